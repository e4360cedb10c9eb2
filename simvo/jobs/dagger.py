"""Closed-loop fine-tuning, DAgger-style (the ``simvo dagger`` job).

An open-loop VO model is trained on flights a planner flew; in closed loop the drone flies where
its own estimate takes it (starts from rest, corrections, hovers at the wrong place), states the
training data may not hold. DAgger's remedy, with ground truth as the expert's labels: fly the
mission suite with the current model, record those flights (their true poses are the targets),
fine-tune on every recording so far plus the recipe's data, and repeat.

Round k (0 .. rounds) flies the suite on model k (round 0: ``checkpoint``), records the flights
and writes the success table; for k < rounds it then fine-tunes model k on the recipe data and
the recordings of rounds 0..k (dataset aggregation) into model k + 1.

The round that is kept is chosen on flights no round was fine-tuned on: model k also flies a
held-out suite, missions outside the training suite from seeds outside its seeds (default: a right
turn and a descent whose counterparts, the left turn and the climb, stay in training,
:data:`DEFAULT_HOLDOUT_MISSIONS`, from seeds 100-102), not recorded. Choosing on the training
suite would reward a round for fitting the very flights it was fine-tuned on. The best round by
held-out success (ties: lower held-out final true error, then lower held-out nav drift, then the
earlier round) is exported to ``OUT/best.pt``. Layout:

    OUT/round_K/suite/           suite.md, suite.json of model K (``simvo fly --suite``'s files)
    OUT/round_K/holdout/         the same for the held-out suite (chooses the kept round)
    OUT/recordings/round_K/      Mid-Air trajectories of those flights (<scene>/<climate>/...)
    OUT/round_K/train/           the ``simvo train`` run that made model K (K >= 1; best.pt = model K)
    OUT/summary.md, summary.json one row per round; OUT/best.pt the kept model

Resumable: a round whose ``suite.json`` exists is not flown again; a round's recordings are
written under ``OUT/recordings/.round_K.partial`` and renamed when its suite is complete (an
interrupted suite is flown again from scratch, its partial recordings removed: simvo wrote them;
a ``recordings/round_K`` without its ``suite.json`` is refused, never replaced);
fine-tuning resumes from its ``last.pt``. Success is judged on the true state (the env's rule);
nothing of the truth reaches the drone's stack while it flies.
"""

from __future__ import annotations

import json
import math
import shutil
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Sequence

from simvo.data.motion_augment import SUGGESTED_MAX_STRIDE, SUGGESTED_REVERSE_PROBABILITY, SUGGESTED_STATIC_PROBABILITY
from simvo.errors import ConfigError

#: Held-out missions by default: a right turn and a descent, while the training suite keeps the left
#: turn and the climb, so a kept round has shown it flies motions it was not fine-tuned on.
DEFAULT_HOLDOUT_MISSIONS: tuple[str, ...] = ("low_right_turn", "low_descent")
#: Held-out starts by default: seeds no training suite uses by default.
DEFAULT_HOLDOUT_SEEDS: tuple[int, ...] = (100, 101, 102)


