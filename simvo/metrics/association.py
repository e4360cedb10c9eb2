"""Pairing of two timestamped trajectories by nearest timestamp (numpy only).

Same rule as ``evo.core.sync.associate_trajectories`` (nearest-time method): every timestamp of
the trajectory with fewer poses is paired with the nearest timestamp of the other one if they
differ by at most ``max_diff_s``; unpaired poses are dropped. Ties go to the earlier stamp.
"""

from __future__ import annotations

import numpy as np

from simvo.errors import TrajectoryError


def associate_timestamps(
    stamps_gt_s, stamps_est_s, *, max_diff_s: float = 0.01
) -> tuple[np.ndarray, np.ndarray]:
    """Indices ``(idx_gt, idx_est)`` of matched poses, in increasing time.

    Args:
        stamps_gt_s: (N,) strictly increasing ground-truth timestamps, seconds.
        stamps_est_s: (M,) strictly increasing estimate timestamps, seconds.
        max_diff_s: largest accepted time difference, seconds.

    Raises:
        TrajectoryError: timestamps not increasing, a negative tolerance, or no match at all.
    """
    t_gt = np.asarray(stamps_gt_s, dtype=np.float64).reshape(-1)
    t_est = np.asarray(stamps_est_s, dtype=np.float64).reshape(-1)
    if max_diff_s < 0:
        raise TrajectoryError(f"timestamp tolerance must be >= 0, got {max_diff_s} s")
    for name, t in (("ground-truth", t_gt), ("estimate", t_est)):
        if t.size == 0 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
            raise TrajectoryError(f"{name} timestamps must be finite and strictly increasing")
    est_shorter = t_est.size < t_gt.size
    short, long_ = (t_est, t_gt) if est_shorter else (t_gt, t_est)

    k = np.clip(np.searchsorted(long_, short, side="right"), 0, long_.size - 1)
    diff_ub = long_[k] - short  # may be negative when clamped at the end
    diff_lb = np.where(k > 0, short - long_[np.maximum(k - 1, 0)], np.inf)
    take_ub = (np.abs(diff_ub) <= max_diff_s) & (np.abs(diff_ub) < diff_lb)
    take_lb = ~take_ub & (diff_lb <= max_diff_s) & (diff_lb <= np.abs(diff_ub))
    idx_short = np.flatnonzero(take_ub | take_lb)
    idx_long = np.where(take_ub, k, k - 1)[idx_short]
    if idx_short.size == 0:
        raise TrajectoryError(
            f"no timestamps of the ground truth and the estimate agree within {max_diff_s} s "
            "(do both files use the same clock?)"
        )
    return (idx_long, idx_short) if est_shorter else (idx_short, idx_long)
