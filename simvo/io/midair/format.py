"""The Mid-Air layout as data: constants, attribute tables, the record types, path rules and the
recorded-settings encoding (no file access)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

import h5py
import numpy as np

from simvo.errors import FormatError
from simvo.rates import MIDAIR_CAMERA_RATE_HZ, MIDAIR_GPS_RATE_HZ, MIDAIR_GT_RATE_HZ
from simvo.trajectory import Trajectory


SENSOR_RECORDS = "sensor_records.hdf5"
#: Folder beside it with one HDF5 file per trajectory, which the index links to (simvo's writer).
TRAJECTORY_STORE = ".sensor_records"
#: Mid-Air's climate folders and the thousands digit of their trajectory numbers.
CLIMATE_DIGIT: dict[str, int] = {
    "sunny": 0, "sunset": 1, "foggy": 2, "cloudy": 3, "spring": 4, "fall": 5, "winter": 6,
}
GT_RATE_HZ = MIDAIR_GT_RATE_HZ
CAMERA_RATE_HZ = MIDAIR_CAMERA_RATE_HZ
GPS_RATE_HZ = MIDAIR_GPS_RATE_HZ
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
#: How simvo's depth and disparity files are defined (recorded with every dataset: :func:`settings_record`).
DEPTH_DEFINITION = "Euclidean range from the focal point, metres (float16 bits in a 16-bit PNG)"
DISPARITY_DEFINITION = ("f B / z in pixels of 1024 px images whatever the image size: f = 512 px, "
                        "B = color_right local_position (1 m); z = 512 B / disparity")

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


def settings_record(*, scene: str, climate: str, resolution_px: int, views, quality: str, fov_deg: float,
                    camera_rate_hz: float, simvo_version: str, source: str | None = None) -> dict:
    """The settings record every trajectory of one simvo climate folder shares (root attribute
    :data:`DATASET_SETTINGS_ATTR`), the same for ``simvo generate`` and the env's recordings.

    ``views``: the views whose images were written (``camera_data`` lists all 8, as Mid-Air does).
    ``source``: what wrote it when not ``simvo generate`` (absent for generate, so folders it wrote
    before this record gained the key still take its trajectories); folders of different sources
    never mix.
    """
    out = {"scene": scene, "climate": climate, "resolution_px": int(resolution_px), "views": list(views),
           "quality": quality, "simvo_version": simvo_version, "fov_deg": fov_deg,
           "camera_rate_hz": float(camera_rate_hz), "groundtruth_rate_hz": GT_RATE_HZ,
           "depth": DEPTH_DEFINITION, "stereo_disparity": DISPARITY_DEFINITION}
    if source is not None:
        out["source"] = source
    return out


def refuse_foreign_index(f: h5py.File, path) -> None:
    """FormatError unless the file's top level holds only ``trajectory_XXXX`` entries: never add to
    an HDF5 file that is not a Mid-Air one (someone else's results)."""
    foreign = [k for k in f if not k.startswith("trajectory_")]
    if foreign:
        raise FormatError(f"{path}: not a Mid-Air sensor_records file (it holds {foreign[:3]}); refusing to add to it")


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


def settings_differences(recorded: dict, wanted: dict) -> list[str]:
    """``key: recorded -> wanted`` for every key whose value differs (a key missing on one side too)."""
    wanted = json.loads(json.dumps(wanted, sort_keys=True))  # tuples -> lists, as recorded
    return [f"{k} {recorded.get(k, '(none)')!r} -> {wanted.get(k, '(none)')!r}"
            for k in sorted(set(recorded) | set(wanted)) if recorded.get(k) != wanted.get(k)]
