"""Per-pair optical-flow distribution of a Mid-Air-format dataset (``simvo stats --flow``).

For every trajectory with a ``depth`` view, every consecutive frame pair (every ``pair_stride``-th
pair) gets its exact flow from the earlier frame's depth and the ground-truth motion
(:func:`simvo.sensors.optical_flow.flow_from_z_depth`), summarised per pair by the median over the
pixels that see a surface (not sky: :func:`simvo.sensors.optical_flow.surface_mask`) of the flow
magnitude, of its translational part and of its rotational part, with the surface fraction. The
distribution of those per-pair medians over all pairs (10th, 50th, 90th percentile and mean) is
reported in pixels at each requested network input width (flow scales with the image width; the
views are square with Mid-Air's 90 degree field of view, K from :func:`simvo.geometry.intrinsics_from_fov`).

Depth meaning: the depth files are read with :func:`simvo.io.images.read_depth` and interpreted as
``depth_kind``: ``"range"`` (Euclidean range, Mid-Air's definition and what simvo writes, converted
with :func:`simvo.sensors.camera.zdepth_from_range`) or ``"z"`` (planar z-depth, as simvo wrote
datasets before it followed Mid-Air's definition). A trajectory without depth is listed in
``no_depth`` and contributes nothing; a dataset without any depth gets no figures.

The per-pair figures of one flight come from :func:`pair_flow_figures`, pure numpy on the flight's
depth frames and KITTI camera poses, so a flight held in memory (``simvo fly --flow``:
:func:`simvo.jobs.fly.mission_flow`) is measured by the same code as a dataset read from disk.

Climates of one flight (Mid-Air renders the same path once per condition, the thousands digit of
the trajectory number naming the condition) share their geometry, so each physical flight is
measured once (the first climate folder, by name, that has its depth).
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Literal, Sequence

import numpy as np

from simvo.errors import ConfigError, FormatError

DepthKind = Literal["z", "range"]
DEPTH_KINDS: tuple[str, ...] = ("z", "range")
PERCENTILES = (10, 50, 90)
FIGURES = ("median_px", "translation_median_px", "rotation_median_px")


def distribution(values: np.ndarray) -> dict[str, float | None]:
    """10th, 50th, 90th percentile and mean of the finite ``values`` (all None when there are none)."""
    v = values[np.isfinite(values)]
    if v.size == 0:
        return {"p10": None, "p50": None, "p90": None, "mean": None}
    p10, p50, p90 = np.percentile(v, PERCENTILES)
    return {"p10": float(p10), "p50": float(p50), "p90": float(p90), "mean": float(v.mean())}


def dataset_flow_stats(root, *, input_widths_px: Sequence[int] = (64, 128), pair_stride: int = 1,
                       depth_kind: DepthKind = "range", view: str = "color_left",
                       progress: Callable[[str], None] = lambda s: None, per_trajectory: bool = False) -> dict:
    """The per-pair flow distribution of the dataset under ``root`` (module docstring).

    Args:
        root: a folder of Mid-Air climate folders (any depth).
        input_widths_px: network input widths to report the flow at, pixels.
        pair_stride: use every N-th consecutive pair.
        depth_kind: what the depth files hold, ``"z"`` or ``"range"``.
        view: the colour view whose camera the depth belongs to (poses, K).
        progress: printer of one line per trajectory.
        per_trajectory: also give each measured flight's own distribution (``"per_trajectory": {name:
            {"num_pairs", "per_input_width": {...}}}``, the same figures).

    Returns:
        ``{"depth_kind", "pair_stride", "num_pairs", "trajectories": [names measured], "no_depth": [names],
        "native_width_px": [...], "surface_fraction": {p10, p50, p90, mean},
        "per_input_width": {"64": {figure: {p10, p50, p90, mean}}}}`` with the figures of :data:`FIGURES`
        (per-pair medians over surface pixels of |flow|, |translational part|, |rotational part|) and the
        distribution of the per-pair fraction of pixels that see a surface.
    """
    from simvo import geometry as geo
    from simvo.io import midair

    if depth_kind not in DEPTH_KINDS:
        raise ConfigError(f"depth kind must be one of {', '.join(DEPTH_KINDS)}, got {depth_kind!r}")
    if pair_stride < 1 or not input_widths_px or any(int(w) < 1 for w in input_widths_px):
        raise ConfigError(f"pair stride and input widths must be positive, got {pair_stride}, {list(input_widths_px)}")
    climates = midair.find_climates(Path(root))
    if not climates:
        raise FormatError(f"{root}: no Mid-Air climate folders (sensor_records.hdf5)")
    per_pair: dict[str, list[float]] = {k: [] for k in FIGURES}
    surface: list[float] = []
    widths_native: list[int] = []
    measured, no_depth, seen = [], [], set()
    own: dict[str, dict] = {}
    for folder in climates:
        with midair.open_climate(folder) as climate:
            for traj in climate.trajectories():
                name = f"{folder.relative_to(root).as_posix() if folder != Path(root) else folder.name}/{traj.name}"
                number = int(traj.name.rsplit("_", 1)[-1])
                flight = (folder.parent.as_posix(), number % 1000)
                if "depth" not in traj.views:
                    no_depth.append(name)
                    continue
                if flight in seen:
                    continue
                seen.add(flight)
                T = traj.kitti_poses(view).as_matrices()
                depth_paths = traj.image_paths("depth")
                if len(depth_paths) != len(T):
                    raise FormatError(f"{name}: {len(depth_paths)} depth images for {len(T)} frames")
                first = len(per_pair["median_px"])
                if len(T) > 1:
                    depths = _DepthFiles(depth_paths)
                    h, w = depths.first.shape
                    widths_native.append(w)
                    figures = pair_flow_figures(depths, T, geo.intrinsics_from_fov(w, h, 90.0),
                                                depth_kind=depth_kind, pair_stride=pair_stride)
                    for k in FIGURES:
                        per_pair[k].extend(figures[k].tolist())
                    surface.extend(figures["surface_fraction"].tolist())
                measured.append(name)
                if per_trajectory:
                    mine = {k: np.array(v[first:]) for k, v in per_pair.items()}
                    own[name] = {"num_pairs": int(len(mine["median_px"])), "per_input_width": {
                        str(int(wd)): {k: distribution(mine[k] * int(wd)) for k in FIGURES} for wd in input_widths_px}}
                progress(f"{name}: {len(range(0, len(T) - 1, pair_stride))} pairs")
    arrays = {k: np.array(v) for k, v in per_pair.items()}
    doc = {"depth_kind": depth_kind, "pair_stride": pair_stride, "num_pairs": int(len(arrays["median_px"])),
           "trajectories": measured, "no_depth": no_depth, "native_width_px": sorted(set(widths_native)),
           "surface_fraction": distribution(np.array(surface)), "per_input_width": {}}
    if measured:
        for width in input_widths_px:
            doc["per_input_width"][str(int(width))] = {k: distribution(arrays[k] * int(width)) for k in FIGURES}
    if per_trajectory:
        doc["per_trajectory"] = own
    return doc


def pair_flow_figures(depths_m, T_cam0_cam, K, *, depth_kind: DepthKind = "range",
                      pair_stride: int = 1) -> dict[str, np.ndarray]:
    """The per-pair flow figures of one flight, from its depth and camera poses (module docstring).

    Pure numpy: the one implementation behind :func:`dataset_flow_stats` (depth read from a dataset)
    and :func:`simvo.jobs.fly.mission_flow` (depth kept in memory during the flight). Pair ``(i, i + 1)``
    for every ``i = 0, pair_stride, 2 pair_stride, ...`` below ``N - 1`` gets the exact flow of frame
    i's pixels (:func:`simvo.sensors.optical_flow.flow_from_z_depth`) and its summary over the pixels
    that see a surface (:func:`simvo.sensors.optical_flow.pair_flow_summary`).

    Args:
        depths_m: the flight's N depth frames, (H, W) each, metres, meaning ``depth_kind``: an (N, H, W)
            array or a sequence (indexed: only the frames that start a pair are taken) or any other
            iterable of N frames (consumed once, in order).
        T_cam0_cam: (N, 4, 4) camera poses in the KITTI convention (camera-to-first-camera, x right, y down,
            z forward), as ``MidAirTrajectory.kitti_poses(view).as_matrices()`` gives.
        K: (3, 3) intrinsics of the depth frames, pixels.
        depth_kind: ``"range"`` (Euclidean range, Mid-Air's depth) or ``"z"`` (planar z-depth).
        pair_stride: use every N-th consecutive pair.

    Returns:
        ``{figure: (P,) float64}`` for the figures of :data:`FIGURES` in units of the native image width
        (multiply by an input width for pixels at that width; NaN for a pair without surface pixels) and
        ``"surface_fraction"``: (P,) the fraction of pixels that see a surface, for the P pairs.

    Raises:
        ConfigError: a bad depth kind or pair stride.
        FormatError: not N depth frames for N poses, or frames of different sizes.
    """
    from simvo import geometry as geo
    from simvo.sensors.optical_flow import flow_from_z_depth, pair_flow_summary, range_to_z_depth, surface_mask

    if depth_kind not in DEPTH_KINDS:
        raise ConfigError(f"depth kind must be one of {', '.join(DEPTH_KINDS)}, got {depth_kind!r}")
    if pair_stride < 1:
        raise ConfigError(f"pair stride must be positive, got {pair_stride}")
    T = np.asarray(T_cam0_cam, dtype=np.float64)
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise FormatError(f"camera poses must be (N, 4, 4), got {T.shape}")
    n = len(T)
    starts = range(0, n - 1, pair_stride)
    if hasattr(depths_m, "__getitem__") and hasattr(depths_m, "__len__"):
        if len(depths_m) != n:
            raise FormatError(f"{len(depths_m)} depth frames for {n} camera poses")
        frames = ((i, depths_m[i]) for i in starts)
    else:
        frames = _pair_starts(depths_m, n, pair_stride)
    per_pair: dict[str, list[float]] = {k: [] for k in (*FIGURES, "surface_fraction")}
    hw = None
    for i, d in frames:
        d = np.asarray(d)
        if hw is None:
            hw = d.shape
        elif d.shape != hw:
            raise FormatError(f"depth frame {i} is {d.shape}, frame 0 {hw}: every frame of a flight must have one size")
        w = d.shape[1]
        z = range_to_z_depth(d, K) if depth_kind == "range" else d
        flow, flow_rot, valid = flow_from_z_depth(z, K, geo.se3_relative(T[i], T[i + 1]))
        s = pair_flow_summary(flow, flow_rot, surface_mask(z, valid))
        for k in FIGURES:  # in units of the native width (scaled per input width by the callers)
            per_pair[k].append(s[k] / w)
        per_pair["surface_fraction"].append(s["mask_fraction"])
    return {k: np.array(v, dtype=np.float64) for k, v in per_pair.items()}


def _pair_starts(frames, n: int, pair_stride: int):
    """``(i, frame)`` for the frames of an iterable that start a pair; FormatError unless it holds ``n`` frames."""
    count = 0
    for i, d in enumerate(frames):
        count += 1
        if i < n - 1 and i % pair_stride == 0:
            yield i, d
    if count != n:
        raise FormatError(f"{count} depth frames for {n} camera poses")


class _DepthFiles:
    """A trajectory's depth images as a sequence read on indexing (only the frames that start a pair
    are read), each checked to have the first frame's size (which is read at once, for K)."""

    def __init__(self, paths: Sequence[Path]):
        from simvo.io.images import read_depth

        self.paths = list(paths)
        self.first = read_depth(self.paths[0])

    def __len__(self) -> int:
        return len(self.paths)

    def __getitem__(self, i: int) -> np.ndarray:
        from simvo.io.images import check_frame_size, read_depth

        if i == 0:
            return self.first
        d = read_depth(self.paths[i])
        check_frame_size(self.paths[i], d, self.first.shape, self.paths[0])
        return d


