"""``simvo bench evaluate``: evaluation time per 1,000 frames, small and paper presets, and the baselines.

* inference: the sliding window (30 frames, 15 overlap, 8 windows per batch) over normalised
  frames already in memory, untrained weights (the cost does not depend on them), eval mode,
  then eq. 2 composition. Timed on ``k`` full windows (``30 + 15 (k - 1)`` frames) and scaled
  by the 66 windows that 1,000 frames take (each frame pair is encoded about twice with 15 of
  overlap, so scaling by frames would undercount).
* decode+preprocess: JPEG decode of a 1024x1024 Mid-Air-size frame, resize to the preset's
  input (INTER_AREA) and normalisation (``simvo.data``), per frame, scaled to 1,000.
* metrics: KITTI drift (100..800 m), ATE (SE(3)) and RPE of a 1,000-frame, 1 km trajectory.
* total: the three added; frames/s = 1000 / total (what ``simvo evaluate`` sustains per model,
  without figures or pose files).
* classical VO: the OpenCV baseline with its default parameters on 1024x1024 JPEG frames of a
  moving textured view (decode + grey + corners + KLT + USAC), scaled to 1,000 frames.
* decoding runs on one thread here; ``simvo evaluate`` decodes with two.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from simvo.rates import MIDAIR_CAMERA_RATE_HZ

PER = 1000.0
WINDOW, OVERLAP = 30, 15


def _sync(device) -> None:
    import torch

    if device.type == "cuda":
        torch.cuda.synchronize(device)


def _texture_frames(folder: Path, n: int, size_px: int = 1024, seed: int = 0) -> list[Path]:
    """n JPEG frames of a multi-scale texture shifted and zoomed a little per frame (camera moving forward)."""
    import cv2

    from simvo.io.images import write_color_jpeg

    rng = np.random.default_rng(seed)
    tex = np.zeros((size_px, size_px, 3), np.float32)
    for cells in (8, 32, 128, 512):
        tex += cv2.resize(rng.uniform(0, 1, (cells, cells, 3)).astype(np.float32), (size_px, size_px),
                          interpolation=cv2.INTER_CUBIC)
    tex = (255 * (tex - tex.min()) / (tex.max() - tex.min())).astype(np.uint8)
    paths = []
    for i in range(n):
        s = 1.0 + 0.004 * i
        M = np.array([[s, 0.0, (1 - s) * size_px / 2 + 1.5 * i], [0.0, s, (1 - s) * size_px / 2]])
        img = cv2.warpAffine(tex, M, (size_px, size_px), borderMode=cv2.BORDER_REFLECT)
        paths.append(write_color_jpeg(folder / f"{i:06d}.JPEG", img))
    return paths


def _preprocess_s_per_frame(paths, width_px: int, height_px: int) -> float:
    from simvo.data.normalization import Normalization
    from simvo.data.transforms import resize_rgb
    from simvo.io.images import read_color

    norm = Normalization.identity()
    t0 = time.perf_counter()
    for p in paths:
        norm.apply_uint8(resize_rgb(read_color(p), width_px, height_px))
    return (time.perf_counter() - t0) / len(paths)


def _metrics_s_per_1000() -> float:
    from simvo import geometry as geo
    from simvo.jobs.evaluate import trajectory_metrics

    rng = np.random.default_rng(0)
    n = 1000
    rel6 = np.concatenate([rng.normal(0, 0.01, (n - 1, 3)), rng.normal([0, 0, 1.0], 0.1, (n - 1, 3))], axis=1)
    T_gt = geo.compose_relative_motions(geo.pose6_yxz_to_se3(rel6))
    T_est = geo.compose_relative_motions(geo.pose6_yxz_to_se3(rel6 + rng.normal(0, 0.01, rel6.shape)))
    t0 = time.perf_counter()
    trajectory_metrics(T_gt, T_est, rate_hz=MIDAIR_CAMERA_RATE_HZ)
    return time.perf_counter() - t0


def _inference_s_per_window(kind: str, preset_name: str, num_windows: int, device) -> tuple[float, float]:
    """(seconds per full 30-frame window of sliding-window inference + composition, parameters in millions)."""
    import torch

    from simvo.inference import TensorFrames, infer_trajectory, plan_windows
    from simvo.models import build_model, load_preset

    num_frames = WINDOW + (num_windows - 1) * (WINDOW - OVERLAP)
    assert len(plan_windows(num_frames, WINDOW, OVERLAP)) == num_windows
    torch.manual_seed(0)
    preset = load_preset(preset_name)
    model = build_model(kind, preset).to(device).eval()
    h, w = preset.image_height_px, preset.image_width_px
    gen = torch.Generator().manual_seed(1)
    frames = TensorFrames(torch.randn(num_frames, 3, h, w, generator=gen).to(device))
    ts = np.arange(num_frames) / MIDAIR_CAMERA_RATE_HZ
    warm = TensorFrames(frames.frames[:30])
    infer_trajectory(model, warm, ts[:30], batch_windows=8)  # warm-up: allocations, kernel selection
    _sync(device)
    t0 = time.perf_counter()
    infer_trajectory(model, frames, ts, window=WINDOW, overlap=OVERLAP, batch_windows=8)
    _sync(device)
    dt = time.perf_counter() - t0
    params = model.num_parameters() / 1e6
    del model, frames
    return dt / num_windows, params


def bench_evaluate(quick: bool = False, presets=("small", "paper"), kinds=("selfattention", "deepvo"),
                   device: str | None = None) -> list[dict]:
    """Rows of evaluation cost per 1,000 frames (see the module docstring).

    Args:
        quick: fewer frames (noisier figures).
        presets, kinds: which models.
        device: torch device (default CUDA if available, else CPU).
    """
    import torch

    from simvo.baselines import ClassicalVOConfig, run_classical_vo
    from simvo.geometry import intrinsics_from_fov
    from simvo.io.images import read_color
    from simvo.models import load_preset

    from simvo.inference import plan_windows

    from simvo.models.devices import resolve_device

    dev = resolve_device(device)
    windows_for = {"small": 6 if quick else 19, "paper": 2 if quick else 5}
    if dev.type == "cuda":
        windows_for = {"small": 19 if quick else 66, "paper": 8 if quick else 66}
    windows_per_1000 = len(plan_windows(int(PER), WINDOW, OVERLAP))
    rows = []
    metrics_s = _metrics_s_per_1000()
    with tempfile.TemporaryDirectory(prefix="simvo-bench-eval-") as tmp:
        paths = _texture_frames(Path(tmp), 10 if quick else 30)
        for preset_name in presets:
            preset = load_preset(preset_name)
            w, h = preset.input_size_wh
            pre_s = _preprocess_s_per_frame(paths, w, h) * PER
            for kind in kinds:
                k = windows_for.get(preset_name, 5)
                per_window_s, params = _inference_s_per_window(kind, preset_name, k, dev)
                inf_s = per_window_s * windows_per_1000
                total = inf_s + pre_s + metrics_s
                rows.append({"estimator": kind, "preset": preset_name, "input WxH": f"{w}x{h}",
                             "params M": params, "device": str(dev), "windows timed": k,
                             "inference s/1k": inf_s, "decode+preprocess s/1k": pre_s, "metrics s/1k": metrics_s,
                             "total s/1k": total, "frames/s": PER / total})
        K = intrinsics_from_fov(1024, 1024, 90.0)
        cfg = ClassicalVOConfig()
        t0 = time.perf_counter()
        res = run_classical_vo((read_color(p) for p in paths), K, cfg)
        vo_s = (time.perf_counter() - t0) / len(paths) * PER
        rows.append({"estimator": "classical VO", "preset": "-", "input WxH": f"1024x1024 (max side {cfg.max_side_px})", "params M": 0.0,
                     "device": "cpu", "windows timed": f"{len(paths)} frames", "inference s/1k": vo_s,
                     "decode+preprocess s/1k": 0.0, "metrics s/1k": metrics_s, "total s/1k": vo_s + metrics_s,
                     "frames/s": PER / (vo_s + metrics_s), "steps": str(res.status_counts())})
    return rows
