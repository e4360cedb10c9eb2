"""Corrupted inputs for the robustness evaluation (paper Table 3): the training augmentation at stated strengths.

A corruption *spec* is ``train`` (the training ranges, :class:`simvo.data.augment.AugmentConfig`
defaults) or a comma-separated list of ``name=strength`` items; names left out are off:

* ``brightness=D`` - additive brightness drawn from U(-D, D) (intensities in [0, 1]);
* ``contrast=C`` - contrast factor about the frame's mean grey from U(1 - C, 1 + C);
* ``saturation=S`` - saturation factor from U(1 - S, 1 + S);
* ``holes=P`` - each frame gets 1..3 holes with probability P, each side 5-25 % of the image
  side, filled with the dataset mean colour (the training code's hole sizes).

A bare name takes the training strength (``brightness`` = ``brightness=0.2``). The perturbation
itself is :func:`simvo.data.augment.augment_segment` (the training code), applied to the frame at
native resolution before resizing and normalisation. Brightness, contrast and saturation are
drawn once per trajectory (training draws them once per segment), holes once per frame; every
draw comes from ``numpy.random.default_rng([seed, crc32(trajectory name), ...])``, so the frame
``i`` of a trajectory is the same image in every window, for every model and on every run.
"""

from __future__ import annotations

import dataclasses
import zlib
from dataclasses import dataclass
from typing import Callable

import numpy as np

from simvo.errors import ConfigError

_KEYS = ("brightness", "contrast", "saturation", "holes")


@dataclass(frozen=True)
class Corruption:
    """A parsed corruption spec.

    Attributes:
        spec: canonical text (``brightness=0.2,holes=0.3``).
        brightness_delta, contrast, saturation: strengths (0 = off), see the module docstring.
        hole_probability: per-frame chance of holes (0 = off).
    """

    spec: str
    brightness_delta: float = 0.0
    contrast: float = 0.0
    saturation: float = 0.0
    hole_probability: float = 0.0

    def augment_config(self):
        """The training code's :class:`~simvo.data.augment.AugmentConfig` for these strengths."""
        from simvo.data.augment import AugmentConfig

        return AugmentConfig(brightness_delta=self.brightness_delta,
                             contrast_range=(1.0 - self.contrast, 1.0 + self.contrast),
                             saturation_range=(1.0 - self.saturation, 1.0 + self.saturation),
                             hole_probability=self.hole_probability)

    def describe(self) -> str:
        """Plain-words statement of the perturbation."""
        parts = []
        if self.brightness_delta:
            parts.append(f"brightness +U(-{self.brightness_delta:g}, {self.brightness_delta:g})")
        if self.contrast:
            parts.append(f"contrast x U({1 - self.contrast:g}, {1 + self.contrast:g})")
        if self.saturation:
            parts.append(f"saturation x U({1 - self.saturation:g}, {1 + self.saturation:g})")
        if self.hole_probability:
            parts.append(f"holes in {100 * self.hole_probability:g} % of frames (1-3 per frame, 5-25 % of the side)")
        return "; ".join(parts)


def _training_strengths() -> dict[str, float]:
    from simvo.data.augment import AugmentConfig

    cfg = AugmentConfig()
    return {"brightness": cfg.brightness_delta, "contrast": round(cfg.contrast_range[1] - 1.0, 9),
            "saturation": round(cfg.saturation_range[1] - 1.0, 9), "holes": cfg.hole_probability}


def parse_corruption(spec: str) -> Corruption:
    """Parse a corruption spec (see the module docstring).

    Raises:
        ConfigError: unknown name, bad number, strength out of range, or nothing switched on.
    """
    text = str(spec).strip().lower()
    train = _training_strengths()
    values: dict[str, float] = {}
    items = list(_KEYS) if text in ("train", "training", "all") else [s.strip() for s in text.split(",") if s.strip()]
    for item in items:
        name, _, value = item.partition("=")
        name = name.strip()
        if name not in _KEYS:
            raise ConfigError(f"corruption spec {spec!r}: unknown name {name!r}; use {', '.join(_KEYS)} or 'train'")
        try:
            v = float(value) if value.strip() else train[name]
        except ValueError:
            raise ConfigError(f"corruption spec {spec!r}: {name} needs a number, got {value!r}") from None
        upper = 1.0 if name in ("brightness", "contrast", "saturation", "holes") else np.inf
        if not 0.0 <= v <= upper or not np.isfinite(v):
            raise ConfigError(f"corruption spec {spec!r}: {name}={v:g} is outside [0, {upper:g}]")
        values[name] = v
    if not any(values.values()):
        raise ConfigError(f"corruption spec {spec!r} switches nothing on")
    canonical = ",".join(f"{k}={values[k]:g}" for k in _KEYS if values.get(k))
    return Corruption(canonical, values.get("brightness", 0.0), values.get("contrast", 0.0),
                      values.get("saturation", 0.0), values.get("holes", 0.0))


def make_corruptor(corruption: Corruption, trajectory_name: str, *, seed: int = 0,
                   fill_rgb: tuple[float, float, float] = (0.5, 0.5, 0.5)) -> Callable[[np.ndarray, int], np.ndarray]:
    """A deterministic ``(rgb uint8 (H, W, 3), frame index) -> rgb uint8`` perturbation for one trajectory.

    Args:
        corruption: the parsed spec.
        trajectory_name: seeds the per-trajectory draws (stable across runs and data sets).
        seed: the evaluation seed.
        fill_rgb: hole colour in [0, 1] (the model's dataset mean, as in training).
    """
    import torch

    from simvo.data.augment import augment_segment

    cfg = corruption.augment_config()
    photometric = dataclasses.replace(cfg, hole_probability=0.0)
    holes = dataclasses.replace(cfg, brightness_delta=0.0, contrast_range=(1.0, 1.0), saturation_range=(1.0, 1.0))
    traj_key = zlib.crc32(trajectory_name.encode("utf-8"))
    has_photometric = bool(corruption.brightness_delta or corruption.contrast or corruption.saturation)

    def corrupt(rgb: np.ndarray, index: int) -> np.ndarray:
        x = torch.from_numpy(np.ascontiguousarray(rgb)).permute(2, 0, 1)[None].to(torch.float32) / 255.0
        if has_photometric:  # the same draws for every frame of the trajectory
            x = augment_segment(x, np.random.default_rng([seed, traj_key, 0]), photometric, fill_rgb)
        if corruption.hole_probability:
            x = augment_segment(x, np.random.default_rng([seed, traj_key, 1, int(index)]), holes, fill_rgb)
        return (x[0] * 255.0).round_().clamp_(0, 255).to(torch.uint8).permute(1, 2, 0).numpy()

    return corrupt
