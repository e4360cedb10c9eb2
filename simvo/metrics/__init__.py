"""Trajectory metrics on numpy arrays: KITTI drift, Umeyama alignment, ATE and RPE.

Pure math on (N, 4, 4) pose stacks ``T_world_body`` (or :class:`~simvo.trajectory.Trajectory`);
no file formats here (those live in :mod:`simvo.io`) and no dependency beyond numpy.

* :func:`kitti_drift` - t_rel / r_rel exactly as the KITTI devkit (``calcSequenceErrors``).
* :func:`umeyama_alignment`, :func:`align_poses` - SE(3) / Sim(3) / none alignment.
* :func:`ate`, :func:`rpe` - absolute and relative errors with evo's definitions.
* :func:`associate_timestamps` - nearest-timestamp pairing of two trajectories (evo's rule).

Layer 1 of the package (README "Layout"): imports only its own layer and the foundation (geometry,
trajectory, errors, config, resources, rates); `tests/test_layers.py` checks it.
"""

from simvo.metrics._poses import as_pose_stack, path_distances_m, rotation_angles_rad, truncate_at_path_length
from simvo.metrics.alignment import (
    ALIGN_METHODS,
    AlignMethod,
    AlignmentError,
    Sim3,
    align_poses,
    umeyama_alignment,
)
from simvo.metrics.association import associate_timestamps
from simvo.metrics.ate_rpe import AteResult, RpeResult, ate, rpe, rpe_pairs
from simvo.metrics.kitti_drift import (
    KITTI_LENGTHS_M,
    DriftSegments,
    KittiDriftResult,
    LengthDrift,
    default_step_frames,
    kitti_drift,
)

__all__ = [
    "ALIGN_METHODS",
    "AlignMethod",
    "AlignmentError",
    "AteResult",
    "DriftSegments",
    "KITTI_LENGTHS_M",
    "KittiDriftResult",
    "LengthDrift",
    "RpeResult",
    "Sim3",
    "align_poses",
    "as_pose_stack",
    "associate_timestamps",
    "ate",
    "default_step_frames",
    "kitti_drift",
    "path_distances_m",
    "rotation_angles_rad",
    "rpe",
    "rpe_pairs",
    "truncate_at_path_length",
    "umeyama_alignment",
]
