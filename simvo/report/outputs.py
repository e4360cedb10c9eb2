"""The files of an evaluation output folder: pose files, figures, rerun recordings, metrics.json, report.md.

Layout (paths relative to the output folder)::

    poses/<trajectory>/groundtruth.kitti.txt   poses/<trajectory>/groundtruth.tum.txt   poses/<trajectory>/times.txt
    poses/<trajectory>/<estimator>.kitti.txt   poses/<trajectory>/<estimator>.tum.txt
    plots/<trajectory>_top.png  _side.png  _drift.png  _error.png      plots/drift_per_length.png
    rerun/<trajectory>.rrd
    metrics.json  report.md

KITTI files hold 12 numbers per frame (camera-to-world of the first camera); TUM files hold
``t x y z qx qy qz qw`` with the trajectory's timestamps; ``evo_traj kitti`` / ``evo_ape tum``
read both. Every file is written atomically.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Mapping, Sequence

from simvo.io.atomic import atomic_write_text
from simvo.io.poses import KITTI_TIMES_FILE, write_kitti_poses, write_kitti_times, write_tum_trajectory
from simvo.report.plots import estimator_styles, plot_drift_per_length, plot_positions_error, plot_trajectory_views
from simvo.report.report_md import write_report_md
from simvo.trajectory import Trajectory

METRICS_FILE = "metrics.json"
REPORT_FILE = "report.md"


def write_pose_files(folder: Path, stem: str, traj: Trajectory, root: Path) -> dict[str, str]:
    """``<stem>.kitti.txt`` and ``<stem>.tum.txt`` in ``folder``; returns their paths relative to ``root``."""
    kitti = write_kitti_poses(folder / f"{stem}.kitti.txt", traj)
    tum = write_tum_trajectory(folder / f"{stem}.tum.txt", traj)
    return {"kitti": kitti.relative_to(root).as_posix(), "tum": tum.relative_to(root).as_posix()}


def write_trajectory_outputs(root, entry: dict, gt: Trajectory, estimates: Mapping[str, Trajectory],
                             estimators: Mapping[str, dict], *, lengths_m: Sequence[float], plots: bool = True,
                             rerun: bool = False, image_paths: Sequence | None = None,
                             K=None) -> tuple[dict[str, str], dict[str, dict[str, str]]]:
    """Pose files, figures and (optionally) the rerun recording of one trajectory.

    Args:
        root: the output folder being built.
        entry: the trajectory's entry of the evaluation document (``name``, ``slug``).
        gt: ground truth (KITTI convention).
        estimates: estimator name -> trajectory.
        estimators: the document's estimator entries (``slug``, ``kind``, per-trajectory metrics).
        lengths_m: drift segment lengths (x axis of the drift figure).
        plots, rerun: which extras to write.
        image_paths, K: images and intrinsics for the rerun recording.

    Returns:
        ``(figures {"top", "side", "drift", "error"} -> relative path,
        pose files {"groundtruth" or estimator name: {"kitti", "tum"} -> relative path})``.
    """
    root = Path(root)
    slug, name = entry["slug"], entry["name"]
    pose_dir = root / "poses" / slug
    files = {"groundtruth": write_pose_files(pose_dir, "groundtruth", gt, root)}
    # KITTI pose files carry no time: times.txt beside them, as in a KITTI sequence, so that
    # `simvo metrics` re-scores them at their own rate (the TUM files carry it per line)
    write_kitti_times(pose_dir / KITTI_TIMES_FILE, gt.timestamps_s)
    for est_name, traj in estimates.items():
        files[est_name] = write_pose_files(pose_dir, estimators[est_name]["slug"], traj, root)
    figures: dict[str, str] = {}
    if plots:
        styles = estimator_styles(estimators)  # over all estimators: the same colours in every figure
        top, side = plot_trajectory_views(gt, estimates, root / "plots" / f"{slug}_top.png",
                                          root / "plots" / f"{slug}_side.png", title=name, styles=styles)
        per_length = {n: estimators[n]["trajectories"][name]["per_length"] for n in estimates}
        drift = plot_drift_per_length(per_length, lengths_m, root / "plots" / f"{slug}_drift.png",
                                      title=f"{name} - drift per path length", styles=styles)
        err = plot_positions_error(gt, estimates, root / "plots" / f"{slug}_error.png",
                                   title=f"{name} - position error (unaligned)", styles=styles)
        figures = {k: p.relative_to(root).as_posix() for k, p in
                   (("top", top), ("side", side), ("drift", drift), ("error", err))}
    if rerun:
        from simvo.report.rerun_log import write_rerun_recording

        write_rerun_recording(root / "rerun" / f"{slug}.rrd", gt, estimates, image_paths=image_paths, K=K,
                              recording_name=name)
    return figures, files


def write_overall_outputs(root, doc: dict, figures: Mapping[str, Mapping[str, str]], *, plots: bool = True) -> None:
    """``plots/drift_per_length.png`` (segments of all trajectories), ``metrics.json`` and ``report.md``."""
    root = Path(root)
    overall = {}
    if plots:
        styles = estimator_styles(doc["estimators"])
        per_length = {n: e["per_length"] for n, e in doc["estimators"].items()}
        p = plot_drift_per_length(per_length, doc["settings"]["lengths_m"], root / "plots" / "drift_per_length.png",
                                  title="drift per path length, all trajectories", styles=styles)
        overall["drift"] = p.relative_to(root).as_posix()
    atomic_write_text(root / METRICS_FILE, json.dumps(doc, indent=1, allow_nan=False) + "\n")
    write_report_md(root / REPORT_FILE, doc, figures, overall)
