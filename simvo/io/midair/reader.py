"""Reading Mid-Air climate folders: :func:`open_climate`, trajectories, ground truth, images, settings."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np

from simvo import geometry as geo
from simvo.errors import FormatError
from simvo.io.midair.format import (CAMERA_RATE_HZ, GPS_SCALARS, GT_RATE_HZ, MAX_ABS_POSITION_M, SENSOR_RECORDS,
                                    TRAJECTORY_SETTINGS_ATTR, TRAJECTORY_STORE, GpsRecord, GroundTruth, ImuRecord,
                                    TrajectoryRecord, _settings_of, decode_path, gt_rows_per_frame,
                                    refuse_foreign_index, safe_relpath, trajectory_name)
from simvo.trajectory import Trajectory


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


def linked_group(f: h5py.File, root: Path, name: str, files: dict | None = None) -> h5py.Group:
    """The group ``name`` of a climate's index ``f`` (``root``: its folder), resolved by simvo, not by HDF5.

    Inline groups (real Mid-Air files) are returned as they are. An external link (simvo's
    per-trajectory store) is followed only to ``root/<its relative path>`` (the text checked like
    an image path, the real location required inside ``root``, the object ``/<name>``), opened by
    absolute path: HDF5's own search (``HDF5_EXT_PREFIX``, then the current folder) could otherwise
    read another folder's trajectory of the same name when this one's file is missing. ``files``
    caches opened store files (the caller closes them).

    Raises:
        FormatError: no such trajectory, an unsafe link, or a missing or unreadable store file.
    """
    where = f"{root / SENSOR_RECORDS}:{name}"
    link = f.get(name, getlink=True)
    if link is None:
        raise FormatError(f"{where}: no such trajectory")
    if not isinstance(link, h5py.ExternalLink):
        return f[name]
    rel = decode_path(link.filename, where)
    if link.path.strip("/") != name or not rel.startswith(f"{TRAJECTORY_STORE}/"):
        raise FormatError(f"{where}: links to {rel}:{link.path}, not to {TRAJECTORY_STORE}/{name}.hdf5:/{name}")
    path = safe_relpath(root, rel, where)
    cache = files if files is not None else {}
    try:
        if path not in cache:
            cache[path] = h5py.File(path, "r")
        return cache[path][name]
    except (OSError, KeyError):
        raise FormatError(f"{where}: its data file {path} is missing or unreadable (simvo keeps each trajectory "
                          f"in {TRAJECTORY_STORE}/ beside {SENSOR_RECORDS}: copy the whole folder)") from None


class MidAirTrajectory:
    """One trajectory group of a climate file. Arrays are read on demand."""

    def __init__(self, climate: "MidAirClimate", name: str):
        self.climate = climate
        self.name = name
        self._where = f"{climate.hdf5_path}:{name}"

    def _group(self) -> h5py.Group:
        return linked_group(self.climate._file(), self.climate.root, self.name, self.climate._store_files)

    @property
    def listed_views(self) -> list[str]:
        """Every view ``camera_data`` lists (all 8 on Mid-Air's files and simvo's, images present or not)."""
        g = self._group()
        return sorted(g["camera_data"].keys()) if "camera_data" in g else []

    @property
    def views(self) -> list[str]:
        """The listed views whose images the dataset holds: those simvo's settings record says were
        written (``views``), else (a file without the record, e.g. Mid-Air's own, where a view whose
        images were not downloaded is listed all the same) those whose first image exists."""
        return [v for v in self.listed_views if self._has_images(v)]

    def _has_images(self, view: str) -> bool:
        rec = self.climate.settings
        if rec is not None and isinstance(rec.get("views"), list):
            return view in rec["views"]
        ds = self._group()["camera_data"][view]
        return bool(ds.ndim == 1 and ds.shape[0] and safe_relpath(self.climate.root, ds[0], self._where).is_file())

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
        """Absolute paths of one view's images, resolved safely under the climate folder.

        Raises:
            FormatError: the view is not listed, or listed without its images (:attr:`views`).
        """
        g = self._group()
        if "camera_data" not in g or view not in g["camera_data"] or not self._has_images(view):
            listed = " (listed, as Mid-Air lists every view, but its images were not written)" \
                if "camera_data" in g and view in g["camera_data"] else ""
            raise FormatError(f"{self._where}: no camera view '{view}'{listed} (have: {', '.join(self.views) or 'none'})")
        return [safe_relpath(self.climate.root, p, self._where) for p in g["camera_data"][view][()]]

    def camera_local_position(self, view: str = "color_left") -> np.ndarray:
        """(3,) offset of a camera from the body origin in body axes (FRD), metres."""
        ds = self._group()["camera_data"][view]
        return np.asarray(ds.attrs.get("local_position", np.zeros(3)), dtype=np.float64)

    def T_body_cam(self, view: str = "color_left") -> np.ndarray:
        """(4, 4) camera pose in the body frame: body-aligned axes (FACTS 1) at ``local_position``."""
        return _T_body_cam(self.camera_local_position(view))

    def kitti_poses(self, view: str = "color_left") -> Trajectory:
        """Camera-rate poses of ``view`` in the KITTI convention (camera-to-world of its first frame)."""
        return kitti_camera_poses(self.groundtruth("camera").trajectory, self.camera_local_position(view))


def _T_body_cam(local_position_frd_m) -> np.ndarray:
    """(4, 4) pose in the body frame of a camera at ``local_position_frd_m`` ((3,) FRD offset, metres),
    its axes body-aligned (FACTS 1): Mid-Air's camera mounting."""
    return geo.se3_from_rt(geo.R_BODY_CAM, np.asarray(local_position_frd_m, dtype=np.float64))


