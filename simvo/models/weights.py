"""Import public checkpoints into our networks, with a report of what matched.

Formats recognised (module names checked against the public code of each project):

* ``flownets``: FlowNetPytorch's ``flownets_bn_EPE2.459.pth.tar``, a dict whose ``state_dict``
  has ``conv1.0.weight`` (conv), ``conv1.1.weight/bias/running_mean/running_var/
  num_batches_tracked`` (BatchNorm) for conv1 ... conv6 plus the decoder (``conv6_1``,
  ``deconv*``, ``predict_flow*``, ``upsampled_flow*``), which we do not use. Loaded into
  ``encoder.*``.
* ``deepvo_pytorch``: a state dict saved by ChiWeiHsiao/DeepVO-pytorch (``conv1`` ... ``conv6``
  Sequential blocks, ``rnn`` an ``nn.LSTM``, ``rnn_drop_out`` (no weights), ``linear``).
* ``selfattention_vo``: a state dict saved by the authors' SelfAttentionVO code
  (olibd/deepvisualodometry, ``Models/SelfAttentionVO.py``): the same conv blocks, ``rnn.0``
  (an LSTM inside a Sequential), ``attention_module``, ``attention_module2``,
  ``attention_module3`` (``nn.MultiheadAttention``) and ``relativeFullyConnected`` whose
  Linear layers sit at indices 2 and 4.
* ``simvo``: our own checkpoints (:mod:`simvo.training.checkpoints`), key ``model_state``.

A ``module.`` prefix (DataParallel / DDP) is stripped. Tensors whose shape differs from ours
(e.g. an LSTM built for another input size) are skipped and reported, never forced in.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import torch
from torch import nn

from simvo.errors import FormatError
from simvo.models.flownet import CONV_NAMES

CheckpointFormat = Literal["simvo", "flownets", "deepvo_pytorch", "selfattention_vo"]

_CONV_KEY = re.compile(r"^(" + "|".join(re.escape(n) for n in CONV_NAMES) + r")\.(\d+)\.(.+)$")
_AUTHOR_ATTENTION = {"attention_module": 0, "attention_module2": 1, "attention_module3": 2}
_AUTHOR_FC = {"2": "0", "4": "2"}  # relativeFullyConnected = Dropout, LeakyReLU, Linear, LeakyReLU, Linear


@dataclass
class LoadReport:
    """What a weight import did.

    Attributes:
        path: the file read.
        source_format: which layout it was recognised as.
        matched: our parameter/buffer names that were loaded.
        missing: our names the file did not provide (left as initialised).
        unexpected: the file's names that have no counterpart in our model.
        mismatched: ``(our name, file shape, our shape)`` for tensors skipped for their shape.
    """

    path: str
    source_format: str
    matched: list[str] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)
    unexpected: list[str] = field(default_factory=list)
    mismatched: list[tuple[str, tuple, tuple]] = field(default_factory=list)

    def summary(self, max_names: int = 6) -> str:
        """A few lines for humans: counts and the first names of each group."""

        def names(xs):
            xs = list(xs)
            more = f", ... (+{len(xs) - max_names})" if len(xs) > max_names else ""
            return ", ".join(xs[:max_names]) + more

        lines = [f"{self.path}: {self.source_format} checkpoint: {len(self.matched)} tensors loaded, "
                 f"{len(self.missing)} missing, {len(self.unexpected)} unexpected, {len(self.mismatched)} shape mismatches"]
        if self.missing:
            lines.append(f"  missing (kept as initialised): {names(self.missing)}")
        if self.unexpected:
            lines.append(f"  unexpected (ignored): {names(self.unexpected)}")
        if self.mismatched:
            lines.append("  shape mismatches (skipped): " + names(f"{k} {tuple(a)} vs ours {tuple(b)}"
                                                                  for k, a, b in self.mismatched))
        return "\n".join(lines)


def read_checkpoint(path) -> dict:
    """``torch.load(path, weights_only=True)`` on CPU; FormatError when unreadable or not a dict."""
    path = Path(path)
    if not path.is_file():
        raise FormatError(f"checkpoint not found: {path}")
    try:
        obj = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # pickle errors, zip errors, disallowed globals
        raise FormatError(f"{path}: not a loadable torch checkpoint ({exc.__class__.__name__}: {str(exc)[:120]})") from None
    if not isinstance(obj, dict):
        raise FormatError(f"{path}: expected a dict of tensors, got {type(obj).__name__}")
    return obj


def _strip_module(state: dict) -> dict:
    if state and all(isinstance(k, str) and k.startswith("module.") for k in state):
        return {k[len("module."):]: v for k, v in state.items()}
    return state


def extract_state_dict(obj: dict) -> tuple[dict[str, torch.Tensor], CheckpointFormat]:
    """Find the tensors of a checkpoint dict and recognise their layout."""
    if obj.get("format") == "simvo-checkpoint" and isinstance(obj.get("model_state"), dict):
        return dict(obj["model_state"]), "simvo"
    state = obj.get("state_dict", obj)
    if not isinstance(state, dict):
        raise FormatError("checkpoint 'state_dict' is not a dict")
    state = _strip_module({k: v for k, v in state.items() if isinstance(v, torch.Tensor)})
    keys = set(state)
    if not keys:
        raise FormatError("checkpoint holds no tensors")
    if any(k.startswith("encoder.") for k in keys):
        return state, "simvo"
    if any(k.startswith(("attention_module", "relativeFullyConnected", "rnn.0.")) for k in keys):
        return state, "selfattention_vo"
    if any(k.startswith(("rnn.", "linear.")) for k in keys):
        return state, "deepvo_pytorch"
    if any(_CONV_KEY.match(k) for k in keys):
        return state, "flownets"
    raise FormatError(f"unrecognised checkpoint layout (first keys: {sorted(keys)[:4]})")


def map_key(key: str, source_format: CheckpointFormat) -> str | None:
    """Our name for one of the file's keys, or None when we have no counterpart."""
    if source_format == "simvo":
        return key
    m = _CONV_KEY.match(key)
    if m:
        return f"encoder.{key}"
    if source_format == "flownets":
        return None
    if source_format == "deepvo_pytorch":
        if key.startswith(("rnn.", "linear.")):
            return key
        return None
    # selfattention_vo (the authors' names)
    if key.startswith("rnn.0."):
        return "rnn." + key[len("rnn.0."):]
    head, _, rest = key.partition(".")
    if head in _AUTHOR_ATTENTION:
        return f"attention.{_AUTHOR_ATTENTION[head]}.{rest}"
    if head == "relativeFullyConnected":
        idx, _, leaf = rest.partition(".")
        if idx in _AUTHOR_FC:
            return f"fc.{_AUTHOR_FC[idx]}.{leaf}"
    return None


