"""Run the baselines on one trajectory and describe them for reports."""

from __future__ import annotations

import time
from typing import Callable, Sequence

import numpy as np

from simvo.baselines.classical_vo import ClassicalVOConfig, classical_vo_trajectory
from simvo.baselines.zero_motion import NAME as ZERO_NAME
from simvo.baselines.zero_motion import zero_motion_trajectory
from simvo.trajectory import Trajectory

#: Baseline keys accepted by ``simvo evaluate --baselines``.
BASELINES: tuple[str, ...] = ("zero", "classical")


def classical_name(scale: str) -> str:
    """Display name of the classical baseline under a scale policy."""
    return f"classical VO ({scale} scale)"


def baseline_entries(baselines: Sequence[str], classical_scale: str,
                     config: ClassicalVOConfig) -> dict[str, dict]:
    """name -> {"kind", "description"} of the requested baselines, in report order."""
    out = {}
    if "zero" in baselines:
        out[ZERO_NAME] = {
            "kind": "baseline-zero",
            "description": ("every pose is the first one (no motion). Its positions are constant, so ATE/RPE are "
                            "computed without alignment (both start at the identity)"),
        }
    if "classical" in baselines:
        scale = ("per-step scale from the ground-truth step length (oracle scale, the common practice for "
                 "classical baselines; only rotation and translation direction are estimated, so its translation "
                 "figures are optimistic)" if classical_scale == "oracle" else
                 "unit steps scaled by one global Sim(3) Umeyama scale against the ground truth")
        out[classical_name(classical_scale)] = {
            "kind": "baseline-classical",
            "description": ("OpenCV monocular front end with keyframes (simvo.baselines.classical_vo): Shi-Tomasi "
                            "corners + pyramidal KLT with forward-backward check; a rotation-only fit against the "
                            "keyframe measures the derotated parallax; once it suffices, findEssentialMat "
                            f"({config.method}) + recoverPose against the keyframe, refined on Sampson distances, "
                            "gives the translation direction, spread over the keyframe span's frame pairs; until "
                            "then the rotation is fitted with the translation held at the last direction. "
                            f"Scale: {scale}. Parameters: {config.describe()}"),
        }
    return out


def run_baselines(image_paths: Sequence, K, T_gt, timestamps_s, *, baselines: Sequence[str] = BASELINES,
                  classical_scale: str = "oracle", classical_config: ClassicalVOConfig | None = None,
                  log: Callable[[str], None] = lambda s: None) -> tuple[dict[str, tuple[Trajectory, dict]], list[str]]:
    """Estimate one trajectory with each requested baseline.

    Args:
        image_paths: the N colour images.
        K: (3, 3) intrinsics at native resolution, or None (the classical baseline is then skipped).
        T_gt: (N, 4, 4) ground truth, KITTI convention (the classical baseline's scale source).
        timestamps_s: (N,) seconds.

    Returns:
        ``({name: (trajectory, extra info)}, notes)``.
    """
    from simvo.io.images import read_color

    cfg = classical_config or ClassicalVOConfig()
    out, notes = {}, []
    if "zero" in baselines:
        out[ZERO_NAME] = (zero_motion_trajectory(timestamps_s), {})
    if "classical" in baselines:
        name = classical_name(classical_scale)
        if K is None:
            notes.append("classical VO skipped: camera intrinsics unknown (no calib.txt; give --intrinsics)")
            log(f"  {name}: skipped (no intrinsics)")
        else:
            t0 = time.perf_counter()
            traj, res, scale = classical_vo_trajectory((read_color(p) for p in image_paths), K, T_gt, timestamps_s,
                                                       scale=classical_scale, config=cfg)
            dt = time.perf_counter() - t0
            n = len(timestamps_s)
            spans = res.keyframe_spans()
            out[name] = (traj, {"seconds": dt, "frames_per_second": n / dt if dt > 0 else None,
                                "steps": res.status_counts(), "global_scale": scale,
                                "median_inliers": float(np.median(res.num_inliers)) if len(res.num_inliers) else None,
                                "num_directions": len(spans),
                                "median_keyframe_span_frames": float(np.median(spans)) if spans else None})
            log(f"  {name}: {n} frames in {dt:.1f} s, steps {res.status_counts()}")
    return out, notes
