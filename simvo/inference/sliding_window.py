"""Whole-trajectory inference with an overlapping sliding window (the paper's test procedure).

Semantics (normative: the streaming engine must reproduce them exactly)
-----------------------------------------------------------------------
A trajectory has frames ``0 .. N-1`` and motions ``m = 0 .. N-2``, motion ``m`` being
``T_{m,m+1}``, the pose of frame ``m+1`` in the camera frame of frame ``m`` (KITTI axes: x right,
y down, z forward), which the networks output as ``[theta_y, theta_x, theta_z, t_x, t_y, t_z]``
(y-x'-z'' angles in radians, metres).

* ``window`` W >= 2 frames, ``overlap`` O frames with ``1 <= O < W`` (consecutive windows share O
  frames; at least one, or the pair straddling two windows would never be seen). The stride is
  ``S = W - O`` frames (paper: W = 30, O = 15, S = 15).
* Window ``k`` (k = 0, 1, ...) covers frames ``[k S, min(k S + W, N))``. Windows are emitted until
  one reaches the last frame (its stop is N), so there are ``K = 1 + max(0, ceil((N - W) / S))``
  windows and only the last one may be shorter than W (it always holds at least O + 1 >= 2
  frames). A trajectory shorter than one window (N < W) is a single window of N frames.
* Each window is one independent forward pass (its recurrent state starts from zero) and predicts
  the motions of its own consecutive pairs, global motions ``[k S, stop_k - 1)``.
* Window 0 contributes all its motions. Every later window ``k`` contributes only the motions no
  earlier window predicted: global ``[stop_{k-1} - 1, stop_k - 1)``. For a full previous window
  that is ``[k S + O - 1, stop_k - 1)``, i.e. its local motions ``O-1 .. W-2`` (the last S of a
  full window). Every motion is therefore taken from exactly one window, always the earliest that
  contains its pair, and with O - 1 motions of context before it.
* Absolute poses by eq. 2: ``P_0 = I``, ``P_i = P_{i-1} T_{i-1,i}`` with
  ``T = pose6_yxz_to_se3(pose6)``, in float64 (:func:`simvo.geometry.compose_relative_motions`).
  The result is a :class:`~simvo.trajectory.Trajectory` in the KITTI convention (camera-to-world
  of the first camera) with the caller's timestamps.
* N = 1 gives the single identity pose and no motion; N = 0 is an error.

Windows of equal length are stacked into batches of ``batch_windows`` for speed; the model runs
in ``eval()`` mode under ``torch.inference_mode()``. Batching does not change the result (each
window is its own sequence), up to float32 round-off.
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Callable, Protocol, Sequence

import numpy as np

from simvo import geometry as geo
from simvo.errors import ConfigError, TrajectoryError
from simvo.trajectory import Trajectory

#: The paper's test-time window and overlap (FACTS section 3).
DEFAULT_WINDOW_FRAMES = 30
DEFAULT_OVERLAP_FRAMES = 15


@dataclass(frozen=True)
class Window:
    """One window of the plan.

    Attributes:
        start: first frame index (global).
        stop: one past the last frame index (global); the window holds ``stop - start`` frames.
        keep_from: first *global* motion index this window contributes; it contributes motions
            ``keep_from .. stop - 2`` (local indices ``keep_from - start .. stop - start - 2``).
    """

    start: int
    stop: int
    keep_from: int

    @property
    def num_frames(self) -> int:
        return self.stop - self.start

    @property
    def local_keep(self) -> slice:
        """Slice of this window's (num_frames - 1) predicted motions that it contributes."""
        return slice(self.keep_from - self.start, self.num_frames - 1)


def check_window(window: int, overlap: int) -> None:
    """Raise :class:`ConfigError` unless ``window >= 2`` and ``1 <= overlap < window``."""
    if isinstance(window, bool) or not isinstance(window, (int, np.integer)) or window < 2:
        raise ConfigError(f"window must be a whole number of at least 2 frames, got {window!r}")
    if isinstance(overlap, bool) or not isinstance(overlap, (int, np.integer)) or not 1 <= overlap < window:
        raise ConfigError(f"overlap must be a whole number of frames in [1, window - 1] = [1, {window - 1}], "
                          f"got {overlap!r} (windows must share at least one frame so every pair is seen)")


