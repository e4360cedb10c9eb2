"""End-point error of optical flow, per flow-magnitude bin (numpy only).

The end-point error of a pixel is ``|f_pred - f_true|`` (pixels, Euclidean). Pixels are binned by
the magnitude of their **true** flow ``|f_true|``: with the default edges (1, 3) the bins are
sub-pixel ``[0, 1)``, ``[1, 3)`` and ``[3, inf)`` pixels, plus ``all``. Only pixels of the mask
count (a surface, visible in both frames: :func:`simvo.data.flow_pairs.pair_flow_target`).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

#: Bin edges of the true flow magnitude, pixels: sub-pixel, 1-3 px, > 3 px.
BIN_EDGES_PX: tuple[float, ...] = (1.0, 3.0)


def bin_names(edges: Sequence[float] = BIN_EDGES_PX) -> list[str]:
    """``["<1px", "1-3px", ">3px"]`` for the default edges."""
    e = [float(x) for x in edges]
    names = [f"<{e[0]:g}px"] + [f"{a:g}-{b:g}px" for a, b in zip(e[:-1], e[1:])] + [f">{e[-1]:g}px"]
    return names


class EpeAccumulator:
    """Sums of EPE and pixel counts per bin over many pairs (each pixel weighs the same)."""

    def __init__(self, edges: Sequence[float] = BIN_EDGES_PX):
        self.edges = tuple(float(x) for x in edges)
        self.names = bin_names(self.edges) + ["all"]
        self.sum = np.zeros(len(self.names))
        self.count = np.zeros(len(self.names), dtype=np.int64)

    def add(self, flow_pred: np.ndarray, flow_true: np.ndarray, valid: np.ndarray) -> None:
        """Add one pair: (H, W, 2) predicted and true flow, pixels, and the (H, W) bool mask."""
        pred = np.asarray(flow_pred, dtype=np.float64)
        true = np.asarray(flow_true, dtype=np.float64)
        m = np.asarray(valid, dtype=bool)
        if pred.shape != true.shape or pred.shape[:2] != m.shape or pred.shape[-1] != 2:
            raise ValueError(f"flow shapes differ: {pred.shape}, {true.shape}, mask {m.shape}")
        epe = np.linalg.norm(pred[m] - true[m], axis=1)
        mag = np.linalg.norm(true[m], axis=1)
        idx = np.searchsorted(np.array(self.edges), mag, side="right")  # 0: < edges[0]
        n_bins = len(self.edges) + 1
        self.sum[:n_bins] += np.bincount(idx, weights=epe, minlength=n_bins)
        self.count[:n_bins] += np.bincount(idx, minlength=n_bins)
        self.sum[-1] += epe.sum()
        self.count[-1] += epe.size

    def result(self) -> dict[str, dict]:
        """``{bin: {"epe_px": mean EPE or None when empty, "pixels": count}}``."""
        return {n: {"epe_px": (float(s / c) if c else None), "pixels": int(c)}
                for n, s, c in zip(self.names, self.sum, self.count)}


def epe_by_bin(flow_pred: np.ndarray, flow_true: np.ndarray, valid: np.ndarray,
               edges: Sequence[float] = BIN_EDGES_PX) -> dict[str, dict]:
    """Mean EPE per true-magnitude bin of one pair (or of (N, H, W, 2) stacks); see :class:`EpeAccumulator`."""
    acc = EpeAccumulator(edges)
    pred, true, m = np.asarray(flow_pred), np.asarray(flow_true), np.asarray(valid)
    if pred.ndim == 4:
        for p, t, v in zip(pred, true, m):
            acc.add(p, t, v)
    else:
        acc.add(pred, true, m)
    return acc.result()
