"""The paper's training claim, in small: epochs to the best validation loss, per model and seed.

The paper reports SelfAttentionVO converging in 44 epochs against DeepVO's 84 (early stopping
with patience 15). :func:`run_study` trains every (model, seed) pair with the paper's procedure
(``simvo train``, one run folder each), :func:`summarize_study` reads their logs, evaluates each
run's ``best.pt`` on held-out test flights and writes a table:

    OUT/<model>_s<seed>/     one ``simvo train`` run (log.csv, best.pt, last.pt, loss_curve.png)
    OUT/eval/                ``simvo evaluate`` of every best.pt and the zero-motion baseline
    OUT/study.json           per run and per model (mean, std) figures
    OUT/study.md             the same as Markdown tables (what model/ci/README.md quotes)
    OUT/study_loss.png       validation loss curves of every run, best epochs marked

Runs are independent processes (``python -m simvo train``, so ``--jobs`` of them can share a
machine, each with ``cores / jobs`` threads). A finished run (early-stopped, or at the epoch
cap) is skipped and an unfinished one resumed, so an interrupted study goes on where it stopped.

"Epochs to best" is the epoch of the lowest validation loss (1-based, the first if tied); a
run that ends at the epoch cap without ``patience`` stale epochs is *censored*: its best epoch
is a lower bound on the epochs it would need, and the table says so.
"""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

from simvo.errors import ConfigError

#: Display names of the model kinds (as ``simvo evaluate`` names them).
MODEL_NAMES = {"selfattention": "SelfAttentionVO", "deepvo": "DeepVO"}
METRICS = ("t_rel_percent", "r_rel_deg_per_100m", "ate_trans_m")


