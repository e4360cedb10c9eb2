"""Model presets: YAML files under ``model/presets/`` parsed, in this one place, into a dataclass.

A preset fixes everything about a network that is not learned: the input size, the encoder's
channel widths (as a multiplier of FlowNetS's), the recurrent and attention sizes and every
dropout. ``paper`` is the configuration of the paper (FACTS section 3); ``small`` is the same
code at CPU size. A preset name or a path to a YAML file is accepted wherever a preset is.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, get_args


from simvo.errors import ConfigError
from simvo.resources import data_dir

#: The two networks of the paper.
ModelKind = Literal["selfattention", "deepvo"]
MODEL_KINDS: tuple[str, ...] = get_args(ModelKind)

#: ``<repo>/model/presets`` (the folder this module's presets live in).
PRESET_DIR = data_dir("model") / "presets"


#: Upper bounds of a preset's sizes, so that a typo or a hostile checkpoint cannot ask for
#: gigabytes: input sides up to 2048 px (Mid-Air's native frames are 1024 px, KITTI's 1241 x 376;
#: the paper resizes to 608 x 184), 4096 LSTM units (the paper: 1000), 8 LSTM layers (2), 16
#: attention layers (3), 64 heads (8), a 4096-unit head (256).
MAX_SIZES: dict[str, int] = {
    "image_width_px": 2048, "image_height_px": 2048, "rnn_hidden_size": 4096, "rnn_num_layers": 8,
    "attention_layers": 16, "attention_heads": 64, "head_hidden_size": 4096,
}
#: At most this many weights (about 3x the paper's SelfAttentionVO, 341 M; 4 GB in float32, as much
#: again for the optimiser's state): checked by :func:`check_model_size` before a model is built.
MAX_PARAMETERS = 1_000_000_000


@dataclass(frozen=True)
class ModelPreset:
    """Hyper-parameters of SelfAttentionVO / DeepVO that are fixed before training.

    Attributes:
        name: preset name (``paper``, ``small`` or the YAML file's stem).
        image_width_px, image_height_px: network input size; frames are resized to it.
        channel_multiplier: FlowNetS conv widths (64 ... 1024) are multiplied by this and rounded.
        conv_dropout: Dropout probability after each conv block but the last.
        conv_last_dropout: Dropout probability after conv6.
        rnn_hidden_size: LSTM hidden units (per direction for the bidirectional SelfAttentionVO).
        rnn_num_layers: stacked LSTM layers.
        rnn_dropout: Dropout on the LSTM output.
        attention_layers, attention_heads: SelfAttentionVO's multi-head self-attention stack;
            the embedding is ``2 * rnn_hidden_size`` and must divide by the head count.
        attention_dropout: dropout on the attention weights (inside ``nn.MultiheadAttention``).
        between_dropout: Dropout applied (with LeakyReLU 0.1) after every attention layer.
        head_hidden_size: SelfAttentionVO's regression head ``Linear(2H, this) -> Linear(this, 6)``.
        attention_residual: add each attention block's output to its input (``x + block(x)``).
            Off in the paper's architecture (the authors' code has no residual). Measured here: without
            it the LSTM outputs are so small (about 0.05) that attention is uniform at initialisation,
            every time step gets the same output, and training stalls at the window's mean motion;
            the CPU ``small`` preset turns it on so the model can learn (a stated deviation).
    """

    name: str
    image_width_px: int
    image_height_px: int
    channel_multiplier: float = 1.0
    conv_dropout: float = 0.2
    conv_last_dropout: float = 0.5
    rnn_hidden_size: int = 1000
    rnn_num_layers: int = 2
    rnn_dropout: float = 0.5
    attention_layers: int = 3
    attention_heads: int = 8
    attention_dropout: float = 0.65
    between_dropout: float = 0.5
    head_hidden_size: int = 256
    attention_residual: bool = False

    def __post_init__(self) -> None:
        where = f"model preset {self.name!r}"
        for key in ("image_width_px", "image_height_px", "rnn_hidden_size", "rnn_num_layers",
                    "attention_layers", "attention_heads", "head_hidden_size"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ConfigError(f"{where}: {key} must be a positive integer, got {v!r}")
            if v > MAX_SIZES[key]:
                raise ConfigError(f"{where}: {key} {v} is above the limit {MAX_SIZES[key]} (the paper's model needs "
                                  f"{_PAPER_SIZES[key]})")
        if self.image_width_px < 64 or self.image_height_px < 64:
            raise ConfigError(f"{where}: input {self.image_width_px}x{self.image_height_px} px is below the 64 px "
                              "the six stride-2 convolutions need")
        if not isinstance(self.channel_multiplier, (int, float)) or not 0.0 < float(self.channel_multiplier) <= 4.0:
            raise ConfigError(f"{where}: channel_multiplier must be in (0, 4], got {self.channel_multiplier!r}")
        for key in ("conv_dropout", "conv_last_dropout", "rnn_dropout", "attention_dropout", "between_dropout"):
            v = getattr(self, key)
            if not isinstance(v, (int, float)) or not 0.0 <= float(v) < 1.0:
                raise ConfigError(f"{where}: {key} must be a probability in [0, 1), got {v!r}")
        if (2 * self.rnn_hidden_size) % self.attention_heads:
            raise ConfigError(f"{where}: the attention embedding 2 x {self.rnn_hidden_size} does not divide into "
                              f"{self.attention_heads} heads")

    @property
    def input_size_wh(self) -> tuple[int, int]:
        """``(width_px, height_px)`` of the network input."""
        return self.image_width_px, self.image_height_px

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (YAML/checkpoint friendly)."""
        return dataclasses.asdict(self)

    def replace(self, **changes) -> "ModelPreset":
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


