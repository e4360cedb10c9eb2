"""FlowNetS pretraining on simvo's exact optical flow (``simvo train --task flow``, issue 23).

The FlowNet paper's recipe at simvo's sizes: FlowNetS (:class:`simvo.models.flownet.FlowNetS`,
the preset's channel multiplier and input size) trained with the multi-scale EPE loss
(:func:`simvo.models.flownet.multiscale_epe`, FlowNetPytorch's weights 0.005 ... 0.32) on frame
pairs whose exact flow the loader derives from range depth and the ground-truth poses
(:mod:`simvo.data.flow_pairs`: sky, out-of-frame and occluded pixels masked; frame skipping, time
reversal, static pairs, mirroring and photometric augmentation). Optimiser: Adam (FlowNet's),
the encoder's dropout off (FlowNet has none).

Every epoch: the full-resolution EPE (flow2 upsampled, FlowNet's evaluation) on the validation
pairs (consecutive, unaugmented), then ``RUNDIR/last.pt`` (the training state: resumable with
``--resume``; a run resumed from it ends with the weights of an unbroken run), ``RUNDIR/best.pt``
when the validation EPE improved, ``RUNDIR/flownets_bn.pth.tar`` (the best weights in
FlowNetPytorch's file layout: ``{"arch": "flownets_bn", "state_dict", "div_flow", "epoch",
"best_EPE"}`` plus simvo's ``normalization`` and ``simvo_flow`` entries), ``log.csv`` and
``epe_curve.png``. ``flownets_bn.pth.tar`` is what ``simvo train --init`` and
:func:`simvo.models.weights.load_flownet_encoder` take, exactly as a user's real
``flownets_bn_EPE2.459.pth.tar``; :func:`load_flownets` reads either back into a FlowNetS.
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
from simvo.data import FrameCache, Normalization, compute_stats, load_stats
from simvo.data.flow_pairs import EpochItems, FlowAugmentConfig, FlowPairDataset, FlowSequence, discover_flow_sequences
from simvo.errors import ConfigError, FormatError
from simvo.io.atomic import atomic_path, remove_stale_temps
from simvo.training.trainer import TrainingDiverged, _check_finite_weights, data_roots
from simvo.models import load_preset
from simvo.models.flownet import CONV_NAMES, MULTISCALE_WEIGHTS, FlowNetS, multiscale_epe

LAST, BEST, EXPORT = "last.pt", "best.pt", "flownets_bn.pth.tar"
RUN_FORMAT = "simvo-flow-run"
#: Options that must not change when a run is resumed.
_RESUME_FIXED = ("preset", "seed", "batch_size", "div_flow", "max_stride", "reverse_probability",
                 "static_probability", "flip_probability", "augment")
_STATS_MAX_FRAMES = 2000


@dataclass
class FlowTrainConfig:
    """Options of ``simvo train --task flow``; paths may be str or Path.

    Attributes:
        data: training roots (Mid-Air folders with ``color_left`` + ``depth``), pooled.
        val: validation root; None: every 5th trajectory by name of ``data``.
        preset: the model preset whose input size and channel multiplier the FlowNetS takes.
        div_flow: outputs are flow / div_flow (FlowNetPytorch: 20; sub-pixel flows here: 1).
        val_pair_stride: every N-th consecutive pair of the validation trajectories is scored.
        max_pairs_per_epoch: an epoch is this many training pairs drawn from all (None: every pair).
        init: start from the weights of a FlowNetPytorch-layout FlowNetS file (ours, e.g. trained at
            another input size, or a real ``flownets_bn``); the widths must match the preset's.
    """

    data: tuple[Path, ...] = (Path("data"),)
    out: Path = Path("runs/flow")
    val: Path | None = None
    preset: str = "small"
    epochs: int = 20
    batch_size: int = 8
    lr: float = 0.0005
    seed: int = 0
    resume: bool = False
    div_flow: float = 1.0
    augment: bool = True
    max_stride: int = 3
    reverse_probability: float = 0.5
    static_probability: float = 0.05
    flip_probability: float = 0.5
    val_pair_stride: int = 4
    max_pairs_per_epoch: int | None = None
    init: Path | None = None
    workers: int = 0
    cache_dir: Path | None = None
    progress: bool = True
    #: use an existing --out / --cache-dir folder that simvo did not write (never an input)
    overwrite: bool = False

    def __post_init__(self) -> None:
        self.data = data_roots(self.data)
        for key in ("out", "val", "cache_dir", "init"):
            v = getattr(self, key)
            if v is not None:
                setattr(self, key, Path(v))
        for key in ("epochs", "batch_size", "max_stride", "val_pair_stride"):
            if int(getattr(self, key)) < 1:
                raise ConfigError(f"--{key.replace('_', '-')} must be >= 1, got {getattr(self, key)}")
        if not (self.lr > 0 and math.isfinite(self.lr)) or not (self.div_flow > 0 and math.isfinite(self.div_flow)):
            raise ConfigError(f"--lr and div_flow must be positive numbers, got {self.lr}, {self.div_flow}")
        from simvo.training.trainer import MAX_LR

        if self.lr > MAX_LR:
            raise ConfigError(f"--lr {self.lr:g} is above the limit of {MAX_LR:g} (FlowNet: 1e-4 to 1e-3)")
        try:
            self.augment_config()
        except ValueError as e:
            raise ConfigError(f"flow augmentation: {e}") from None

    def augment_config(self) -> FlowAugmentConfig | None:
        if not self.augment:
            return None
        return FlowAugmentConfig(max_stride=self.max_stride, reverse_probability=self.reverse_probability,
                                 static_probability=self.static_probability, flip_probability=self.flip_probability)

    def to_dict(self) -> dict:
        d = {k: (str(v) if isinstance(v, Path) else v) for k, v in dataclasses.asdict(self).items()}
        d["data"] = [str(r) for r in self.data]
        return d


@dataclass
class FlowTrainResult:
    run_dir: Path
    epochs_completed: int
    best_val_epe: float
    best_epoch: int
    history: list[dict] = field(default_factory=list)


def _sequences(cfg: FlowTrainConfig) -> tuple[list[FlowSequence], list[FlowSequence], str]:
    train = [s for r in cfg.data for s in discover_flow_sequences(r)]
    if cfg.val is not None:
        return train, discover_flow_sequences(cfg.val), f"validation data: {cfg.val}"
    if len(train) < 2:
        raise ConfigError("flow training needs --val or at least 2 trajectories with depth (one is held out)")
    val = [s for i, s in enumerate(train) if i % 5 == 4] or [train[-1]]
    names = {s.name for s in val}
    return ([s for s in train if s.name not in names], val,
            f"no --val given: validating on {len(val)} of {len(train)} trajectories (one in 5 by name)")


def _normalization(cfg: FlowTrainConfig, train: list[FlowSequence], ckpt: dict | None) -> tuple[Normalization, str]:
    """The resumed run's, else the stats stored with the (single) data root, else computed (stored in the run)."""
    if ckpt is not None:
        return Normalization.from_dict(ckpt["normalization"]), "the resumed run's"
    if len(cfg.data) == 1:
        norm = load_stats(cfg.data[0])
        if norm is not None:
            return norm, f"{cfg.data[0]}/simvo_stats.json"
    paths = [p for s in train for p in s.frames.image_paths]
    stride = max(1, math.ceil(len(paths) / _STATS_MAX_FRAMES))
    norm, frames, _ = compute_stats(paths[::stride])
    return norm, f"computed from {frames} training frames"