@dataclass
class DaggerConfig:
    """Options of ``simvo dagger`` (see its ``--help``).

    Attributes:
        checkpoint: model of round 0 (a simvo checkpoint).
        data: the recipe's training roots, mixed into every fine-tuning round.
        val: validation root of the fine-tuning runs (each round keeps its lowest-loss epoch).
        out: run folder (layout in the module docstring).
        rounds: fine-tuning rounds K (K + 1 suite flights: the last checks model K).
        missions: suite missions (None: every mission in flights/missions/ not held out).
        seeds: seeded jittered starts per mission, the same every round (rounds compare).
        holdout_missions, holdout_seeds: the held-out suite that chooses the kept round (module
            docstring); neither may overlap the training suite's.
        start_jitter_m: true start displaced up to this per axis, unknown to the drone.
        resolution_px: onboard camera size of the flights and recordings.
        epochs, lr, optimizer, batch_size, seed, workers: of each fine-tuning run.
        reverse_probability, static_probability, max_stride: motion augmentation of the fine-tuning.
    """

    checkpoint: Path
    data: tuple[Path, ...]
    val: Path
    out: Path = Path("runs/dagger")
    rounds: int = 3
    missions: tuple[str, ...] | None = None
    seeds: tuple[int, ...] = (0, 1, 2)
    holdout_missions: tuple[str, ...] = DEFAULT_HOLDOUT_MISSIONS
    holdout_seeds: tuple[int, ...] = DEFAULT_HOLDOUT_SEEDS
    start_jitter_m: float = 0.5
    resolution_px: int = 128
    epochs: int = 3
    lr: float = 1e-4
    optimizer: str = "adam"
    batch_size: int = 15
    seed: int = 0
    workers: int = 0
    reverse_probability: float = SUGGESTED_REVERSE_PROBABILITY
    static_probability: float = SUGGESTED_STATIC_PROBABILITY
    max_stride: int = SUGGESTED_MAX_STRIDE
    progress: bool = True
    overwrite: bool = False  # use an --out folder simvo did not write (never an input)

    def __post_init__(self) -> None:
        self.checkpoint, self.val, self.out = Path(self.checkpoint), Path(self.val), Path(self.out)
        self.data = tuple(Path(d) for d in ((self.data,) if isinstance(self.data, (str, Path)) else self.data))
        if not self.data:
            raise ConfigError("--data needs at least one training root (the recipe's training split)")
        if self.rounds < 1 or self.epochs < 1:
            raise ConfigError(f"--rounds and --epochs must be >= 1, got {self.rounds} and {self.epochs}")
        if not self.seeds:
            raise ConfigError("--seeds needs at least one seed")
        self._check_holdout()
        if not self.checkpoint.is_file():
            raise ConfigError(f"--checkpoint {self.checkpoint}: no such file")
        from simvo.training.checkpoints import checkpoint_translation_target

        if checkpoint_translation_target(self.checkpoint) != "metric":
            raise ConfigError(f"--checkpoint {self.checkpoint} predicts translation over height; DAgger fine-tunes "
                              "metric VO only (its recordings carry no depth to take the heights from)")
        for what, root in [*(("--data", d) for d in self.data), ("--val", self.val)]:
            if not root.is_dir():  # found before the first suite is flown, not after it
                raise ConfigError(f"{what} {root}: no such folder")
        from simvo.training.trainer import MAX_LR

        if not (0 < self.lr <= MAX_LR):
            raise ConfigError(f"--lr {self.lr:g} is outside (0, {MAX_LR:g}] (the limit of simvo train)")
        if any(self.val.resolve() == d.resolve() for d in self.data):
            raise ConfigError(f"--val {self.val} is one of the --data roots; validate on other trajectories")
        if not (self.start_jitter_m >= 0 and math.isfinite(self.start_jitter_m)):
            raise ConfigError(f"--jitter must be a finite number >= 0, got {self.start_jitter_m}")


    def _check_holdout(self) -> None:
        from simvo.jobs.fly import suite_missions

        self.holdout_missions = tuple(self.holdout_missions)
        self.holdout_seeds = tuple(int(s) for s in self.holdout_seeds)
        if not self.holdout_missions or not self.holdout_seeds:
            raise ConfigError("--holdout-missions and --holdout-seeds need at least one each: the kept round is "
                              "chosen on flights it was not fine-tuned on")
        known = set(suite_missions())
        for name in (*self.holdout_missions, *(self.missions or ())):
            if name not in known and not Path(name).is_file():
                raise ConfigError(f"mission {name!r} is not in flights/missions/ ({', '.join(sorted(known))})")
        if self.missions is None:
            self.missions = tuple(m for m in sorted(known) if m not in self.holdout_missions)
        shared = sorted(set(self.missions) & set(self.holdout_missions))
        if shared:
            raise ConfigError(f"--holdout-missions {','.join(shared)} also in --missions: the kept round must be "
                              "chosen on missions no round was fine-tuned on")
        seeds = sorted(set(self.seeds) & set(self.holdout_seeds))
        if seeds:
            raise ConfigError(f"--holdout-seeds {','.join(map(str, seeds))} also in --seeds: held-out starts must "
                              "differ from the training starts")


@dataclass
class RoundResult:
    """One round: model k's suite flights and, for k >= 1, the fine-tuning that made it.

    Attributes:
        round: k. checkpoint: model k. successes / runs: suite flights that reached the goal.
        nav_drift_frac: mean over flights of final nav error / distance flown.
        final_true_error_m: mean true distance to the goal at the end.
        recordings: the round's recordings root. val_loss: model k's validation loss (None at round 0).
        holdout_successes / holdout_runs, holdout_final_true_error_m, holdout_nav_drift_frac: the same
            on the held-out suite (these choose the kept round).
        improved: held-out success rate above every earlier round's.
    """

    round: int
    checkpoint: str
    successes: int
    runs: int
    nav_drift_frac: float
    final_true_error_m: float
    recordings: str
    val_loss: float | None = None
    holdout_successes: int = 0
    holdout_runs: int = 0
    holdout_final_true_error_m: float = float("nan")
    holdout_nav_drift_frac: float = float("nan")
    improved: bool = False

    @property
    def success_rate(self) -> float:
        return self.successes / max(self.runs, 1)

    @property
    def holdout_success_rate(self) -> float:
        return self.holdout_successes / max(self.holdout_runs, 1)


