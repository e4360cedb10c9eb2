"""Training checkpoints: one torch file with everything needed to resume or to run the model.

Layout (a dict of plain types and tensors, loadable with ``torch.load(weights_only=True)``)::

    format: "simvo-checkpoint", version: 1, simvo_version
    model_kind: "selfattention" | "deepvo", preset: ModelPreset fields
    model_state, optimizer_state
    epoch (completed epochs), best_val_loss, best_epoch, epochs_without_improvement
    normalization: {mean_rgb, std_rgb}, train_config: {...}, data: {train/val sequence names}
    history: [per-epoch rows as in log.csv], rng_states: {torch, cuda}

Files are written to a temporary name and renamed (``os.replace``), so a killed run leaves
the previous checkpoint intact.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import torch

from simvo.data.normalization import Normalization
from simvo.errors import FormatError
from simvo.io.atomic import atomic_path
from simvo.models import VOModel, build_model
from simvo.models.presets import ModelPreset, preset_from_dict
from simvo.models.weights import read_checkpoint as _read_torch_dict

CHECKPOINT_FORMAT = "simvo-checkpoint"
CHECKPOINT_VERSION = 1
LAST = "last.pt"
BEST = "best.pt"


def save_checkpoint(path, payload: dict[str, Any]) -> Path:
    """Write ``payload`` (see the module docstring) to ``path`` atomically."""
    payload = {"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION, **payload}
    with atomic_path(Path(path)) as tmp:
        torch.save(payload, tmp)
    return Path(path)


def read_checkpoint(path) -> dict[str, Any]:
    """Load one of our checkpoints on the CPU (``weights_only=True``).

    Raises:
        FormatError: missing or unreadable file, or not a simvo checkpoint.
    """
    ckpt = _read_torch_dict(path)
    if ckpt.get("format") != CHECKPOINT_FORMAT:
        raise FormatError(f"{path}: not a simvo training checkpoint (public weights go through --init)")
    if int(ckpt.get("version", 0)) > CHECKPOINT_VERSION:
        raise FormatError(f"{path}: checkpoint version {ckpt.get('version')} is newer than this simvo reads")
    for key in ("model_kind", "preset", "model_state", "normalization"):
        if key not in ckpt:
            raise FormatError(f"{path}: checkpoint lacks '{key}'")
    return ckpt


@dataclass(frozen=True)
class CheckpointMeta:
    """What evaluation and streaming need besides the weights.

    Attributes:
        path: the checkpoint file.
        model_kind: "selfattention" or "deepvo".
        preset: the model preset (input size ``preset.input_size_wh``).
        normalization: per-channel stats the model was trained with.
        epoch: completed training epochs.
        best_val_loss, best_epoch: validation loss (eq. 3) of the best epoch so far.
        train_config: the training options, as saved.
    """

    path: Path
    model_kind: str
    preset: ModelPreset
    normalization: Normalization
    epoch: int
    best_val_loss: float | None
    best_epoch: int | None
    train_config: dict

    @property
    def translation_target(self) -> str:
        """What its translation means: ``"metric"`` (metres) or ``"ground-height"`` (over the earlier frame's
        height above the ground, times :data:`simvo.data.ground_heights.GROUND_HEIGHT_UNIT_M`)."""
        return _translation_target(self.train_config)


def checkpoint_translation_target(path) -> str:
    """``"metric"`` or ``"ground-height"``: what a checkpoint's translations mean (read without building the model)."""
    return _translation_target(read_checkpoint(path).get("train_config", {}))


def _translation_target(train_config) -> str:
    """A saved training config's translation target (checkpoints from before the option: metric)."""
    return str(dict(train_config or {}).get("translation_target", "metric"))


def load_model(path, device: str | torch.device = "cpu") -> tuple[VOModel, CheckpointMeta]:
    """Rebuild the model of a checkpoint, load its weights, put it in eval mode on ``device``."""
    ckpt = read_checkpoint(path)
    preset = preset_from_dict(dict(ckpt["preset"]), where=f"{path} preset")
    model = build_model(ckpt["model_kind"], preset)
    try:
        model.load_state_dict(ckpt["model_state"])
    except RuntimeError as exc:
        raise FormatError(f"{path}: weights do not fit a {ckpt['model_kind']} model of its preset ({str(exc)[:200]})") from None
    model.to(device).eval()
    meta = CheckpointMeta(Path(path), ckpt["model_kind"], preset, Normalization.from_dict(ckpt["normalization"]),
                          int(ckpt.get("epoch", 0)), ckpt.get("best_val_loss"), ckpt.get("best_epoch"),
                          dict(ckpt.get("train_config", {})))
    return model, meta


#: Keys a checkpoint keeps when exported for inference (no optimizer or RNG state: 1/3 the size).
_EXPORT_DROP = ("optimizer_state", "rng_states")


def export_checkpoint(src, dst) -> Path:
    """Write ``src`` without its optimizer and RNG state to ``dst`` (a model to ship, not to resume).

    Everything :func:`load_model` reads is kept, with the training config, data and history.
    """
    ckpt = read_checkpoint(src)
    return save_checkpoint(dst, {k: v for k, v in ckpt.items() if k not in _EXPORT_DROP + ("format", "version")})


@dataclass
class LoadedModel:
    """A checkpoint's model ready to run, with what the report states about it."""

    name: str
    model: object
    meta: object
    preprocess: Callable
    info: dict


def frame_preprocessor(meta: CheckpointMeta) -> Callable:
    """``rgb (H, W, 3) uint8 -> (3, h, w) float32`` tensor as the checkpoint was trained: resized to the
    preset's input size (area filter), then normalised with the checkpoint's statistics."""
    from simvo.data.transforms import resize_rgb

    w, h = meta.preset.input_size_wh
    norm = meta.normalization

    def preprocess(rgb):
        return norm.apply_uint8(resize_rgb(rgb, w, h))

    return preprocess


def load_models(checkpoints: Sequence, device) -> list[LoadedModel]:
    """Load every checkpoint (:func:`simvo.training.checkpoints.load_model`); names from the model class
    (SelfAttentionVO, DeepVO), made unique with the checkpoint name when two share one."""

    loaded = []
    for path in checkpoints:
        model, meta = load_model(path, device=device)
        w, h = meta.preset.input_size_wh
        norm = meta.normalization
        preprocess = frame_preprocessor(meta)

        info = {"checkpoint": str(path), "model_kind": meta.model_kind, "preset": meta.preset.name,
                "input_size": f"{w}x{h}", "epoch": meta.epoch, "num_parameters": int(model.num_parameters()),
                "normalization": norm.to_dict()}
        loaded.append(LoadedModel(type(model).__name__, model, meta, preprocess, info))
    counts: dict[str, int] = {}
    for lm in loaded:
        counts[lm.name] = counts.get(lm.name, 0) + 1
    seen: set[str] = set()
    for lm in loaded:
        if counts[lm.name] > 1:
            stem = Path(lm.info["checkpoint"]).stem
            parent = Path(lm.info["checkpoint"]).parent.name
            lm.name = f"{lm.name} ({parent}/{stem})" if parent else f"{lm.name} ({stem})"
        while lm.name in seen:
            lm.name += "'"
        seen.add(lm.name)
    return loaded
