"""Reader and writer of the Mid-Air dataset layout (FACTS section 1).

One *climate* folder ``<Env>/<condition>/`` holds ``sensor_records.hdf5`` with one group per
trajectory and the image folders (``color_left/trajectory_XXXX/NNNNNN.JPEG``, ``depth/...PNG``).

Conventions, reproduced exactly as on the real file and never "fixed" here:

* ground truth at 100 Hz, NED world at the trajectory start with yaw zero, FRD body;
  ``attitude`` is a w, x, y, z quaternion body->world;
* ``velocity`` and ``acceleration`` are central differences of position, in world axes;
* ``groundtruth/angular_velocity`` and ``imu/gyroscope`` are in **world** axes although their
  ``referential`` attribute says 'body' / 'local' (checked on the real file: they equal
  ``log(R_{k+1} R_{k-1}^T) / (2 dt)``); ``imu/accelerometer`` is in body axes;
* camera frame j is ground-truth row 4j (25 Hz camera, 100 Hz ground truth). simvo's
  closed-loop recordings may run the camera at another rate that divides 100 Hz; their
  ``camera_data`` group then carries a ``camera_rate_hz`` attribute and frame j is row
  ``j * 100 / camera_rate_hz`` (absent on Mid-Air's own files and on 25 Hz recordings);
* ``depth`` images hold Euclidean **range** in metres (focal point to surface, the dataset's
  FAQ), not planar z-depth; ``stereo_disparity`` is in pixels of the 1024 px images whatever the
  image size: ``f B / z`` with f = :data:`DISPARITY_FOCAL_PX` = 512 px and the stereo baseline B
  (1 m), so Mid-Air loaders read ``z = 512 / disparity``.

simvo also records what wrote a climate folder (ignored by Mid-Air clients, which only list the
file's groups): the root attribute :data:`DATASET_SETTINGS_ATTR` holds the settings every
trajectory of the file shares (scene, resolution, views, quality, simvo version, depth and
disparity conventions) and each group's attribute :data:`TRAJECTORY_SETTINGS_ATTR` the flight
it holds, both as JSON text; :func:`write_trajectory` refuses a group written with other settings.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

import h5py
import numpy as np

from simvo import geometry as geo
from simvo.errors import FormatError
from simvo.trajectory import Trajectory

SENSOR_RECORDS = "sensor_records.hdf5"
#: Mid-Air's climate folders and the thousands digit of their trajectory numbers.
CLIMATE_DIGIT: dict[str, int] = {
    "sunny": 0, "sunset": 1, "foggy": 2, "cloudy": 3, "spring": 4, "fall": 5, "winter": 6,
}
GT_RATE_HZ = 100.0
CAMERA_RATE_HZ = 25.0
GPS_RATE_HZ = 1.0
GT_ROWS_PER_FRAME = int(GT_RATE_HZ / CAMERA_RATE_HZ)
#: Stereo disparity files are in pixels of Mid-Air's 1024 px images: f = 512 px (90 degrees).
DISPARITY_REFERENCE_WIDTH_PX = 1024
DISPARITY_FOCAL_PX = 512.0
#: Ground-truth positions beyond this (metres, any axis) are refused as corrupt: Mid-Air's
#: flights are 4-6 km long, so no real value comes near.
MAX_ABS_POSITION_M = 1e6
#: HDF5 attributes (JSON text) recording what wrote a file / a trajectory group (module docstring).
DATASET_SETTINGS_ATTR = "simvo_dataset"
TRAJECTORY_SETTINGS_ATTR = "simvo_flight"

#: Views of the real file, in its order, with the image extension each uses.
VIEW_EXTENSIONS: dict[str, str] = {
    "color_down": "JPEG",
    "color_left": "JPEG",
    "color_right": "JPEG",
    "depth": "PNG",
    "normals": "PNG",
    "segmentation": "PNG",
    "stereo_disparity": "PNG",
    "stereo_occlusion": "PNG",
}

# dataset -> (attribute dict) exactly as on the real file; the writer uses these.
_XYZ_WORLD = {"axis_ordering": "xyz", "referential": "world", "sampling_frequency": GT_RATE_HZ}
GROUNDTRUTH_ATTRS = {
    "position": _XYZ_WORLD,
    "velocity": _XYZ_WORLD,
    "acceleration": _XYZ_WORLD,
    "attitude": {"axis_ordering": "wxyz", "referential": "world", "sampling_frequency": GT_RATE_HZ},
    # The real file says 'body'; the values are world axes (see the module docstring).
    "angular_velocity": {"axis_ordering": "xyz", "referential": "body", "sampling_frequency": GT_RATE_HZ},
}
IMU_ATTRS = {"axis_ordering": "xyz", "referential": "local", "sampling_frequency": GT_RATE_HZ}
GPS_VECTOR_ATTRS = {"axis_ordering": "xyz", "referential": "global", "sampling_frequency": GPS_RATE_HZ}
GPS_SCALARS = ("GDOP", "HDOP", "PDOP", "VDOP", "no_vis_sats")


# ----------------------------------------------------------------------------- records


@dataclass
class GroundTruth:
    """Ground truth of one trajectory at one rate (all arrays float64, NED world, FRD body).

    Attributes:
        trajectory: poses body->world with timestamps (s from the trajectory start).
        velocity_xyz: (N, 3) m/s, world axes.
        acceleration_xyz: (N, 3) m/s^2, world axes (gravity not included).
        angular_velocity_world_xyz: (N, 3) rad/s, **world** axes (Mid-Air's convention).
    """

    trajectory: Trajectory
    velocity_xyz: np.ndarray
    acceleration_xyz: np.ndarray
    angular_velocity_world_xyz: np.ndarray


@dataclass
class ImuRecord:
    """IMU at 100 Hz: accelerometer (G, 3) m/s^2 in body axes, gyroscope (G, 3) rad/s in world axes
    (Mid-Air's convention), and the initial bias estimates (1, 3) of each."""

    accelerometer: np.ndarray
    gyroscope: np.ndarray
    accelerometer_init_bias_est: np.ndarray
    gyroscope_init_bias_est: np.ndarray


@dataclass
class GpsRecord:
    """GPS at 1 Hz: position and velocity (N, 3) in the 'global' frame, DOPs (N, 1), satellites (N, 1) int32."""

    position: np.ndarray
    velocity: np.ndarray
    GDOP: np.ndarray
    HDOP: np.ndarray
    PDOP: np.ndarray
    VDOP: np.ndarray
    no_vis_sats: np.ndarray


@dataclass
class TrajectoryRecord:
    """Everything one ``trajectory_XXXX`` group holds; what the writer takes and the reader returns.

    Attributes:
        position, velocity, acceleration, angular_velocity_world: (G, 3) float64.
        attitude_wxyz: (G, 4) float64.
        imu: the IMU record (G rows).
        gps: the GPS record.
        camera_paths: view -> F relative paths ('color_left/trajectory_0000/000000.JPEG').
        camera_local_positions: view -> (3,) offset of the camera in the body frame, metres.
        camera_rate_hz: the camera's rate; frame j is ground-truth row ``j * 100 / camera_rate_hz``
            (25 Hz, Mid-Air's, unless a closed-loop recording ran its camera at another rate).
    """

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    attitude_wxyz: np.ndarray
    angular_velocity_world: np.ndarray
    imu: ImuRecord
    gps: GpsRecord
    camera_paths: dict[str, list[str]] = field(default_factory=dict)
    camera_local_positions: dict[str, np.ndarray] = field(default_factory=dict)
    camera_rate_hz: float = CAMERA_RATE_HZ

    @property
    def gt_rows_per_frame(self) -> int:
        return gt_rows_per_frame(self.camera_rate_hz)


def gt_rows_per_frame(camera_rate_hz: float) -> int:
    """Ground-truth rows (100 Hz) per camera frame; the camera rate must divide 100 Hz."""
    rows = GT_RATE_HZ / float(camera_rate_hz)
    if not np.isfinite(rows) or rows < 1 or abs(rows - round(rows)) > 1e-9:
        raise FormatError(f"camera rate {camera_rate_hz!r} Hz does not divide the {GT_RATE_HZ:g} Hz ground truth")
    return int(round(rows))


def trajectory_name(number: int) -> str:
    """``trajectory_0042`` for 42 (Mid-Air's 4-digit scheme)."""
    if not 0 <= int(number) <= 9999:
        raise FormatError(f"trajectory number {number} is outside 0..9999")
    return f"trajectory_{int(number):04d}"


def image_relpath(view: str, traj_name: str, frame: int) -> str:
    """Relative image path as Mid-Air writes it: ``<view>/<trajectory>/NNNNNN.<EXT>``."""
    ext = VIEW_EXTENSIONS.get(view)
    if ext is None:
        raise FormatError(f"unknown camera view {view!r}; known: {', '.join(VIEW_EXTENSIONS)}")
    return f"{view}/{traj_name}/{int(frame):06d}.{ext}"


# ----------------------------------------------------------------------------- reading


def _require(group: h5py.Group, name: str, shape_tail: tuple, where: str, allow_nan: bool = False) -> np.ndarray:
    if name not in group:
        raise FormatError(f"{where}: missing dataset '{name}'")
    ds = group[name]
    if not isinstance(ds, h5py.Dataset):
        raise FormatError(f"{where}: '{name}' is not a dataset")
    if ds.ndim != 1 + len(shape_tail) or tuple(ds.shape[1:]) != shape_tail:
        raise FormatError(f"{where}: '{name}' has shape {ds.shape}, expected (N, {', '.join(map(str, shape_tail))})")
    arr = ds[()]
    if not allow_nan and arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
        row = int(np.flatnonzero(~np.all(np.isfinite(arr.reshape(arr.shape[0], -1)), axis=1))[0])
        raise FormatError(f"{where}: '{name}' row {row} is NaN or infinite ({_row_text(arr[row])})")
    return arr


def _row_text(row) -> str:
    return ", ".join(f"{float(x):.6g}" for x in np.ravel(row))


def _check_positions(pos: np.ndarray, where: str) -> None:
    """Refuse absurd ground-truth positions (|x| > :data:`MAX_ABS_POSITION_M`), naming the first row."""
    bad = np.flatnonzero(np.any(np.abs(pos) > MAX_ABS_POSITION_M, axis=1))
    if bad.size:
        r = int(bad[0])
        raise FormatError(f"{where}: 'groundtruth/position' row {r} is absurd ({_row_text(pos[r])} m; "
                          f"|x| > {MAX_ABS_POSITION_M:g} m); {bad.size} such row(s)")


def safe_relpath(root: Path, rel: str | bytes, where: str) -> Path:
    """Resolve a relative image path under ``root``; reject absolute paths, '..' components, text
    that is not UTF-8, and paths whose real location (symlinks followed) is outside ``root``.

    Returns ``root / rel`` (not resolved, so messages show the dataset's own names).
    """
    from simvo.io.output_policy import require_inside

    rel = decode_path(rel, where)
    _check_relpath_text(rel, where)
    return require_inside(Path(root).joinpath(*PurePosixPath(rel.replace("\\", "/")).parts), Path(root), where)


def decode_path(rel: str | bytes, where: str) -> str:
    """An HDF5 path string as text; FormatError when it is not UTF-8."""
    if isinstance(rel, bytes):
        try:
            return rel.decode("utf-8", errors="strict")
        except UnicodeDecodeError:
            raise FormatError(f"{where}: image path {rel[:60]!r} is not UTF-8 text") from None
    if not isinstance(rel, str):
        raise FormatError(f"{where}: image path {rel!r} is not text")
    return rel


def _check_relpath_text(rel: str, where: str) -> None:
    """The text checks of :func:`safe_relpath` (for the writer: no files to resolve yet)."""
    p = PurePosixPath(decode_path(rel, where).replace("\\", "/"))
    if p.is_absolute() or rel.startswith("/") or any(part == ".." for part in p.parts) or not p.parts or "\0" in rel:
        raise FormatError(f"{where}: unsafe image path {rel!r} (absolute or contains '..')")


class MidAirTrajectory:
    """One trajectory group of a climate file. Arrays are read on demand."""

    def __init__(self, climate: "MidAirClimate", name: str):
        self.climate = climate
        self.name = name
        self._where = f"{climate.hdf5_path}:{name}"

    def _group(self) -> h5py.Group:
        return self.climate._file()[self.name]

    @property
    def views(self) -> list[str]:
        g = self._group()
        return sorted(g["camera_data"].keys()) if "camera_data" in g else []

    @property
    def num_frames(self) -> int:
        """Number of camera frames F (of color_left, else of the first view)."""
        g = self._group()
        if "camera_data" not in g or not len(g["camera_data"]):
            raise FormatError(f"{self._where}: no camera_data")
        view = "color_left" if "color_left" in g["camera_data"] else sorted(g["camera_data"])[0]
        return int(g["camera_data"][view].shape[0])

    @property
    def camera_rate_hz(self) -> float:
        """The camera rate: 25 Hz (Mid-Air's) unless the file says otherwise (closed-loop recordings)."""
        g = self._group()
        if "camera_data" in g and "camera_rate_hz" in g["camera_data"].attrs:
            rate = float(g["camera_data"].attrs["camera_rate_hz"])
            gt_rows_per_frame(rate)  # validates
            return rate
        return CAMERA_RATE_HZ

    @property
    def num_gt_rows(self) -> int:
        return int(self._group()["groundtruth/position"].shape[0])

    def read_record(self) -> TrajectoryRecord:
        """The whole group as a :class:`TrajectoryRecord` (validated shapes)."""
        g = self._group()
        w = self._where
        if "groundtruth" not in g:
            raise FormatError(f"{w}: missing group 'groundtruth'")
        gt = g["groundtruth"]
        pos = _require(gt, "position", (3,), w)
        _check_positions(pos, w)
        n = pos.shape[0]
        arrays = {"position": pos}
        for name, tail in (("velocity", (3,)), ("acceleration", (3,)), ("attitude", (4,)), ("angular_velocity", (3,))):
            arrays[name] = _require(gt, name, tail, w)
            if arrays[name].shape[0] != n:
                raise FormatError(f"{w}: groundtruth/{name} has {arrays[name].shape[0]} rows, position has {n}")
        imu = self._read_imu(g, n)
        gps = self._read_gps(g)
        paths, local = {}, {}
        if "camera_data" in g:
            for view, ds in g["camera_data"].items():
                if ds.ndim != 1:
                    raise FormatError(f"{w}: camera_data/{view} must be 1-D, got shape {ds.shape}")
                paths[view] = [decode_path(p, f"{w}: camera_data/{view}") for p in ds[()]]
                local[view] = np.asarray(ds.attrs.get("local_position", np.zeros(3)), dtype=np.float64)
        return TrajectoryRecord(
            position=pos, velocity=arrays["velocity"], acceleration=arrays["acceleration"],
            attitude_wxyz=arrays["attitude"], angular_velocity_world=arrays["angular_velocity"],
            imu=imu, gps=gps, camera_paths=paths, camera_local_positions=local, camera_rate_hz=self.camera_rate_hz,
        )

    def _read_imu(self, g: h5py.Group, n: int) -> ImuRecord:
        w = self._where
        if "imu" not in g:
            raise FormatError(f"{w}: missing group 'imu'")
        acc = _require(g["imu"], "accelerometer", (3,), w)
        gyr = _require(g["imu"], "gyroscope", (3,), w)
        if acc.shape[0] != n or gyr.shape[0] != n:
            raise FormatError(f"{w}: IMU has {acc.shape[0]}/{gyr.shape[0]} rows, ground truth {n}")
        bias = [np.asarray(g["imu"][k].attrs.get("init_bias_est", np.zeros((1, 3))), dtype=np.float64).reshape(1, 3)
                for k in ("accelerometer", "gyroscope")]
        return ImuRecord(acc, gyr, bias[0], bias[1])

    def _read_gps(self, g: h5py.Group) -> GpsRecord:
        w = self._where
        if "gps" not in g:
            raise FormatError(f"{w}: missing group 'gps'")
        # GPS may hold NaN rows (no fix): the real file has them, so they pass through.
        vals = {k: _require(g["gps"], k, (3,), w, allow_nan=True) for k in ("position", "velocity")}
        for k in GPS_SCALARS:
            vals[k] = _require(g["gps"], k, (1,), w, allow_nan=True)
        return GpsRecord(**vals)

    def groundtruth(self, at: str = "camera") -> GroundTruth:
        """Ground truth at 100 Hz (``at="imu"``) or at camera rate (``at="camera"``: rows 4j at 25 Hz)."""
        rec = self.read_record()
        n = rec.position.shape[0]
        if at == "imu":
            rows = np.arange(n)
            rate = GT_RATE_HZ
        elif at == "camera":
            f = self.num_frames
            rate = rec.camera_rate_hz
            step = gt_rows_per_frame(rate)
            if step * (f - 1) >= n:
                raise FormatError(f"{self._where}: {f} camera frames need {step * (f - 1) + 1} "
                                  f"ground-truth rows, file has {n}")
            rows = np.arange(f) * step
        else:
            raise ValueError(f"at must be 'camera' or 'imu', not {at!r}")
        traj = Trajectory(np.arange(rows.size) / rate, rec.position[rows], rec.attitude_wxyz[rows])
        return GroundTruth(traj, rec.velocity[rows], rec.acceleration[rows], rec.angular_velocity_world[rows])

    def imu(self) -> ImuRecord:
        return self.read_record().imu

    def gps(self) -> GpsRecord:
        return self.read_record().gps

    def image_paths(self, view: str = "color_left") -> list[Path]:
        """Absolute paths of one view's images, resolved safely under the climate folder."""
        g = self._group()
        if "camera_data" not in g or view not in g["camera_data"]:
            raise FormatError(f"{self._where}: no camera view '{view}' (have: {', '.join(self.views) or 'none'})")
        return [safe_relpath(self.climate.root, p, self._where) for p in g["camera_data"][view][()]]

    def camera_local_position(self, view: str = "color_left") -> np.ndarray:
        """(3,) offset of a camera from the body origin in body axes (FRD), metres."""
        ds = self._group()["camera_data"][view]
        return np.asarray(ds.attrs.get("local_position", np.zeros(3)), dtype=np.float64)

    def T_body_cam(self, view: str = "color_left") -> np.ndarray:
        """(4, 4) camera pose in the body frame: body-aligned axes (FACTS 1) at ``local_position``."""
        return geo.se3_from_rt(geo.R_BODY_CAM, self.camera_local_position(view))

    def kitti_poses(self, view: str = "color_left") -> Trajectory:
        """Camera-rate poses of ``view`` in the KITTI convention (camera-to-world of its first frame)."""
        gt = self.groundtruth("camera").trajectory
        T = geo.midair_to_kitti_poses(gt.as_matrices(), self.T_body_cam(view))
        return Trajectory.from_matrices(T, gt.timestamps_s)


class MidAirClimate:
    """One ``<Env>/<condition>/`` folder. Opens the HDF5 file lazily, read-only; use as a context manager."""

    def __init__(self, root):
        self.root = Path(root)
        self.hdf5_path = self.root / SENSOR_RECORDS
        if not self.hdf5_path.is_file():
            raise FormatError(f"{self.root}: not a Mid-Air climate folder (no {SENSOR_RECORDS})")
        self._h5: h5py.File | None = None
        names = list(self._file().keys())
        bad = [n for n in names if not n.startswith("trajectory_")]
        if bad:
            raise FormatError(f"{self.hdf5_path}: unexpected top-level entries {bad[:3]}")
        self.trajectory_names: list[str] = sorted(names)

    def _file(self) -> h5py.File:
        if self._h5 is None:
            try:
                self._h5 = h5py.File(self.hdf5_path, "r")
            except OSError as exc:
                raise FormatError(f"{self.hdf5_path}: not a readable HDF5 file ({exc.__class__.__name__})") from None
        return self._h5

    def trajectory(self, name: str | int) -> MidAirTrajectory:
        if isinstance(name, int):
            name = trajectory_name(name)
        if name not in self.trajectory_names:
            raise FormatError(f"{self.hdf5_path}: no trajectory '{name}' (have {len(self.trajectory_names)})")
        return MidAirTrajectory(self, name)

    def trajectories(self) -> list[MidAirTrajectory]:
        return [MidAirTrajectory(self, n) for n in self.trajectory_names]

    def close(self) -> None:
        if self._h5 is not None:
            self._h5.close()
            self._h5 = None

    def __enter__(self) -> "MidAirClimate":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __getstate__(self):  # picklable for DataLoader workers: reopen lazily
        state = self.__dict__.copy()
        state["_h5"] = None
        return state


def open_climate(folder) -> MidAirClimate:
    """Open a Mid-Air climate folder (``<Env>/<condition>/`` with ``sensor_records.hdf5``)."""
    return MidAirClimate(folder)


def find_climates(root) -> list[Path]:
    """Every folder under ``root`` (itself included) that holds a ``sensor_records.hdf5``, sorted."""
    root = Path(root)
    if not root.exists():
        raise FormatError(f"dataset folder not found: {root}")
    if (root / SENSOR_RECORDS).is_file():
        return [root]
    return sorted(p.parent for p in root.rglob(SENSOR_RECORDS) if not p.parent.name.startswith("."))


# ----------------------------------------------------------------------------- writing


def _check_rows(name: str, arr, tail: tuple, n: int | None, dtype=np.float64, allow_nan: bool = False) -> np.ndarray:
    a = np.asarray(arr, dtype=dtype)
    if a.ndim != 1 + len(tail) or tuple(a.shape[1:]) != tail or (n is not None and a.shape[0] != n):
        want = f"({n if n is not None else 'N'}, {', '.join(map(str, tail))})"
        raise FormatError(f"cannot write {name}: shape {a.shape}, expected {want}")
    if not allow_nan and a.dtype.kind == "f" and not np.all(np.isfinite(a)):
        raise FormatError(f"cannot write {name}: contains NaN or infinity")
    return a


def _set_attrs(ds: h5py.Dataset, attrs: dict) -> None:
    for k, v in attrs.items():
        if isinstance(v, str):
            ds.attrs.create(k, v, dtype=h5py.string_dtype("utf-8"))
        else:
            ds.attrs.create(k, np.float64(v) if np.isscalar(v) else np.asarray(v, dtype=np.float64))


def _write_group(f: h5py.File, name: str, rec: TrajectoryRecord) -> None:
    g = f.create_group(name)
    n = np.asarray(rec.position).shape[0]
    gt = g.create_group("groundtruth")
    for key, arr, tail in (("position", rec.position, (3,)), ("velocity", rec.velocity, (3,)),
                           ("acceleration", rec.acceleration, (3,)), ("attitude", rec.attitude_wxyz, (4,)),
                           ("angular_velocity", rec.angular_velocity_world, (3,))):
        _set_attrs(gt.create_dataset(key, data=_check_rows(f"groundtruth/{key}", arr, tail, n)), GROUNDTRUTH_ATTRS[key])
    imu = g.create_group("imu")
    for key, arr, bias in (("accelerometer", rec.imu.accelerometer, rec.imu.accelerometer_init_bias_est),
                           ("gyroscope", rec.imu.gyroscope, rec.imu.gyroscope_init_bias_est)):
        ds = imu.create_dataset(key, data=_check_rows(f"imu/{key}", arr, (3,), n))
        attrs = dict(IMU_ATTRS)
        attrs["init_bias_est"] = _check_rows(f"imu/{key} init_bias_est", np.reshape(bias, (1, 3)), (3,), 1)
        # attribute order on the real file: axis_ordering, init_bias_est, referential, sampling_frequency
        _set_attrs(ds, dict(sorted(attrs.items())))
    gps = g.create_group("gps")
    m = np.asarray(rec.gps.position).shape[0]
    for key in GPS_SCALARS:
        dtype = np.int32 if key == "no_vis_sats" else np.float64
        ds = gps.create_dataset(key, data=_check_rows(f"gps/{key}", getattr(rec.gps, key), (1,), m, dtype, allow_nan=True))
        _set_attrs(ds, {"sampling_frequency": GPS_RATE_HZ})
    for key in ("position", "velocity"):
        _set_attrs(gps.create_dataset(key, data=_check_rows(f"gps/{key}", getattr(rec.gps, key), (3,), m, allow_nan=True)),
                   GPS_VECTOR_ATTRS)
    cam = g.create_group("camera_data")
    if float(rec.camera_rate_hz) != CAMERA_RATE_HZ:
        gt_rows_per_frame(rec.camera_rate_hz)
        cam.attrs.create("camera_rate_hz", np.float64(rec.camera_rate_hz))
    for view in sorted(rec.camera_paths):
        paths = list(rec.camera_paths[view])
        for p in paths:
            _check_relpath_text(p, f"camera_data/{view}")
        ds = cam.create_dataset(view, data=np.array([p.encode("utf-8") for p in paths], dtype=object),
                                dtype=h5py.string_dtype("utf-8"))
        local = rec.camera_local_positions.get(view, np.zeros(3))
        ds.attrs.create("local_position", _check_rows(f"{view} local_position", np.reshape(local, (1, 3)), (3,), 1)[0])


class _FileLock:
    """An exclusive advisory lock on ``<path>.lock`` so parallel workers update one climate file in turn."""

    def __init__(self, path: Path):
        self.path = path.with_name(f".{path.name}.lock")

    def __enter__(self):
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = open(self.path, "a+")
        fcntl.flock(self._fh.fileno(), fcntl.LOCK_EX)
        return self

    def __exit__(self, *exc):
        fcntl.flock(self._fh.fileno(), fcntl.LOCK_UN)
        self._fh.close()


@contextlib.contextmanager
def climate_lock(climate_dir):
    """Hold the lock that serialises every writer of ``<climate_dir>/sensor_records.hdf5`` (and of
    the image folders its groups list; see :func:`simvo.generate.run_job`). Not re-entrant: inside
    it call :func:`write_trajectory` with ``lock=False``."""
    with _FileLock(Path(climate_dir) / SENSOR_RECORDS):
        yield


def write_trajectory(climate_dir, name: str, rec: TrajectoryRecord, overwrite: bool = False, *,
                     lock: bool = True, dataset_settings: dict | None = None,
                     trajectory_settings: dict | None = None) -> Path:
    """Add one trajectory group to ``<climate_dir>/sensor_records.hdf5`` atomically.

    The current file (if any) is copied to a temporary file, the group is written there, and
    the copy replaces the original by rename; a lock serialises parallel writers. A killed
    writer therefore leaves the previous file intact (and its temporary copy is removed by the
    next writer). Image files are the caller's to write first (the group only lists their paths).
    ``lock=False``: the caller holds :func:`climate_lock` already.

    ``dataset_settings`` (JSON-able): the settings the file's trajectories share, recorded in the
    root attribute :data:`DATASET_SETTINGS_ATTR` by the first writer and checked (under the
    lock) against every later one; ``trajectory_settings``: recorded on the group.

    Raises:
        FormatError: a shape, dtype or NaN problem in ``rec``, an unsafe image path, an
            existing group of that name when ``overwrite`` is False, or ``dataset_settings``
            that differ from the file's (:func:`settings_differences`).
    """
    climate_dir = Path(climate_dir)
    path = climate_dir / SENSOR_RECORDS
    tmp = path.with_name(f".{SENSOR_RECORDS}.tmp-{os.getpid()}")
    with _FileLock(path) if lock else contextlib.nullcontext():
        from simvo.io.atomic import remove_stale_temps

        remove_stale_temps(climate_dir, SENSOR_RECORDS)
        try:
            if path.exists():
                shutil.copyfile(path, tmp)
            with h5py.File(tmp, "a") as f:
                foreign = [k for k in f if not k.startswith("trajectory_")]
                if foreign:  # not a Mid-Air file: never add to someone else's HDF5
                    raise FormatError(f"{path}: not a Mid-Air sensor_records file (it holds {foreign[:3]}); "
                                      "refusing to add to it")
                if name in f:
                    if not overwrite:
                        raise FormatError(f"{path}: trajectory '{name}' exists already")
                    del f[name]
                if dataset_settings is not None:
                    check_dataset_settings(path, _settings_of(f.attrs, path), len(f), dataset_settings)
                    _set_settings(f.attrs, DATASET_SETTINGS_ATTR, dataset_settings)
                _write_group(f, name, rec)
                if trajectory_settings is not None:
                    _set_settings(f[name].attrs, TRAJECTORY_SETTINGS_ATTR, trajectory_settings)
            os.replace(tmp, path)
        finally:
            if tmp.exists():
                tmp.unlink()
    return path


def has_trajectory(climate_dir, name: str) -> bool:
    """True when ``<climate_dir>/sensor_records.hdf5`` exists and holds ``name``."""
    path = Path(climate_dir) / SENSOR_RECORDS
    if not path.is_file():
        return False
    try:
        with h5py.File(path, "r") as f:
            return name in f
    except OSError:
        raise FormatError(f"{path}: not a readable HDF5 file") from None


# ----------------------------------------------------------------------------- recorded settings


def _set_settings(attrs, key: str, settings: dict) -> None:
    attrs.create(key, json.dumps(settings, sort_keys=True), dtype=h5py.string_dtype("utf-8"))


def _settings_of(attrs, where, key: str = DATASET_SETTINGS_ATTR) -> dict | None:
    if key not in attrs:
        return None
    raw = attrs[key]
    try:
        out = json.loads(raw.decode("utf-8") if isinstance(raw, bytes) else str(raw))
    except ValueError:
        raise FormatError(f"{where}: attribute '{key}' is not JSON") from None
    if not isinstance(out, dict):
        raise FormatError(f"{where}: attribute '{key}' is not a JSON object")
    return out


def read_settings(climate_dir) -> tuple[dict | None, dict[str, dict | None]]:
    """(dataset settings, trajectory name -> its flight settings) recorded in a climate folder.

    ``(None, {})`` when there is no ``sensor_records.hdf5``; None entries where nothing was
    recorded (a file not written by simvo, or by a simvo older than these records).

    Raises:
        FormatError: the file is not HDF5, or holds anything but ``trajectory_XXXX`` groups (not
            a Mid-Air file: nothing may be added to it).
    """
    path = Path(climate_dir) / SENSOR_RECORDS
    if not path.is_file():
        return None, {}
    try:
        with h5py.File(path, "r") as f:
            foreign = [k for k in f if not k.startswith("trajectory_")]
            if foreign:
                raise FormatError(f"{path}: not a Mid-Air sensor_records file (it holds {foreign[:3]}); "
                                  "refusing to add to it")
            return (_settings_of(f.attrs, path),
                    {n: _settings_of(g.attrs, f"{path}:{n}", TRAJECTORY_SETTINGS_ATTR) for n, g in f.items()})
    except OSError:
        raise FormatError(f"{path}: not a readable HDF5 file") from None


def settings_differences(recorded: dict, wanted: dict) -> list[str]:
    """``key: recorded -> wanted`` for every key whose value differs (a key missing on one side too)."""
    wanted = json.loads(json.dumps(wanted, sort_keys=True))  # tuples -> lists, as recorded
    return [f"{k} {recorded.get(k, '(none)')!r} -> {wanted.get(k, '(none)')!r}"
            for k in sorted(set(recorded) | set(wanted)) if recorded.get(k) != wanted.get(k)]


def check_dataset_settings(path, recorded: dict | None, num_trajectories: int, wanted: dict) -> None:
    """Raise FormatError unless trajectories with ``wanted`` settings may join the file at ``path``.

    They may when the file is new or empty, or records the same settings; a file with
    trajectories but no record (another writer, or an older simvo) takes none.
    """
    if recorded is None:
        if num_trajectories:
            raise FormatError(f"{path}: holds {num_trajectories} trajectories without simvo's settings record "
                              "(another writer or an older simvo); write to a new --out folder")
        return
    diff = settings_differences(recorded, wanted)
    if diff:
        raise FormatError(f"{path}: was written with other settings ({'; '.join(diff)}); adding to it would mix "
                          "datasets - write to a new --out folder (or delete this one to re-render)")