def flownets_payload(model: FlowNetS, norm: Normalization, preset_dict: dict, epoch: int, best_epe: float) -> dict:
    """The FlowNetPytorch-layout file's content (module docstring): CPU tensors, plain values."""
    return {"arch": "flownets_bn", "state_dict": {k: v.detach().cpu().clone() for k, v in model.state_dict().items()},
            "div_flow": float(model.div_flow), "epoch": int(epoch), "best_EPE": float(best_epe),
            "normalization": norm.to_dict(),
            "simvo_flow": {"simvo_version": __version__, "channel_multiplier": model.channel_multiplier,
                           "preset": preset_dict}}


def _save(path: Path, payload: dict) -> None:
    with atomic_path(path) as tmp:
        torch.save(payload, tmp)


def load_flownets(path, div_flow: float | None = None) -> tuple[FlowNetS, dict]:
    """A FlowNetS with the weights of a FlowNetPytorch-layout file (ours or a real ``flownets_bn``).

    The channel multiplier is read from ``conv1.0.weight`` (64 output channels = 1.0); ``div_flow`` from
    the file, else ``div_flow``, else FlowNetPytorch's 20. Returns ``(model in eval mode, file dict)``.

    Raises:
        FormatError: unreadable file, no FlowNetS decoder in it, or tensors that do not fit.
    """
    from simvo.models.weights import read_checkpoint

    doc = read_checkpoint(path)
    state = doc.get("state_dict", doc)
    if isinstance(state, dict):
        state = {k[len("module."):] if isinstance(k, str) and k.startswith("module.") else k: v for k, v in state.items()}
    if not isinstance(state, dict) or "conv1.0.weight" not in state:
        raise FormatError(f"{path}: not a FlowNetS file (no state_dict with conv1.0.weight)")
    if "predict_flow2.weight" not in state:
        raise FormatError(f"{path}: holds a FlowNetS encoder but no flow decoder (predict_flow2); it cannot give flow")
    mult = state["conv1.0.weight"].shape[0] / 64.0
    df = float(doc.get("div_flow", div_flow if div_flow is not None else 20.0))
    model = FlowNetS(mult, div_flow=df)
    try:
        model.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        raise FormatError(f"{path}: FlowNetS tensors do not fit ({str(exc).splitlines()[0][:160]})") from None
    return model.eval(), doc


