"""Optical flow methods judged on the same held-out frame pairs (issue 23): end-point error per bin.

Every consecutive pair (every ``pair_stride``-th) of the trajectories with depth under ``root`` is
resized to each input size (``cv2.INTER_AREA``, as the networks' frames) and given its exact flow
and mask (:func:`simvo.data.flow_pairs.pair_flow_target`: surface pixels visible in both frames).
Each method estimates the flow of the earlier frame's pixels from the two uint8 frames alone, and
:class:`simvo.metrics.flow_epe.EpeAccumulator` scores it per true-magnitude bin (sub-pixel, 1-3 px,
> 3 px, all), every valid pixel weighing the same.

Methods: zero flow; OpenCV's Farneback (pyramid scale 0.5, 3 levels, window 15, 3 iterations,
poly_n 5, sigma 1.2: OpenCV's sample values) and DIS (``cv2.DISOpticalFlow`` presets ultrafast, fast,
medium) on the grey frames; FlowNetS from a FlowNetPytorch-layout file
(:func:`simvo.training.flow_trainer.load_flownets`), normalised with the file's statistics, at the
input size itself and, when the size differs from the one it was trained at, also at its trained
size with the flow upsampled (bilinear, times the size ratio). Times are per pair on this machine,
one thread, wall clock.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Callable, Sequence

import cv2
import numpy as np
import torch

from simvo.data import FrameCache, Normalization
from simvo.data.flow_pairs import FlowPairDataset, discover_flow_sequences
from simvo.errors import ConfigError
from simvo.metrics.flow_epe import BIN_EDGES_PX, EpeAccumulator

FlowMethod = Callable[[np.ndarray, np.ndarray], np.ndarray]
DIS_PRESETS = {"ultrafast": cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST, "fast": cv2.DISOPTICAL_FLOW_PRESET_FAST,
               "medium": cv2.DISOPTICAL_FLOW_PRESET_MEDIUM}


def _grey(rgb: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY)


def zero_flow(rgb_a: np.ndarray, rgb_b: np.ndarray) -> np.ndarray:
    """(H, W, 2) zeros."""
    return np.zeros(rgb_a.shape[:2] + (2,), np.float32)


def farneback_flow(rgb_a: np.ndarray, rgb_b: np.ndarray) -> np.ndarray:
    """OpenCV Farneback flow (H, W, 2), pixels (module docstring's parameters)."""
    return cv2.calcOpticalFlowFarneback(_grey(rgb_a), _grey(rgb_b), None, 0.5, 3, 15, 3, 5, 1.2, 0)


def dis_method(preset: str) -> FlowMethod:
    """OpenCV DIS flow with one of :data:`DIS_PRESETS`."""
    dis = cv2.DISOpticalFlow_create(DIS_PRESETS[preset])

    def run(rgb_a, rgb_b):
        return dis.calc(_grey(rgb_a), _grey(rgb_b), None)

    return run


def flownets_method(model, normalization: Normalization, run_size_px: int | None = None) -> FlowMethod:
    """FlowNetS (eval mode) on a pair of uint8 frames; at ``run_size_px`` (square) with the flow
    resized back to the frames' size when given, else at the frames' own size."""
    model.eval()

    def run(rgb_a, rgb_b):
        h, w = rgb_a.shape[:2]
        a, b = rgb_a, rgb_b
        if run_size_px is not None and (h, w) != (run_size_px, run_size_px):
            a = cv2.resize(rgb_a, (run_size_px, run_size_px), interpolation=cv2.INTER_AREA)
            b = cv2.resize(rgb_b, (run_size_px, run_size_px), interpolation=cv2.INTER_AREA)
        x = normalization.apply_uint8(np.stack([a, b])).reshape(1, 6, *a.shape[:2])
        with torch.inference_mode():
            f = model.full_resolution_flow(x)
        if f.shape[-2:] != (h, w):
            scale = torch.tensor([w / f.shape[-1], h / f.shape[-2]]).reshape(1, 2, 1, 1)
            f = torch.nn.functional.interpolate(f, size=(h, w), mode="bilinear", align_corners=False) * scale
        return f[0].permute(1, 2, 0).numpy()

    return run


def classical_methods() -> dict[str, FlowMethod]:
    """Zero flow, Farneback and the DIS presets, by label."""
    methods: dict[str, FlowMethod] = {"zero flow": zero_flow, "Farneback": farneback_flow}
    for name in DIS_PRESETS:
        methods[f"DIS {name}"] = dis_method(name)
    return methods


def evaluate_flow_methods(root, checkpoint=None, sizes_px: Sequence[int] = (64, 128), pair_stride: int = 2,
                          max_pairs: int | None = None, edges: Sequence[float] = BIN_EDGES_PX,
                          progress: Callable[[str], None] = lambda s: None) -> dict:
    """EPE per bin of every method at every size on the held-out pairs under ``root`` (module docstring).

    Args:
        root: Mid-Air folders with colour + depth (e.g. a recipe's ``test`` split).
        checkpoint: a FlowNetPytorch-layout FlowNetS file (ours or real), a list of them (e.g. one trained
            at each size), or None for the classical methods only.
        sizes_px: square input sizes.
        pair_stride: every N-th consecutive pair.
        max_pairs: at most this many pairs (evenly spread), None for all.

    Returns:
        ``{"root", "checkpoint": [paths], "num_pairs", "pair_stride", "bins", "sizes": {"64": {"methods": {label:
        {"bins": {bin: {"epe_px", "pixels"}}, "ms_per_pair"}}}}}``.
    """
    if pair_stride < 1 or not sizes_px or any(int(s) < 8 for s in sizes_px):
        raise ConfigError(f"pair stride >= 1 and sizes >= 8 px needed, got {pair_stride}, {list(sizes_px)}")
    seqs = discover_flow_sequences(root)
    paths = [] if checkpoint is None else [checkpoint] if isinstance(checkpoint, (str, Path)) else list(checkpoint)
    nets = []  # (label, model, normalisation, trained size or None)
    if paths:
        from simvo.training.flow_trainer import load_flownets

        for path in paths:
            model, doc = load_flownets(path)
            norm = (Normalization.from_dict(doc["normalization"]) if isinstance(doc.get("normalization"), dict)
                    else Normalization((0.411, 0.432, 0.45), (1.0, 1.0, 1.0)))  # FlowNetPytorch's input transform
            trained_px = ((doc.get("simvo_flow") or {}).get("preset") or {}).get("image_width_px")
            label = f"FlowNetS (ours, trained at {trained_px} px)" if trained_px else f"FlowNetS ({Path(path).name})"
            nets.append((label, model, norm, None if trained_px is None else int(trained_px)))
    torch.set_num_threads(1)
    out = {"root": str(root), "checkpoint": [str(p) for p in paths], "pair_stride": pair_stride,
           "bins": EpeAccumulator(edges).names, "sizes": {}}
    with tempfile.TemporaryDirectory(prefix="simvo-flow-eval-") as tmp:
        for size in sizes_px:
            size = int(size)
            cache = FrameCache(Path(tmp) / str(size), size, size)
            for s in seqs:
                cache.ensure(s.frames)
            ds = FlowPairDataset(seqs, cache, Normalization.identity(), augment=None, pair_stride=pair_stride)
            idx = np.arange(len(ds))
            if max_pairs is not None and len(idx) > max_pairs:
                idx = np.unique(np.linspace(0, len(ds) - 1, int(max_pairs)).round().astype(int))
            methods = classical_methods()
            for label, model, norm, trained_px in nets:
                methods[label] = flownets_method(model, norm)
                if trained_px is not None and trained_px != size:
                    methods[f"{label}, run at {trained_px} px, flow resized"] = flownets_method(model, norm, trained_px)
            accs = {k: EpeAccumulator(edges) for k in methods}
            times = {k: 0.0 for k in methods}
            for n, i in enumerate(idx):
                rgb_a, rgb_b, flow, valid = ds.raw_item(int(i))
                for k, fn in methods.items():
                    t0 = time.perf_counter()
                    pred = fn(rgb_a, rgb_b)
                    times[k] += time.perf_counter() - t0
                    accs[k].add(pred, flow, valid)
                if n % 200 == 0:
                    progress(f"{size} px: pair {n + 1}/{len(idx)}")
            out["num_pairs"] = int(len(idx))
            out["sizes"][str(size)] = {"methods": {k: {"bins": accs[k].result(), "ms_per_pair": 1000 * times[k] / len(idx)}
                                                   for k in methods}}
    return out


def flow_rows(doc: dict) -> list[dict]:
    """Table rows (one per size and method): EPE per bin, pixel share per bin, ms per pair."""
    rows = []
    for size, entry in doc["sizes"].items():
        for label, m in entry["methods"].items():
            total = max(1, m["bins"]["all"]["pixels"])
            row = {"input px": int(size), "method": label}
            for b in doc["bins"]:
                e = m["bins"][b]["epe_px"]
                row[f"EPE {b}"] = float("nan") if e is None else float(e)
            row["pixels <1/1-3/>3 px (%)"] = " / ".join(f"{100 * m['bins'][b]['pixels'] / total:.0f}"
                                                        for b in doc["bins"][:-1])
            row["ms/pair"] = float(m["ms_per_pair"])
            rows.append(row)
    return rows
