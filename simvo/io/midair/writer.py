"""Writing Mid-Air climate folders: one trajectory at a time, under the climate lock (see the package docstring)."""

from __future__ import annotations

import contextlib
import fcntl
import os
import re
import shutil
import time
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


def write_trajectory(climate_dir, name: str, rec: "TrajectoryRecord | h5py.Group", overwrite: bool = False, *,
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
    only lists their paths). An index that :func:`finish_climate` made self-contained keeps its
    data where it is: it is hard-linked (O(1); copied where the file system has no hard links)
    into the store as ``base-<ns>.hdf5`` and the new index links to its groups there.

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
                if isinstance(rec, h5py.Group):  # a group of another simvo file, copied as it is (simvo merge)
                    f.copy(rec, f, name=name)
                else:
                    _write_group(f, name, rec)
                if trajectory_settings is not None:
                    _set_settings(f[name].attrs, TRAJECTORY_SETTINGS_ATTR, trajectory_settings)
            _fsync(tmp_data)
            os.replace(tmp_data, data_file)
            # 3. a new index (a few KiB: attributes and links), with one more link, replaces the old one
            tmp_index = marked_temp_file(path)
            _write_index(path, tmp_index, name, dataset_settings)
            _fsync(tmp_index)
            os.replace(tmp_index, path)
        finally:
            for t in (tmp_index, tmp_data):
                if t is not None:
                    discard_temp_file(t)
    return path


_STORE_FILE_RE = re.compile(r"^(?:trajectory_\d{4}|base-\d+)\.hdf5$")


def _write_index(path: Path, tmp_index: Path, name: str, dataset_settings: dict | None) -> None:
    """Write at ``tmp_index`` the index ``path`` holds (its attributes and one link per trajectory)
    plus the link of ``name`` into the store. Inline groups of ``path`` (a self-contained file)
    stay in that file: it is hard-linked into the store first and linked to from there."""
    store = trajectory_store(path.parent)
    links: dict[str, tuple[str, str]] = {}
    attrs: dict = {}
    if path.exists():
        with h5py.File(path, "r") as f:
            attrs = {k: (v, f.attrs.get_id(k).dtype) for k, v in f.attrs.items()}
            inline = []
            for k in f:
                link = f.get(k, getlink=True)
                if isinstance(link, h5py.ExternalLink):
                    links[k] = (link.filename, link.path)
                else:
                    inline.append(k)
        if inline:
            base = store / f"base-{time.time_ns()}.hdf5"
            try:
                os.link(path, base)
            except OSError:  # no hard links here (some network file systems): a copy, then
                from simvo.io.atomic import discard_temp_file, marked_temp_file

                tmp = marked_temp_file(base)
                try:
                    shutil.copyfile(path, tmp)
                    _fsync(tmp)
                    os.replace(tmp, base)
                finally:
                    discard_temp_file(tmp)
            for k in inline:
                links[k] = (f"{TRAJECTORY_STORE}/{base.name}", f"/{k}")
    links[name] = (f"{TRAJECTORY_STORE}/{name}.hdf5", f"/{name}")
    with h5py.File(tmp_index, "w") as out:
        for k, (v, dtype) in attrs.items():
            out.attrs.create(k, v, dtype=dtype)
        if dataset_settings is not None:
            _set_settings(out.attrs, DATASET_SETTINGS_ATTR, dataset_settings)
        for k in sorted(links):
            out[k] = h5py.ExternalLink(*links[k])


def is_self_contained(climate_dir) -> bool:
    """True when ``<climate_dir>/sensor_records.hdf5`` holds every trajectory inline (no external
    links: what :func:`finish_climate` writes and Mid-Air's own files are); False when it links."""
    path = Path(climate_dir) / SENSOR_RECORDS
    try:
        with h5py.File(path, "r") as f:
            return not any(isinstance(f.get(k, getlink=True), h5py.ExternalLink) for k in f)
    except OSError:
        raise FormatError(f"{path}: not a readable HDF5 file") from None


def finish_climate(climate_dir, *, lock: bool = True) -> bool:
    """Make ``<climate_dir>/sensor_records.hdf5`` self-contained (called when a run completes, and by
    ``simvo consolidate``): every trajectory's group copied in from the store, so ``visititems``,
    ``f.copy("/")``, ``h5repack`` and a copy of the file alone see the whole dataset.

    Atomic: the new file is written under a temporary name, flushed and renamed over the index
    (a kill leaves the linked index, which still reads); then the store's files (simvo's names,
    ``trajectory_XXXX.hdf5`` and ``base-*.hdf5``, none of them referenced any more) are removed and
    the store folder too when that empties it. Holds the climate lock (``lock=False``: the caller does).

    Returns:
        True when the file was rewritten, False when it was self-contained already (or absent).

    Raises:
        FormatError: a file that is not a Mid-Air one, a link outside the store, or a missing
            store file (nothing is changed).
    """
    from simvo.io.atomic import remove_stale_temps
    from simvo.io.midair.reader import linked_group

    climate_dir = Path(climate_dir)
    path = climate_dir / SENSOR_RECORDS
    tmp = path.with_name(f".{SENSOR_RECORDS}.tmp-{os.getpid()}")
    store = trajectory_store(climate_dir)
    if not path.is_file() or is_self_contained(climate_dir):
        return False  # nothing to do, nothing written (not even the lock file: a real, read-only dataset)
    with _FileLock(path) if lock else contextlib.nullcontext():
        if not path.is_file() or is_self_contained(climate_dir):
            return False
        remove_stale_temps(climate_dir, SENSOR_RECORDS)
        files: dict = {}
        try:
            with h5py.File(path, "r") as f:
                refuse_foreign_index(f, path)
                with h5py.File(tmp, "w") as out:
                    for k, v in f.attrs.items():
                        out.attrs.create(k, v, dtype=f.attrs.get_id(k).dtype)
                    for name in sorted(f):
                        g = linked_group(f, climate_dir, name, files)
                        g.file.copy(g, out, name=name)
            for h in files.values():
                h.close()
            files = {}
            _fsync(tmp)
            os.replace(tmp, path)
        except OSError as exc:
            raise FormatError(f"{path}: cannot make it self-contained ({exc.strerror or exc})") from None
        finally:
            for h in files.values():
                h.close()
            if tmp.exists():
                tmp.unlink()
        if store.is_dir():
            for p in store.iterdir():
                if _STORE_FILE_RE.match(p.name) and p.is_file() and not p.is_symlink():
                    p.unlink()
            remove_stale_temps(store)
            with contextlib.suppress(OSError):
                store.rmdir()  # only when empty: anything else there stays
    return True