def kitti_camera_poses(gt_camera: Trajectory, local_position_frd_m) -> Trajectory:
    """Camera-rate Mid-Air ground truth (body poses, Mid-Air's NED world, FRD body) -> the KITTI poses
    (camera-to-world of its first frame) of the camera at ``local_position_frd_m``.

    The one conversion behind :meth:`MidAirTrajectory.kitti_poses` (a file's ground truth) and
    :meth:`simvo.envs.vonav_v0.VONavEnv.depth_flight` (a flight's, in memory, before it is written).
    """
    T = geo.midair_to_kitti_poses(gt_camera.as_matrices(), _T_body_cam(local_position_frd_m))
    return Trajectory.from_matrices(T, gt_camera.timestamps_s)


class MidAirClimate:
    """One ``<Env>/<condition>/`` folder. Opens the HDF5 file lazily, read-only; use as a context manager."""

    def __init__(self, root):
        self.root = Path(root)
        self.hdf5_path = self.root / SENSOR_RECORDS
        if not self.hdf5_path.is_file():
            raise FormatError(f"{self.root}: not a Mid-Air climate folder (no {SENSOR_RECORDS})")
        self._h5: h5py.File | None = None
        self._store_files: dict = {}  # opened per-trajectory store files (linked_group)
        names = list(self._file().keys())
        bad = [n for n in names if not n.startswith("trajectory_")]
        if bad:
            raise FormatError(f"{self.hdf5_path}: unexpected top-level entries {bad[:3]}")
        self.trajectory_names: list[str] = sorted(names)
        self._settings = _settings_of(self._file().attrs, self.hdf5_path)

    @property
    def settings(self) -> dict | None:
        """simvo's settings record of the folder (:data:`~simvo.io.midair.DATASET_SETTINGS_ATTR`), None on other files."""
        return self._settings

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
        for h in self._store_files.values():
            h.close()
        self._store_files = {}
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
        state["_store_files"] = {}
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
            refuse_foreign_index(f, path)
            files: dict = {}
            try:
                return (_settings_of(f.attrs, path),
                        {n: _settings_of(linked_group(f, path.parent, n, files).attrs, f"{path}:{n}",
                                         TRAJECTORY_SETTINGS_ATTR) for n in f})
            finally:
                for h in files.values():
                    h.close()
    except OSError:
        raise FormatError(f"{path}: not a readable HDF5 file") from None
