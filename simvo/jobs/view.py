"""A rerun recording of a Mid-Air-format dataset folder (the ``simvo view`` job).

Logs, over a ``frame`` timeline at camera rate: the colour image (decoded, then encoded again as
JPEG, so only pixels of a real image reach the recording), planar z-depth in metres (converted
from the files' Euclidean range, which rerun would misplace), segmentation, the ground-truth camera pose with its pinhole frustum, and the
whole ground-truth path. World axes are Mid-Air's NED (rerun: right-handed, z down); the camera
uses OpenCV axes (rerun's RDF).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np

from simvo import geometry as geo
from simvo.errors import FormatError
from simvo.io import images, midair
from simvo.sensors import camera


def _select(root: Path, trajectory: str | None) -> list[tuple[Path, str]]:
    climates = midair.find_climates(root)
    if not climates:
        raise FormatError(f"{root}: no sensor_records.hdf5 found (not a Mid-Air-format dataset)")
    out = []
    for c in climates:
        with midair.open_climate(c) as clim:
            for name in clim.trajectory_names:
                if trajectory is None or name == trajectory:
                    out.append((c, name))
    if not out:
        raise FormatError(f"{root}: no trajectory named {trajectory}")
    return out


#: The output-policy kind of a ``simvo view`` recording (:mod:`simvo.io.output_policy`).
OUTPUT_KIND = "view-recording"


def default_output(root) -> Path:
    """``<root>/view.rrd`` for a dataset root; ``<climate>_view.rrd`` beside a climate folder given
    itself (an output never goes inside the data it shows)."""
    root = Path(root)
    if (root / midair.SENSOR_RECORDS).is_file():
        return root.parent / f"{root.name}_view.rrd"
    return root / "view.rrd"


def record_dataset(root, out_rrd=None, *, trajectory: str | None = None, max_frames: int | None = None,
                   every: int = 1, spawn: bool = False, show_progress: bool = True,
                   overwrite: bool = False, log=print) -> Path | None:
    """Write a ``.rrd`` recording of every (or one) trajectory under ``root``; returns its path.

    Args:
        root: a dataset root or one climate folder.
        out_rrd: output file (default :func:`default_output`); ignored when ``spawn`` is True. It
            may not be inside a climate folder; an existing file is replaced only when it is an
            earlier ``simvo view`` recording or ``overwrite`` is given (:mod:`simvo.io.output_policy`).
        trajectory: only this trajectory name.
        max_frames: stop each trajectory after this many frames.
        every: log every n-th frame.
        spawn: open a rerun viewer instead of writing a file (needs a display).
        overwrite: replace an existing file simvo did not write.
        log: where the note about replacing an earlier recording goes.
    """
    import rerun as rr
    from tqdm import tqdm

    from simvo.io.atomic import atomic_path, remove_stale_temps
    from simvo.io.output_policy import check_output, os_errors, write_file_marker

    root = Path(root)
    if spawn and sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        from simvo.errors import ConfigError

        raise ConfigError("--spawn opens a rerun viewer and needs a display (DISPLAY / WAYLAND_DISPLAY are unset); "
                          "write a file with --out and open it where there is a screen")
    selection = _select(root, trajectory)
    out_path = None
    tmp_ctx = None
    if not spawn:
        given = out_rrd if out_rrd else default_output(root)
        check = check_output(given, kind=OUTPUT_KIND, folder=False, inputs=sorted({c for c, _ in selection}),
                             overwrite=overwrite)
        if check.note:
            log(check.note)
        out_path = check.path
        with os_errors(f"--out {given}"):
            out_path.parent.mkdir(parents=True, exist_ok=True)
            remove_stale_temps(out_path.parent, out_path.name)  # what a killed run left
            tmp_ctx = atomic_path(out_path)
            tmp = tmp_ctx.__enter__()
    rr.init("simvo_view", spawn=spawn)
    if tmp_ctx is not None:
        rr.save(str(tmp))
    try:
        rr.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_DOWN, static=True)
        for climate_dir, name in selection:
            with midair.open_climate(climate_dir) as clim:
                traj = clim.trajectory(name)
                gt = traj.groundtruth("camera").trajectory
                T_w_cam = geo.body_to_camera_poses(gt.as_matrices(), traj.T_body_cam("color_left"))
                base = f"world/{climate_dir.name}/{name}"
                rr.log(f"{base}/groundtruth_path", rr.LineStrips3D([gt.positions_xyz], colors=[[40, 200, 80]]), static=True)
                views = set(traj.views)
                color = traj.image_paths("color_left")
                depth = traj.image_paths("depth") if "depth" in views else None
                seg = traj.image_paths("segmentation") if "segmentation" in views else None
                n = len(color) if max_frames is None else min(len(color), max_frames)
                first = images.read_color(color[0])
                h, w = first.shape[:2]
                K = geo.intrinsics_from_fov(w, h, 90.0)
                for j in tqdm(range(0, n, every), desc=f"{climate_dir.name}/{name}", disable=not show_progress):
                    rr.set_time("frame", sequence=j)
                    rr.set_time("time", duration=float(gt.timestamps_s[j]))
                    rr.log(f"{base}/camera", rr.Transform3D(translation=T_w_cam[j, :3, 3], mat3x3=T_w_cam[j, :3, :3]))
                    rr.log(f"{base}/camera/image", rr.Pinhole(image_from_camera=K, resolution=[w, h],
                                                              camera_xyz=rr.ViewCoordinates.RDF))
                    frame_rgb = images.read_color(color[j])
                    images.check_frame_size(color[j], frame_rgb, (h, w), color[0])
                    rgb = images.encode_color_jpeg(frame_rgb)  # decoded: pixels only
                    rr.log(f"{base}/camera/image/rgb", rr.EncodedImage(contents=rgb, media_type="image/jpeg"))
                    if depth is not None:
                        # rerun back-projects planar depth; Mid-Air files hold range
                        range_m = images.read_depth(depth[j])
                        images.check_frame_size(depth[j], range_m, (h, w), color[0])
                        z_m = camera.zdepth_from_range(range_m, K).astype(np.float32)
                        rr.log(f"{base}/camera/image/depth", rr.DepthImage(z_m, meter=1.0))
                    if seg is not None:
                        rr.log(f"{base}/camera/image/segmentation", rr.SegmentationImage(images.read_label_png(seg[j])))
                    rr.log(f"{base}/position", rr.Points3D([gt.positions_xyz[j]], radii=[0.2], colors=[[255, 80, 40]]))
        if tmp_ctx is not None:
            rr.disconnect() if hasattr(rr, "disconnect") else None
            with os_errors(f"--out {out_path}"):
                tmp_ctx.__exit__(None, None, None)
                write_file_marker(out_path, OUTPUT_KIND)
    except BaseException as exc:
        if tmp_ctx is not None:
            tmp_ctx.__exit__(type(exc), exc, exc.__traceback__)
        raise
    return out_path


def rrd_is_valid(path) -> bool:
    """True when ``path`` starts with rerun's file magic (a cheap integrity check for tests)."""
    head = Path(path).read_bytes()[:4]
    return head in (b"RRF2", b"RRF1", b"RRF0")


__all__ = ["record_dataset", "rrd_is_valid", "np"]
