"""Training of SelfAttentionVO / DeepVO as in the paper (FACTS section 3).

Loss eq. 3, Adagrad (lr 0.0005), mini-batches of 15 equal-length segments of 5-7 frames,
validation every epoch, early stopping after ``patience`` epochs without a better validation
loss. Every epoch writes ``RUNDIR/last.pt`` (and ``RUNDIR/best.pt`` when it improved),
``log.csv`` and ``loss_curve.png``.

Reproducibility: the model is initialised from ``seed``; each epoch reseeds torch's global
generator (dropout) from ``(seed, epoch, rank)``; batch order and augmentation depend on
``(seed, epoch)`` only. A run resumed from ``last.pt`` therefore ends with exactly the
weights of an unbroken run.

Distributed: under ``torchrun`` the same code runs DistributedDataParallel (see
:mod:`simvo.training.distributed`); ``batch_size`` is the global batch, shared out over the
processes; only rank 0 writes files.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from simvo import __version__
from simvo.data import (AugmentConfig, FrameCache, LengthGroupedBatchSampler, Normalization, SegmentDataset,
                        compute_stats, discover_sequences, load_stats, save_stats, split_validation, stats_path)
from simvo.data.ground_heights import TRANSLATION_TARGETS, ground_heights_for
from simvo.data.motion_augment import MotionAugmentConfig
from simvo.errors import ConfigError, FormatError
from simvo.io.atomic import remove_stale_temps
from simvo.io.output_policy import os_errors
from simvo.models import MODEL_KINDS, VOModel, build_model, load_preset
from simvo.models.loss import segment_losses
from simvo.models.weights import load_pretrained
from simvo.training import distributed as dd
from simvo.training.checkpoints import BEST, LAST, read_checkpoint, save_checkpoint
from simvo.training.report import plot_loss_curve, write_log_csv

#: Options that must be the same when a run is resumed.
_RESUME_FIXED = ("model", "preset", "seed", "batch_size", "min_segment_frames", "max_segment_frames", "freeze_encoder",
                 "optimizer", "reverse_probability", "static_probability", "max_stride", "translation_target")
#: Optimizers ``--optimizer`` offers: the paper's Adagrad, and Adam for experiments.
OPTIMIZERS = {"adagrad": torch.optim.Adagrad, "adam": torch.optim.Adam}
#: Frames used to compute normalisation stats when the dataset has none stored.
_STATS_MAX_FRAMES = 2000
#: Largest learning rate accepted (the paper: Adagrad 0.0005; above 1 every optimiser here diverges).
MAX_LR = 1.0
#: Kind of the output-policy marker of a run folder (simvo.io.output_policy) and of a shared frame cache.
RUN_KIND = "train-run"
CACHE_KIND = "frame-cache"
#: What a run folder holds: files, and sub-folders that are wholly the run's.
RUN_FILES = (LAST, BEST, "log.csv", "loss_curve.png", "simvo_stats.json")
RUN_TREES = ("cache",)


def data_roots(data) -> tuple[Path, ...]:
    """``simvo train --data``: one root or several, as a tuple of Paths; none, or one listed twice
    (its trajectories would be counted twice), is a ConfigError."""
    roots = tuple(Path(r) for r in ((data,) if isinstance(data, (str, Path)) else data))
    if not roots:
        raise ConfigError("--data needs at least one training data root")
    seen: dict[Path, Path] = {}
    for r in roots:
        key = r.resolve()
        if key in seen:
            raise ConfigError(f"--data lists {seen[key]} twice (as {r}); give each training root once")
        seen[key] = r
    return roots


class TrainingDiverged(ConfigError):
    """The loss became non-finite: training stopped; the last good checkpoint is kept."""


@dataclass
class TrainConfig:
    """Options of ``simvo train`` (see its ``--help``); paths may be str or Path.

    ``data`` is one training data root or several (a list: their trajectories are pooled; e.g. a
    recipe's training split plus closed-loop recordings); it is stored as a tuple of Paths.
    """

    data: tuple[Path, ...] = (Path("data"),)
    out: Path = Path("runs/train")
    val: Path | None = None
    model: str = "selfattention"
    preset: str = "small"
    epochs: int = 100
    batch_size: int = 15
    lr: float = 0.0005
    optimizer: str = "adagrad"  # the paper's; "adam" for experiments (stated wherever used)
    patience: int = 15
    seed: int = 0
    workers: int = 2
    resume: bool = False
    init: Path | None = None
    freeze_encoder: bool = False
    augment: bool = True
    #: motion augmentation of the training segments (simvo.data.motion_augment); all off by default
    reverse_probability: float = 0.0
    static_probability: float = 0.0
    max_stride: int = 1
    #: what the translation targets mean: "metric" (m, the paper's) or "ground-height" (over the earlier
    #: frame's height above the ground, simvo.data.ground_heights; needs the flights' depth)
    translation_target: str = "metric"
    min_segment_frames: int = 5
    max_segment_frames: int = 7
    val_fraction: float = 0.2
    cache_dir: Path | None = None
    device: str | None = None
    progress: bool = True
    #: use an existing --out / --cache-dir folder that simvo did not write (never an input)
    overwrite: bool = False

    def __post_init__(self) -> None:
        self.data = data_roots(self.data)
        for key in ("out", "val", "init", "cache_dir"):
            v = getattr(self, key)
            if v is not None:
                setattr(self, key, Path(v))
        if self.model not in MODEL_KINDS:
            raise ConfigError(f"--model must be one of {', '.join(MODEL_KINDS)}, got {self.model!r}")
        for key in ("epochs", "batch_size", "patience"):
            if getattr(self, key) < 1:
                raise ConfigError(f"--{key.replace('_', '-')} must be >= 1, got {getattr(self, key)}")
        if self.workers < 0:
            raise ConfigError(f"--loader-workers must be >= 0, got {self.workers}")
        if self.translation_target not in TRANSLATION_TARGETS:
            raise ConfigError(f"--translation-target must be one of {', '.join(TRANSLATION_TARGETS)}, "
                              f"got {self.translation_target!r}")
        if self.optimizer not in OPTIMIZERS:
            raise ConfigError(f"--optimizer must be one of {', '.join(OPTIMIZERS)}, got {self.optimizer!r}")
        if not (self.lr > 0 and math.isfinite(self.lr)):
            raise ConfigError(f"--lr must be a positive number, got {self.lr}")
        if self.lr > MAX_LR:
            raise ConfigError(f"--lr {self.lr:g} is above the limit of {MAX_LR:g} (the paper: 0.0005); training "
                              "would diverge")
        if self.val is not None:
            for r in self.data:
                if Path(self.val).resolve() == r.resolve():
                    raise ConfigError(f"--val {self.val} is the training data {r}; validate on other trajectories "
                                      "(or leave --val out to split some off --data)")
        try:
            self.motion_augment()
        except ValueError as e:
            raise ConfigError(f"motion augmentation: {e}") from None

    def motion_augment(self) -> MotionAugmentConfig:
        """The motion augmentation of the training segments."""
        return MotionAugmentConfig(self.reverse_probability, self.static_probability, self.max_stride)

    def to_dict(self) -> dict:
        d = {k: (str(v) if isinstance(v, Path) else v) for k, v in dataclasses.asdict(self).items()}
        d["data"] = [str(r) for r in self.data]
        return d


@dataclass
class TrainResult:
    """Outcome of :func:`train`: where the run is and how it ended."""

    run_dir: Path
    epochs_completed: int
    best_val_loss: float
    best_epoch: int
    stopped_early: bool
    history: list[dict] = field(default_factory=list)


def _epoch_seed(seed: int, epoch: int, rank: int) -> int:
    return int(np.random.SeedSequence([seed, epoch, rank]).generate_state(1, dtype=np.uint64)[0] >> 1)


def _log(ctx: dd.DistContext, msg: str) -> None:
    if ctx.is_main:
        print(msg, flush=True)


def _normalization(cfg: TrainConfig, ctx: dd.DistContext, train_seqs, fixed: tuple | None) -> Normalization:
    """The input normalisation of this run, decided on rank 0 and broadcast.

    In order: ``fixed`` = (normalisation, where from), the one the weights already depend on (the
    ``--init`` checkpoint's when it is a simvo checkpoint: fine-tuning keeps the statistics the
    weights were trained with; a resumed run's own); with one data root, the stats stored with
    it, else computed from its training frames and stored there (or in the run folder when the
    data is read-only); with several roots, the stats of their pooled training frames, stored in
    the run folder (they describe no single root).
    """
    norm, msg = None, ""
    if ctx.is_main:
        if fixed is not None:
            norm, msg = fixed[0], f"normalisation: {fixed[1]}"
        else:
            home = cfg.data[0] if len(cfg.data) == 1 else cfg.out
            norm = load_stats(home)
            if norm is not None:
                msg = f"normalisation: {stats_path(home)}"
            else:
                paths = [p for s in train_seqs for p in s.image_paths]
                stride = max(1, math.ceil(len(paths) / _STATS_MAX_FRAMES))
                norm, frames, pixels = compute_stats(paths[::stride], workers=max(1, cfg.workers))
                try:
                    where = save_stats(home, norm, frames, pixels, frame_stride=stride, sequences=len(train_seqs))
                except OSError:
                    where = save_stats(cfg.out, norm, frames, pixels, frame_stride=stride, sequences=len(train_seqs))
                msg = (f"normalisation: no stats stored with the data; computed from {frames} training frames"
                       f"{f' of {len(cfg.data)} roots' if len(cfg.data) > 1 else ''} -> {where}")
        _log(ctx, msg)
    return dd.broadcast_object(ctx, norm)


def _training_sequences(roots: tuple[Path, ...]) -> list:
    """The trajectories of every training root; with several roots each name gets its root's
    folder name in front (``train/ci_small/sunny/trajectory_0000``), made unique by position
    when two roots share a folder name."""
    if len(roots) == 1:
        return discover_sequences(roots[0])
    seqs, used = [], set()
    for i, root in enumerate(roots):
        label = root.name or str(i)
        if label in used:
            label = f"{label}#{i + 1}"
        used.add(label)
        seqs += [dataclasses.replace(s, name=f"{label}/{s.name}") for s in discover_sequences(root)]
    return seqs


def _build_data(cfg: TrainConfig, ctx: dd.DistContext, preset, fixed_norm: tuple | None = None):
    train_seqs = _training_sequences(cfg.data)
    if cfg.val is not None:
        val_seqs, split_note = discover_sequences(cfg.val), f"validation data: {cfg.val}"
    else:
        train_seqs, val_seqs, split_note = split_validation(train_seqs, cfg.val_fraction)
    _log(ctx, split_note)
    norm = _normalization(cfg, ctx, train_seqs, fixed_norm)
    cache = FrameCache(cfg.cache_dir or cfg.out / "cache", preset.image_width_px, preset.image_height_px,
                       workers=max(1, cfg.workers))
    if ctx.is_main:
        for s in train_seqs + val_seqs:
            cache.ensure(s, progress=cfg.progress)
    dd.barrier(ctx)
    augment = AugmentConfig() if cfg.augment else None
    lengths = (cfg.min_segment_frames, cfg.max_segment_frames)
    motion = cfg.motion_augment()
    heights = {"train": None, "val": None}
    if cfg.translation_target == "ground-height":
        for key, seqs in (("train", train_seqs), ("val", val_seqs)):
            heights[key] = dd.broadcast_object(ctx, ground_heights_for(seqs, show_progress=cfg.progress)
                                               if ctx.is_main else None)
    train_ds = SegmentDataset(train_seqs, cache, norm, cfg.seed, augment, *lengths, motion_augment=motion,
                              heights_m=heights["train"])
    val_ds = SegmentDataset(val_seqs, cache, norm, cfg.seed + 1, None, *lengths, heights_m=heights["val"])
    if len(train_ds) == 0 or len(val_ds) == 0:
        raise ConfigError(f"no segments of {cfg.min_segment_frames}+ frames in the "
                          f"{'training' if len(train_ds) == 0 else 'validation'} data")
    data_info = {"train_sequences": [s.name for s in train_seqs], "val_sequences": [s.name for s in val_seqs],
                 "split": split_note, "train_segments": len(train_ds), "val_segments": len(val_ds),
                 "translation_target": cfg.translation_target,
                 "motion_augment": {"reverse_probability": motion.reverse_probability,
                                    "static_probability": motion.static_probability, "max_stride": motion.max_stride}}
    return train_ds, val_ds, norm, data_info


def _checkpoint_normalization(path: Path) -> Normalization | None:
    """The normalisation a simvo checkpoint was trained with; None for public weights (FlowNetS,
    DeepVO-pytorch), which carry none."""
    try:
        doc = read_checkpoint(path)
    except FormatError:  # public weights: load_pretrained has read them already
        from simvo.models.weights import read_checkpoint as read_any

        doc = read_any(path)  # a FlowNetPytorch-layout file: simvo's flow pretraining stores its normalisation
        return Normalization.from_dict(doc["normalization"]) if isinstance(doc.get("normalization"), dict) else None
    return Normalization.from_dict(doc["normalization"])


def _loader(ds, sampler, cfg: TrainConfig, ctx: dd.DistContext):
    return torch.utils.data.DataLoader(
        ds, batch_sampler=sampler, num_workers=cfg.workers, persistent_workers=cfg.workers > 0,
        pin_memory=ctx.device.type == "cuda", generator=torch.Generator().manual_seed(cfg.seed))


#: What ``last.pt`` must hold to be resumed (an exported checkpoint has no optimiser or RNG state).
_RESUME_KEYS = ("optimizer_state", "rng_states", "epoch", "best_val_loss", "best_epoch", "epochs_without_improvement")


def _check_resume(cfg: TrainConfig, ckpt: dict, path: Path) -> None:
    missing = [k for k in _RESUME_KEYS if k not in ckpt]
    if missing:
        raise ConfigError(f"--resume: {path} cannot be resumed (it lacks {', '.join(missing)}: an exported model, "
                          "not a training run's last.pt); start from its weights with --init instead")
    saved = ckpt.get("train_config", {})
    now = cfg.to_dict()
    diff = [f"{k}: {saved.get(k)!r} -> {now[k]!r}" for k in _RESUME_FIXED if k in saved and saved[k] != now[k]]
    if diff:
        raise ConfigError(f"--resume: {path} was trained with other settings ({'; '.join(diff)})")


def _run_epoch(model, loader, optimizer, ctx, cfg, epoch, train: bool) -> tuple[float, int]:
    """Mean per-segment loss (eq. 3) over the epoch, and the number of segments, over all ranks."""
    total, count = 0.0, 0
    desc = f"epoch {epoch + 1}/{cfg.epochs} {'train' if train else 'val'}"
    from tqdm import tqdm

    bar = tqdm(loader, desc=desc, unit="batch", leave=False, disable=not (cfg.progress and ctx.is_main))
    for frames, targets in bar:
        frames = frames.to(ctx.device, non_blocking=True)
        targets = targets.to(ctx.device, non_blocking=True)
        if train:
            n_global = dd.all_reduce_sum(ctx, frames.shape[0])[0] if ctx.distributed else frames.shape[0]
            per_segment = segment_losses(model(frames), targets)
            # DDP averages gradients over ranks: scale so the step is that of the global batch mean.
            loss = per_segment.sum() * (ctx.world_size / n_global)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
        else:
            with torch.no_grad():
                per_segment = segment_losses(model(frames), targets)
        total += float(per_segment.detach().sum())
        count += int(frames.shape[0])
        bar.set_postfix(loss=f"{total / max(count, 1):.4g}")
    total, count = dd.all_reduce_sum(ctx, total, count)
    return total / max(count, 1.0), int(count)


def train(cfg: TrainConfig) -> TrainResult:
    """Train (or resume) a model as configured; returns how the run ended. See the module docstring."""
    ctx = dd.init_distributed(cfg.device)
    try:
        result = _train(cfg, ctx)
        # every rank done (rank 0 writes the last checkpoint alone) before any tears the group down:
        # once in a clean-clone CI run, rank 1 aborted in its teardown while rank 0 was still writing
        # ("terminate called without an active exception", gloo). Only on success: after an error the
        # other rank may never arrive, and the launcher stops both.
        dd.barrier(ctx)
        return result
    finally:
        dd.shutdown(ctx)


def _claim_outputs(cfg: TrainConfig, resumable: bool) -> None:
    """The output policy for the run folder and a --cache-dir elsewhere (:func:`claim_run_outputs`)."""
    claim_run_outputs(cfg.out, cfg.cache_dir, [*cfg.data, cfg.val, cfg.init], preset=cfg.preset,
                      overwrite=cfg.overwrite, resumable=resumable, files=RUN_FILES)


def claim_run_outputs(out: Path, cache: Path | None, inputs, *, preset, overwrite: bool, resumable: bool,
                      files=RUN_FILES) -> None:
    """The output policy of a training run (VO or flow), before anything is written: a new, empty or
    simvo run folder (a folder with a resumable ``last.pt`` counts as one: runs of simvo versions
    before the marker), never an input (``inputs``, and ``preset`` when it is a YAML file); a
    ``cache`` folder outside ``out`` alike; then mark them (``files``: what the run writes)."""
    from simvo.io.output_policy import check_output, claim_folder

    inputs = [*inputs, Path(preset) if str(preset).endswith((".yaml", ".yml")) else None]
    if not resumable:
        check = check_output(out, kind=RUN_KIND, folder=True, inputs=inputs, overwrite=overwrite)
        if check.note and check.replaces and overwrite:
            print(check.note, flush=True)
    else:
        check_output(out, kind=RUN_KIND, folder=True, inputs=inputs, overwrite=True)  # the inputs rule
    elsewhere = cache is not None and not (cache.resolve() == out.resolve() / "cache")
    if elsewhere:
        check_output(cache, kind=CACHE_KIND, folder=True, inputs=inputs, overwrite=overwrite, what="--cache-dir")
    with os_errors(f"--out {out}"):
        claim_folder(out, RUN_KIND, files=files, trees=RUN_TREES)
    if elsewhere:
        with os_errors(f"--cache-dir {cache}"):
            claim_folder(cache, CACHE_KIND, trees=(".",))


def _check_finite_weights(model: torch.nn.Module, what: str) -> None:
    """Refuse weights that hold NaN or infinity (training from them gives non-finite losses)."""
    bad = [name for name, t in model.state_dict().items() if t.is_floating_point() and not bool(torch.isfinite(t).all())]
    if bad:
        more = f" and {len(bad) - 1} more" if len(bad) > 1 else ""
        raise ConfigError(f"{what}: the weights hold non-finite values (NaN or infinity) in {bad[0]}{more}; "
                          "refusing to train from them")


def _train(cfg: TrainConfig, ctx: dd.DistContext) -> TrainResult:
    out = cfg.out
    last_path, best_path = out / LAST, out / BEST
    ckpt = None
    if cfg.resume and last_path.is_file():
        ckpt = read_checkpoint(last_path)
        _check_resume(cfg, ckpt, last_path)
    elif cfg.resume:
        _log(ctx, f"--resume: no {last_path} yet, starting a new run")
    elif last_path.is_file():
        raise ConfigError(f"{out} already holds a run ({LAST}); pass --resume to continue it or choose another --out")
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} is a file; give a run folder")
    if ctx.is_main:
        _claim_outputs(cfg, resumable=ckpt is not None)
        remove_stale_temps(out)  # checkpoints half-saved by a killed run

    preset = load_preset(cfg.preset)
    torch.manual_seed(cfg.seed)
    model: VOModel = build_model(cfg.model, preset)
    fixed_norm = None  # (normalisation, where from) that the weights already depend on
    if cfg.init is not None and ckpt is None:
        report = load_pretrained(model, cfg.init)
        _check_finite_weights(model, f"--init {cfg.init}")
        _log(ctx, "--init " + report.summary())
        init_norm = _checkpoint_normalization(cfg.init)
        fixed_norm = None if init_norm is None else (init_norm, f"the --init checkpoint's ({cfg.init})")
    elif ckpt is not None:
        fixed_norm = (Normalization.from_dict(ckpt["normalization"]), f"the resumed run's ({last_path})")
    if cfg.freeze_encoder:
        model.freeze_encoder()
    model.to(ctx.device)
    params = [p for p in model.parameters() if p.requires_grad]
    optimizer = OPTIMIZERS[cfg.optimizer](params, lr=cfg.lr)

    train_ds, val_ds, norm, data_info = _build_data(cfg, ctx, preset, fixed_norm)
    history: list[dict] = []
    start_epoch, best_val, best_epoch, stale = 0, math.inf, 0, 0
    if ckpt is not None:
        model.load_state_dict(ckpt["model_state"])
        optimizer.load_state_dict(ckpt["optimizer_state"])
        for group in optimizer.param_groups:
            group["lr"] = cfg.lr
        start_epoch, history = int(ckpt["epoch"]), list(ckpt.get("history", []))
        best_val, best_epoch = float(ckpt["best_val_loss"]), int(ckpt["best_epoch"])
        stale = int(ckpt["epochs_without_improvement"])
        torch.set_rng_state(ckpt["rng_states"]["torch"])
        _log(ctx, f"resuming {last_path} after epoch {start_epoch} (best val {best_val:.5g} at epoch {best_epoch})")

    net = model
    if ctx.distributed:
        net = torch.nn.parallel.DistributedDataParallel(
            model, device_ids=[ctx.device.index] if ctx.device.type == "cuda" else None)
    train_sampler = LengthGroupedBatchSampler(train_ds.lengths, cfg.batch_size, cfg.seed, shuffle=True,
                                              rank=ctx.rank, world_size=ctx.world_size)
    val_sampler = LengthGroupedBatchSampler(val_ds.lengths, cfg.batch_size, cfg.seed, shuffle=False,
                                            rank=ctx.rank, world_size=ctx.world_size, shard_batches=True)
    train_loader, val_loader = _loader(train_ds, train_sampler, cfg, ctx), _loader(val_ds, val_sampler, cfg, ctx)
    _log(ctx, f"{cfg.model} ({preset.name}, {preset.image_width_px}x{preset.image_height_px}, "
              f"{model.num_parameters(trainable_only=True):,} trainable parameters) on {ctx.device}"
              f"{f' x {ctx.world_size} processes ({ctx.backend})' if ctx.distributed else ''}: "
              f"{len(train_ds)} training / {len(val_ds)} validation segments")

    stopped_early = stale >= cfg.patience
    for epoch in range(start_epoch, cfg.epochs):
        if stale >= cfg.patience:
            stopped_early = True
            break
        torch.manual_seed(_epoch_seed(cfg.seed, epoch, ctx.rank))
        train_sampler.set_epoch(epoch)
        t0 = time.perf_counter()
        net.train()
        train_loss, n_train = _run_epoch(net, train_loader, optimizer, ctx, cfg, epoch, train=True)
        t_train = time.perf_counter() - t0
        model.eval()
        val_loss, _ = _run_epoch(model, val_loader, None, ctx, cfg, epoch, train=False)
        if not (math.isfinite(train_loss) and math.isfinite(val_loss)):
            kept = (f"the last good checkpoint is {last_path} (epoch {start_epoch if not history else history[-1]['epoch']})"
                    if last_path.is_file() else "no checkpoint was written")
            raise TrainingDiverged(f"epoch {epoch + 1}: the {'training' if not math.isfinite(train_loss) else 'validation'}"
                                   f" loss is not finite ({train_loss if not math.isfinite(train_loss) else val_loss}) "
                                   f"at --lr {cfg.lr:g}; training stopped, {kept} - lower --lr")
        improved = val_loss < best_val
        if improved:
            best_val, best_epoch, stale = val_loss, epoch + 1, 0
        else:
            stale += 1
        history.append({"epoch": epoch + 1, "train_loss": train_loss, "val_loss": val_loss, "best_val_loss": best_val,
                        "epochs_without_improvement": stale, "lr": cfg.lr,
                        "epoch_time_s": time.perf_counter() - t0, "train_segments_per_s": n_train / max(t_train, 1e-9)})
        if ctx.is_main:
            payload = {
                "simvo_version": __version__, "model_kind": cfg.model, "preset": preset.to_dict(),
                "model_state": model.state_dict(), "optimizer_state": optimizer.state_dict(),
                "epoch": epoch + 1, "best_val_loss": best_val, "best_epoch": best_epoch,
                "epochs_without_improvement": stale, "normalization": norm.to_dict(),
                "train_config": cfg.to_dict(), "data": data_info, "history": history,
                "world_size": ctx.world_size,
                "rng_states": {"torch": torch.get_rng_state(),
                               "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else []},
            }
            if improved:
                save_checkpoint(best_path, payload)
            save_checkpoint(last_path, payload)
            write_log_csv(out / "log.csv", history)
            plot_loss_curve(out / "loss_curve.png", history, title=f"{cfg.model} / {preset.name}")
            _log(ctx, f"epoch {epoch + 1}/{cfg.epochs}: train {train_loss:.5g}  val {val_loss:.5g}"
                      f"{'  (best)' if improved else f'  (best {best_val:.5g} at {best_epoch}, {stale}/{cfg.patience})'}")
    if stale >= cfg.patience:
        stopped_early = True
        _log(ctx, f"early stop: {stale} epochs without improvement; best val {best_val:.5g} at epoch {best_epoch}")
    return TrainResult(out, len(history), best_val, best_epoch, stopped_early, history)
