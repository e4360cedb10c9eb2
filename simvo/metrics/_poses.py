"""Input checks shared by the metrics: pose stacks, rotation angles, path lengths (numpy only)."""

from __future__ import annotations

import numpy as np

from simvo.errors import TrajectoryError
from simvo.trajectory import Trajectory

#: Largest |R^T R - I| entry accepted for a rotation block (KITTI files carry 9-10 digits).
ROTATION_TOLERANCE = 1e-3


def as_pose_stack(poses, what: str = "trajectory") -> np.ndarray:
    """(N, 4, 4) float64 poses ``T_world_body`` from a :class:`Trajectory` or an array.

    The array is used exactly as given (no re-orthonormalisation), so that results reproduce
    reference evaluators that read the raw file values.

    Raises:
        TrajectoryError: wrong shape, no poses, NaN/infinity, a bottom row other than
            ``[0, 0, 0, 1]`` or a 3x3 block that is not a rotation (tolerance 1e-3).
    """
    if isinstance(poses, Trajectory):
        return poses.as_matrices()
    T = np.asarray(poses, dtype=np.float64)
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise TrajectoryError(f"{what}: expected an (N, 4, 4) pose stack, got shape {T.shape}")
    if T.shape[0] == 0:
        raise TrajectoryError(f"{what}: no poses")
    if not np.all(np.isfinite(T)):
        bad = int(np.flatnonzero(~np.isfinite(T).all(axis=(1, 2)))[0])
        raise TrajectoryError(f"{what}: pose {bad} contains NaN or infinity")
    if np.any(np.abs(T[:, 3, :] - np.array([0.0, 0.0, 0.0, 1.0])) > 1e-12):
        raise TrajectoryError(f"{what}: bottom row of a pose is not [0, 0, 0, 1]")
    R = T[:, :3, :3]
    err = np.abs(R @ np.swapaxes(R, 1, 2) - np.eye(3)).max(axis=(1, 2))
    bad = np.flatnonzero((err > ROTATION_TOLERANCE) | (np.linalg.det(R) < 0))
    if bad.size:
        raise TrajectoryError(f"{what}: the 3x3 block of pose {int(bad[0])} is not a rotation matrix")
    return T


def check_same_length(T_gt: np.ndarray, T_est: np.ndarray) -> None:
    """Raise :class:`TrajectoryError` unless both stacks hold the same number of poses."""
    if T_gt.shape[0] != T_est.shape[0]:
        raise TrajectoryError(
            f"ground truth has {T_gt.shape[0]} poses but the estimate has {T_est.shape[0]}; "
            "they must correspond frame by frame"
        )


def path_distances_m(T_w_b: np.ndarray) -> np.ndarray:
    """(N,) cumulative path length of the positions in metres, starting at 0.

    Computed term by term like the devkit's ``trajectoryDistances``:
    ``dist[i] = dist[i-1] + sqrt(dx^2 + dy^2 + dz^2)``.
    """
    d = T_w_b[:-1, :3, 3] - T_w_b[1:, :3, 3]
    steps = np.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2 + d[:, 2] ** 2)
    return np.concatenate([[0.0], np.cumsum(steps)])


def truncate_at_path_length(T_gt, T_est, max_length_m: float | None) -> tuple[np.ndarray, np.ndarray]:
    """Keep the frames whose ground-truth path length is at most ``max_length_m`` (both stacks).

    The paper truncates every test trajectory at 1,000 m of path. ``None`` keeps everything.
    The first frame is always kept.
    """
    T_gt = as_pose_stack(T_gt, "ground truth")
    T_est = as_pose_stack(T_est, "estimate")
    check_same_length(T_gt, T_est)
    if max_length_m is None:
        return T_gt, T_est
    if not max_length_m > 0:
        raise TrajectoryError(f"max path length must be positive, got {max_length_m}")
    n = int(np.searchsorted(path_distances_m(T_gt), float(max_length_m), side="right"))
    n = max(n, 1)
    return T_gt[:n], T_est[:n]


def rotation_angles_rad(R: np.ndarray) -> np.ndarray:
    """Rotation angles (...,) in [0, pi] radians of rotation matrices (..., 3, 3).

    Uses ``atan2(|vee(R - R^T)| / 2, (trace(R) - 1) / 2)``, accurate near 0 and pi, unlike
    ``acos`` of the trace alone (which loses ~1e-8 rad near 0).
    """
    R = np.asarray(R, dtype=np.float64)
    s = 0.5 * np.sqrt(
        (R[..., 2, 1] - R[..., 1, 2]) ** 2 + (R[..., 0, 2] - R[..., 2, 0]) ** 2 + (R[..., 1, 0] - R[..., 0, 1]) ** 2
    )
    c = 0.5 * (np.trace(R, axis1=-2, axis2=-1) - 1.0)
    return np.arctan2(s, c)
