"""Writing Mid-Air climate folders: one trajectory at a time, under the climate lock (see the package docstring)."""

from __future__ import annotations

import contextlib
import fcntl
import os
import shutil
from pathlib import Path

import h5py
import numpy as np

from simvo.errors import FormatError
from simvo.io.midair.format import (CAMERA_RATE_HZ, DATASET_SETTINGS_ATTR, GPS_RATE_HZ, GPS_SCALARS, GPS_VECTOR_ATTRS,
                                    GROUNDTRUTH_ATTRS, IMU_ATTRS, SENSOR_RECORDS, TRAJECTORY_SETTINGS_ATTR,
                                    TRAJECTORY_STORE, TrajectoryRecord, _check_relpath_text, _set_settings,
                                    _settings_of, gt_rows_per_frame, refuse_foreign_index,
                                    settings_differences)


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
    the image folders its groups list; see :func:`simvo.jobs.generate.run_job`). Not re-entrant: inside
    it call :func:`write_trajectory` with ``lock=False``."""
    with _FileLock(Path(climate_dir) / SENSOR_RECORDS):
        yield


def trajectory_store(climate_dir) -> Path:
    """The folder holding one HDF5 file per trajectory (``<climate>/.sensor_records/``)."""
    return Path(climate_dir) / TRAJECTORY_STORE


def write_trajectory(climate_dir, name: str, rec: TrajectoryRecord, overwrite: bool = False, *,
                     lock: bool = True, dataset_settings: dict | None = None,
                     trajectory_settings: dict | None = None) -> Path:
    """Add one trajectory to ``<climate_dir>/sensor_records.hdf5`` without rewriting the others.

    How (the package docstring's storage): the group is written into its own file
    ``.sensor_records/trajectory_XXXX.hdf5`` (a temporary name, then renamed), and only then is
    the index ``sensor_records.hdf5`` (attributes and one external link per trajectory: a few KiB,
    whatever the data) copied, given the new link and renamed over the old one. I/O per added
    trajectory is its own size plus the index, not the whole file. A writer killed at any point
    leaves the previous index intact and readable: before the last rename the new trajectory is an
    unlisted file that the next write of that name replaces, and temporaries of dead writers are
    removed by the next writer. A lock serialises parallel writers; ``lock=False``: the caller
    holds :func:`climate_lock` already. Image files are the caller's to write first (the group
    only lists their paths).

    ``dataset_settings`` (JSON-able): the settings the file's trajectories share, recorded in the
    index's root attribute :data:`DATASET_SETTINGS_ATTR` by the first writer and checked (under the
    lock) against every later one; ``trajectory_settings``: recorded on the group.

    Raises:
        FormatError: a shape, dtype or NaN problem in ``rec``, an unsafe image path, an
            existing group of that name when ``overwrite`` is False, a file that is not a Mid-Air
            one, or ``dataset_settings`` that differ from the file's (:func:`settings_differences`).
    """
    from simvo.io.atomic import discard_temp_file, marked_temp_file, remove_stale_temps

    climate_dir = Path(climate_dir)
    path = climate_dir / SENSOR_RECORDS
    store = trajectory_store(climate_dir)
    data_file = store / f"{name}.hdf5"
    tmp_index = tmp_data = None  # marked temporaries (simvo.io.atomic), made once needed
    with _FileLock(path) if lock else contextlib.nullcontext():
        remove_stale_temps(climate_dir, SENSOR_RECORDS)
        remove_stale_temps(store)
        try:
            # 1. the index says whether the trajectory may be added (nothing written yet)
            if path.exists():
                try:
                    with h5py.File(path, "r") as f:
                        refuse_foreign_index(f, path)
                        if name in f and not overwrite:
                            raise FormatError(f"{path}: trajectory '{name}' exists already")
                        if dataset_settings is not None:
                            check_dataset_settings(path, _settings_of(f.attrs, path), len(f) - (name in f),
                                                   dataset_settings)
                except OSError:
                    raise FormatError(f"{path}: not a readable HDF5 file") from None
            # 2. the trajectory's own file
            store.mkdir(parents=True, exist_ok=True)
            tmp_data = marked_temp_file(data_file)
            with h5py.File(tmp_data, "w") as f:
                _write_group(f, name, rec)
                if trajectory_settings is not None:
                    _set_settings(f[name].attrs, TRAJECTORY_SETTINGS_ATTR, trajectory_settings)
            _fsync(tmp_data)
            os.replace(tmp_data, data_file)
            # 3. the index, with one more link, replaces the old one
            tmp_index = marked_temp_file(path)
            if path.exists():
                shutil.copyfile(path, tmp_index)
            with h5py.File(tmp_index, "a") as f:
                if dataset_settings is not None:
                    _set_settings(f.attrs, DATASET_SETTINGS_ATTR, dataset_settings)
                if name in f:
                    del f[name]
                f[name] = h5py.ExternalLink(f"{TRAJECTORY_STORE}/{data_file.name}", f"/{name}")
            _fsync(tmp_index)
            os.replace(tmp_index, path)
        finally:
            for t in (tmp_index, tmp_data):
                if t is not None:
                    discard_temp_file(t)
    return path


def _fsync(path: Path) -> None:
    """Flush a finished file to disk before it is renamed into place."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def consolidate(climate_dir, out_path) -> Path:
    """Write the climate's trajectories as one self-contained ``sensor_records.hdf5`` at ``out_path``
    (the external links resolved and copied in), e.g. to hand the file alone to a tool that is given
    no folder. Atomic: a temporary file renamed when complete."""
    from simvo.io.atomic import atomic_path

    src = Path(climate_dir) / SENSOR_RECORDS
    if not src.is_file():
        raise FormatError(f"{src}: no such file")
    from simvo.io.midair.reader import linked_group

    files: dict = {}
    with atomic_path(Path(out_path)) as tmp:
        with h5py.File(src, "r") as f, h5py.File(tmp, "w") as out:
            try:
                for k, v in f.attrs.items():
                    out.attrs[k] = v
                for name in f:
                    g = linked_group(f, src.parent, name, files)
                    g.file.copy(g, out, name=name)
            finally:
                for h in files.values():
                    h.close()
    return Path(out_path)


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
