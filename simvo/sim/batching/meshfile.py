"""MuJoCo's binary ``.msh`` mesh format (what the batches are passed as, in-memory assets)."""

from __future__ import annotations

import struct

import numpy as np


def _msh_bytes(xyz: np.ndarray, normal: np.ndarray, uv: np.ndarray | None, faces: np.ndarray) -> bytes:
    """MuJoCo's binary mesh: int32 nvertex, nnormal, ntexcoord, nface; float32 data; int32 faces."""
    nv = len(xyz)
    head = struct.pack("<4i", nv, nv, 0 if uv is None else nv, len(faces))
    parts = [head, xyz.astype("<f4").tobytes(), normal.astype("<f4").tobytes()]
    if uv is not None:
        parts.append(uv.astype("<f4").tobytes())
    parts.append(faces.astype("<i4").tobytes())
    return b"".join(parts)
