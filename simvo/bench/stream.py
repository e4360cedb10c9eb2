"""``simvo bench stream``: frames per second of the recompute-every-window method, the cached engine and the machine's ceiling.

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
  input projections cached, only recurrences + attention + head per window; head on one thread);
  ``auto`` is the engine with ``--precision auto``, the precision it resolved to in brackets.
* ceiling: in the same lockstep, ``bare encoder`` rows call ``model.encoder`` itself under
  ``torch.inference_mode()`` (fp32, or bf16 under ``torch.autocast``; NCHW or channels-last
  weights and inputs) on each pair as it arrives (pair batch 1) or on 8 pairs at a time, and
  ``bare head`` rows call ``model.head`` on a window of cached features (fp32 or bf16 autocast,
  at the run's threads or one thread) once per window. fps of an encoder row = 1000 / ms per
  pair. An engine row's ``ceiling_fps`` = 1000 / (fastest bare encoder of its encoder precision
  and pair batch + fastest bare head / 15 new frames per window): what the bare network needs
  per frame; ``of_ceiling`` = engine fps / that.
* all rows of a preset and thread count run **in lockstep**: every frame is pushed to every
  engine and ceiling probe in turn (rotating the order), so load from other processes hits them
  alike; fps = frames after the first window / the time their pushes took (the first window
  costs the same in every method); ``speedup`` is against ``recompute`` at the same threads;
  ``max_push_ms`` is the slowest single push (a window completing: what final poses wait for on
  top of the window itself). Each preset runs at the process's torch threads and again at one
  thread (recompute, auto and the ceiling), because on a 2-core machine shared with other work
  one thread ran faster.
* ``pair_batch`` 1: pushed as from a live source the engine keeps up with (each pair encoded on
  arrival); 8: as from a file or a source that is ahead (up to 8 pairs per encoder call).
* accuracy: t_rel (KITTI drift on segments of 25/50/75 % of the flight's path, a start every 5
  frames) against the ground truth; ``t_rel_change_%`` is relative to the engine's fp32 t_rel;
  ``dpose6_rms_%`` is the RMS difference of the predicted motions from fp32, in % of their RMS;
  ``feature_err_%`` the encoder's: ``|f - f_fp32| / |f_fp32|`` (L2 over all features) on up to 32
  pairs after the first window, against the BatchNorm-folded fp32 encoder.
  With an untrained model t_rel itself means little; its change and ``dpose6_rms_%`` show what
  the precision does. The 2 % rule: a setting counts only if its ``t_rel_change_%`` is within 2 %.
* ``int8-static`` rows (where torchao is installed): the encoder's convolutions statically
  quantised (:mod:`simvo.stream.static_int8`), calibrated on the flight's first window (30
  frames: what the engine calibrates on by itself; here before the timed pushes, since
  quantising and compiling takes 10-30 s), the head in bf16 where the CPU has native bf16, else
  int8; ``int8-static/int8-head`` is the same encoder with the dynamic int8 head, what ``auto``
  runs on CPUs with VNNI but no native bf16 (accuracy; its speed there is the int8 head's plus
  the static encoder's).
  Outside this run (``simvo/stream/static_int8.py`` has the set-up): with oneDNN capped at
  AVX512-VNNI (``ONEDNN_MAX_CPU_ISA=AVX512_CORE_VNNI``: a VNNI-only CPU's kernels) the static
  int8 encoder took 34.8 ms per pair against the fp32 encoder's 101 (paper, batch 1; 48 vs 111
  at batch 8; small 1.54 vs 2.13 and 0.78 vs 1.21), which is why ``auto`` picks it on CPUs
  with VNNI but no native bf16. With the trained CI checkpoint (``model/ci/selfattention_small.pt``)
  on the 8 rendered test flights of ``model/ci/recipe_v2.yaml`` (half of them stop-and-go flights
  it was not trained for; calibrated on each flight's first window, window 30 / overlap 15), mean
  t_rel changed by -0.90 % (int8-static, bf16 head), -0.63 % (int8 head), -0.33 % (bf16) and
  -0.02 % (int8) against fp32's 59.6 %; per flight by -2.3 .. +0.1 %, -2.4 .. +3.4 %, -2.3 .. +0.1 %
  and -0.5 .. +3.1 %.
* bf16 rows run only where the CPU has native bf16 (``avx512_bf16`` / ``amx_bf16``); elsewhere
  oneDNN emulates it tens of times slower than fp32.
* paper preset on the first 120 frames (6 windows after the first); quick mode: 60 frames (two
  windows after the first), and no pair-batch-8 fp32 row.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np

WINDOW, OVERLAP = 30, 15
STRIDE = WINDOW - OVERLAP
FEATURE_PAIRS = 32
TARGET_FPS = 25.0
_NOTES: list[str] = []
_HEADER: list[str] = []


def _flight(folder: Path) -> tuple[list[Path], np.ndarray]:
    """Generate (or reuse) the benchmark flight: image paths and (N, 4, 4) KITTI ground truth."""
    from simvo.io import midair

    folder.mkdir(parents=True, exist_ok=True)
    climates = midair.find_climates(folder)
    if not climates:
        os.environ.setdefault("MUJOCO_GL", "egl")
        from simvo.jobs.generate import DEFAULT_VIEWS, generate, plan_jobs

        # what `simvo generate --out FOLDER --resolution 128` writes
        jobs = plan_jobs(scene=None, flights=None, climates=["sunny"], count=1, seed=0, resolution_px=128,
                         views=DEFAULT_VIEWS, out_root=folder)
        failed = [r for r in generate(jobs, show_progress=False) if r.status == "failed"]
        if failed:
            raise RuntimeError(f"generating the benchmark flight failed: {failed[0].message}")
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
    """Push every frame to every engine and probe in turn; per engine: steady fps, slowest push,
    poses, motions (engines); the probes keep their own timings."""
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
        if key.startswith("probe"):
            continue  # a ceiling probe: it keeps its own timings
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


def _t_rel(T_gt, T_est) -> float | None:
    from simvo.jobs.evaluate import trajectory_metrics

    path_m = float(np.sum(np.linalg.norm(np.diff(T_gt[:, :3, 3], axis=0), axis=1)))
    lengths = tuple(round(path_m * f, 2) for f in (0.25, 0.5, 0.75))
    return trajectory_metrics(T_gt, T_est, rate_hz=25.0, lengths_m=lengths, step_frames=5)["t_rel_percent"]


def _progress(msg: str) -> None:
    import sys

    print(f"bench stream: {msg}", file=sys.stderr, flush=True)


def _rms(x) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def _configs(quick: bool, preset: str, bf16_ok: bool, static_ok: bool = False) -> list[tuple[str, int]]:
    """(precision label, pair batch) of the engine rows at the process's threads; ``auto`` first.

    ``int8-static/int8-head`` is int8-static with the dynamic int8 head, what ``auto`` runs on a
    CPU with VNNI but no native bf16 (:func:`_precision`)."""
    cfgs = [("auto", 1), ("auto", 8), ("fp32", 1)]
    if not quick or preset == "small":
        cfgs.append(("fp32", 8))
    if bf16_ok:
        cfgs += [("bf16", 1), ("bf16", 8)]
    cfgs.append(("int8", 8))
    if static_ok:
        cfgs += [("int8-static", 1), ("int8-static", 8)]
        if bf16_ok:
            cfgs.append(("int8-static/int8-head", 8))
    return cfgs


def _precision(label: str):
    """The PrecisionConfig of a :func:`_configs` label."""
    from simvo.stream.precision import PrecisionConfig

    name, _, head = label.partition("/")
    return PrecisionConfig(name, head=head.removesuffix("-head") or None)


def _fp32_key(labels: dict) -> str:
    """The key of the fp32 engine row at pair batch 1: ``fp32/1``, or ``auto/1`` where ``auto``
    resolves to fp32 (on a CPU without native bf16 or int8 dot products the explicit fp32 row
    is skipped as a duplicate of auto's)."""
    for key, (method, label, batch) in labels.items():
        if method == "engine" and batch == 1 and label in ("fp32", "auto (fp32)"):
            return key
    raise KeyError(f"no fp32 engine row at pair batch 1 among {sorted(labels)}")


def _label(cfg) -> str:
    """A row's precision: the config, for int8-static with the head it runs (``int8-static/bf16-head``)."""
    import dataclasses

    if cfg.precision == "int8-static" and not cfg.head:
        cfg = dataclasses.replace(cfg, head=cfg.head_precision())
    return cfg.describe()


def _probes(model, frames, preset: str, bf16_ok: bool, single_thread: bool) -> list:
    """Ceiling probes (:mod:`simvo.bench.ceiling`): bare encoders per precision / layout / batch, bare heads."""
    import torch

    from simvo.bench.ceiling import BareEncoder, BareHead

    with torch.inference_mode():
        feats = model.encode_pairs(frames[:WINDOW].unsqueeze(0))  # (1, W-1, D) fp32
    precisions = [False, True] if bf16_ok else [False]
    layouts = [True] if single_thread else [False, True]
    probes = [BareEncoder(model.encoder, bf16=bf16, channels_last=cl, batch=b)
              for bf16 in precisions for cl in layouts for b in (1, 8)]
    head_threads = [None] if single_thread else [None, 1]
    probes += [BareHead(model, feats, window=WINDOW, stride=STRIDE, bf16=bf16, threads=t)
               for bf16 in precisions for t in head_threads]
    return probes


def _run_set(model, frames, preset: str, quick: bool, bf16_ok: bool, threads: int) -> tuple[list, dict, dict]:
    """One lockstep at ``threads`` torch threads: (probes, results by key, labels by key)."""
    import torch

    single = threads == 1
    before = torch.get_num_threads()
    torch.set_num_threads(threads)  # before building: inductor compiles int8-static for this many threads
    try:
        return _run_set_at(model, frames, preset, quick, bf16_ok, single)
    finally:
        torch.set_num_threads(before)


def _run_set_at(model, frames, preset: str, quick: bool, bf16_ok: bool, single: bool) -> tuple[list, dict, dict]:
    import torch

    from simvo.stream.engine import RecomputeEngine, StreamingEngine
    from simvo.stream.kernels import folded_flownet

    threads = torch.get_num_threads()
    engines = [("recompute", RecomputeEngine(model, window=WINDOW, overlap=OVERLAP), False)]
    labels = {"recompute": ("recompute (paper)", "fp32", 1)}
    from simvo.stream.static_int8 import torchao_problem

    static_ok = torchao_problem() is None
    cfgs = [c for c in _configs(quick, preset, bf16_ok, static_ok) if not single or c[0] == "auto"]
    seen = set()
    for name, batch in cfgs:
        cfg = _precision(name).resolve("cpu")
        resolved = _label(cfg)
        if (resolved, batch) in seen:
            continue  # auto already runs this setting
        seen.add((resolved, batch))
        # int8-static: calibrated on the stream's first window, as the engine does by itself, but
        # before the timed pushes (quantising and compiling takes 10-30 s)
        calib = frames[:WINDOW] if cfg.precision == "int8-static" else None
        engine = StreamingEngine(model, window=WINDOW, overlap=OVERLAP, precision=cfg, pair_batch=batch,
                                 calibration_frames=calib)
        key = f"{name}/{batch}"
        label = f"auto ({resolved})" if name == "auto" else resolved
        engines.append((key, engine, batch > 1))
        labels[key] = ("engine", label, batch)
    probes = _probes(model, frames, preset, bf16_ok, single)
    entries = engines + [(f"probe{i}", p, False) for i, p in enumerate(probes)]
    _progress(f"{preset}: {len(engines)} methods and {len(probes)} ceiling probes in lockstep on "
              f"{frames.shape[0]} frames, {threads} thread(s)")
    results = _lockstep(entries, frames)
    # feature error: up to 32 pairs after the first window (not the int8-static calibration frames)
    pairs = torch.cat([frames[WINDOW:-1], frames[WINDOW + 1:]], dim=1)[:FEATURE_PAIRS]
    with torch.inference_mode():
        ref = folded_flownet(model.encoder)(pairs).flatten(1)
        for key, engine, _ in engines:
            if key != "recompute" and pairs.shape[0]:
                got = torch.cat([engine.encode_pairs(pairs[i:i + 8]) for i in range(0, pairs.shape[0], 8)])
                results[key]["feature_err"] = 100 * float((got - ref).norm() / ref.norm())
    return probes, results, labels


def _ceiling_rows(preset: str, threads: int, probes) -> list[dict]:
    from simvo.bench.ceiling import BareEncoder

    rows = []
    for p in probes:
        enc = isinstance(p, BareEncoder)
        rows.append({"preset": preset, "threads": threads, "method": "ceiling: bare " + ("encoder" if enc else "head"),
                     "precision": p.label, "pair_batch": p.batch if enc else "-", "frames": "-",
                     "fps": 1000.0 / p.ms_per_pair if enc else "-", "speedup": "-", "ceiling_fps": "-",
                     "of_ceiling": "-", "encoder_ms_per_pair": p.ms_per_pair if enc else "-",
                     "head_ms_per_window": "-" if enc else p.ms_per_window, "max_push_ms": "-", "t_rel_%": "-",
                     "t_rel_change_%": "-", "dpose6_rms_%": "-", "feature_err_%": "-"})
    return rows


def _ceiling_of(probes, bf16: bool, batch: int) -> float:
    from simvo.bench.ceiling import BareEncoder, ceiling_fps

    enc = [p.ms_per_pair for p in probes if isinstance(p, BareEncoder) and p.bf16 == bf16 and p.batch == batch]
    heads = [p.ms_per_window for p in probes if not isinstance(p, BareEncoder)]
    return ceiling_fps(min(enc), min(heads), STRIDE)


def machine_flags() -> str:
    """The CPU flags that matter for the engine's kernels, present and absent: ``avx2 amx_bf16 (no avx_vnni)``."""
    from simvo.stream.precision import SPEED_FLAGS, cpu_flags

    flags = cpu_flags()
    have = [f for f in SPEED_FLAGS if f in flags]
    missing = [f for f in SPEED_FLAGS if f not in flags]
    return " ".join(have) + (f" (absent: {' '.join(missing)})" if missing else "")


def bench_stream(quick: bool = False, presets=("paper", "small"), data: str | Path | None = None) -> list[dict]:
    """Rows of streaming speed, ceiling and accuracy per preset, thread count, method and precision (module docstring).

    Args:
        quick: the paper preset on 60 frames, fewer rows (a smoke run).
        presets: which model presets.
        data: a folder holding the benchmark flight (generated there when empty); default: a
            temporary folder.
    """
    from simvo.stream.threads import bounded_openmp_spin

    bounded_openmp_spin()  # as simvo stream runs
    import torch

    from simvo.stream.precision import auto_precision, native_bf16

    _NOTES.clear()
    bf16_ok = native_bf16()
    threads0 = torch.get_num_threads()
    load0 = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    rows: list[dict] = []
    with tempfile.TemporaryDirectory(prefix="simvo-bench-stream-") as tmp_name:
        tmp = Path(tmp_name)
        paths, T_gt_all = _flight(Path(data) if data else tmp / "flight")
        for preset in presets:
            n = len(paths) if preset != "paper" else min(len(paths), WINDOW + (2 if quick else 6) * STRIDE)
            model, meta = _checkpoint(tmp, preset)
            frames = _frames(paths, meta, n)
            T_gt = T_gt_all[:n]
            t_ref = ref = None
            for threads in dict.fromkeys([threads0, 1]):
                probes, results, labels = _run_set(model, frames, preset, quick, bf16_ok, threads)
                base = results["recompute"]
                if ref is None:
                    ref = results[_fp32_key(labels)]
                    t_ref = _t_rel(T_gt, ref["T"])
                    _NOTES.append(f"{preset}: engine fp32 vs recompute, max |pose difference| over {n} frames: "
                                  f"{np.abs(ref['T'] - base['T']).max():.1e}")
                rows += _ceiling_rows(preset, threads, probes)
                for key, res in results.items():
                    method, label, batch = labels[key]
                    t_rel = _t_rel(T_gt, res["T"])
                    k = res["pose6"].shape[0]
                    ceil = "-"
                    if method == "engine":
                        # int8-static has no bare int8 encoder to compare with: the fastest bare one
                        fast = "bf16" in label or ("int8-static" in label and bf16_ok)
                        ceil = _ceiling_of(probes, fast, batch if batch in (1, 8) else 8)
                    rows.append({
                        "preset": preset, "threads": threads, "method": method, "precision": label,
                        "pair_batch": batch, "frames": res["frames"], "fps": res["fps"],
                        "speedup": res["fps"] / base["fps"], "ceiling_fps": ceil,
                        "of_ceiling": res["fps"] / ceil if method == "engine" else "-",
                        "encoder_ms_per_pair": res.get("encoder_ms", "-"), "head_ms_per_window": res["head_ms"],
                        "max_push_ms": res.get("max_push_ms", "-"),
                        "t_rel_%": "-" if t_rel is None else t_rel,
                        "t_rel_change_%": "-" if t_rel is None or not t_ref else 100 * (t_rel - t_ref) / t_ref,
                        "dpose6_rms_%": 100 * _rms(res["pose6"] - ref["pose6"][:k]) / _rms(ref["pose6"][:k]),
                        "feature_err_%": res.get("feature_err", "-"),
                    })
                del probes, results
            del model, frames, ref
    load1 = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    _HEADER.clear()
    pick, why = auto_precision("cpu")
    _HEADER.append(f"- CPU flags: {machine_flags()}; `--precision auto` picks **{pick}** here ({why})")
    _HEADER.append(f"- torch threads: {threads0} (and 1), OMP_WAIT_POLICY={os.environ.get('OMP_WAIT_POLICY', 'unset')}, "
                  f"GOMP_SPINCOUNT={os.environ.get('GOMP_SPINCOUNT', 'unset')}; "
                  f"load average {load0:.1f} at the start, {load1:.1f} at the end (other processes share the "
                  "cores); model untrained (seed 0)")
    return rows


def preamble() -> str:
    """Markdown lines for the section header: the CPU flags, the auto pick, threads and load of the last run."""
    return "\n".join(_HEADER) + "\n" if _HEADER else ""


def _pct(v) -> str:
    return f"{v:.2g} %" if isinstance(v, float) else str(v)


def summarize(rows: list[dict]) -> str:
    """Markdown lines: the targets of the issue checked on this run's ratios."""
    lines = []
    engines = [r for r in rows if r["method"] == "engine"]
    for preset in dict.fromkeys(r["preset"] for r in rows):
        for threads in dict.fromkeys(r["threads"] for r in rows if r["preset"] == preset):
            rs = [r for r in engines if r["preset"] == preset and r["threads"] == threads]
            live = [r for r in rs if r["pair_batch"] == 1 and r["precision"].startswith("auto")]
            for r in live:
                verdict = "meets" if r["speedup"] >= 1.9 else "misses"
                lines.append(f"- **{preset}**, {threads} thread(s), live source (pair batch 1), {r['precision']}: "
                             f"**{r['speedup']:.2f}x** the paper's recompute ({r['fps']:.1f} vs "
                             f"{r['fps'] / r['speedup']:.1f} frames/s): {verdict} the 1.9x target.")
            ok = [r for r in rs if isinstance(r["t_rel_change_%"], float) and abs(r["t_rel_change_%"]) <= 2.0]
            if ok:
                best = max(ok, key=lambda r: r["fps"])
                part = (f"fastest setting within 2 % t_rel of fp32: {best['precision']} (pair batch "
                        f"{best['pair_batch']}), {best['fps']:.1f} frames/s = {best['of_ceiling']:.2f} of its "
                        f"ceiling ({best['ceiling_fps']:.1f})")
                if preset == "paper":
                    part += f": {'meets' if best['fps'] >= TARGET_FPS else 'misses'} {TARGET_FPS:g} fps"
                lines.append(f"- {preset}, {threads} thread(s): {part}.")
            for r in (r for r in rs if r["precision"].startswith("int8-static")):
                # bf16's row is "auto (bf16)" where auto picks it
                rival = "bf16" if any(x["precision"] in ("bf16", "auto (bf16)") for x in rs) else "fp32"
                other = [x for x in rs if x["precision"] in (rival, f"auto ({rival})")
                         and x["pair_batch"] == r["pair_batch"]]
                vs = f"{r['fps'] / other[0]['fps']:.2f}x {rival}'s fps at the same pair batch, " if other else ""
                lines.append(f"- {preset}, {threads} thread(s), {r['precision']} (pair batch {r['pair_batch']}): "
                             f"{vs}t_rel change {_pct(r['t_rel_change_%'])}, features {_pct(r['feature_err_%'])} "
                             "off fp32.")
            low = [r for r in rs if isinstance(r["of_ceiling"], float) and r["of_ceiling"] < 0.8]
            if low:
                lines.append(f"- {preset}, {threads} thread(s): below 0.8 of the ceiling: "
                             + ", ".join(f"{r['precision']}/{r['pair_batch']} {r['of_ceiling']:.2f}" for r in low) + ".")
    lines += [f"- {n}" for n in _NOTES]
    return "\n".join(lines) + "\n"
