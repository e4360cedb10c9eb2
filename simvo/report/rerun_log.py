"""A rerun recording (``.rrd``) of one evaluated trajectory, for ``rerun <file>.rrd``.

Layout (world = the first camera's frame, KITTI axes: x right, y down, z forward, logged as
``ViewCoordinates.RDF``):

* ``world/groundtruth/path`` and ``world/<estimator>/path``: the whole trajectories as
  ``LineStrips3D`` (static);
* on the ``frame`` timeline (sequence = frame index; also ``time`` = timestamp in seconds):
  ``world/<name>/position`` the current position as ``Points3D``; ``world/groundtruth/camera``
  the ground-truth camera pose (``Transform3D``) with a ``Pinhole`` and the input image
  (downscaled, JPEG-compressed) at ``world/groundtruth/camera/image``.

The recording is written with an explicit ``rr.RecordingStream`` (``spawn``-free, the same as
``rr.init(..., spawn=False)`` + ``rr.save(path)`` without touching rerun's global recording),
to a temporary file renamed onto ``path`` when complete.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from simvo.io.atomic import atomic_path
from simvo.trajectory import Trajectory

APPLICATION_ID = "simvo_evaluate"
_COLOURS = [(31, 119, 180), (214, 39, 40), (44, 160, 44), (148, 103, 189), (255, 127, 14), (140, 86, 75),
            (227, 119, 194), (188, 189, 34), (23, 190, 207)]


def _entity(name: str) -> str:
    """An entity-path-safe version of an estimator name."""
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in name).strip("_") or "estimate"


def write_rerun_recording(path, gt: Trajectory, estimates: Mapping[str, Trajectory], *,
                          image_paths: Sequence | None = None, K=None, image_max_side_px: int = 256,
                          recording_name: str = "") -> Path:
    """Write ground truth, estimates and images of one trajectory to a ``.rrd`` file.

    Args:
        path: output ``.rrd`` path.
        gt: ground truth (KITTI convention), N poses.
        estimates: name -> estimated trajectory with the same N frames.
        image_paths: the N input images (optional).
        K: (3, 3) intrinsics of the images at native resolution, for the pinhole (optional).
        image_max_side_px: images are downscaled so their longer side is at most this.
        recording_name: shown in the viewer (e.g. the trajectory name).
    """
    import cv2
    import rerun as rr

    from simvo.io.images import read_color

    rec = rr.RecordingStream(APPLICATION_ID)
    path = Path(path)
    with atomic_path(path) as tmp:
        rec.save(tmp)
        if recording_name:
            rec.send_recording_name(recording_name)
        rec.log("world", rr.ViewCoordinates.RDF, static=True)
        rec.log("world/groundtruth/path", rr.LineStrips3D([gt.positions_xyz], colors=[(0, 0, 0)], radii=[0.02]),
                static=True)
        names = {name: _entity(name) for name in estimates}
        for k, (name, traj) in enumerate(estimates.items()):
            rec.log(f"world/{names[name]}/path", rr.LineStrips3D([traj.positions_xyz], colors=[_COLOURS[k % 9]],
                                                                  radii=[0.02], labels=[name]), static=True)
        scale = None
        for i in range(len(gt)):
            rec.set_time("frame", sequence=i)
            rec.set_time("time", duration=float(gt.timestamps_s[i]))
            rec.log("world/groundtruth/position", rr.Points3D([gt.positions_xyz[i]], colors=[(0, 0, 0)], radii=[0.08]))
            q = gt.quats_wxyz[i]
            rec.log("world/groundtruth/camera",
                    rr.Transform3D(translation=gt.positions_xyz[i], quaternion=rr.Quaternion(xyzw=[q[1], q[2], q[3], q[0]])))
            for k, (name, traj) in enumerate(estimates.items()):
                rec.log(f"world/{names[name]}/position",
                        rr.Points3D([traj.positions_xyz[i]], colors=[_COLOURS[k % 9]], radii=[0.08]))
            if image_paths is not None:
                rgb = read_color(image_paths[i])
                h, w = rgb.shape[:2]
                if scale is None:
                    scale = min(1.0, image_max_side_px / max(h, w))
                    if K is not None:
                        Ks = np.diag([scale, scale, 1.0]) @ np.asarray(K, dtype=np.float64)
                        rec.log("world/groundtruth/camera/image",
                                rr.Pinhole(image_from_camera=Ks, resolution=[round(w * scale), round(h * scale)],
                                           camera_xyz=rr.ViewCoordinates.RDF, image_plane_distance=0.5), static=True)
                if scale < 1.0:
                    rgb = cv2.resize(rgb, (round(w * scale), round(h * scale)), interpolation=cv2.INTER_AREA)
                rec.log("world/groundtruth/camera/image", rr.Image(rgb).compress(jpeg_quality=85))
        rec.flush()
        rec.disconnect()
    return path