def validation_epe(model: FlowNetS, ds: FlowPairDataset, batch_size: int = 32) -> float:
    """Mean end-point error (input pixels) over the valid pixels of every pair of ``ds`` (unaugmented)."""
    loader = torch.utils.data.DataLoader(ds, batch_size=batch_size, shuffle=False, num_workers=0)
    model.eval()
    total, count = 0.0, 0
    with torch.no_grad():
        for pair, flow, valid in loader:
            pred = model.full_resolution_flow(pair)
            epe = torch.linalg.vector_norm(pred - flow, dim=1)
            total += float(epe[valid].sum())
            count += int(valid.sum())
    return total / max(count, 1)


def _plot(path: Path, history: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5))
    ep = [h["epoch"] for h in history]
    ax.plot(ep, [h["val_epe_px"] for h in history], "o-", label="validation EPE (px)")
    ax2 = ax.twinx()
    ax2.plot(ep, [h["train_loss"] for h in history], "s--", color="tab:orange", label="training loss (multi-scale)")
    ax.set_xlabel("epoch")
    ax.set_ylabel("EPE (px)")
    ax2.set_ylabel("multi-scale EPE loss")
    fig.legend(loc="upper right")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=100)
    plt.close(fig)


def _write_csv(path: Path, history: list[dict]) -> None:
    from simvo.io.atomic import atomic_write_text

    cols = list(history[0])
    atomic_write_text(path, ",".join(cols) + "\n" + "".join(",".join(str(h[c]) for c in cols) + "\n" for h in history))


RUN_FILES = (LAST, BEST, EXPORT, "log.csv", "epe_curve.png", "simvo_stats.json")


