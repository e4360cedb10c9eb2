"""The training dataset: segments of cached frames with their relative-motion targets.

``SegmentDataset[i]`` (or ``[(i, epoch)]``, as :class:`~simvo.data.segments.LengthGroupedBatchSampler`
yields) returns ``(frames, targets)``:

* ``frames``: (L, 3, H, W) float32, normalised (:mod:`simvo.data.normalization`), augmented
  when augmentation is on, with a generator seeded from ``(seed, epoch, i)`` only;
* ``targets``: (L-1, 6) float32 ``[theta_y, theta_x, theta_z, t_x, t_y, t_z]``; with ``heights_m``
  the translation is over the earlier frame's height above the ground, ``t * GROUND_HEIGHT_UNIT_M /
  h`` (:mod:`simvo.data.ground_heights`).

With ``motion_augment`` (:mod:`simvo.data.motion_augment`) a segment may instead hold strided,
reversed or repeated frames of its sequence (:meth:`SegmentDataset.plan`), with targets composed
to match; its plan is drawn from ``(seed, epoch, i, 1)``, a stream apart from the photometric one.

Frames come from the uint8 memory maps of :class:`~simvo.data.cache.FrameCache`, opened lazily
in each DataLoader worker (a memmap is never pickled).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import torch

from simvo import geometry as geo
from simvo.data.augment import AugmentConfig, augment_segment
from simvo.data.cache import FrameCache
from simvo.data.ground_heights import over_height_factors
from simvo.data.motion_augment import MotionAugmentConfig, SegmentPlan, draw_plan, plain_plan, plan_targets
from simvo.data.normalization import Normalization
from simvo.data.segments import Segment, draw_segments, segment_targets
from simvo.data.sources import FrameSequence


class SegmentDataset(torch.utils.data.Dataset):
    """Segments of ``sequences`` read from ``cache``.

    Args:
        sequences: the trajectories (their caches must be built: ``cache.ensure(seq)``).
        cache: the frame cache at the model's input size.
        normalization: per-channel stats.
        seed: draws the segment lengths and seeds augmentation.
        augment: augmentation ranges, or None for none (validation).
        min_frames, max_frames: segment length range (frames).
        motion_augment: time reversal / frame skipping / static segments, or None (or disabled) for none.
        heights_m: per sequence, (F,) every frame's height above the ground (m), for translation-over-height
            targets (:func:`simvo.data.ground_heights.ground_heights_for`); None: metric targets.
    """

    def __init__(self, sequences: Sequence[FrameSequence], cache: FrameCache, normalization: Normalization,
                 seed: int = 0, augment: AugmentConfig | None = None, min_frames: int = 5, max_frames: int = 7,
                 motion_augment: MotionAugmentConfig | None = None, heights_m: Sequence[np.ndarray] | None = None):
        self.sequences = list(sequences)
        if heights_m is not None:
            heights_m = [np.asarray(h, dtype=np.float64) for h in heights_m]
            if len(heights_m) != len(self.sequences) or any(h.shape != (s.num_frames,)
                                                            for h, s in zip(heights_m, self.sequences)):
                raise ValueError("heights_m needs one (F,) array per sequence")
        self.heights_m = heights_m
        self.cache = cache
        self.normalization = normalization
        self.seed = int(seed)
        self.augment = augment
        self.segments: list[Segment] = draw_segments([s.num_frames for s in self.sequences], seed, min_frames, max_frames)
        self._targets = [segment_targets(self.sequences[g.sequence_index].T_w_cam[g.start:g.start + g.length])
                         .astype(np.float32) for g in self.segments]
        self.motion_augment = motion_augment if motion_augment is not None and motion_augment.enabled else None
        # consecutive motions of every sequence, for composed targets (only needed with motion augmentation)
        self._motions = ([geo.relative_motions(s.T_w_cam) for s in self.sequences]
                         if self.motion_augment is not None else [])
        self._maps: dict[int, np.memmap] = {}

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_maps"] = {}
        return state

    def __len__(self) -> int:
        return len(self.segments)

    @property
    def lengths(self) -> list[int]:
        """Frames per segment (for the batch sampler)."""
        return [g.length for g in self.segments]

    def plan(self, index: int, epoch: int = 0) -> SegmentPlan:
        """Which frames of its sequence segment ``index`` holds in ``epoch`` (as recorded without motion augmentation)."""
        seg = self.segments[int(index)]
        if self.motion_augment is None:
            return plain_plan(seg.start, seg.length)
        rng = np.random.default_rng([self.seed, int(epoch), int(index), 1])
        return draw_plan(rng, self.motion_augment, seg.start, seg.length,
                         self.sequences[seg.sequence_index].num_frames)

    def _frames_u8(self, seg: Segment, plan: SegmentPlan) -> np.ndarray:
        m = self._maps.get(seg.sequence_index)
        if m is None:
            m = self._maps[seg.sequence_index] = self.cache.open(self.sequences[seg.sequence_index])
        if plan.is_plain:
            return np.array(m[seg.start:seg.start + seg.length])
        return np.array(m[plan.frame_indices])

    def __getitem__(self, key) -> tuple[torch.Tensor, torch.Tensor]:
        index, epoch = (key if isinstance(key, tuple) else (key, 0))
        seg = self.segments[int(index)]
        plan = self.plan(int(index), int(epoch))
        frames01 = torch.from_numpy(self._frames_u8(seg, plan)).permute(0, 3, 1, 2).to(torch.float32) / 255.0
        if self.augment is not None:
            rng = np.random.default_rng([self.seed, int(epoch), int(index)])
            frames01 = augment_segment(frames01, rng, self.augment, self.normalization.mean_rgb)
        if plan.is_plain:
            targets = self._targets[int(index)]
        else:
            targets = plan_targets(self._motions[seg.sequence_index], plan.frame_indices).astype(np.float32)
        if self.heights_m is not None:
            # each pair's translation over the height of the frame it is expressed in: the pair's first in the
            # segment (in a reversed segment, the later one in time)
            f = over_height_factors(self.heights_m[seg.sequence_index], plan.frame_indices[:-1])
            targets = targets.copy()
            targets[:, 3:6] *= f.astype(np.float32)[:, None]
        return self.normalization.apply(frames01), torch.from_numpy(targets)
