"""Absolute trajectory error (ATE) and relative pose error (RPE), with evo's definitions (numpy only).

* ATE (paper eqs. 6 and 7, evo's APE): after aligning the estimate (:mod:`.alignment`),
  translation error ``|p_est_i - p_gt_i|`` in metres and rotation error = angle of
  ``R_gt_i^T R_est_i`` in degrees; the headline figures are their RMSE over all frames.
* RPE (evo's RPE, TUM RGB-D notation): for index pairs ``(i, j = i + delta)``,
  ``E = inv(inv(Q_i) Q_j) inv(P_i) P_j`` with ``Q`` ground truth and ``P`` the (aligned)
  estimate; translation error ``|t_E|`` (evo ``trans_part``), rotation error ``angle(R_E)``
  (evo ``angle_deg``) and the full error ``|E - I|_F`` (evo ``full``). Pairs are evo's: by
  default consecutive, non-overlapping ``(0, d), (d, 2d), ...``; with ``all_pairs`` every
  ``(i, i + d)``. RPE is unchanged by an SE(3) alignment; a Sim(3) alignment scales it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from simvo.errors import TrajectoryError
from simvo.metrics._poses import as_pose_stack, check_same_length, rotation_angles_rad
from simvo.metrics.alignment import AlignMethod, Sim3, align_poses


def _rmse(errors: np.ndarray) -> float:
    return float(np.sqrt(np.mean(errors**2))) if errors.size else float("nan")


@dataclass(frozen=True)
class AteResult:
    """Absolute trajectory error after alignment.

    Attributes:
        trans_errors_m: (N,) position error per frame, metres.
        rot_errors_deg: (N,) rotation angle of ``R_gt^T R_est_aligned`` per frame, degrees.
        align: the alignment method used.
        transform: the transform applied to the estimate.
    """

    trans_errors_m: np.ndarray
    rot_errors_deg: np.ndarray
    align: str
    transform: Sim3

    @property
    def trans_rmse_m(self) -> float:
        """RMSE of the position errors, metres (paper eq. 6)."""
        return _rmse(self.trans_errors_m)

    @property
    def rot_rmse_deg(self) -> float:
        """RMSE of the rotation errors, degrees (paper eq. 7)."""
        return _rmse(self.rot_errors_deg)

    @property
    def trans_mean_m(self) -> float:
        """Mean position error, metres."""
        return float(np.mean(self.trans_errors_m))


def ate(T_w_gt, T_w_est, *, align: AlignMethod = "se3") -> AteResult:
    """Absolute trajectory error of an estimate against its ground truth.

    Args:
        T_w_gt: (N, 4, 4) ground-truth poses ``T_world_body`` (or a Trajectory).
        T_w_est: (N, 4, 4) estimated poses, frame by frame with the ground truth.
        align: ``"se3"``, ``"sim3"`` or ``"none"`` (Umeyama on positions, see :mod:`.alignment`).

    Returns:
        An :class:`AteResult`; ``trans_rmse_m`` and ``rot_rmse_deg`` agree with
        ``evo_ape`` (``-r trans_part`` / ``-r angle_deg``, with ``-a`` / ``-as``).
    """
    T_gt = as_pose_stack(T_w_gt, "ground truth")
    T_est, transform = align_poses(T_w_est, T_gt, align)
    trans = np.linalg.norm(T_est[:, :3, 3] - T_gt[:, :3, 3], axis=1)
    R_err = np.swapaxes(T_gt[:, :3, :3], 1, 2) @ T_est[:, :3, :3]
    rot = np.degrees(rotation_angles_rad(R_err))
    return AteResult(trans, rot, align, transform)


@dataclass(frozen=True)
class RpeResult:
    """Relative pose error over index pairs.

    Attributes:
        pairs: (M, 2) frame indices ``(i, j)`` compared.
        trans_errors_m: (M,) ``|t_E|``, metres.
        rot_errors_deg: (M,) rotation angle of ``R_E``, degrees.
        full_errors: (M,) ``|E - I|_F`` (dimensionless, mixes metres and radians like evo).
        delta_frames: the index step.
        all_pairs: whether every ``(i, i + delta)`` was used.
        align: the alignment method applied to the estimate first.
    """

    pairs: np.ndarray
    trans_errors_m: np.ndarray
    rot_errors_deg: np.ndarray
    full_errors: np.ndarray
    delta_frames: int
    all_pairs: bool
    align: str

    @property
    def trans_rmse_m(self) -> float:
        """RMSE of the relative translation errors, metres."""
        return _rmse(self.trans_errors_m)

    @property
    def rot_rmse_deg(self) -> float:
        """RMSE of the relative rotation errors, degrees."""
        return _rmse(self.rot_errors_deg)

    @property
    def full_rmse(self) -> float:
        """RMSE of ``|E - I|_F``."""
        return _rmse(self.full_errors)

    @property
    def trans_mean_m(self) -> float:
        """Mean relative translation error, metres."""
        return float(np.mean(self.trans_errors_m))

    @property
    def rot_mean_deg(self) -> float:
        """Mean relative rotation error, degrees."""
        return float(np.mean(self.rot_errors_deg))


def rpe_pairs(num_poses: int, delta_frames: int, all_pairs: bool = False) -> np.ndarray:
    """(M, 2) index pairs as evo's ``filter_pairs_by_index``.

    Consecutive: ``(0, d), (d, 2d), ...`` while ``j < num_poses``; all pairs: every ``(i, i + d)``.
    """
    d = int(delta_frames)
    if d < 1:
        raise TrajectoryError(f"RPE delta must be at least 1 frame, got {delta_frames}")
    i = np.arange(0, num_poses - d) if all_pairs else np.arange(0, num_poses, d)[:-1]
    i = i[i + d < num_poses]
    return np.stack([i, i + d], axis=1).astype(np.int64)


def rpe(
    T_w_gt,
    T_w_est,
    *,
    delta_frames: int = 1,
    all_pairs: bool = False,
    align: AlignMethod = "none",
) -> RpeResult:
    """Relative pose error for a frame step, as ``evo_rpe --delta d --delta_unit f``.

    Args:
        T_w_gt: (N, 4, 4) ground-truth poses (or a Trajectory).
        T_w_est: (N, 4, 4) estimated poses, frame by frame.
        delta_frames: index step between the two poses of a pair.
        all_pairs: use every ``(i, i + delta)`` instead of consecutive non-overlapping pairs.
        align: alignment of the estimate first (only ``"sim3"`` changes the result).

    Raises:
        TrajectoryError: malformed input or no pair fits (``delta >= N``).
    """
    T_gt = as_pose_stack(T_w_gt, "ground truth")
    T_est = as_pose_stack(T_w_est, "estimate")
    check_same_length(T_gt, T_est)
    pairs = rpe_pairs(T_gt.shape[0], delta_frames, all_pairs)
    if pairs.shape[0] == 0:
        raise TrajectoryError(f"RPE delta of {delta_frames} frames leaves no pair in {T_gt.shape[0]} poses")
    T_est, _ = align_poses(T_est, T_gt, align)
    i, j = pairs[:, 0], pairs[:, 1]
    inv = np.linalg.inv
    Q_rel = inv(T_gt[i]) @ T_gt[j]
    P_rel = inv(T_est[i]) @ T_est[j]
    E = inv(Q_rel) @ P_rel
    trans = np.linalg.norm(E[:, :3, 3], axis=1)
    rot = np.degrees(rotation_angles_rad(E[:, :3, :3]))
    full = np.linalg.norm(E - np.eye(4), axis=(1, 2))
    return RpeResult(pairs, trans, rot, full, int(delta_frames), bool(all_pairs), align)
