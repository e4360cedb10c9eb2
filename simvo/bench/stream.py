"""``simvo bench stream``: frames per second of the paper's recompute-every-window method vs the cached engine.

* workload: a flight rendered by ``simvo generate`` (scene ci_small, its default flight, 128 px,
  25 Hz; generated into a temporary folder, ~15 s), decoded and preprocessed to the preset's
  input size in memory beforehand (608x184 for ``paper``, upscaled from 128 px; 128x128 for
  ``small``): the figures are inference only (``simvo stream`` decodes on its reader thread,
  beside inference, on the same cores).
* models: SelfAttentionVO, **untrained** (seed 0, PyTorch's initialisation), written with the
  training code's ``save_checkpoint`` and read back with ``load_model`` (eval mode).
* methods, same model, window 30 / overlap 15, frames pushed one at a time: ``recompute`` = the
  paper's method (the whole network on every window, each pair encoded about twice);
  ``engine`` = :class:`simvo.stream.engine.StreamingEngine` (each pair encoded once, layer-1 LSTM
  input projections cached, only recurrences + attention + head per window).
* all rows of a preset run **in lockstep**: every frame is pushed to every engine in turn
  (rotating the order), so load from other processes hits them alike; fps = frames after the
  first window / the time their pushes took (the first window costs the same in every method);
  ``speedup`` is against ``recompute``; ``max_push_ms`` is the slowest single push (a window
  completing: what final poses wait for on top of the window itself).
* ``pair_batch`` 1: pushed as from a live source the engine keeps up with (each pair encoded on
  arrival); 8: as from a file or a source that is ahead (up to 8 pairs per encoder call).
* accuracy: t_rel (KITTI drift on segments of 25/50/75 % of the flight's path, a start every 5
  frames) against the ground truth; ``t_rel_change_%`` is relative to the engine's fp32 t_rel;
  ``dpose6_rms_%`` is the RMS difference of the predicted motions from fp32, in % of their RMS.
  With an untrained model t_rel itself means little; its change and ``dpose6_rms_%`` show what
  the precision does.
* bf16 without native support (no ``avx512_bf16`` / ``amx_bf16`` flag) is emulated and very slow:
  it runs alone on 45 frames (small) or 2 pairs (paper: fps = 1 / encoder time per pair, an upper
  bound), full mode only.
* paper preset on the first 120 frames (6 windows after the first); quick mode: 45 frames (one
  window after the first), fp32 and int8 rows only.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np

WINDOW, OVERLAP = 30, 15
STRIDE = WINDOW - OVERLAP
TARGET_FPS = 25.0
_NOTES: list[str] = []


def _flight(folder: Path) -> tuple[list[Path], np.ndarray]:
    """Generate (or reuse) the benchmark flight: image paths and (N, 4, 4) KITTI ground truth."""
    from simvo.io import midair

    folder.mkdir(parents=True, exist_ok=True)
    climates = midair.find_climates(folder)
    if not climates:
        os.environ.setdefault("MUJOCO_GL", "egl")
        from simvo.cli import main

        rc = main(["generate", "--out", str(folder), "--resolution", "128", "--quiet"])
        if rc != 0:
            raise RuntimeError(f"simvo generate failed ({rc})")
        climates = midair.find_climates(folder)
    climate = midair.open_climate(climates[0])
    traj = climate.trajectory(climate.trajectory_names[0])
    return traj.image_paths(), traj.kitti_poses().as_matrices()


def _checkpoint(tmp: Path, preset_name: str):
    """An untrained SelfAttentionVO saved by the training code and loaded back: (model, meta)."""
    import torch

    from simvo.data.normalization import Normalization
    from simvo.models import build_model, load_preset
    from simvo.training.checkpoints import load_model, save_checkpoint

    torch.manual_seed(0)
    preset = load_preset(preset_name)
    model = build_model("selfattention", preset)
    path = save_checkpoint(tmp / f"{preset_name}.pt", {
        "model_kind": "selfattention", "preset": preset.to_dict(), "model_state": model.state_dict(),
        "normalization": Normalization.identity().to_dict(), "epoch": 0})
    del model
    loaded = load_model(path)
    path.unlink()
    return loaded


def _frames(paths, meta, n: int):
    import torch

    from simvo.data.transforms import resize_rgb
    from simvo.io.images import read_color

    w, h = meta.preset.input_size_wh
    return torch.stack([meta.normalization.apply_uint8(resize_rgb(read_color(p), w, h)) for p in paths[:n]])


def _lockstep(engines: list[tuple[str, object, bool]], frames) -> dict[str, dict]:
    """Push every frame to every engine in turn; per engine: steady fps, slowest push, poses, motions."""
    n = frames.shape[0]
    outs = {k: [] for k, _, _ in engines}
    steady = {k: 0.0 for k, _, _ in engines}
    slowest = {k: 0.0 for k, _, _ in engines}
    for i in range(n):
        r = i % len(engines)
        for key, engine, more_queued in engines[r:] + engines[:r]:
            t0 = time.perf_counter()
            outs[key] += engine.push(frames[i], i / 25.0, more_queued=more_queued)
            dt = time.perf_counter() - t0
            if i >= WINDOW:
                steady[key] += dt
            slowest[key] = max(slowest[key], dt)
    for key, engine, _ in engines:
        t0 = time.perf_counter()
        outs[key] += engine.finish()
        steady[key] += time.perf_counter() - t0
    res = {}
    for key, engine, _ in engines:
        out = outs[key]
        assert [p.index for p in out] == list(range(n))
        res[key] = {"fps": (n - WINDOW) / steady[key], "frames": n, "max_push_ms": 1000 * slowest[key],
                    "T": np.stack([p.T_world_cam for p in out]), "pose6": np.stack([p.pose6 for p in out[1:]])}
        res[key].update(_engine_parts(engine))
    return res


def _engine_parts(engine) -> dict:
    if not hasattr(engine, "pairs_encoded"):  # the recompute baseline: the whole network per window
        return {"head_ms": 1000 * engine.timings_s["head"] / max(engine.windows_run, 1)}
    return {"encoder_ms": 1000 * engine.timings_s["encode"] / max(engine.pairs_encoded, 1),
            "head_ms": 1000 * (engine.timings_s["head"] + engine.timings_s["project"]) / max(engine.windows_run, 1)}


def _alone(engine, frames) -> dict:
    """One engine on its own (emulated bf16). With less than a window of frames (the paper model),
    fps is bounded from the encoder alone: ``1 / encoder time per pair``."""
    n = frames.shape[0]
    t_steady, out = 0.0, []
    for i in range(n):
        t0 = time.perf_counter()
        out += engine.push(frames[i], i / 25.0)
        if i >= WINDOW:
            t_steady += time.perf_counter() - t0
    t0 = time.perf_counter()
    out += engine.finish()
    t_steady += time.perf_counter() - t0
    res = {"frames": n, "pose6": np.stack([p.pose6 for p in out[1:]]), **_engine_parts(engine)}
    res["fps"] = (n - WINDOW) / t_steady if n > WINDOW else 1000.0 / res["encoder_ms"]
    return res


def _t_rel(T_gt, T_est) -> float | None:
    from simvo.evaluate import trajectory_metrics

    path_m = float(np.sum(np.linalg.norm(np.diff(T_gt[:, :3, 3], axis=0), axis=1)))
    lengths = tuple(round(path_m * f, 2) for f in (0.25, 0.5, 0.75))
    return trajectory_metrics(T_gt, T_est, rate_hz=25.0, lengths_m=lengths, step_frames=5)["t_rel_percent"]


def _progress(msg: str) -> None:
    import sys

    print(f"bench stream: {msg}", file=sys.stderr, flush=True)


def _rms(x) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def _configs(quick: bool, preset: str) -> list:
    """(precision config, pair batch) of the lockstep engine rows."""
    from simvo.stream.precision import PrecisionConfig

    cfgs = [(PrecisionConfig("fp32"), 1), (PrecisionConfig("int8"), 8)]
    if not quick or preset == "small":
        cfgs.insert(1, (PrecisionConfig("fp32"), 8))
        cfgs.append((PrecisionConfig("int8", channels_last=True), 8))
    if not quick:
        cfgs.append((PrecisionConfig("int8", compile=True), 1))
    return cfgs


def bench_stream(quick: bool = False, presets=("paper", "small"), data: str | Path | None = None) -> list[dict]:
    """Rows of streaming speed and accuracy per preset, method and precision (module docstring).

    Args:
        quick: the paper preset on 45 frames, fewer rows (a smoke run).
        presets: which model presets.
        data: a folder holding the benchmark flight (generated there when empty); default: a
            temporary folder.
    """
    from simvo.commands.stream import passive_openmp

    passive_openmp()  # as simvo stream runs
    import torch

    from simvo.stream.engine import RecomputeEngine, StreamingEngine
    from simvo.stream.precision import PrecisionConfig, native_bf16

    _NOTES.clear()
    rows: list[dict] = []
    with tempfile.TemporaryDirectory(prefix="simvo-bench-stream-") as tmp_name:
        tmp = Path(tmp_name)
        paths, T_gt_all = _flight(Path(data) if data else tmp / "flight")
        for preset in presets:
            n = len(paths) if preset != "paper" else min(len(paths), WINDOW + (1 if quick else 6) * STRIDE)
            model, meta = _checkpoint(tmp, preset)
            frames = _frames(paths, meta, n)
            T_gt = T_gt_all[:n]
            engines = [("recompute", RecomputeEngine(model, window=WINDOW, overlap=OVERLAP), False)]
            labels = {"recompute": ("recompute (paper)", "fp32", 1)}
            for cfg, batch in _configs(quick, preset):
                _progress(f"{preset}: setting up {cfg.describe()}")
                t0 = time.perf_counter()
                engine = StreamingEngine(model, window=WINDOW, overlap=OVERLAP, precision=cfg, pair_batch=batch)
                setup_s = time.perf_counter() - t0
                key = f"{cfg.describe()}/{batch}"
                label = cfg.describe() + (f" (compile {setup_s:.0f} s)" if cfg.compile else "")
                engines.append((key, engine, batch > 1))
                labels[key] = ("engine", label, engine.pair_batch)
            _progress(f"{preset}: {len(engines)} methods in lockstep on {n} frames")
            results = _lockstep(engines, frames)
            del engines
            if native_bf16() or not quick:
                short = frames if native_bf16() else (frames[:WINDOW + STRIDE] if preset == "small"
                                                      else frames[:3])  # emulated: ~100x slower
                _progress(f"{preset}: bf16 on {short.shape[0]} frames")
                engine = StreamingEngine(model, window=WINDOW, overlap=OVERLAP, precision=PrecisionConfig("bf16"),
                                         pair_batch=1)
                results["bf16/1"] = _alone(engine, short)
                bound = not native_bf16() and short.shape[0] <= WINDOW
                labels["bf16/1"] = ("engine", "bf16" + ("" if native_bf16() else " (emulated)")
                                    + (": fps = encoder bound, 2 pairs" if bound else ""), 1)
                del engine
            base, ref = results["recompute"], results["fp32/1"]
            _NOTES.append(f"{preset}: engine fp32 vs recompute, max |pose difference| over {n} frames: "
                          f"{np.abs(ref['T'] - base['T']).max():.1e}")
            t_ref = _t_rel(T_gt, ref["T"])
            for key, res in results.items():
                method, label, batch = labels[key]
                t_rel = _t_rel(T_gt, res["T"]) if "T" in res else None
                k = res["pose6"].shape[0]
                rows.append({
                    "preset": preset, "method": method, "precision": label, "pair_batch": batch,
                    "frames": res["frames"], "fps": res["fps"], "speedup": res["fps"] / base["fps"],
                    "encoder_ms_per_pair": res.get("encoder_ms", "-"), "head_ms_per_window": res["head_ms"],
                    "max_push_ms": res.get("max_push_ms", "-"),
                    "t_rel_%": "-" if t_rel is None else t_rel,
                    "t_rel_change_%": "-" if t_rel is None or not t_ref else 100 * (t_rel - t_ref) / t_ref,
                    "dpose6_rms_%": 100 * _rms(res["pose6"] - ref["pose6"][:k]) / _rms(ref["pose6"][:k]),
                })
            del model, frames, results, base, ref
    _NOTES.append(f"torch threads: {torch.get_num_threads()}, OMP_WAIT_POLICY="
                  f"{os.environ.get('OMP_WAIT_POLICY', 'unset')}; model untrained (seed 0)")
    return rows


def summarize(rows: list[dict]) -> str:
    """Markdown lines: the cache's speedup at fp32, the best paper-preset fps against the 25 fps target."""
    lines = []
    for preset in dict.fromkeys(r["preset"] for r in rows):
        rs = [r for r in rows if r["preset"] == preset]
        for fp32 in [r for r in rs if r["method"] == "engine" and r["precision"] == "fp32"]:
            batch = fp32["pair_batch"]
            how = "one pair per encoder call" if batch == 1 else f"up to {batch} pairs per call"
            lines.append(f"- **{preset}**: cached engine vs recompute-every-window, fp32, window {WINDOW} / overlap "
                         f"{OVERLAP}, {how}: **{fp32['speedup']:.2f}x** ({fp32['fps']:.1f} vs "
                         f"{fp32['fps'] / fp32['speedup']:.1f} frames/s; the encoder alone would give "
                         f"{(WINDOW - 1) / STRIDE:.2f}x).")
        ok = [r for r in rs if r["method"] == "engine" and isinstance(r["t_rel_change_%"], float)
              and abs(r["t_rel_change_%"]) <= 2.0]
        if ok and preset == "paper":
            best = max(ok, key=lambda r: r["fps"])
            verdict = "meets" if best["fps"] >= TARGET_FPS else "misses"
            lines.append(f"- paper preset, fastest setting with t_rel within 2 % of fp32: {best['precision']} "
                         f"(pair batch {best['pair_batch']}), {best['fps']:.1f} frames/s: {verdict} the "
                         f"{TARGET_FPS:g} fps target on this machine (encoder {best['encoder_ms_per_pair']:.0f} ms "
                         "per pair).")
    lines += [f"- {n}" for n in _NOTES]
    return "\n".join(lines) + "\n"
