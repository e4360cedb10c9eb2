"""Per-pair errors of an estimate: what a front end reads from each consecutive frame pair.

For consecutive frames ``(i-1, i)`` the relative motions ``T_{i-1,i} = inv(T_w_{i-1}) T_w_i`` of the
ground truth and of the estimate are compared:

* rotation error: the angle of ``R_gt^T R_est`` (deg), every pair;
* translation-direction error: the angle between ``t_gt`` and ``t_est`` (deg), only for pairs whose
  ground-truth step exceeds ``min_step_m`` (below it the direction is noise). A pair whose estimate
  has no translation (``|t_est| <= 1e-12``; the zero-motion baseline, a standstill) has no
  direction: it is counted in ``num_pairs_without_direction`` and left out of the direction figures.

Both are scale-free, so a monocular front end is judged on what it reads, not on its scale policy.
No alignment: relative motions do not depend on the world frame. Numpy only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from simvo import geometry as geo
from simvo.errors import TrajectoryError
from simvo.metrics._poses import as_pose_stack, rotation_angles_rad

#: Default ground-truth step (m) below which a pair has no direction figure.
MIN_STEP_M = 0.01


@dataclass(frozen=True)
class PairErrors:
    """Per-pair errors of one estimate (see the module docstring).

    Attributes:
        rot_err_deg: (N-1,) rotation error of every pair, degrees.
        dir_err_deg: (N-1,) translation-direction error, degrees; NaN where the ground-truth step is
            at most ``min_step_m`` or the estimate has no translation.
        gt_step_m: (N-1,) ground-truth step lengths, metres.
        min_step_m: the direction threshold used.
    """

    rot_err_deg: np.ndarray
    dir_err_deg: np.ndarray
    gt_step_m: np.ndarray
    min_step_m: float

    @property
    def num_pairs(self) -> int:
        return int(self.rot_err_deg.shape[0])

    @property
    def num_direction_pairs(self) -> int:
        """Pairs with a direction figure."""
        return int(np.isfinite(self.dir_err_deg).sum())

    @property
    def num_pairs_without_direction(self) -> int:
        """Pairs moving more than ``min_step_m`` whose estimate has no translation."""
        return int(((self.gt_step_m > self.min_step_m) & ~np.isfinite(self.dir_err_deg)).sum())

    def summary(self) -> dict:
        """JSON-ready medians and means (None where no pair counts)."""
        d = self.dir_err_deg[np.isfinite(self.dir_err_deg)]
        r = self.rot_err_deg
        return {
            "num_pairs": self.num_pairs,
            "min_step_m": self.min_step_m,
            "num_direction_pairs": int(d.size),
            "num_pairs_without_direction": self.num_pairs_without_direction,
            "dir_err_median_deg": float(np.median(d)) if d.size else None,
            "dir_err_mean_deg": float(np.mean(d)) if d.size else None,
            "rot_err_median_deg": float(np.median(r)) if r.size else None,
            "rot_err_mean_deg": float(np.mean(r)) if r.size else None,
        }


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle between rows of (n, 3) vectors, degrees (atan2 form: exact near 0 and 180)."""
    cross = np.linalg.norm(np.cross(a, b), axis=1)
    dot = np.sum(a * b, axis=1)
    return np.degrees(np.arctan2(cross, dot))


def pair_errors(T_gt, T_est, min_step_m: float = MIN_STEP_M) -> PairErrors:
    """Per-pair rotation and translation-direction errors of ``T_est`` against ``T_gt``.

    Args:
        T_gt, T_est: (N, 4, 4) poses ``T_world_cam`` (or Trajectories), frame by frame, any axes
            convention as long as both use the same one.
        min_step_m: ground-truth steps at or below this get no direction figure.

    Returns:
        :class:`PairErrors`.
    """
    A, B = as_pose_stack(T_gt), as_pose_stack(T_est)
    if A.shape != B.shape:
        raise TrajectoryError(f"ground truth {A.shape} and estimate {B.shape} differ in shape")
    ra = geo.relative_motions(A)
    rb = geo.relative_motions(B)
    dR = np.swapaxes(ra[:, :3, :3], 1, 2) @ rb[:, :3, :3]
    rot = np.degrees(rotation_angles_rad(dR))  # atan2 form: accurate for small angles
    ta, tb = ra[:, :3, 3], rb[:, :3, 3]
    step = np.linalg.norm(ta, axis=1)
    ok = (step > min_step_m) & (np.linalg.norm(tb, axis=1) > 1e-12)
    d = np.full(step.shape, np.nan)
    if ok.any():
        d[ok] = _angle_deg(ta[ok], tb[ok])
    return PairErrors(rot, d, step, float(min_step_m))


def pool_pair_errors(parts) -> PairErrors:
    """The pairs of several trajectories as one :class:`PairErrors` (they must share ``min_step_m``)."""
    parts = list(parts)
    if not parts:
        empty = np.zeros(0)
        return PairErrors(empty, empty, empty, MIN_STEP_M)
    steps = {p.min_step_m for p in parts}
    if len(steps) != 1:
        raise TrajectoryError(f"pair errors with different direction thresholds {sorted(steps)} cannot be pooled")
    return PairErrors(np.concatenate([p.rot_err_deg for p in parts]), np.concatenate([p.dir_err_deg for p in parts]),
                      np.concatenate([p.gt_step_m for p in parts]), steps.pop())
