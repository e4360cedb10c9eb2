"""Each frame's height above the ground, for training and judging VO on translation over height.

A VO trained with ``--translation-target ground-height`` predicts ``t * GROUND_HEIGHT_UNIT_M / h``
instead of the metric ``t`` (``h``: the earlier camera's height above the ground): the part of the
translation the pixels determine (:mod:`simvo.sensors.ground_plane`). The unit keeps the targets
near the metric ones on simvo's low flights, so the paper's loss weights (rotation x100) keep their
balance. Its heights come from the flight's range depth (the Mid-Air ``depth`` view, which
``simvo generate`` writes) and ground truth, fitted on every ``every``-th frame
(:func:`simvo.sensors.ground_plane.flight_ground_heights_m`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from simvo import geometry as geo
from simvo.data.sources import FrameSequence
from simvo.errors import FormatError

#: Metres: a ground-height VO's translation unit (``t * unit / h``); 4 m is the middle of the low missions' 2-6 m.
GROUND_HEIGHT_UNIT_M = 4.0
#: Heights below this (m) are clipped before dividing: a camera on the ground is not a flight.
MIN_GROUND_HEIGHT_M = 0.3
#: The training choices of what a VO's translation means.
TRANSLATION_TARGETS = ("metric", "ground-height")


def sequence_ground_heights_m(frames: FrameSequence, depth_paths: Sequence[Path], *, every: int = 5) -> np.ndarray:
    """(F,) height (m) above the ground of every camera of ``frames``, from its range depth images (Mid-Air's
    90 degree camera, as :mod:`simvo.data.flow_pairs`).

    Raises:
        FormatError: the depth images do not match the frames, or none sees the ground.
    """
    from simvo.data.flow_pairs import FOV_DEG
    from simvo.io.images import read_depth
    from simvo.sensors.ground_plane import flight_ground_heights_m, ground_plane_in_camera

    if len(depth_paths) != frames.num_frames:
        raise FormatError(f"{frames.name}: {len(depth_paths)} depth images for {frames.num_frames} frames")
    planes = {}
    K = None
    for i in range(0, frames.num_frames, max(int(every), 1)):
        range_m = read_depth(depth_paths[i])
        if K is None:
            K = geo.intrinsics_from_fov(range_m.shape[1], range_m.shape[0], FOV_DEG)
        planes[i] = ground_plane_in_camera(range_m, K)
    try:
        return flight_ground_heights_m(planes, frames.T_w_cam)
    except FormatError as exc:
        raise FormatError(f"{frames.name}: {exc}") from None


def ground_heights_for(sequences: Sequence[FrameSequence], *, show_progress: bool = False) -> list[np.ndarray]:
    """Heights of every frame of ``sequences`` (Mid-Air trajectories with a ``depth`` view), in order.

    Raises:
        FormatError: a trajectory without depth (one line saying how to render it).
    """
    from tqdm import tqdm

    from simvo.io import midair

    depth_of: dict[Path, tuple[Path, ...]] = {}
    out = []
    for seq in tqdm(sequences, desc="ground heights", disable=not show_progress):
        first = Path(seq.image_paths[0])
        if first not in depth_of:
            # .../<climate>/color_left/<trajectory>/000000.JPEG: the climate folder holds its depth view
            climate = first.parents[2]
            if (climate / midair.SENSOR_RECORDS).is_file():  # else not Mid-Air (KITTI): no depth view
                with midair.open_climate(climate) as c:
                    for traj in c.trajectories():
                        if "depth" in traj.views and "color_left" in traj.views:
                            colour = tuple(Path(p) for p in traj.image_paths("color_left"))
                            depth_of[colour[0]] = tuple(traj.image_paths("depth"))
        depth = depth_of.get(first)
        if depth is None:
            raise FormatError(f"{seq.name}: no depth view; a ground-height VO needs the range depth of its flights "
                              "(render with e.g. `simvo generate --views color_left,depth`)")
        out.append(sequence_ground_heights_m(seq, depth))
    return out


def over_height_factors(heights_m: np.ndarray, reference_frames: np.ndarray) -> np.ndarray:
    """``GROUND_HEIGHT_UNIT_M / h`` (per pair) of the pairs whose earlier frames are ``reference_frames``."""
    h = np.maximum(np.asarray(heights_m, dtype=np.float64)[np.asarray(reference_frames, dtype=np.int64)],
                   MIN_GROUND_HEIGHT_M)
    return GROUND_HEIGHT_UNIT_M / h


def metric_pose6(pose6_over_height: np.ndarray, heights_m: np.ndarray, reference_frames) -> np.ndarray:
    """(N, 6) pose6 of a ground-height VO with its translation made metric: times ``h / GROUND_HEIGHT_UNIT_M``
    of each pair's ``reference_frames`` (the frame its motion is expressed in) in the flight's ``heights_m``."""
    out = np.array(pose6_over_height, dtype=np.float64, copy=True)
    out[:, 3:6] /= over_height_factors(heights_m, reference_frames)[:, None]
    return out
