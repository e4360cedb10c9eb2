"""KITTI pose files, TUM trajectory files and KITTI odometry sequence folders.

* KITTI: one line per frame, 12 numbers, row-major 3x4 ``[R|t]`` (camera-to-world of the first
  camera), no timestamps. Written with ``%.9e`` like the devkit's own files, which ``evo_traj
  kitti`` reads.
* TUM: one line per pose, ``timestamp tx ty tz qx qy qz qw`` (quaternion **x, y, z, w** on
  disk; converted to our w, x, y, z here and nowhere else). ``#`` starts a comment line.

Writes go to a temporary file in the same folder and are renamed when complete.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from simvo.errors import FormatError
from simvo.io.atomic import atomic_write_text
from simvo.trajectory import Trajectory


def _read_numeric_rows(path: Path, ncols: int, what: str) -> np.ndarray:
    path = Path(path)
    if not path.is_file():
        raise FormatError(f"{what} file not found: {path}")
    rows = []
    with path.open("r", encoding="utf-8", errors="replace") as fh:
        for lineno, line in enumerate(fh, start=1):
            s = line.strip()
            if not s or s.startswith("#"):
                continue
            parts = s.replace(",", " ").split()
            if len(parts) != ncols:
                raise FormatError(f"{path}:{lineno}: {what} line has {len(parts)} numbers, expected {ncols}")
            try:
                vals = [float(v) for v in parts]
            except ValueError:
                raise FormatError(f"{path}:{lineno}: {what} line is not numeric: {s[:60]!r}") from None
            if not all(np.isfinite(vals)):
                raise FormatError(f"{path}:{lineno}: {what} line contains NaN or infinity")
            rows.append(vals)
    if not rows:
        raise FormatError(f"{path}: no poses in {what} file")
    return np.asarray(rows, dtype=np.float64)


# ----------------------------------------------------------------------------- KITTI


def read_kitti_poses(path, rate_hz: float = 10.0) -> Trajectory:
    """Read a KITTI pose file into a :class:`Trajectory` with timestamps ``i / rate_hz``.

    Raises:
        FormatError: missing file, wrong number of columns, non-numeric or non-finite values,
            or a rotation block that is not a rotation (tolerance 1e-3).
    """
    rows = _read_numeric_rows(Path(path), 12, "KITTI pose")
    T = np.zeros((rows.shape[0], 4, 4))
    T[:, :3, :] = rows.reshape(-1, 3, 4)
    T[:, 3, 3] = 1.0
    R = T[:, :3, :3]
    err = np.abs(R @ np.swapaxes(R, 1, 2) - np.eye(3)).max(axis=(1, 2))
    bad = np.flatnonzero((err > 1e-3) | (np.linalg.det(R) < 0))
    if bad.size:
        raise FormatError(f"{path}: line {bad[0] + 1}: the 3x3 block is not a rotation matrix")
    return Trajectory.from_matrices(T, rate_hz=rate_hz)


def read_kitti_matrices(path) -> np.ndarray:
    """Read a KITTI pose file as raw (N, 4, 4) matrices, exactly as written (no re-orthonormalising)."""
    rows = _read_numeric_rows(Path(path), 12, "KITTI pose")
    T = np.zeros((rows.shape[0], 4, 4))
    T[:, :3, :] = rows.reshape(-1, 3, 4)
    T[:, 3, 3] = 1.0
    return T


def format_kitti_poses(T_w_cam) -> str:
    """KITTI text of (N, 4, 4) poses."""
    T = np.asarray(T_w_cam, dtype=np.float64)
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise FormatError(f"KITTI poses must be (N, 4, 4), got {T.shape}")
    rows = T[:, :3, :].reshape(-1, 12)
    return "".join(" ".join(f"{v:.9e}" for v in row) + "\n" for row in rows)


def format_kitti_row(T_w_cam) -> str:
    """One KITTI line (the top 3 x 4 of a (4, 4) pose, row-major, ``%.9e``), newline included."""
    return format_kitti_poses(np.asarray(T_w_cam, dtype=np.float64)[None])


def format_tum_row(timestamp_s: float, position_xyz, quat_wxyz) -> str:
    """One TUM line ``t tx ty tz qx qy qz qw`` (as :func:`format_tum_trajectory`), newline included."""
    p, q = np.asarray(position_xyz, float), np.asarray(quat_wxyz, float)
    vals = [float(timestamp_s), p[0], p[1], p[2], q[1], q[2], q[3], q[0]]
    return " ".join(f"{v:.9f}" if i == 0 else f"{v:.9e}" for i, v in enumerate(vals)) + "\n"


def write_kitti_poses(path, traj_or_matrices) -> Path:
    """Write a :class:`Trajectory` or an (N, 4, 4) stack as a KITTI pose file (atomically)."""
    T = traj_or_matrices.as_matrices() if isinstance(traj_or_matrices, Trajectory) else traj_or_matrices
    return atomic_write_text(Path(path), format_kitti_poses(T))


#: KITTI's per-sequence timestamp file (one time in seconds per frame), beside the poses here too.
KITTI_TIMES_FILE = "times.txt"


def write_kitti_times(path, timestamps_s) -> Path:
    """Write KITTI ``times.txt`` (one ``%.6e`` second value per line, as the odometry devkit's), atomically."""
    t = np.asarray(timestamps_s, dtype=np.float64).reshape(-1)
    return atomic_write_text(Path(path), "".join(f"{v:.6e}\n" for v in t))


def read_kitti_times(path) -> np.ndarray:
    """(F,) seconds from a KITTI ``times.txt``."""
    return _read_numeric_rows(Path(path), 1, "KITTI times")[:, 0]


# ----------------------------------------------------------------------------- TUM


def read_tum_trajectory(path) -> Trajectory:
    """Read a TUM file (``t tx ty tz qx qy qz qw``) into a :class:`Trajectory`."""
    rows = _read_numeric_rows(Path(path), 8, "TUM trajectory")
    quat_xyzw = rows[:, 4:8]
    quat_wxyz = np.concatenate([quat_xyzw[:, 3:4], quat_xyzw[:, :3]], axis=1)
    try:
        return Trajectory(rows[:, 0], rows[:, 1:4], quat_wxyz)
    except Exception as exc:  # TrajectoryError: bad timestamps or zero quaternion
        raise FormatError(f"{path}: {exc}") from None


def format_tum_trajectory(traj: Trajectory) -> str:
    """TUM text of a trajectory (quaternions written x, y, z, w)."""
    return "".join(format_tum_row(t, p, q) for t, p, q in zip(traj.timestamps_s, traj.positions_xyz, traj.quats_wxyz))


def write_tum_trajectory(path, traj: Trajectory) -> Path:
    """Write a trajectory as a TUM file (atomically)."""
    return atomic_write_text(Path(path), format_tum_trajectory(traj))


# ----------------------------------------------------------------------------- KITTI sequences


@dataclass(frozen=True)
class KittiSequence:
    """A KITTI odometry sequence: left colour images and (optionally) ground-truth poses.

    Attributes:
        name: sequence id, e.g. ``"07"``.
        image_paths: sorted ``image_2/*.png`` paths.
        poses: camera-to-world poses of the first camera, or None for test sequences.
        timestamps_s: (F,) seconds from ``times.txt`` where present, else ``i / 10``.
    """

    name: str
    image_paths: tuple[Path, ...]
    poses: Trajectory | None
    timestamps_s: np.ndarray


def read_kitti_sequence(sequence_dir, poses_file=None) -> KittiSequence:
    """Open a KITTI odometry sequence folder.

    Accepts the devkit layout ``<root>/sequences/NN/{image_2,times.txt}`` with poses in
    ``<root>/poses/NN.txt``, or a folder that holds ``image_2/`` and ``poses.txt`` itself.
    """
    seq = Path(sequence_dir)
    img_dir = seq / "image_2"
    if not img_dir.is_dir():
        raise FormatError(f"{seq}: not a KITTI sequence folder (no image_2/)")
    from simvo.io.output_policy import require_inside

    images = tuple(require_inside(p, seq, str(seq)) for p in
                   sorted(p for p in img_dir.iterdir() if p.suffix.lower() in (".png", ".jpg", ".jpeg")))
    if not images:
        raise FormatError(f"{img_dir}: no images")
    times_file = seq / KITTI_TIMES_FILE
    if times_file.is_file():
        ts = read_kitti_times(times_file)
    else:
        ts = np.arange(len(images)) / 10.0
    if len(ts) != len(images):
        raise FormatError(f"{seq}: {len(images)} images but {len(ts)} timestamps")
    if poses_file is None:
        for cand in (seq / "poses.txt", seq.parent.parent / "poses" / f"{seq.name}.txt"):
            if cand.is_file():
                poses_file = cand
                break
    poses = None
    if poses_file is not None:
        T = read_kitti_poses(poses_file).as_matrices()
        if len(T) != len(images):
            raise FormatError(f"{poses_file}: {len(T)} poses but {len(images)} images in {img_dir}")
        poses = Trajectory.from_matrices(T, ts if np.all(np.diff(ts) > 0) else None, rate_hz=10.0)
    return KittiSequence(seq.name, images, poses, ts)


def read_kitti_calib_K(sequence_dir, camera: int = 2) -> np.ndarray | None:
    """(3, 3) intrinsics of camera ``camera`` from a KITTI odometry ``calib.txt`` (``P<camera>:`` line,
    12 numbers, row-major 3x4 projection; K is its left 3x3 block), or None when there is no calib.txt.

    Raises:
        FormatError: the file exists but the line is missing or malformed.
    """
    calib = Path(sequence_dir) / "calib.txt"
    if not calib.is_file():
        return None
    key = f"P{int(camera)}:"
    for lineno, line in enumerate(calib.read_text(encoding="utf-8", errors="replace").splitlines(), start=1):
        if line.startswith(key):
            vals = line.split()[1:]
            try:
                P = np.asarray([float(v) for v in vals], dtype=np.float64)
            except ValueError:
                raise FormatError(f"{calib}:{lineno}: {key} line is not numeric") from None
            if P.shape != (12,) or not np.all(np.isfinite(P)):
                raise FormatError(f"{calib}:{lineno}: {key} has {len(vals)} numbers, expected 12 finite ones")
            return P.reshape(3, 4)[:, :3].copy()
    raise FormatError(f"{calib}: no {key} line")