def plan_windows(num_frames: int, window: int = DEFAULT_WINDOW_FRAMES,
                 overlap: int = DEFAULT_OVERLAP_FRAMES) -> list[Window]:
    """The windows covering ``num_frames`` frames (see the module docstring); [] for one frame.

    Raises:
        ConfigError: bad window / overlap.
        TrajectoryError: ``num_frames < 1``.
    """
    check_window(window, overlap)
    n = int(num_frames)
    if n < 1:
        raise TrajectoryError(f"cannot run inference on {num_frames} frames")
    if n == 1:
        return []
    stride = window - overlap
    count = 1 + max(0, math.ceil((n - window) / stride))
    plan: list[Window] = []
    prev_stop = None
    for k in range(count):
        start = k * stride
        stop = min(start + window, n)
        keep_from = start if prev_stop is None else prev_stop - 1
        plan.append(Window(start, stop, keep_from))
        prev_stop = stop
    assert plan[-1].stop == n
    return plan


class FrameSource(Protocol):
    """Normalised network-input frames of one trajectory, loaded on demand."""

    def __len__(self) -> int: ...

    def load(self, start: int, stop: int):
        """Frames ``start .. stop-1`` as a (stop - start, 3, H, W) float32 tensor."""


class TensorFrames:
    """A :class:`FrameSource` over an in-memory (N, 3, H, W) tensor of normalised frames."""

    def __init__(self, frames):
        if frames.ndim != 4 or frames.shape[1] != 3:
            raise ValueError(f"frames must be (N, 3, H, W), got {tuple(frames.shape)}")
        self.frames = frames

    def __len__(self) -> int:
        return int(self.frames.shape[0])

    def load(self, start: int, stop: int):
        return self.frames[start:stop]


class ImageFrames:
    """A :class:`FrameSource` reading image files and preprocessing them on demand.

    Each frame is read (RGB uint8), optionally perturbed by ``corrupt(rgb, frame_index)`` (which
    must be a deterministic function of the index, so overlapping windows see the same frame),
    then turned into a (3, H, W) float32 tensor by ``preprocess`` (resize + normalise). The
    frames of the last loaded range are kept, so overlapping batches decode each image once.

    Args:
        image_paths: one path per frame.
        preprocess: ``rgb (H0, W0, 3) uint8 -> (3, H, W) float32 tensor``.
        corrupt: optional ``(rgb, index) -> rgb`` applied before ``preprocess``.
        read_image: reader, default :func:`simvo.io.images.read_color`.
        threads: decoding threads (OpenCV releases the GIL).
    """

    def __init__(self, image_paths: Sequence, preprocess: Callable, corrupt: Callable | None = None,
                 read_image: Callable | None = None, threads: int = 2):
        self.image_paths = list(image_paths)
        if read_image is None:  # frames of another size than the first are an error naming the frame
            from simvo.io.images import SameSizeReader

            read_image = SameSizeReader(self.image_paths)
        self.preprocess = preprocess
        self.corrupt = corrupt
        self.read_image = read_image
        self.threads = max(1, int(threads))
        self._cache: dict[int, object] = {}

    def __len__(self) -> int:
        return len(self.image_paths)

    def frame(self, index: int):
        """One preprocessed frame (3, H, W)."""
        rgb = self.read_image(self.image_paths[index])
        if self.corrupt is not None:
            rgb = self.corrupt(rgb, index)
        return self.preprocess(rgb)

    def load(self, start: int, stop: int):
        import torch

        todo = [i for i in range(start, stop) if i not in self._cache]
        if self.threads > 1 and len(todo) > 1:
            with ThreadPoolExecutor(self.threads) as pool:
                fresh = dict(zip(todo, pool.map(self.frame, todo)))
        else:
            fresh = {i: self.frame(i) for i in todo}
        frames = [self._cache[i] if i in self._cache else fresh[i] for i in range(start, stop)]
        self._cache = {i: f for i, f in zip(range(start, stop), frames)}
        return torch.stack(frames)