@dataclass
class DaggerResult:
    rounds: list[RoundResult] = field(default_factory=list)
    best_round: int = 0
    best_checkpoint: Path | None = None


#: Output-policy kind of a DAgger run folder (simvo.io.output_policy).
RUN_KIND = "dagger-run"


def _round_model(cfg: DaggerConfig, k: int) -> Path:
    return cfg.checkpoint if k == 0 else cfg.out / f"round_{k}" / "train" / "best.pt"


def _fly_holdout(cfg: DaggerConfig, k: int, model: Path) -> dict:
    """Held-out suite flights of model k (not recorded: no round trains on them), or its stored ``suite.json``."""
    from simvo.jobs.fly import fly_suite, write_suite

    suite_dir = cfg.out / f"round_{k}" / "holdout"
    if (suite_dir / "suite.json").is_file():
        return json.loads((suite_dir / "suite.json").read_text(encoding="utf-8"))
    _ensure_nav_noise(cfg, model)
    rows, reports = fly_suite(cfg.holdout_missions, seeds=cfg.holdout_seeds, start_jitter_m=cfg.start_jitter_m,
                              nav_source="vo", checkpoint=str(model), show_progress=cfg.progress,
                              resolution_px=cfg.resolution_px)
    _, doc = write_suite(suite_dir, rows, reports, nav_source="vo", checkpoint=str(model), seeds=cfg.holdout_seeds,
                         start_jitter_m=cfg.start_jitter_m, resolution_px=cfg.resolution_px)
    return doc


def _fly_round(cfg: DaggerConfig, k: int, model: Path) -> dict:
    """Suite flights of model k (recorded), or the stored ``suite.json`` of a finished round."""
    from simvo.jobs.fly import fly_suite, write_suite

    suite_dir = cfg.out / f"round_{k}" / "suite"
    done = cfg.out / "recordings" / f"round_{k}"
    if (suite_dir / "suite.json").is_file() and done.is_dir():
        return json.loads((suite_dir / "suite.json").read_text(encoding="utf-8"))
    if done.exists():  # recordings without the suite that made them: not replaced (they may not be ours)
        raise ConfigError(f"{done} exists but {suite_dir / 'suite.json'} does not: remove {done} to fly round {k} "
                          "again, or use another --out")
    from simvo.io.atomic import is_marked_temp, unmark_temp_dir, write_temp_marker

    partial = cfg.out / "recordings" / f".round_{k}.partial"
    if partial.exists():  # an interrupted suite of ours (it carries simvo's temp marker): fly it again
        if not is_marked_temp(partial):
            raise ConfigError(f"{partial} exists and simvo did not make it (no temp marker); refusing to delete it - "
                              "move it away or use another --out")
        shutil.rmtree(partial)
    _ensure_nav_noise(cfg, model)
    partial.mkdir(parents=True)
    write_temp_marker(partial, f"round_{k}")
    rows, reports = fly_suite(cfg.missions, seeds=cfg.seeds, start_jitter_m=cfg.start_jitter_m, nav_source="vo",
                              checkpoint=str(model), show_progress=cfg.progress, resolution_px=cfg.resolution_px,
                              record_dir=str(partial))
    unmark_temp_dir(partial)
    partial.rename(done)
    for r in reports:  # the reports name where each flight now lies
        if r.recorded:
            r.recorded = str(done / Path(r.recorded).relative_to(partial))
    _, doc = write_suite(suite_dir, rows, reports, nav_source="vo", checkpoint=str(model), seeds=cfg.seeds,
                         start_jitter_m=cfg.start_jitter_m, resolution_px=cfg.resolution_px)
    return doc


def _recorded_roots(cfg: DaggerConfig, upto: int) -> list[Path]:
    """Recording roots of rounds 0..upto that hold at least one trajectory (a suite whose every
    flight ended before its first frame pair records nothing usable)."""
    from simvo.io import midair

    return [r for r in (cfg.out / "recordings" / f"round_{j}" for j in range(upto + 1))
            if r.is_dir() and midair.find_climates(r)]


