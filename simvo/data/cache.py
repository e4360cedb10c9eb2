"""A uint8 memory-map cache of resized frames, so JPEG decoding never starves training.

Each sequence is decoded once, resized to the network input and stored as one raw
``(F, H, W, 3)`` uint8 RGB file ``<cache_dir>/<sequence>-<source>-<W>x<H>-<key>.u8``. The key hashes the
target size, the resize method and every source file's path, size and modification time:
a changed source or size gives a new key, so a stale cache is never read (the old file of
that sequence is deleted when the new one is built). Files are built under a temporary
name and renamed when complete. Workers open the files read-only with ``np.memmap``.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from simvo.data.sources import FrameSequence
from simvo.data.transforms import RESIZE_METHOD, resize_rgb
from simvo.errors import FormatError
from simvo.io.atomic import atomic_path
from simvo.io.images import read_color

CACHE_VERSION = 1


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_")[:80] or "seq"


def cache_key(seq: FrameSequence, width_px: int, height_px: int) -> str:
    """Hex digest identifying the cached content of ``seq`` at ``width_px x height_px``."""
    h = hashlib.sha1()
    h.update(json.dumps({"v": CACHE_VERSION, "w": int(width_px), "h": int(height_px), "resize": RESIZE_METHOD}).encode())
    for p in seq.image_paths:
        try:
            st = os.stat(p)
        except FileNotFoundError:
            raise FormatError(f"{seq.name}: image not found: {p}") from None
        h.update(f"{p}\0{st.st_size}\0{st.st_mtime_ns}\n".encode())
    return h.hexdigest()[:20]


class FrameCache:
    """Resized frames of sequences in ``cache_dir`` at ``width_px x height_px``.

    Use :meth:`ensure` (in one process) to build what is missing, then :meth:`open` anywhere.
    """

    def __init__(self, cache_dir, width_px: int, height_px: int, workers: int = 4):
        self.cache_dir = Path(cache_dir)
        self.width_px, self.height_px = int(width_px), int(height_px)
        self.workers = max(1, int(workers))

    def _prefix(self, seq: FrameSequence) -> str:
        # The name is relative to its dataset root, so two roots (train/ and val/) can hold the same
        # name: the source folder's hash keeps their files apart (and stale-file cleanup per source).
        source = hashlib.sha1(str(Path(seq.image_paths[0]).resolve().parent).encode()).hexdigest()[:8]
        return f"{_safe(seq.name)}-{source}-{self.width_px}x{self.height_px}-"

    def path_for(self, seq: FrameSequence) -> Path:
        return self.cache_dir / f"{self._prefix(seq)}{cache_key(seq, self.width_px, self.height_px)}.u8"

    def shape_for(self, seq: FrameSequence) -> tuple[int, int, int, int]:
        return (seq.num_frames, self.height_px, self.width_px, 3)

    def ensure(self, seq: FrameSequence, progress: bool = False) -> Path:
        """Build the cache file of ``seq`` unless an up-to-date one exists; returns its path."""
        path = self.path_for(seq)
        expected = int(np.prod(self.shape_for(seq)))
        if path.is_file() and path.stat().st_size == expected:
            return path
        self.cache_dir.mkdir(parents=True, exist_ok=True)
        for old in self.cache_dir.glob(self._prefix(seq) + "*.u8"):
            if old != path:
                old.unlink(missing_ok=True)
        with atomic_path(path) as tmp:
            out = np.memmap(tmp, dtype=np.uint8, mode="w+", shape=self.shape_for(seq))

            def load(i_path):
                i, p = i_path
                out[i] = resize_rgb(read_color(p), self.width_px, self.height_px)

            with ThreadPoolExecutor(max_workers=self.workers) as pool:
                it = pool.map(load, enumerate(seq.image_paths))
                if progress:
                    from tqdm import tqdm

                    it = tqdm(it, total=seq.num_frames, desc=f"cache {seq.name}", unit="frame", leave=False)
                for _ in it:
                    pass
            out.flush()
            del out
        return path

    def open(self, seq: FrameSequence) -> np.memmap:
        """Read-only (F, H, W, 3) uint8 view of a built cache file."""
        path = self.path_for(seq)
        if not path.is_file():
            raise FormatError(f"{seq.name}: frame cache not built ({path}); call ensure() first")
        return np.memmap(path, dtype=np.uint8, mode="r", shape=self.shape_for(seq))