def _claim_outputs(cfg: FlowTrainConfig, resumable: bool) -> None:
    """The output policy of ``simvo train`` (:func:`simvo.training.trainer.claim_run_outputs`) for a flow run."""
    from simvo.training.trainer import claim_run_outputs

    claim_run_outputs(cfg.out, cfg.cache_dir, [*cfg.data, cfg.val, cfg.init], preset=cfg.preset,
                      overwrite=cfg.overwrite, resumable=resumable, files=RUN_FILES)


def train_flow(cfg: FlowTrainConfig) -> FlowTrainResult:
    """Train (or resume) FlowNetS as configured (module docstring); returns how the run ended."""
    out = cfg.out
    last_path = out / LAST
    ckpt = None
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} is a file; give a run folder")
    if cfg.resume and last_path.is_file():
        ckpt = torch.load(last_path, map_location="cpu", weights_only=True)
        if not isinstance(ckpt, dict) or ckpt.get("format") != RUN_FORMAT:
            raise ConfigError(f"--resume: {last_path} is not a flow training run (simvo train --task flow)")
        saved = ckpt.get("train_config", {})
        now = cfg.to_dict()
        diff = [f"{k}: {saved.get(k)!r} -> {now[k]!r}" for k in _RESUME_FIXED if k in saved and saved[k] != now[k]]
        if diff:
            raise ConfigError(f"--resume: {last_path} was trained with other settings ({'; '.join(diff)})")
    elif cfg.resume:
        print(f"--resume: no {last_path} yet, starting a new run", flush=True)
    elif last_path.is_file():
        raise ConfigError(f"{out} already holds a run ({LAST}); pass --resume to continue it or choose another --out")
    preset = load_preset(cfg.preset)
    train_seqs, val_seqs, note = _sequences(cfg)  # one-line FormatError when there is no depth
    _claim_outputs(cfg, resumable=ckpt is not None)
    remove_stale_temps(out)
    print(note, flush=True)
    norm, where = _normalization(cfg, train_seqs, ckpt)
    print(f"normalisation: {where}", flush=True)
    w_px, h_px = preset.image_width_px, preset.image_height_px
    cache = FrameCache(cfg.cache_dir or out / "cache", w_px, h_px)
    for s in train_seqs + val_seqs:
        cache.ensure(s.frames, progress=cfg.progress)
    train_ds = FlowPairDataset(train_seqs, cache, norm, cfg.seed, cfg.augment_config())
    val_ds = FlowPairDataset(val_seqs, cache, norm, cfg.seed + 1, None, pair_stride=cfg.val_pair_stride)

    torch.manual_seed(cfg.seed)
    model = FlowNetS(preset.channel_multiplier, div_flow=cfg.div_flow)
    if cfg.init is not None and ckpt is None:
        init_model, _ = load_flownets(cfg.init, div_flow=cfg.div_flow)
        if init_model.channel_multiplier != model.channel_multiplier:
            raise ConfigError(f"--init {cfg.init}: FlowNetS x{init_model.channel_multiplier:g}, but the preset's widths "
                              f"are x{model.channel_multiplier:g}")
        _check_finite_weights(init_model, f"--init {cfg.init}")
        model.load_state_dict(init_model.state_dict())
        # the outputs are flow / div_flow: the run keeps the file's scale (a real flownets_bn: 20)
        model.div_flow = cfg.div_flow = init_model.div_flow
        print(f"--init: FlowNetS weights from {cfg.init} (div_flow {model.div_flow:g})", flush=True)
    optimizer = torch.optim.Adam(model.parameters(), lr=cfg.lr, betas=(0.9, 0.999))
    history: list[dict] = []
    start, best_epe, best_epoch = 0, math.inf, 0
    if ckpt is not None:
        model.load_state_dict(ckpt["state_dict"])
        optimizer.load_state_dict(ckpt["optimizer_state"])
        for g in optimizer.param_groups:
            g["lr"] = cfg.lr
        start, history = int(ckpt["epoch"]), list(ckpt["history"])
        best_epe, best_epoch = float(ckpt["best_EPE"]), int(ckpt["best_epoch"])
        print(f"resuming {last_path} after epoch {start} (best validation EPE {best_epe:.4f} px at epoch {best_epoch})",
              flush=True)
    n_params = sum(p.numel() for p in model.parameters())
    print(f"FlowNetS x{preset.channel_multiplier:g} ({n_params:,} parameters) at {w_px}x{h_px}: {len(train_ds)} training "
          f"pairs, {len(val_ds)} validation pairs; Adam lr {cfg.lr:g}, batch {cfg.batch_size}", flush=True)
    sampler = EpochItems(len(train_ds), cfg.seed)
    from tqdm import tqdm

    for epoch in range(start, cfg.epochs):
        torch.manual_seed(int(np.random.SeedSequence([cfg.seed, epoch]).generate_state(1)[0]))
        sampler.set_epoch(epoch)
        items = list(sampler)[: cfg.max_pairs_per_epoch or None]
        batches = [items[i:i + cfg.batch_size] for i in range(0, len(items), cfg.batch_size)]
        if len(batches) > 1 and len(batches[-1]) < cfg.batch_size:
            batches.pop()  # a short last batch (one pair: BatchNorm of conv6's 1 x 1 cell cannot train on it)
        loader = torch.utils.data.DataLoader(train_ds, batch_sampler=batches, num_workers=cfg.workers)
        model.train()
        t0, total, n = time.perf_counter(), 0.0, 0
        bar = tqdm(loader, desc=f"epoch {epoch + 1}/{cfg.epochs} flow", unit="batch", leave=False, disable=not cfg.progress)
        for pair, flow, valid in bar:
            loss = multiscale_epe(model(pair), flow, valid, cfg.div_flow, MULTISCALE_WEIGHTS)
            if not bool(torch.isfinite(loss)):
                kept = f"; the last good checkpoint is {last_path}" if last_path.is_file() else ""
                raise TrainingDiverged(f"epoch {epoch + 1}: the flow loss became non-finite ({float(loss)}) at "
                                       f"lr {cfg.lr:g}; training stopped{kept} (try a lower --lr)")
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            total += float(loss.detach()) * pair.shape[0]
            n += pair.shape[0]
            bar.set_postfix(loss=f"{total / n:.4g}")
        t_train = time.perf_counter() - t0
        val_epe = validation_epe(model, val_ds)
        improved = val_epe < best_epe
        if improved:
            best_epe, best_epoch = val_epe, epoch + 1
        history.append({"epoch": epoch + 1, "train_loss": total / max(n, 1), "val_epe_px": val_epe,
                        "best_val_epe_px": best_epe, "train_pairs": n, "lr": cfg.lr,
                        "epoch_time_s": time.perf_counter() - t0, "train_pairs_per_s": n / max(t_train, 1e-9)})
        export = flownets_payload(model, norm, preset.to_dict(), epoch + 1, best_epe)
        state = {"format": RUN_FORMAT, **export, "optimizer_state": optimizer.state_dict(), "history": history,
                 "best_epoch": best_epoch, "train_config": cfg.to_dict(),
                 "data": {"train_sequences": [s.name for s in train_seqs], "val_sequences": [s.name for s in val_seqs]}}
        if improved:
            _save(out / BEST, state)
            _save(out / EXPORT, export)
        _save(last_path, state)
        _write_csv(out / "log.csv", history)
        _plot(out / "epe_curve.png", history)
        print(f"epoch {epoch + 1}/{cfg.epochs}: train loss {total / max(n, 1):.5g}  validation EPE {val_epe:.4f} px"
              f"{'  (best)' if improved else f'  (best {best_epe:.4f} at {best_epoch})'}  {time.perf_counter() - t0:.0f} s",
              flush=True)
    return FlowTrainResult(out, len(history), best_epe, best_epoch, history)


__all__ = ["FlowTrainConfig", "FlowTrainResult", "train_flow", "load_flownets", "flownets_payload", "validation_epe",
           "CONV_NAMES"]