def load_state_into(model: nn.Module, state: dict[str, torch.Tensor], source_format: CheckpointFormat,
                    path: str = "<memory>", only_prefix: str | None = None) -> LoadReport:
    """Copy the tensors of ``state`` into ``model`` by name (mapped with :func:`map_key`), by shape.

    Args:
        only_prefix: load only our names under this prefix (e.g. ``"encoder."``); the rest of
            the model is neither loaded nor reported as missing.
    """
    ours = model.state_dict()
    wanted = {k for k in ours if only_prefix is None or k.startswith(only_prefix)}
    report = LoadReport(path=str(path), source_format=source_format)
    to_load: dict[str, torch.Tensor] = {}
    for key, tensor in state.items():
        target = map_key(key, source_format)
        if target is None or target not in wanted:
            report.unexpected.append(key)
            continue
        if tuple(tensor.shape) != tuple(ours[target].shape):
            report.mismatched.append((target, tuple(tensor.shape), tuple(ours[target].shape)))
            continue
        to_load[target] = tensor.to(dtype=ours[target].dtype)
    report.matched = sorted(to_load)
    report.missing = sorted(wanted - set(to_load) - {m[0] for m in report.mismatched})
    if to_load:
        model.load_state_dict(to_load, strict=False)
    return report


def load_pretrained(model: nn.Module, path, only_encoder: bool = False) -> LoadReport:
    """Load any recognised checkpoint (ours or public) into ``model``; returns the report.

    Raises:
        FormatError: unreadable file, unknown layout, or not a single tensor matched.
    """
    state, fmt = extract_state_dict(read_checkpoint(path))
    # A public checkpoint of the *other* network shares only the encoder with ours.
    kind = getattr(model, "kind", None)
    other_net = (fmt == "deepvo_pytorch" and kind == "selfattention") or (fmt == "selfattention_vo" and kind == "deepvo")
    prefix = "encoder." if (only_encoder or fmt == "flownets" or other_net) else None
    report = load_state_into(model, state, fmt, str(path), only_prefix=prefix)
    if not [k for k in report.matched if not k.endswith("num_batches_tracked")]:
        raise FormatError(report.summary() + "\n  nothing could be loaded into this model")
    return report


def load_flownet_encoder(model: nn.Module, path) -> LoadReport:
    """Load the encoder part of a FlowNetS checkpoint (or of any recognised checkpoint) into ``model``.

    ``model`` is a :class:`~simvo.models.base.VOModel` (its ``encoder.*`` is loaded) or a bare
    :class:`~simvo.models.flownet.FlowNetEncoder`.
    """
    if not hasattr(model, "encoder"):
        holder = nn.Module()
        holder.encoder = model
        model = holder
    return load_pretrained(model, path, only_encoder=True)