@dataclass
class StudyConfig:
    """What to train and where (see ``simvo study --help``)."""

    data: Path
    val: Path
    test: Path | None
    out: Path
    models: tuple[str, ...] = ("selfattention", "deepvo")
    seeds: tuple[int, ...] = (0, 1, 2)
    preset: str = "small"
    epochs: int = 100
    patience: int = 15
    lengths_m: tuple[float, ...] = (5.0, 10.0, 15.0, 20.0, 25.0)
    jobs: int = 1
    extra_train_args: tuple[str, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        self.data, self.val, self.out = Path(self.data), Path(self.val), Path(self.out)
        self.test = None if self.test is None else Path(self.test)
        bad = [m for m in self.models if m not in MODEL_NAMES]
        if bad or not self.models:
            raise ConfigError(f"--models: choose from {', '.join(MODEL_NAMES)}, got {', '.join(self.models) or 'none'}")
        if not self.seeds or len(set(self.seeds)) != len(self.seeds):
            raise ConfigError(f"--seeds must be distinct, got {list(self.seeds)}")
        if self.epochs < 1 or self.patience < 1 or self.jobs < 1:
            raise ConfigError("--epochs, --patience and --jobs must be >= 1")
        for name, path in (("--data", self.data), ("--val", self.val), ("--test", self.test)):
            if path is not None and not path.exists():
                raise ConfigError(f"{name} {path} does not exist")

    def run_dir(self, model: str, seed: int) -> Path:
        return self.out / f"{model}_s{seed}"


def read_log(path: Path) -> list[dict]:
    """Rows of a ``simvo train`` log.csv as dicts of floats (``epoch`` as int)."""
    with open(path, newline="") as f:
        rows = [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]
    for r in rows:
        r["epoch"] = int(r["epoch"])
    return rows


def run_state(log: list[dict], epochs: int, patience: int) -> str:
    """``"early-stopped"``, ``"epoch cap"``, ``"unfinished"`` or ``"missing"`` for a run's log."""
    if not log:
        return "missing"
    last = log[-1]
    if last["epochs_without_improvement"] >= patience:
        return "early-stopped"
    if last["epoch"] >= epochs:
        return "epoch cap"
    return "unfinished"


def _train_command(cfg: StudyConfig, model: str, seed: int, resume: bool) -> list[str]:
    cmd = [sys.executable, "-m", "simvo", "train", "--data", str(cfg.data), "--val", str(cfg.val),
           "--model", model, "--preset", cfg.preset, "--epochs", str(cfg.epochs), "--patience", str(cfg.patience),
           "--seed", str(seed), "--out", str(cfg.run_dir(model, seed)), "--quiet", *cfg.extra_train_args]
    return cmd + (["--resume"] if resume else [])


def run_study(cfg: StudyConfig, log: Callable[[str], None] = print) -> None:
    """Train every (model, seed) run that is not finished, ``cfg.jobs`` at a time.

    Each run's output goes to ``OUT/<model>_s<seed>.log``. Raises :class:`ConfigError` naming the
    first run that failed (the others still finish).
    """
    cfg.out.mkdir(parents=True, exist_ok=True)
    pending = []
    for model in cfg.models:
        for seed in cfg.seeds:
            d = cfg.run_dir(model, seed)
            state = run_state(read_log(d / "log.csv") if (d / "log.csv").is_file() else [], cfg.epochs, cfg.patience)
            if state in ("early-stopped", "epoch cap"):
                log(f"{d.name}: finished ({state}), skipped")
                continue
            pending.append((model, seed, (d / "last.pt").is_file()))
    threads = max(1, (os.cpu_count() or 1) // cfg.jobs)
    env = {**os.environ, "OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads)}
    running: list[tuple[subprocess.Popen, str, object]] = []
    failed: list[str] = []
    while pending or running:
        while pending and len(running) < cfg.jobs:
            model, seed, resume = pending.pop(0)
            name = cfg.run_dir(model, seed).name
            out = open(cfg.out / f"{name}.log", "a")
            log(f"{name}: {'resuming' if resume else 'training'} ({threads} thread{'s' * (threads > 1)})")
            running.append((subprocess.Popen(_train_command(cfg, model, seed, resume), stdout=out,
                                             stderr=subprocess.STDOUT, env=env), name, out))
        time.sleep(1.0)
        for proc, name, out in list(running):
            if proc.poll() is not None:
                out.close()
                running.remove((proc, name, out))
                log(f"{name}: exit {proc.returncode}")
                if proc.returncode != 0:
                    failed.append(name)
    if failed:
        raise ConfigError(f"training failed for {', '.join(failed)} (see {cfg.out}/<run>.log)")


def _mean_std(values: Sequence[float]) -> tuple[float, float]:
    v = [x for x in values if x is not None and math.isfinite(x)]
    if not v:
        return float("nan"), float("nan")
    m = sum(v) / len(v)
    return m, (math.sqrt(sum((x - m) ** 2 for x in v) / (len(v) - 1)) if len(v) > 1 else 0.0)


def summarize_study(cfg: StudyConfig, log: Callable[[str], None] = print) -> dict:
    """Read every run, evaluate the best checkpoints on ``cfg.test``, write study.json/.md/.png."""
    from simvo.io.atomic import atomic_write_text

    runs = []
    for model in cfg.models:
        for seed in cfg.seeds:
            d = cfg.run_dir(model, seed)
            rows = read_log(d / "log.csv") if (d / "log.csv").is_file() else []
            state = run_state(rows, cfg.epochs, cfg.patience)
            if state == "missing":
                raise ConfigError(f"{d}: no log.csv (run the study first)")
            best = min(rows, key=lambda r: (r["val_loss"], r["epoch"]))
            runs.append({"model": model, "seed": seed, "run": d.name, "state": state, "epochs_run": rows[-1]["epoch"],
                         "best_epoch": best["epoch"], "best_val_loss": best["val_loss"],
                         "censored": state != "early-stopped",
                         "train_hours": sum(r["epoch_time_s"] for r in rows) / 3600.0,
                         "checkpoint": str(d / "best.pt"), "_rows": rows})
    baseline = None
    if cfg.test is not None:
        from simvo.jobs.evaluate import EvaluateOptions, evaluate

        opts = EvaluateOptions(lengths_m=tuple(cfg.lengths_m), baselines=("zero",), plots=False, max_length_m=None)
        doc = evaluate([r["checkpoint"] for r in runs], cfg.test, cfg.out / "eval", opts, log=lambda s: None)
        by_ckpt = {str(Path(e["checkpoint"])): e for e in doc["estimators"].values() if e["kind"] == "model"}
        for r in runs:
            r.update({m: by_ckpt[str(Path(r["checkpoint"]))]["mean"][m] for m in METRICS})
        zero = next(e for e in doc["estimators"].values() if e["kind"] == "baseline-zero")
        baseline = {m: zero["mean"][m] for m in METRICS}
    models = {}
    for model in cfg.models:
        mine = [r for r in runs if r["model"] == model]
        entry = {"runs": len(mine), "censored_runs": sum(r["censored"] for r in mine)}
        for key in ("best_epoch", "best_val_loss", *(METRICS if cfg.test is not None else ())):
            entry[key] = _mean_std([r[key] for r in mine])
        models[MODEL_NAMES[model]] = entry
    result = {"config": {"data": str(cfg.data), "val": str(cfg.val), "test": None if cfg.test is None else str(cfg.test),
                         "preset": cfg.preset, "epochs": cfg.epochs, "patience": cfg.patience,
                         "seeds": list(cfg.seeds), "lengths_m": list(cfg.lengths_m)},
              "runs": [{k: v for k, v in r.items() if not k.startswith("_")} for r in runs],
              "models": models, "zero_motion": baseline}
    atomic_write_text(cfg.out / "study.json", json.dumps(result, indent=2) + "\n")
    atomic_write_text(cfg.out / "study.md", format_study(result))
    _plot(runs, cfg.out / "study_loss.png")
    log(format_study(result))
    return result


def format_study(result: dict) -> str:
    """Markdown: per-model means over seeds, then every run."""
    has_test = result["zero_motion"] is not None
    cap = result["config"]["epochs"]
    lines = ["| model | seeds | epochs to best (mean +- std) | best val loss |"
             + (" t_rel (%) | r_rel (deg/100 m) | ATE (m) |" if has_test else ""),
             "|---|---|---|---|" + ("---|---|---|" if has_test else "")]
    for name, m in result["models"].items():
        e, s = m["best_epoch"]
        cens = f" ({m['censored_runs']} at the {cap}-epoch cap)" if m["censored_runs"] else ""
        row = f"| {name} | {m['runs']} | {e:.1f} +- {s:.1f}{cens} | {m['best_val_loss'][0]:.4f} +- {m['best_val_loss'][1]:.4f} |"
        if has_test:
            row += "".join(f" {m[k][0]:.1f} +- {m[k][1]:.1f} |" if k != "ate_trans_m" else f" {m[k][0]:.2f} +- {m[k][1]:.2f} |"
                           for k in METRICS)
        lines.append(row)
    if has_test:
        z = result["zero_motion"]
        lines.append(f"| zero motion | - | - | - | {z['t_rel_percent']:.1f} | {z['r_rel_deg_per_100m']:.1f} | "
                     f"{z['ate_trans_m']:.2f} |")
    lines += ["", "| run | ended | epochs run | best epoch | best val loss |"
              + (" t_rel (%) | r_rel (deg/100 m) | ATE (m) |" if has_test else "") + " hours |",
              "|---|---|---|---|---|" + ("---|---|---|" if has_test else "") + "---|"]
    for r in result["runs"]:
        row = f"| {r['run']} | {r['state']} | {r['epochs_run']} | {r['best_epoch']} | {r['best_val_loss']:.4f} |"
        if has_test:
            row += f" {r['t_rel_percent']:.1f} | {r['r_rel_deg_per_100m']:.1f} | {r['ate_trans_m']:.2f} |"
        lines.append(row + f" {r['train_hours']:.2f} |")
    return "\n".join(lines) + "\n"


def _plot(runs: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from simvo.io.atomic import atomic_path

    fig, ax = plt.subplots(figsize=(8, 4.5))
    colours = {"selfattention": "tab:blue", "deepvo": "tab:red"}
    for r in runs:
        ep = [x["epoch"] for x in r["_rows"]]
        ax.plot(ep, [x["val_loss"] for x in r["_rows"]], color=colours[r["model"]], alpha=0.8,
                label=f"{MODEL_NAMES[r['model']]} seed {r['seed']}")
        ax.plot([r["best_epoch"]], [r["best_val_loss"]], "o", color=colours[r["model"]])
    ax.set_yscale("log")
    ax.set_xlabel("epoch")
    ax.set_ylabel("validation loss (eq. 3, per segment)")
    ax.set_title("epochs to the best validation loss (dots)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
