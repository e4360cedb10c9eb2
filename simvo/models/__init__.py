"""The VO networks: SelfAttentionVO (the paper's) and DeepVO (its benchmark), built from presets.

``build_model("selfattention", "paper")`` gives the paper's network; every model maps
(B, N, 3, H, W) normalised frames to (B, N-1, 6) relative motions and exposes
``encode_pairs`` / ``head`` for feature caching.

Layer 1 of the package (README "Layout"): imports only its own layer and the foundation (geometry,
trajectory, errors, config, resources, rates); `tests/test_layers.py` checks it.
"""

from __future__ import annotations

from simvo.errors import ConfigError
from simvo.models.base import POSE6_NAMES, VOModel
from simvo.models.deepvo import DeepVO
from simvo.models.presets import MODEL_KINDS, ModelKind, ModelPreset, check_model_size, load_preset
from simvo.models.selfattention_vo import SelfAttentionVO

_CLASSES: dict[str, type[VOModel]] = {"selfattention": SelfAttentionVO, "deepvo": DeepVO}


def build_model(kind: ModelKind | str, preset: str | ModelPreset = "small") -> VOModel:
    """A freshly initialised model of ``kind`` ("selfattention" or "deepvo") for a preset name, path or object.

    Initialisation draws from torch's global generator: call ``torch.manual_seed`` first for
    reproducible weights (the trainer does). Build under ``torch.device("meta")`` to inspect
    the paper model without allocating its ~1.2 GB of weights.
    """
    if kind not in _CLASSES:
        raise ConfigError(f"unknown model {kind!r}; choose one of {', '.join(MODEL_KINDS)}")
    preset = load_preset(preset)
    check_model_size(preset)
    return _CLASSES[kind](preset)


__all__ = ["POSE6_NAMES", "MODEL_KINDS", "DeepVO", "ModelKind", "ModelPreset", "SelfAttentionVO", "VOModel",
           "build_model", "load_preset"]
