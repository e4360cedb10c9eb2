"""Motion augmentation of training segments: time reversal, frame skipping, static segments.

Issue 14: every training flight moves forward at cruise speed, so a network can score well by
predicting "forward at the mean speed" for every pair. These augmentations change *which frames*
a segment holds, and its targets with them, so that only reading the pixels predicts the motion:

* **frame skipping** (``max_stride`` > 1): the segment takes every ``stride``-th frame, stride
  drawn uniformly from ``1 .. max_stride``; each target is the composition of the ``stride``
  recorded motions between its two frames (``T_{a,a+s} = T_{a,a+1} ... T_{a+s-1,a+s}``). The
  stride is lowered to the largest that fits when the sequence ends before the strided segment would.
* **time reversal** (``reverse_probability``): the frames in reverse order; each target is the
  inverse of a recorded (possibly composed) motion, in reverse order.
* **static segments** (``static_probability``): one frame of the segment's span repeated for the
  whole segment; every target is the identity (exactly zero).

A segment's plan (:class:`SegmentPlan`) is drawn from a generator the dataset seeds from
``(seed, epoch, segment index)`` on a stream of its own (so turning these on does not change the
photometric augmentation's draws), always with the same draws in the same order: ``u_static``,
the static frame's offset, the stride, ``u_reverse``. A static segment ignores stride and reversal.

Targets (:func:`plan_targets`) are composed from the sequence's consecutive relative motions
``T_{i,i+1} = inv(P_i) P_{i+1}`` (KITTI camera frame of the earlier frame), and converted to the
paper's 6-vectors ``[theta_y, theta_x, theta_z, t_x, t_y, t_z]`` (y-x'-z'' radians, metres).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from simvo import geometry as geo

#: Probabilities ``simvo train --motion-augment`` uses (each option can be given on its own too).
SUGGESTED_REVERSE_PROBABILITY = 0.25
SUGGESTED_STATIC_PROBABILITY = 0.1
SUGGESTED_MAX_STRIDE = 3


@dataclass(frozen=True)
class MotionAugmentConfig:
    """How often each motion augmentation is applied to a training segment.

    Attributes:
        reverse_probability: chance a segment is played backwards, in [0, 1].
        static_probability: chance a segment is one frame repeated, in [0, 1].
        max_stride: frame skipping: stride drawn uniformly from 1 .. max_stride (1 = off).
    """

    reverse_probability: float = 0.0
    static_probability: float = 0.0
    max_stride: int = 1

    def __post_init__(self) -> None:
        for key in ("reverse_probability", "static_probability"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0.0 <= v <= 1.0:
                raise ValueError(f"{key} must be a probability in [0, 1], got {v!r}")
        if isinstance(self.max_stride, bool) or not isinstance(self.max_stride, (int, np.integer)) \
                or self.max_stride < 1:
            raise ValueError(f"max_stride must be a whole number >= 1, got {self.max_stride!r}")

    @property
    def enabled(self) -> bool:
        """Whether any augmentation can change a segment."""
        return self.reverse_probability > 0 or self.static_probability > 0 or self.max_stride > 1

    @classmethod
    def suggested(cls) -> "MotionAugmentConfig":
        """Reversal 25%, static 10%, strides 1-3 (the ``simvo train --motion-augment`` defaults)."""
        return cls(SUGGESTED_REVERSE_PROBABILITY, SUGGESTED_STATIC_PROBABILITY, SUGGESTED_MAX_STRIDE)


@dataclass(frozen=True)
class SegmentPlan:
    """Which frames one training segment holds.

    Attributes:
        frame_indices: (L,) int64 indices into the sequence, in the order the network sees them.
        stride: frames between consecutive indices (1 for a static segment).
        reversed: played backwards.
        static: one frame repeated.
    """

    frame_indices: np.ndarray
    stride: int
    reversed: bool
    static: bool

    @property
    def is_plain(self) -> bool:
        """The segment as recorded (consecutive frames, forwards)."""
        return not self.static and not self.reversed and self.stride == 1


def plain_plan(start: int, length: int) -> SegmentPlan:
    """Frames ``start .. start + length - 1`` as recorded."""
    return SegmentPlan(np.arange(start, start + length, dtype=np.int64), 1, False, False)


def draw_plan(rng: np.random.Generator, cfg: MotionAugmentConfig, start: int, length: int,
              sequence_frames: int) -> SegmentPlan:
    """The plan of a segment of ``length`` frames starting at ``start`` in a sequence of ``sequence_frames``.

    Draws, always all four and in this order: ``u_static``, the static frame's offset in
    ``[0, length)``, the stride in ``[1, max_stride]``, ``u_reverse`` (module docstring).
    """
    if length < 2 or start < 0 or start + length > sequence_frames:
        raise ValueError(f"segment [{start}, {start + length}) does not fit a sequence of {sequence_frames} frames")
    u_static = rng.random()
    offset = int(rng.integers(0, length))
    stride = int(rng.integers(1, cfg.max_stride + 1))
    u_reverse = rng.random()
    if u_static < cfg.static_probability:
        return SegmentPlan(np.full(length, start + offset, dtype=np.int64), 1, False, True)
    stride = max(1, min(stride, (sequence_frames - 1 - start) // (length - 1)))
    idx = start + stride * np.arange(length, dtype=np.int64)
    rev = u_reverse < cfg.reverse_probability
    return SegmentPlan(idx[::-1].copy() if rev else idx, stride, bool(rev), False)


def plan_targets(T_rel: np.ndarray, frame_indices) -> np.ndarray:
    """Targets (L-1, 6) float64 of a segment holding ``frame_indices`` of a sequence.

    Args:
        T_rel: (F-1, 4, 4) the sequence's consecutive motions ``T_{i,i+1}`` (:func:`simvo.geometry.relative_motions`).
        frame_indices: (L,) the segment's frames in order.

    Returns:
        Row k: the motion from frame ``a = idx[k]`` to ``b = idx[k+1]`` in a's camera frame, as pose6: the
        identity (exact zeros) when a == b, the product ``T_{a,a+1} ... T_{b-1,b}`` when b > a, and the
        inverse of ``T_{b,b+1} ... T_{a-1,a}`` when b < a.
    """
    idx = np.asarray(frame_indices, dtype=np.int64)
    out = np.zeros((len(idx) - 1, 6))
    for k, (a, b) in enumerate(zip(idx[:-1], idx[1:])):
        if a == b:
            continue
        lo, hi = (a, b) if b > a else (b, a)
        T = np.eye(4)
        for i in range(lo, hi):
            T = T @ T_rel[i]
        out[k] = geo.se3_to_pose6_yxz(T if b > a else geo.se3_inverse(T))
    return out
