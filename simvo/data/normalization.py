"""Per-channel normalisation of the input frames and the stats file stored with a dataset.

``x_norm = (x / 255 - mean_rgb) / std_rgb`` per RGB channel, with mean and std measured on the
dataset's frames in [0, 1] units. The authors' code first subtracts 0.5 and then normalises
by the mean of ``x - 0.5``; that is the same transform.

The stats live beside the data as ``<root>/simvo_stats.json`` (written by ``simvo stats``),
a small JSON of our own: ``{"format": "simvo-stats", "version": 1, "mean_rgb": [...],
"std_rgb": [...], "num_frames": F, "num_pixels": P, "frame_stride": k, "sequences": S}``.
"""

from __future__ import annotations

import json
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

import numpy as np
import torch

from simvo.errors import FormatError
from simvo.io.atomic import atomic_write_text
from simvo.io.images import read_color

STATS_FILENAME = "simvo_stats.json"
STATS_FORMAT = "simvo-stats"


@dataclass(frozen=True)
class Normalization:
    """Per-channel RGB mean and std in [0, 1] units."""

    mean_rgb: tuple[float, float, float]
    std_rgb: tuple[float, float, float]

    def __post_init__(self) -> None:
        if len(self.mean_rgb) != 3 or len(self.std_rgb) != 3 or min(self.std_rgb) <= 0:
            raise FormatError(f"normalisation needs 3 means and 3 positive stds, got {self.mean_rgb}, {self.std_rgb}")

    @classmethod
    def identity(cls) -> "Normalization":
        """x / 255 - 0.5 (no dataset stats): the authors' baseline shift."""
        return cls((0.5, 0.5, 0.5), (1.0, 1.0, 1.0))

    def to_dict(self) -> dict:
        return {"mean_rgb": [float(v) for v in self.mean_rgb], "std_rgb": [float(v) for v in self.std_rgb]}

    @classmethod
    def from_dict(cls, d: dict) -> "Normalization":
        try:
            return cls(tuple(float(v) for v in d["mean_rgb"]), tuple(float(v) for v in d["std_rgb"]))
        except (KeyError, TypeError, ValueError):
            raise FormatError("normalisation entry needs 'mean_rgb' and 'std_rgb' lists of 3 numbers") from None

    def apply(self, frames01: torch.Tensor, channel_dim: int = -3) -> torch.Tensor:
        """Normalise float frames in [0, 1] with channels at ``channel_dim`` (default (..., 3, H, W))."""
        shape = [1] * frames01.ndim
        shape[channel_dim] = 3
        mean = torch.tensor(self.mean_rgb, dtype=frames01.dtype, device=frames01.device).reshape(shape)
        std = torch.tensor(self.std_rgb, dtype=frames01.dtype, device=frames01.device).reshape(shape)
        return (frames01 - mean) / std

    def apply_uint8(self, frames_hwc: torch.Tensor | np.ndarray) -> torch.Tensor:
        """(..., H, W, 3) uint8 RGB -> (..., 3, H, W) float32 normalised."""
        t = torch.as_tensor(np.asarray(frames_hwc))
        if t.dtype != torch.uint8 or t.shape[-1] != 3:
            raise ValueError(f"expected (..., H, W, 3) uint8 frames, got {tuple(t.shape)} {t.dtype}")
        return self.apply(t.movedim(-1, -3).to(torch.float32) / 255.0)


class _Accumulator:
    def __init__(self):
        self.n = 0
        self.s = np.zeros(3, dtype=np.float64)
        self.ss = np.zeros(3, dtype=np.float64)

    def add(self, rgb_u8: np.ndarray) -> None:
        x = rgb_u8.reshape(-1, 3).astype(np.float64) / 255.0
        self.n += x.shape[0]
        self.s += x.sum(axis=0)
        self.ss += np.square(x).sum(axis=0)


def compute_stats(image_paths: Iterable[Path], workers: int = 4, progress: bool = False) -> tuple[Normalization, int, int]:
    """Mean and std per RGB channel over every pixel of the given images.

    Sums of x and x^2 are accumulated in float64 (exact enough for 1e10 pixels).

    Returns:
        ``(normalization, num_frames, num_pixels)``.
    """
    paths = list(image_paths)
    if not paths:
        raise FormatError("no images to compute normalisation stats from")
    acc = _Accumulator()
    from simvo.io.images import SameSizeReader

    reader = SameSizeReader(paths)  # a frame of another size than its trajectory's first is an error
    with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        it = pool.map(reader, paths)
        if progress:
            from tqdm import tqdm

            it = tqdm(it, total=len(paths), desc="stats", unit="frame")
        for img in it:
            acc.add(img)
    mean = acc.s / acc.n
    std = np.sqrt(np.maximum(acc.ss / acc.n - mean**2, 0.0))
    std = np.maximum(std, 1e-6)
    return Normalization(tuple(mean.tolist()), tuple(std.tolist())), len(paths), acc.n


def stats_path(root) -> Path:
    return Path(root) / STATS_FILENAME


def check_stats_file(root, overwrite: bool = False) -> None:
    """The output policy for ``<root>/simvo_stats.json``: an existing file is replaced only when it is a
    simvo stats file (its own ``format`` header is the marker), or with ``overwrite``; never a folder.

    Raises:
        ConfigError: the path is a folder, or a file simvo did not write and ``overwrite`` is False.
    """
    from simvo.errors import ConfigError

    path = stats_path(root)
    if path.is_dir():
        raise ConfigError(f"{path} is a folder; refusing to replace it with the stats file")
    if not os.path.lexists(path) or overwrite:
        return
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
        ours = isinstance(doc, dict) and doc.get("format") == STATS_FORMAT and not path.is_symlink()
    except (OSError, ValueError):
        ours = False
    if not ours:
        raise ConfigError(f"{path} exists and is not a simvo stats file (no \"format\": \"{STATS_FORMAT}\"); refusing to "
                          "replace it - move it away or pass --overwrite")


def save_stats(root, norm: Normalization, num_frames: int, num_pixels: int, frame_stride: int = 1,
               sequences: int | None = None, overwrite: bool = False) -> Path:
    """Write ``<root>/simvo_stats.json`` atomically (only over a simvo stats file, unless ``overwrite``:
    :func:`check_stats_file`)."""
    check_stats_file(root, overwrite=overwrite)
    doc = {"format": STATS_FORMAT, "version": 1, **norm.to_dict(), "num_frames": int(num_frames),
           "num_pixels": int(num_pixels), "frame_stride": int(frame_stride), "sequences": sequences}
    return atomic_write_text(stats_path(root), json.dumps(doc, indent=2) + "\n")


def load_stats(root) -> Normalization | None:
    """The stats stored with a dataset, or None when there are none.

    Raises:
        FormatError: the file exists but is not a simvo stats file.
    """
    path = stats_path(root)
    if not path.is_file():
        return None
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise FormatError(f"{path}: unreadable stats file ({exc.__class__.__name__})") from None
    if not isinstance(doc, dict) or doc.get("format") != STATS_FORMAT:
        raise FormatError(f"{path}: not a {STATS_FORMAT} file")
    return Normalization.from_dict(doc)
