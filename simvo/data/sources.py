"""Image sequences with ground truth, found under a dataset folder (Mid-Air layout or KITTI odometry).

Every sequence is reduced to what training needs: its colour image paths and the camera poses
in the KITTI convention (camera-to-world of its first camera; x right, y down, z forward), so
Mid-Air and KITTI data feed the same targets. Reading goes through :mod:`simvo.io`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from simvo.errors import FormatError
from simvo.io import midair
from simvo.io.poses import read_kitti_sequence


@dataclass(frozen=True)
class FrameSequence:
    """One trajectory's frames and ground truth.

    Attributes:
        name: readable id relative to the dataset root, e.g. ``Kite_training/sunny/trajectory_0000``
            or ``kitti/07``.
        image_paths: F colour image paths (Mid-Air ``color_left`` or KITTI ``image_2``).
        T_w_cam: (F, 4, 4) float64 camera poses, KITTI convention (identity first).
        rate_hz: camera rate (25 for Mid-Air, 10 for KITTI).
    """

    name: str
    image_paths: tuple[Path, ...]
    T_w_cam: np.ndarray
    rate_hz: float

    def __post_init__(self) -> None:
        if self.T_w_cam.shape != (len(self.image_paths), 4, 4):
            raise FormatError(f"{self.name}: {len(self.image_paths)} images but poses of shape {self.T_w_cam.shape}")

    @property
    def num_frames(self) -> int:
        return len(self.image_paths)

    def sliced(self, start: int, stop: int, suffix: str) -> "FrameSequence":
        """Frames ``start:stop`` as their own sequence (poses left as they are)."""
        return FrameSequence(f"{self.name}{suffix}", self.image_paths[start:stop], self.T_w_cam[start:stop], self.rate_hz)


def _midair_sequences(root: Path, climates: list[Path], view: str) -> list[FrameSequence]:
    out = []
    for folder in climates:
        with midair.open_climate(folder) as climate:
            rel = folder.relative_to(root).as_posix() if folder != root else folder.name
            for name in climate.trajectory_names:
                traj = climate.trajectory(name)
                paths = tuple(traj.image_paths(view))
                T = traj.kitti_poses(view).as_matrices()
                out.append(FrameSequence(f"{rel}/{name}", paths, T, midair.CAMERA_RATE_HZ))
    return out


def _kitti_dirs(root: Path) -> list[Path]:
    if (root / "image_2").is_dir():
        return [root]
    base = root / "sequences" if (root / "sequences").is_dir() else root
    return sorted(p for p in base.iterdir() if p.is_dir() and (p / "image_2").is_dir())


def discover_sequences(root, view: str = "color_left") -> list[FrameSequence]:
    """All sequences with ground truth under ``root``, sorted by name.

    ``root`` may hold Mid-Air climate folders (any depth; :func:`simvo.io.midair.find_climates`),
    or be a KITTI odometry folder: one sequence (``image_2/`` + ``poses.txt``), the devkit root
    (``sequences/NN`` + ``poses/NN.txt``) or a folder of sequence folders. KITTI sequences
    without poses (the test split) are skipped.

    Raises:
        FormatError: ``root`` missing, or nothing usable under it.
    """
    root = Path(root)
    if root.exists() and not root.is_dir():
        raise FormatError(f"{root} is a file, not a dataset folder (Mid-Air climates or KITTI sequences)")
    climates = midair.find_climates(root)
    if climates:
        seqs = _midair_sequences(root, climates, view)
    else:
        seqs = []
        for d in _kitti_dirs(root):
            ks = read_kitti_sequence(d)
            if ks.poses is None:
                continue
            # names: "kitti/07" for a sequence folder given directly, else its path under root's name
            name = f"kitti/{ks.name}" if d == root else f"{root.name}/{d.relative_to(root).as_posix()}"
            seqs.append(FrameSequence(name, ks.image_paths, ks.poses.as_matrices(), 10.0))
    if not seqs:
        raise FormatError(f"{root}: no Mid-Air climate folders (sensor_records.hdf5) or KITTI sequences with poses")
    return sorted(seqs, key=lambda s: s.name)


def split_validation(sequences: list[FrameSequence], val_fraction: float = 0.2) -> tuple[list[FrameSequence],
                                                                                          list[FrameSequence], str]:
    """Deterministically split off validation data when no ``--val`` folder is given.

    With several sequences, every k-th one by name (k = round(1 / val_fraction), the k-th,
    2k-th, ...) goes to validation, at least one and never all. A single sequence is cut in
    time: its last ``val_fraction`` of frames (at least 8) validate.

    Returns:
        ``(train, val, description)``; the description says what was done, for the log.
    """
    if not 0.0 < val_fraction < 1.0:
        raise FormatError(f"validation fraction must be in (0, 1), got {val_fraction}")
    seqs = sorted(sequences, key=lambda s: s.name)
    if len(seqs) >= 2:
        k = max(2, int(round(1.0 / val_fraction)))
        val_idx = [i for i in range(len(seqs)) if i % k == k - 1] or [len(seqs) - 1]
        val = [seqs[i] for i in val_idx]
        train = [s for i, s in enumerate(seqs) if i not in set(val_idx)]
        return train, val, (f"no --val given: validating on {len(val)} of {len(seqs)} trajectories "
                            f"(one in {k} by name: {', '.join(s.name for s in val[:4])}{' ...' if len(val) > 4 else ''})")
    (only,) = seqs
    n_val = max(8, int(round(only.num_frames * val_fraction)))
    cut = only.num_frames - n_val
    if cut < 8:
        raise FormatError(f"{only.name}: {only.num_frames} frames are too few to split off validation; give --val")
    return ([only.sliced(0, cut, "[train]")], [only.sliced(cut, only.num_frames, "[val]")],
            f"no --val given and one trajectory: validating on its last {n_val} of {only.num_frames} frames")