def _fine_tune(cfg: DaggerConfig, k: int, init: Path) -> float:
    """Fine-tune model k on the recipe data and the recordings of rounds 0..k into model k + 1;
    returns its best validation loss. Resumes an interrupted run; a finished one is not redone."""
    from simvo.training.trainer import TrainConfig, train

    roots = [*cfg.data, *_recorded_roots(cfg, k)]
    run = cfg.out / f"round_{k + 1}" / "train"
    kind, preset = _model_of(cfg, k, init)
    result = train(TrainConfig(
        data=tuple(roots), val=cfg.val, out=run, resume=True, init=init, preset=preset,
        model=kind, epochs=cfg.epochs, lr=cfg.lr, optimizer=cfg.optimizer, batch_size=cfg.batch_size,
        seed=cfg.seed + k + 1, workers=cfg.workers, patience=max(cfg.epochs, 1),
        reverse_probability=cfg.reverse_probability, static_probability=cfg.static_probability,
        max_stride=cfg.max_stride, cache_dir=cfg.out / "cache", progress=cfg.progress))
    return float(result.best_val_loss)


def _model_of(cfg: DaggerConfig, k: int, init: Path) -> tuple[str, str]:
    """(model kind, preset YAML path) of the checkpoint round k starts from: fine-tuning keeps its
    architecture and input size. The preset is written into round k + 1's folder."""
    import yaml

    from simvo.io.atomic import atomic_write_text
    from simvo.models import load_preset
    from simvo.training.checkpoints import read_checkpoint

    doc = read_checkpoint(init)
    target = cfg.out / f"round_{k + 1}" / "preset.yaml"
    text = yaml.safe_dump(dict(doc["preset"]), sort_keys=False)  # ModelPreset.to_dict(): plain values
    if not target.is_file() or target.read_text(encoding="utf-8") != text:
        target.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(target, text)
    load_preset(target)  # the checkpoint's preset must be one this simvo builds
    return str(doc["model_kind"]), str(target)


def _suite_figures(doc: dict) -> tuple[int, int, float, float]:
    """(successes, flights, mean final true error m, mean nav drift fraction) of a ``suite.json``."""
    flights = doc["flights"]
    n = max(len(flights), 1)
    return (sum(bool(f["success"]) for f in flights), len(flights),
            float(sum(f["final_true_error_m"] for f in flights) / n),
            float(sum(f["nav_error_per_distance"] for f in flights) / n))


def _round_result(k: int, model: Path, doc: dict, holdout: dict, recordings: Path,
                  val_loss: float | None) -> RoundResult:
    ok, n, final_m, drift = _suite_figures(doc)
    h_ok, h_n, h_final_m, h_drift = _suite_figures(holdout)
    return RoundResult(round=k, checkpoint=str(model), successes=ok, runs=n, nav_drift_frac=drift,
                       final_true_error_m=final_m, recordings=str(recordings), val_loss=val_loss,
                       holdout_successes=h_ok, holdout_runs=h_n, holdout_final_true_error_m=h_final_m,
                       holdout_nav_drift_frac=h_drift)


def _best(rounds: Sequence[RoundResult]) -> RoundResult:
    """The kept round: on the held-out suite, most successes, then the lowest final true error (a
    round that flies closer to its goals is better even when every flight fails), then the lowest
    nav drift, then the earliest round."""
    return max(rounds, key=lambda r: (r.holdout_success_rate, -r.holdout_final_true_error_m,
                                      -r.holdout_nav_drift_frac, -r.round))


