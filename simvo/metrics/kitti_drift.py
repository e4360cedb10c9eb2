"""The KITTI odometry drift metric (t_rel, r_rel) exactly as the devkit computes it (numpy only).

Devkit ``evaluate_odometry.cpp`` (``calcSequenceErrors``), see ``shared/docs/FACTS.md`` section 2:

* segment lengths 100, 200, ..., 800 m of ground-truth path;
* a segment starts every ``step`` frames (devkit: 10 frames = one second at 10 Hz);
* its last frame is the first frame whose cumulative ground-truth path distance *exceeds*
  (``>``) the start's distance plus the length; starts without such a frame are skipped;
* error pose ``E = inv(inv(P_est[f]) P_est[l]) (inv(P_gt[f]) P_gt[l])``;
  ``r_err = acos(clamp((trace(R_E) - 1) / 2, -1, 1)) / length`` in rad/m and
  ``t_err = |t_E| / length`` as a fraction;
* the overall figures are the plain mean over all (start, length) entries; a length with no
  segment has no entry (reported as ``None``).

The estimate is *not* aligned to the ground truth (the devkit does not align): a constant scale
error of 10 % shows up as ~10 % t_rel on straight segments.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from simvo.errors import TrajectoryError
from simvo.metrics._poses import as_pose_stack, check_same_length, path_distances_m, truncate_at_path_length

#: Segment lengths of the KITTI odometry benchmark, metres.
KITTI_LENGTHS_M: tuple[float, ...] = (100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0)

_DEG_PER_100M_PER_RAD_PER_M = 100.0 * 180.0 / np.pi


@dataclass(frozen=True)
class LengthDrift:
    """Mean drift over the segments of one length.

    Attributes:
        length_m: segment length, metres.
        num_segments: how many (start, length) entries were averaged.
        t_err_fraction: mean translation error per metre travelled (0.1 = 10 %).
        r_err_rad_per_m: mean rotation error per metre travelled, rad/m.
    """

    length_m: float
    num_segments: int
    t_err_fraction: float
    r_err_rad_per_m: float

    @property
    def t_err_percent(self) -> float:
        """Translation drift in percent."""
        return 100.0 * self.t_err_fraction

    @property
    def r_err_deg_per_100m(self) -> float:
        """Rotation drift in degrees per 100 m."""
        return self.r_err_rad_per_m * _DEG_PER_100M_PER_RAD_PER_M


@dataclass(frozen=True)
class DriftSegments:
    """Every (start, length) entry, in the devkit's order (start outer, length inner); (S,) arrays.

    Attributes:
        first_frame: start frame index.
        last_frame: end frame index (first frame beyond ``length_m`` of ground-truth path).
        length_m: segment length, metres.
        t_err_fraction: ``|t_E| / length``.
        r_err_rad_per_m: ``angle(R_E) / length``, rad/m.
        speed_m_per_s: ``length / (num_frames / rate_hz)`` with ``num_frames = last - first + 1``
            (the devkit's definition, at ``rate_hz`` instead of its fixed 10 Hz).
    """

    first_frame: np.ndarray
    last_frame: np.ndarray
    length_m: np.ndarray
    t_err_fraction: np.ndarray
    r_err_rad_per_m: np.ndarray
    speed_m_per_s: np.ndarray

    def __len__(self) -> int:
        return int(self.first_frame.shape[0])


@dataclass(frozen=True)
class KittiDriftResult:
    """KITTI drift of one estimate against its ground truth.

    Attributes:
        t_rel_fraction: overall mean translation drift (fraction; NaN if no segment fits).
        r_rel_rad_per_m: overall mean rotation drift, rad/m (NaN if no segment fits).
        per_length: segment length (metres) -> :class:`LengthDrift`, or ``None`` where the
            trajectory is too short for any segment of that length.
        segments: every (start, length) entry.
        step_frames: start-frame spacing used.
        rate_hz: frame rate used for the speeds.
        num_frames: frames evaluated (after truncation).
        path_length_m: ground-truth path length of the evaluated frames, metres.
        max_length_m: truncation applied (None = none).
    """

    t_rel_fraction: float
    r_rel_rad_per_m: float
    per_length: dict[float, LengthDrift | None]
    segments: DriftSegments
    step_frames: int
    rate_hz: float
    num_frames: int
    path_length_m: float
    max_length_m: float | None

    @property
    def t_rel_percent(self) -> float:
        """Overall translation drift in percent."""
        return 100.0 * self.t_rel_fraction

    @property
    def r_rel_deg_per_100m(self) -> float:
        """Overall rotation drift in degrees per 100 m."""
        return self.r_rel_rad_per_m * _DEG_PER_100M_PER_RAD_PER_M


def default_step_frames(rate_hz: float) -> int:
    """One second of frames, the devkit's start spacing (10 at 10 Hz, 25 at 25 Hz); at least 1."""
    if not rate_hz > 0:
        raise TrajectoryError(f"frame rate must be positive, got {rate_hz} Hz")
    return max(1, int(round(rate_hz)))


def kitti_drift(
    T_w_gt,
    T_w_est,
    *,
    lengths_m=KITTI_LENGTHS_M,
    step_frames: int | None = None,
    rate_hz: float = 10.0,
    max_length_m: float | None = None,
) -> KittiDriftResult:
    """KITTI translational and rotational drift, as the devkit's ``calcSequenceErrors``.

    Args:
        T_w_gt: (N, 4, 4) ground-truth poses ``T_world_cam`` (or a :class:`Trajectory`).
        T_w_est: (N, 4, 4) estimated poses, frame by frame with the ground truth.
        lengths_m: segment lengths, metres (default 100..800 step 100).
        step_frames: start-frame spacing; default one second of frames at ``rate_hz``.
        rate_hz: frame rate, Hz (used for the default step and the segment speeds).
        max_length_m: truncate both trajectories at this ground-truth path length first
            (the paper uses 1,000 m); None evaluates everything.

    Returns:
        A :class:`KittiDriftResult`.

    Raises:
        TrajectoryError: malformed poses, different lengths, bad step, rate or lengths.
    """
    T_gt = as_pose_stack(T_w_gt, "ground truth")
    T_est = as_pose_stack(T_w_est, "estimate")
    check_same_length(T_gt, T_est)
    step = default_step_frames(rate_hz) if step_frames is None else int(step_frames)
    if step < 1:
        raise TrajectoryError(f"step must be at least 1 frame, got {step_frames}")
    lengths = tuple(float(x) for x in lengths_m)
    if not lengths or any(not x > 0 for x in lengths):
        raise TrajectoryError(f"segment lengths must be positive, got {lengths_m}")
    T_gt, T_est = truncate_at_path_length(T_gt, T_est, max_length_m)

    dist = path_distances_m(T_gt)
    n = T_gt.shape[0]
    first = np.arange(0, n, step)
    # (starts, lengths) grid, start outer and length inner like the devkit's loops
    ff = np.repeat(first, len(lengths))
    ll = np.tile(np.asarray(lengths), first.shape[0])
    # first index i with dist[i] > dist[first] + length (dist is non-decreasing)
    last = np.searchsorted(dist, dist[ff] + ll, side="right")
    keep = last < n
    ff, ll, last = ff[keep], ll[keep], last[keep]

    if ff.size:
        inv = np.linalg.inv
        delta_gt = inv(T_gt[ff]) @ T_gt[last]
        delta_est = inv(T_est[ff]) @ T_est[last]
        E = inv(delta_est) @ delta_gt
        d = 0.5 * (E[:, 0, 0] + E[:, 1, 1] + E[:, 2, 2] - 1.0)
        r_err = np.arccos(np.maximum(np.minimum(d, 1.0), -1.0)) / ll
        t = E[:, :3, 3]
        t_err = np.sqrt(t[:, 0] ** 2 + t[:, 1] ** 2 + t[:, 2] ** 2) / ll
        num_frames = (last - ff + 1).astype(np.float64)
        speed = ll / ((1.0 / rate_hz) * num_frames)
    else:
        r_err = t_err = speed = np.zeros(0)
    segments = DriftSegments(ff, last, ll, t_err, r_err, speed)

    per_length: dict[float, LengthDrift | None] = {}
    for length in lengths:
        sel = ll == length
        count = int(np.count_nonzero(sel))
        per_length[length] = (
            LengthDrift(length, count, float(np.mean(t_err[sel])), float(np.mean(r_err[sel]))) if count else None
        )

    return KittiDriftResult(
        t_rel_fraction=float(np.mean(t_err)) if t_err.size else float("nan"),
        r_rel_rad_per_m=float(np.mean(r_err)) if r_err.size else float("nan"),
        per_length=per_length,
        segments=segments,
        step_frames=step,
        rate_hz=float(rate_hz),
        num_frames=n,
        path_length_m=float(dist[-1]),
        max_length_m=None if max_length_m is None else float(max_length_m),
    )
