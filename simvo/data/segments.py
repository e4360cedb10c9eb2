"""Training segments: random-length windows of a sequence, their targets, and length-grouped batches.

* Segments are 5 to 7 frames long (the paper's range), drawn once from the seed: each
  sequence is cut into consecutive segments whose lengths are drawn uniformly, and each
  segment starts on the last frame of the previous one, so every consecutive motion of the
  sequence is in exactly one segment.
* Targets are the paper's 6-vectors ``[theta_y, theta_x, theta_z, t_x, t_y, t_z]`` of each
  consecutive relative motion ``T_{i-1,i}`` of the segment re-based at its first frame.
* Batching: segments of different lengths cannot be stacked, so the batch sampler groups
  segments of equal length (as DeepVO-pytorch does) rather than padding (padding would leak
  into the bidirectional LSTM and the attention).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator, Sequence

import numpy as np
import torch

from simvo import geometry as geo


@dataclass(frozen=True)
class Segment:
    """Frames ``start .. start + length - 1`` of sequence ``sequence_index``."""

    sequence_index: int
    start: int
    length: int


def draw_segments(num_frames: Sequence[int], seed: int, min_frames: int = 5, max_frames: int = 7) -> list[Segment]:
    """Cut every sequence into consecutive segments of random length in ``[min_frames, max_frames]``.

    Lengths come from ``numpy.random.default_rng([seed, sequence_index])``, so a sequence's
    segments do not change when other sequences are added. A tail shorter than
    ``min_frames`` is dropped.
    """
    if not 2 <= min_frames <= max_frames:
        raise ValueError(f"segment lengths must satisfy 2 <= min <= max, got {min_frames}, {max_frames}")
    out: list[Segment] = []
    for s, n in enumerate(num_frames):
        rng = np.random.default_rng([int(seed), s])
        start = 0
        while start + min_frames <= n:
            length = min(int(rng.integers(min_frames, max_frames + 1)), n - start)
            out.append(Segment(s, start, length))
            start += length - 1
    return out


def rebase(T_w_cam: np.ndarray) -> np.ndarray:
    """Express (N, 4, 4) poses relative to the first: ``inv(P_0) P_i`` (first pose = identity)."""
    T = np.asarray(T_w_cam, dtype=np.float64)
    return geo.se3_inverse(T[0]) @ T


def segment_targets(T_w_cam: np.ndarray) -> np.ndarray:
    """Targets (N-1, 6) float64 of a segment's (N, 4, 4) KITTI-convention camera poses.

    Row i is ``se3_to_pose6_yxz(T_{i,i+1})`` with ``T_{i,i+1} = inv(P_i) P_{i+1}`` of the
    re-based poses: y-x'-z'' angles (radians) and translation (metres) in camera i's frame.
    Composing them with eq. 2 gives back the re-based poses.
    """
    return geo.se3_to_pose6_yxz(geo.relative_motions(rebase(T_w_cam)))


class LengthGroupedBatchSampler(torch.utils.data.Sampler):
    """Batches of equal-length segments, in an order that depends on ``(seed, epoch)`` only.

    Each epoch, indices of each length are shuffled with a ``torch.Generator`` seeded from
    ``(seed, epoch)``, cut into batches of ``batch_size`` and the batches shuffled. Every
    item yielded is ``(segment_index, epoch)`` so the dataset can seed augmentation from it
    without shared state (safe with DataLoader workers).

    Distributed runs: ``DistributedSampler`` cannot keep lengths grouped, so this sampler
    shards itself: every rank builds the same global batches and takes elements
    ``rank::world_size`` of each, batches with fewer than ``world_size`` segments are dropped,
    so every rank runs the same number of steps (the trainer weights each rank's loss by its
    share of the global batch).

    With ``shard_batches=True`` (validation, no gradient synchronisation) whole batches go to
    the ranks in turn instead and none is dropped.

    Args:
        lengths: frames per segment, indexed like the dataset.
        batch_size: segments per global batch (the paper uses 15).
        shuffle: False keeps the natural order (validation).
    """

    def __init__(self, lengths: Sequence[int], batch_size: int, seed: int = 0, shuffle: bool = True,
                 rank: int = 0, world_size: int = 1, shard_batches: bool = False):
        if batch_size < 1:
            raise ValueError(f"batch size must be positive, got {batch_size}")
        self.lengths = np.asarray(lengths, dtype=np.int64)
        self.batch_size = int(batch_size)
        self.seed, self.shuffle = int(seed), bool(shuffle)
        self.rank, self.world_size = int(rank), int(world_size)
        self.shard_batches = bool(shard_batches)
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def global_batches(self) -> list[list[int]]:
        """The epoch's batches of segment indices before sharding."""
        gen = torch.Generator().manual_seed(self.seed * 1_000_003 + self.epoch)
        batches: list[list[int]] = []
        for length in np.unique(self.lengths):
            idx = np.flatnonzero(self.lengths == length)
            if self.shuffle:
                idx = idx[torch.randperm(len(idx), generator=gen).numpy()]
            batches += [idx[i:i + self.batch_size].tolist() for i in range(0, len(idx), self.batch_size)]
        if not self.shard_batches:
            batches = [b for b in batches if len(b) >= self.world_size]
        if self.shuffle:
            batches = [batches[i] for i in torch.randperm(len(batches), generator=gen).tolist()]
        return batches

    def _local(self) -> list[list[int]]:
        batches = self.global_batches()
        if self.shard_batches:
            return batches[self.rank::self.world_size]
        return [b[self.rank::self.world_size] for b in batches]

    def __iter__(self) -> Iterator[list[tuple[int, int]]]:
        for batch in self._local():
            yield [(i, self.epoch) for i in batch]

    def __len__(self) -> int:
        return len(self._local())