def format_flow_stats(doc: dict) -> str:
    """The flow report as printed by ``simvo stats --flow``."""
    lines = []
    if not doc["trajectories"]:
        lines.append(f"optical flow: no depth in this dataset ({len(doc['no_depth'])} trajectories without a depth "
                     "view): render it with depth (e.g. simvo generate --views color_left,depth) to measure the flow")
        return "\n".join(lines)
    lines.append(f"optical flow per frame pair ({doc['num_pairs']} pairs of {len(doc['trajectories'])} flights, every "
                 f"{doc['pair_stride']} pair(s); exact, from {doc['depth_kind']}-depth and ground truth; per pair the "
                 "median over the pixels that see a surface, not sky; percentiles over pairs; pixels of the network "
                 "input):")
    lines.append("| input px | flow p10 | flow median | flow p90 | translation p10 | translation median | "
                 "translation p90 | rotation median |")
    lines.append("|---|---|---|---|---|---|---|---|")
    for width, figs in doc["per_input_width"].items():
        f, t, r = figs["median_px"], figs["translation_median_px"], figs["rotation_median_px"]
        lines.append(f"| {width} | {f['p10']:.3f} | {f['p50']:.3f} | {f['p90']:.3f} | {t['p10']:.3f} | {t['p50']:.3f} | "
                     f"{t['p90']:.3f} | {r['p50']:.3f} |")
    sf = doc["surface_fraction"]
    lines.append(f"pixels that see a surface (not sky) per pair: median {100 * sf['p50']:.0f}% "
                 f"(10th-90th percentile {100 * sf['p10']:.0f}-{100 * sf['p90']:.0f}%)")
    if doc["no_depth"]:
        lines.append(f"({len(doc['no_depth'])} trajectories have no depth view and are not measured)")
    return "\n".join(lines)
