"""Umeyama alignment of an estimated trajectory to its ground truth: SE(3), Sim(3) or none.

Umeyama, "Least-squares estimation of transformation parameters between two point patterns",
IEEE PAMI 1991 (eqs. 34-43), as used by evo (``evo.core.geometry.umeyama_alignment``): find
``s, R, t`` minimising ``sum_i |y_i - (s R x_i + t)|^2`` over positions only. The estimate is
then mapped pose by pose like evo's ``align``: translations scaled by ``s``, then the rigid
``[R | t]`` applied from the left, so ``T'_i = [R R_i | s R t_i + t]`` (numpy only).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, get_args

import numpy as np

from simvo.errors import TrajectoryError
from simvo.metrics._poses import as_pose_stack, check_same_length

#: How to align an estimate before absolute errors: rigid, similarity (scale too), or not at all.
AlignMethod = Literal["se3", "sim3", "none"]
ALIGN_METHODS: tuple[str, ...] = get_args(AlignMethod)

#: A point set is degenerate when its second singular value of the cross-covariance is below
#: this fraction of the first (collinear or constant points: the rotation is not determined).
DEGENERACY_RTOL = 1e-10


class AlignmentError(TrajectoryError):
    """The point sets cannot be aligned (too few, NaN, constant or collinear points)."""


@dataclass(frozen=True)
class Sim3:
    """A similarity transform ``y = scale * R x + t`` (``scale = 1`` for SE(3)).

    Attributes:
        rotation: (3, 3) rotation ``R_gt_est`` (estimate world frame -> ground-truth world frame).
        translation_m: (3,) translation, metres in the ground-truth world frame.
        scale: scale factor applied to estimated positions (dimensionless).
    """

    rotation: np.ndarray
    translation_m: np.ndarray
    scale: float = 1.0

    @classmethod
    def identity(cls) -> "Sim3":
        """The transform that changes nothing."""
        return cls(np.eye(3), np.zeros(3), 1.0)

    def as_matrix(self) -> np.ndarray:
        """(4, 4) matrix ``[s R | t; 0 0 0 1]`` acting on homogeneous points."""
        M = np.eye(4)
        M[:3, :3] = self.scale * self.rotation
        M[:3, 3] = self.translation_m
        return M

    def apply_points(self, points_xyz) -> np.ndarray:
        """Map points (..., 3) of the estimate's world frame into the ground truth's."""
        p = np.asarray(points_xyz, dtype=np.float64)
        return self.scale * p @ self.rotation.T + self.translation_m

    def apply_poses(self, T_w_b) -> np.ndarray:
        """Map (N, 4, 4) poses: rotations ``R R_i``, positions ``s R t_i + t`` (stays in SE(3))."""
        T = np.asarray(T_w_b, dtype=np.float64)
        out = np.array(T, copy=True)
        out[..., :3, :3] = self.rotation @ T[..., :3, :3]
        out[..., :3, 3] = self.apply_points(T[..., :3, 3])
        return out


def umeyama_alignment(source_xyz, target_xyz, *, with_scale: bool = False) -> Sim3:
    """Least-squares ``Sim3`` (or SE(3) if not ``with_scale``) mapping source points onto target.

    Args:
        source_xyz: (N, 3) points to be moved (estimated positions), metres.
        target_xyz: (N, 3) corresponding reference points (ground-truth positions), metres.
        with_scale: also estimate the scale (Sim(3)); otherwise scale is 1 (SE(3)).

    Returns:
        The :class:`Sim3` minimising ``sum |target - (s R source + t)|^2``.

    Raises:
        AlignmentError: shapes differ, fewer than 3 points, NaN/infinity, or the source points
            are collinear (the rotation about their line is undetermined) or, with scale,
            constant. Constant source points without scale (a zero-motion estimate) are not an
            error: every rotation is optimal, and the identity with matched centroids is returned.
    """
    x = np.asarray(source_xyz, dtype=np.float64)
    y = np.asarray(target_xyz, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 3 or x.shape != y.shape:
        raise AlignmentError(f"alignment needs two (N, 3) point sets of equal shape, got {x.shape} and {y.shape}")
    n = x.shape[0]
    if n < 3:
        raise AlignmentError(f"alignment needs at least 3 point pairs, got {n}")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise AlignmentError("alignment points contain NaN or infinity")

    mean_x = x.mean(axis=0)  # eq. 34
    mean_y = y.mean(axis=0)  # eq. 35
    xc = x - mean_x
    yc = y - mean_y
    sigma2_x = float(np.sum(xc * xc)) / n  # eq. 36
    cov_yx = yc.T @ xc / n  # eq. 38, (3, 3)
    if sigma2_x <= DEGENERACY_RTOL * max(float(np.sum(yc * yc)) / n, 1e-300) and not with_scale:
        # constant source (a zero-motion estimate): every rotation gives the same cost, so the rigid
        # optimum is the identity rotation with the centroids matched (one SE(3) rule for every estimate)
        return Sim3(np.eye(3), mean_y - mean_x, 1.0)
    if not (np.all(np.isfinite(cov_yx)) and np.isfinite(sigma2_x)):
        raise AlignmentError("alignment points are too large to align (their covariance overflows float64: "
                             "translations beyond ~1e150 m)")
    try:
        u, d, vt = np.linalg.svd(cov_yx)
    except np.linalg.LinAlgError:
        raise AlignmentError("alignment failed: the points' cross-covariance has no SVD (values out of range)") from None
    if not d[0] > 0 or d[1] <= DEGENERACY_RTOL * d[0] or sigma2_x <= 0.0:
        raise AlignmentError(
            "alignment is degenerate: the positions are constant or collinear, so the rotation "
            "is not determined (use --align none, or a trajectory that turns)"
        )
    S = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0.0:  # eq. 43: keep a proper rotation
        S[2, 2] = -1.0
    R = u @ S @ vt  # eq. 40
    scale = float(np.trace(np.diag(d) @ S) / sigma2_x) if with_scale else 1.0  # eq. 42
    t = mean_y - scale * R @ mean_x  # eq. 41
    return Sim3(R, t, scale)


def align_poses(T_w_est, T_w_gt, method: AlignMethod = "se3") -> tuple[np.ndarray, Sim3]:
    """Align estimated poses to the ground truth by their positions.

    Args:
        T_w_est: (N, 4, 4) estimated poses (or a :class:`~simvo.trajectory.Trajectory`).
        T_w_gt: (N, 4, 4) ground-truth poses, frame by frame.
        method: ``"se3"`` (rotation + translation), ``"sim3"`` (and scale) or ``"none"``.

    Returns:
        ``(T_w_est_aligned, transform)``: the (N, 4, 4) aligned estimate and the transform used.
    """
    if method not in ALIGN_METHODS:
        raise AlignmentError(f"unknown alignment {method!r}; choose one of {', '.join(ALIGN_METHODS)}")
    T_est = as_pose_stack(T_w_est, "estimate")
    T_gt = as_pose_stack(T_w_gt, "ground truth")
    check_same_length(T_gt, T_est)
    if method == "none":
        return T_est.copy(), Sim3.identity()
    transform = umeyama_alignment(T_est[:, :3, 3], T_gt[:, :3, 3], with_scale=(method == "sim3"))
    return transform.apply_poses(T_est), transform