def _model_device(model):
    import torch

    for p in model.parameters():
        return p.device
    for b in model.buffers():
        return b.device
    return torch.device("cpu")


def predict_pose6(model, frames: FrameSource, *, window: int = DEFAULT_WINDOW_FRAMES,
                  overlap: int = DEFAULT_OVERLAP_FRAMES, batch_windows: int = 8, device=None,
                  progress: Callable[[int, int], None] | None = None) -> np.ndarray:
    """Relative motions of a whole trajectory by the sliding-window rule of the module docstring.

    Args:
        model: a ``torch.nn.Module`` mapping (B, n, 3, H, W) normalised frames to (B, n-1, 6)
            ``[theta_y, theta_x, theta_z, t_x, t_y, t_z]``; it is put in ``eval()`` mode.
        frames: the trajectory's frames (a :class:`FrameSource`, e.g. :class:`ImageFrames`).
        window, overlap: frames per window and frames shared by consecutive windows.
        batch_windows: windows of equal length per forward pass.
        device: where to run (default: the model's device).
        progress: optional ``callback(windows_done, windows_total)``.

    Returns:
        (N-1, 6) float64 motions ``T_{m,m+1}`` as pose6 (radians, metres).
    """
    import torch

    if batch_windows < 1:
        raise ConfigError(f"batch_windows must be at least 1, got {batch_windows}")
    plan = plan_windows(len(frames), window, overlap)
    out = np.full((max(len(frames) - 1, 0), 6), np.nan)
    if not plan:
        return out
    device = _model_device(model) if device is None else torch.device(device)
    model.eval()
    done = 0
    with torch.inference_mode():
        i = 0
        while i < len(plan):
            # a batch: up to batch_windows consecutive windows of the same length
            j = i + 1
            while j < len(plan) and j - i < batch_windows and plan[j].num_frames == plan[i].num_frames:
                j += 1
            batch = plan[i:j]
            span = frames.load(batch[0].start, batch[-1].stop)
            stacked = torch.stack([span[w.start - batch[0].start:w.stop - batch[0].start] for w in batch])
            pred = model(stacked.to(device=device, dtype=torch.float32))
            expected = (len(batch), batch[0].num_frames - 1, 6)
            if tuple(pred.shape) != expected:
                raise ValueError(f"model returned {tuple(pred.shape)} for {tuple(stacked.shape)} frames, "
                                 f"expected {expected}")
            pred = pred.detach().to("cpu", torch.float64).numpy()
            for w, p in zip(batch, pred):
                out[w.keep_from:w.stop - 1] = p[w.local_keep]
            done += len(batch)
            if progress is not None:
                progress(done, len(plan))
            i = j
    if not np.all(np.isfinite(out)):
        raise TrajectoryError("the model predicted NaN or infinite motions")
    return out


def compose_pose6(pose6, timestamps_s) -> Trajectory:
    """Eq. 2 over (N-1, 6) pose6 motions: an N-pose :class:`Trajectory` starting at the identity."""
    p = np.asarray(pose6, dtype=np.float64).reshape(-1, 6)
    t = np.asarray(timestamps_s, dtype=np.float64).reshape(-1)
    if t.shape[0] != p.shape[0] + 1:
        raise TrajectoryError(f"{p.shape[0]} motions need {p.shape[0] + 1} timestamps, got {t.shape[0]}")
    return Trajectory.from_matrices(geo.compose_relative_motions(geo.pose6_yxz_to_se3(p)), t)


def infer_trajectory(model, frames: FrameSource, timestamps_s, **kwargs) -> Trajectory:
    """:func:`predict_pose6` then :func:`compose_pose6`: the estimated trajectory (KITTI convention)."""
    return compose_pose6(predict_pose6(model, frames, **kwargs), timestamps_s)
