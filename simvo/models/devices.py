"""The torch device a command runs on: ``auto`` (CUDA where available), ``cpu``, ``cuda``, ``cuda:1``."""

from __future__ import annotations

from simvo.errors import ConfigError


def resolve_device(device: str | None = "auto"):
    """A ``torch.device`` for a user's ``--device`` (None or ``"auto"``: CUDA where available, else CPU).

    Raises:
        ConfigError: an unknown device, or CUDA asked for where there is none.
    """
    import torch

    if device is None or device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        dev = torch.device(device)
    except RuntimeError:
        raise ConfigError(f"unknown device {device!r}") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError(f"--device {device} given but CUDA is not available")
    return dev