def commit_trajectory(climate_dir, name: str, rec, folders, *, dataset_settings: dict,
                      trajectory_settings: dict, sidecar: dict | None = None, overwrite: bool = False) -> None:
    """The one commit path of a Mid-Air trajectory (``simvo generate`` and the env's recordings).

    Under the climate lock, which the caller holds (:func:`climate_lock`): rename the trajectory's
    staged image folders into place (``folders``: a :class:`simvo.io.staging.ImageFolders` whose
    images are written), add its HDF5 group with the settings records (:func:`write_trajectory`),
    then rewrite the ``simvo_scene.json`` sidecar (``sidecar``: its JSON object, None for none).
    A failure before the group is listed removes the folders again (nothing half-written).
    ``rec``: a :class:`TrajectoryRecord`, or a simvo trajectory group copied as it is (merge).

    The group's flight record gains :data:`IMAGE_FILES_KEY`: per written view, the number of
    image files and their total bytes, which a resume checks (:func:`image_files_problem`).
    ``overwrite``: replace the trajectory's group and its listed folders (a re-render).
    """
    import json

    from simvo.io.atomic import atomic_write_text

    climate_dir = Path(climate_dir)

    trajectory_settings = {**trajectory_settings, IMAGE_FILES_KEY: folder_files(folders.tmp)}

    def write() -> None:
        write_trajectory(climate_dir, name, rec, overwrite=overwrite, lock=False, dataset_settings=dataset_settings,
                         trajectory_settings=trajectory_settings)
        if sidecar is not None:
            atomic_write_text(climate_dir / SCENE_SIDECAR, json.dumps(sidecar, indent=2) + "\n")

    folders.commit_and_write(write)


#: Key of a trajectory's flight record: view -> [number of image files, their total bytes].
IMAGE_FILES_KEY = "image_files"


def folder_files(view_dirs: dict) -> dict[str, list[int]]:
    """view -> [number of files, total bytes] of each view's image folder (a staging folder's
    temporary marker, :data:`simvo.io.atomic.TEMP_MARKER`, is not one of them)."""
    from simvo.io.atomic import TEMP_MARKER

    out = {}
    for view, d in sorted(view_dirs.items()):
        files = [p for p in Path(d).iterdir() if p.is_file() and p.name != TEMP_MARKER]
        out[view] = [len(files), int(sum(p.stat().st_size for p in files))]
    return out


def image_files_problem(climate_dir, name: str, views, flight: dict | None) -> str | None:
    """Why trajectory ``name``'s image files are not whole, or None when they are.

    For each written view, its folder must hold every file ``camera_data`` lists (the count), each
    non-empty, and, when the flight record holds :data:`IMAGE_FILES_KEY` (simvo since it was added),
    the number and total bytes recorded at commit. ``views``: the views written (the settings record).
    """
    from simvo.io.midair.reader import open_climate

    recorded = (flight or {}).get(IMAGE_FILES_KEY) or {}
    with open_climate(climate_dir) as climate:
        traj = climate.trajectory(name)
        for view in views:
            if view not in traj.listed_views:
                return f"camera_data lists no {view}"
            paths = traj.image_paths(view)
            folder = Path(climate_dir) / view / name
            missing = [p for p in paths if not p.is_file()]
            if missing:
                return f"{view}/{name} misses {len(missing)} of {len(paths)} images (first {missing[0].name})"
            empty = [p for p in paths if p.stat().st_size == 0]
            if empty:
                return f"{view}/{name}/{empty[0].name} is empty"
            want = recorded.get(view)
            if want is not None:
                have = folder_files({view: folder})[view]
                if list(have) != list(want):
                    return (f"{view}/{name} holds {have[0]} files of {have[1]} bytes, "
                            f"{want[0]} of {want[1]} were written")
    return None


#: JSON beside ``sensor_records.hdf5``: the settings record plus the scene's classes and camera.
SCENE_SIDECAR = "simvo_scene.json"


def scene_sidecar(dataset_settings: dict, *, class_names, stereo_baseline_m: float, generator: str) -> dict:
    """The ``simvo_scene.json`` object: the settings record, the disparity scale, the stereo baseline,
    the segmentation classes (name -> label) and what wrote the folder."""
    from simvo.io.midair.format import DISPARITY_FOCAL_PX, DISPARITY_REFERENCE_WIDTH_PX

    return {**dataset_settings, "disparity_focal_px": DISPARITY_FOCAL_PX,
            "disparity_reference_width_px": DISPARITY_REFERENCE_WIDTH_PX, "stereo_baseline_m": float(stereo_baseline_m),
            "segmentation_classes": {n: i for i, n in enumerate(class_names)}, "generator": generator}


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