_FIELDS = {f.name: f for f in dataclasses.fields(ModelPreset)}
_PAPER_SIZES = {"image_width_px": 608, "image_height_px": 184, "rnn_hidden_size": 1000, "rnn_num_layers": 2,
                "attention_layers": 3, "attention_heads": 8, "head_hidden_size": 256}


def estimated_parameters(preset: ModelPreset) -> int:
    """Weights of the recurrent, attention and head layers a preset asks for (they dominate; the
    encoder adds about 14 M at full width), counting the LSTM as bidirectional (SelfAttentionVO):
    the paper preset gives 326 M of its 341 M."""
    from simvo.models.flownet import conv_output_hw, scaled_widths

    h6, w6 = conv_output_hw(preset.image_height_px, preset.image_width_px)
    features = scaled_widths(preset.channel_multiplier)[-1] * h6 * w6
    H, embed = preset.rnn_hidden_size, 2 * preset.rnn_hidden_size
    lstm = 2 * (4 * H * (features + H + 2) + (preset.rnn_num_layers - 1) * 4 * H * (embed + H + 2))
    attention = preset.attention_layers * (4 * embed * embed + 4 * embed)
    head = embed * preset.head_hidden_size + preset.head_hidden_size * 7
    return int(lstm + attention + head)


def check_model_size(preset: ModelPreset) -> None:
    """Raise :class:`ConfigError` when a preset asks for more than :data:`MAX_PARAMETERS` weights."""
    n = estimated_parameters(preset)
    if n > MAX_PARAMETERS:
        raise ConfigError(f"model preset {preset.name!r} asks for about {n / 1e6:,.0f} M weights, above the limit of "
                          f"{MAX_PARAMETERS / 1e6:,.0f} M (the paper's model has 341 M)")


def preset_from_dict(data: dict[str, Any], where: str = "model preset") -> ModelPreset:
    """Build a :class:`ModelPreset` from a mapping; unknown or missing keys raise :class:`ConfigError`."""
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a mapping, got {type(data).__name__}")
    unknown = sorted(set(data) - set(_FIELDS))
    if unknown:
        raise ConfigError(f"{where}: unknown keys {unknown}; known: {sorted(_FIELDS)}")
    required = [n for n, f in _FIELDS.items()
                if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]
    missing = [k for k in required if k not in data]
    if missing:
        raise ConfigError(f"{where}: missing keys {missing}")
    return ModelPreset(**data)


def available_presets() -> list[str]:
    """Names of the YAML presets shipped under ``model/presets/``."""
    return sorted(p.stem for p in PRESET_DIR.glob("*.yaml")) if PRESET_DIR.is_dir() else []


def load_preset(name_or_path: str | Path | ModelPreset) -> ModelPreset:
    """Load a preset by name (``paper``, ``small``) or from a YAML file path.

    Raises:
        ConfigError: unknown name, unreadable/invalid YAML, unknown keys or bad values.
    """
    if isinstance(name_or_path, ModelPreset):
        return name_or_path
    text = str(name_or_path)
    path = Path(text)
    if not (path.suffix in (".yaml", ".yml") or path.is_file()):
        path = PRESET_DIR / f"{text}.yaml"
        if not path.is_file():
            raise ConfigError(f"unknown model preset {text!r}; available: {', '.join(available_presets()) or 'none'} "
                              "(or give a path to a YAML file)")
    if not path.is_file():
        raise ConfigError(f"model preset file not found: {path}")
    from simvo.config import parse_yaml_text

    data = parse_yaml_text(path, "model preset")
    if isinstance(data, dict):
        data.setdefault("name", path.stem)
    return preset_from_dict(data, where=str(path))