def summary_md(result: DaggerResult, cfg: DaggerConfig) -> str:
    """The per-round table as Markdown."""
    lines = [f"Closed-loop fine-tuning (DAgger-style) from `{cfg.checkpoint}`: {len(result.rounds) - 1} round(s), "
             f"suite seeds {', '.join(str(s) for s in cfg.seeds)}, start jitter +-{cfg.start_jitter_m:g} m, "
             f"{cfg.epochs} epoch(s) per round at lr {cfg.lr:g} ({cfg.optimizer}). Success is judged on the true state.",
             "",
             f"Training suite (flown, recorded, fine-tuned on): {', '.join(cfg.missions or ())}. Held-out suite (chooses "
             f"the kept round; never recorded): {', '.join(cfg.holdout_missions)} from seeds "
             f"{', '.join(str(s) for s in cfg.holdout_seeds)}.",
             "", "| round | model | training suite | held-out success | held-out final true error (m) | "
             "held-out nav drift (%) | training final true error (m) | val loss | improved |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in result.rounds:
        val = "-" if r.val_loss is None else f"{r.val_loss:.4g}"
        mark = " **(kept)**" if r.round == result.best_round else ""
        lines.append(f"| {r.round}{mark} | `{r.checkpoint}` | {r.successes}/{r.runs} ({100 * r.success_rate:.0f}%) | "
                     f"{r.holdout_successes}/{r.holdout_runs} ({100 * r.holdout_success_rate:.0f}%) | "
                     f"{r.holdout_final_true_error_m:.2f} | {100 * r.holdout_nav_drift_frac:.1f} | "
                     f"{r.final_true_error_m:.2f} | {val} | "
                     f"{'yes' if r.improved else ('-' if r.round == 0 else 'no')} |")
    return "\n".join(lines) + "\n"


def run_dagger(cfg: DaggerConfig, echo=print) -> DaggerResult:
    """Run (or resume) the rounds; see the module docstring. ``echo`` prints each round's line."""
    from simvo.io.atomic import atomic_write_text
    from simvo.io.output_policy import os_errors
    from simvo.training.checkpoints import export_checkpoint

    from simvo.io.output_policy import check_output, claim_folder

    legacy = (cfg.out / "round_0" / "suite" / "suite.json").is_file()  # a run of simvo before the marker
    check_output(cfg.out, kind=RUN_KIND, folder=True, inputs=[cfg.checkpoint, *cfg.data, cfg.val],
                 overwrite=cfg.overwrite or legacy)
    with os_errors(f"--out {cfg.out}"):
        claim_folder(cfg.out, RUN_KIND, files=("summary.json", "summary.md", "best.pt"),
                     trees=("recordings", "cache", *(f"round_{j}" for j in range(cfg.rounds + 1))))
    result = DaggerResult()
    best_rate = -1.0
    val_loss: float | None = None
    for k in range(cfg.rounds + 1):
        model = _round_model(cfg, k)
        doc = _fly_round(cfg, k, model)
        holdout = _fly_holdout(cfg, k, model)
        r = _round_result(k, model, doc, holdout, cfg.out / "recordings" / f"round_{k}", val_loss)
        r.improved = k > 0 and r.holdout_success_rate > best_rate
        best_rate = max(best_rate, r.holdout_success_rate)
        result.rounds.append(r)
        echo(f"round {k}: suite success {r.successes}/{r.runs} ({100 * r.success_rate:.0f}%), final true error "
             f"{r.final_true_error_m:.2f} m; held out {r.holdout_successes}/{r.holdout_runs} "
             f"({100 * r.holdout_success_rate:.0f}%), final true error {r.holdout_final_true_error_m:.2f} m, nav drift "
             f"{100 * r.holdout_nav_drift_frac:.1f}% of distance"
             + ("" if k == 0 else f", val loss {r.val_loss:.4g}, {'improved' if r.improved else 'no better'}"))
        if k < cfg.rounds:
            val_loss = _fine_tune(cfg, k, model)
    best = _best(result.rounds)
    result.best_round = best.round
    result.best_checkpoint = export_checkpoint(best.checkpoint, cfg.out / "best.pt")
    doc = {"config": {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(cfg).items()},
           "rounds": [{**asdict(r), "success_rate": r.success_rate, "holdout_success_rate": r.holdout_success_rate}
                      for r in result.rounds],
           "best_round": best.round, "best_checkpoint": str(result.best_checkpoint)}
    doc["config"]["data"] = [str(d) for d in cfg.data]
    atomic_write_text(cfg.out / "summary.json", json.dumps(doc, indent=2) + "\n")
    atomic_write_text(cfg.out / "summary.md", summary_md(result, cfg))
    echo(f"kept round {best.round} (held out {best.holdout_successes}/{best.holdout_runs}, final true error "
         f"{best.holdout_final_true_error_m:.2f} m) -> {result.best_checkpoint}")
    return result


def _ensure_nav_noise(cfg, model) -> None:
    """The flight stack fuses a learned VO with the per-pair noise measured for that checkpoint
    (:mod:`simvo.flight.calibration`). A round's fine-tuned checkpoint (inside ``--out``) is measured
    here on ``--val``; the user's own checkpoint must carry its measurement already (simvo writes
    nothing beside an input): refused in one line, before its round is flown, when it does not."""
    from simvo.flight.calibration import load_motion_noise, noise_path, write_motion_noise
    from simvo.io.output_policy import is_within, resolved
    from simvo.jobs.calibrate_nav import calibrate_nav

    model = Path(model)
    if noise_path(model).is_file() or not is_within(resolved(model), resolved(cfg.out)):
        load_motion_noise(model)  # the ConfigError that says how to measure it, where it is missing
        return
    noise, pairs = calibrate_nav(model, cfg.val, show_progress=cfg.progress)
    write_motion_noise(model, noise, measured_on=str(cfg.val), pairs=pairs)
