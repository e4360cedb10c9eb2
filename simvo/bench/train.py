"""``simvo bench train``: training throughput, peak memory and forward time of SelfAttentionVO and DeepVO.

* train segments/s: full training steps (forward, eq. 3 loss, backward, Adagrad step) on
  batches of 7-frame segments of random normalised frames at the preset's input size (the
  model's cost alone, no data loading).
* forward ms/pair: eval-mode forward of one 30-frame window (the paper's test window), no
  gradients, divided by its 29 frame pairs.
* peak RSS MB: peak resident memory of a fresh process that built the model and ran both
  measurements (each model/preset row runs in its own spawned process).
* data pipeline row: a DataLoader (2 workers) over the uint8 frame cache with augmentation,
  batches of 15 segments at the small preset's size, on textured-plane frames written to a
  temporary Mid-Air folder; its ``cache frames/s`` is the one-off JPEG decode + resize.
"""

from __future__ import annotations

import multiprocessing as mp
import resource
import tempfile
import time
from pathlib import Path

WINDOW_FRAMES = 30
SEGMENT_FRAMES = 7


def _sync(device) -> None:
    import torch

    if device.type == "cuda":
        torch.cuda.synchronize(device)


def _measure(kind: str, preset_name: str, batch_size: int, train_iters: int, forward_iters: int,
             device_name: str | None) -> dict:
    """One row, measured in the calling process (run it in a fresh process for a clean peak RSS)."""
    import torch

    from simvo.models import build_model, load_preset
    from simvo.models.loss import pose_loss

    from simvo.models.devices import resolve_device

    device = resolve_device(device_name)
    torch.manual_seed(0)
    preset = load_preset(preset_name)
    model = build_model(kind, preset).to(device)
    h, w = preset.image_height_px, preset.image_width_px
    gen = torch.Generator().manual_seed(1)
    frames = torch.randn(batch_size, SEGMENT_FRAMES, 3, h, w, generator=gen).to(device)
    target = (0.1 * torch.randn(batch_size, SEGMENT_FRAMES - 1, 6, generator=gen)).to(device)
    opt = torch.optim.Adagrad(model.parameters(), lr=5e-4)
    model.train()

    def step():
        loss = pose_loss(model(frames), target)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    step()  # warm-up (allocations, kernel selection)
    _sync(device)
    t0 = time.perf_counter()
    for _ in range(train_iters):
        step()
    _sync(device)
    seg_per_s = batch_size * train_iters / (time.perf_counter() - t0)

    model.eval()
    window = torch.randn(1, WINDOW_FRAMES, 3, h, w, generator=gen).to(device)
    with torch.no_grad():
        model(window)
        _sync(device)
        t0 = time.perf_counter()
        for _ in range(forward_iters):
            model(window)
        _sync(device)
    fwd_ms = 1000.0 * (time.perf_counter() - t0) / forward_iters / (WINDOW_FRAMES - 1)
    row = {"model": kind, "preset": preset.name, "input WxH": f"{w}x{h}", "params M": model.num_parameters() / 1e6,
           "batch": batch_size, "train segments/s": seg_per_s, "forward ms/pair": fwd_ms,
           "peak RSS MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, "device": str(device)}
    if device.type == "cuda":
        row["peak GPU MB"] = torch.cuda.max_memory_allocated(device) / 2**20
    return row


def _measure_in_child(args) -> dict:
    ctx = mp.get_context("spawn")
    with ctx.Pool(1) as pool:
        return pool.apply(_measure, args)


def _bench_pipeline(quick: bool, workers: int = 2) -> dict:
    import torch

    from simvo.data import (AugmentConfig, FrameCache, LengthGroupedBatchSampler, Normalization, SegmentDataset,
                            discover_sequences)
    from simvo.data.synthetic import write_textured_plane_climate
    from simvo.models import load_preset

    preset = load_preset("small")
    with tempfile.TemporaryDirectory(prefix="simvo-bench-train-") as tmp:
        root = Path(tmp) / "data"
        n_traj, n_frames = (2, 40) if quick else (4, 100)
        write_textured_plane_climate(root / "Bench" / "sunny", n_traj, n_frames, size_px=512, seed=0)
        seqs = discover_sequences(root)
        cache = FrameCache(Path(tmp) / "cache", preset.image_width_px, preset.image_height_px, workers=4)
        t0 = time.perf_counter()
        for s in seqs:
            cache.ensure(s)
        cache_fps = sum(s.num_frames for s in seqs) / (time.perf_counter() - t0)
        ds = SegmentDataset(seqs, cache, Normalization.identity(), seed=0, augment=AugmentConfig())
        sampler = LengthGroupedBatchSampler(ds.lengths, 15, seed=0)
        loader = torch.utils.data.DataLoader(ds, batch_sampler=sampler, num_workers=workers)
        n, t0 = 0, time.perf_counter()
        for epoch in range(1 if quick else 3):
            sampler.set_epoch(epoch)
            for frames, _ in loader:
                n += frames.shape[0]
        seg_per_s = n / (time.perf_counter() - t0)
    return {"model": "data pipeline", "preset": preset.name, "input WxH": f"{preset.image_width_px}x{preset.image_height_px}",
            "batch": 15, "train segments/s": seg_per_s, "cache frames/s": cache_fps,
            "device": f"cpu, {workers} workers, 512 px JPEG source"}


def bench_train(quick: bool = False, presets: tuple[str, ...] = ("small", "paper"),
                models: tuple[str, ...] = ("selfattention", "deepvo"), device: str | None = None) -> list[dict]:
    """Rows of figures (see the module docstring); ``quick`` runs fewer iterations."""
    import torch

    on_gpu = (device or ("cuda" if torch.cuda.is_available() else "cpu")).startswith("cuda")
    rows = []
    for preset in presets:
        big = preset == "paper"
        batch = (15 if on_gpu else 2) if big else 15
        train_iters = 1 if (quick or (big and not on_gpu)) else 5
        forward_iters = 1 if (quick or (big and not on_gpu)) else 5
        for kind in models:
            rows.append(_measure_in_child((kind, preset, batch, train_iters, forward_iters, device)))
    rows.append(_bench_pipeline(quick))
    columns = ["model", "preset", "input WxH", "params M", "batch", "train segments/s", "forward ms/pair",
               "peak RSS MB", "peak GPU MB", "cache frames/s", "device"]
    return [{c: r.get(c, "") for c in columns if any(c in x for x in rows)} for r in rows]
