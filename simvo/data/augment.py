"""The paper's training augmentation: random brightness, contrast, saturation and random holes.

Photometric changes are drawn once per segment and applied to all its frames (a change of
exposure or colour between consecutive frames would be a motion cue the network should not
learn); holes are drawn per frame, at random places and sizes, and filled with the dataset
mean colour (0 after normalisation). All draws come from the ``numpy.random.Generator``
passed in, which the dataset seeds from ``(seed, epoch, segment index)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

_LUMA = (0.299, 0.587, 0.114)


@dataclass(frozen=True)
class AugmentConfig:
    """Ranges of the random augmentation (intensities in [0, 1] units).

    Attributes:
        brightness_delta: additive brightness drawn from U(-d, d).
        contrast_range: contrast factor about the frame's mean grey, U(lo, hi).
        saturation_range: saturation factor about each pixel's grey, U(lo, hi).
        hole_probability: chance that a frame gets holes.
        max_holes: 1 .. max_holes holes in such a frame.
        hole_size_range: hole side as a fraction of the image side, U(lo, hi), per axis.
    """

    brightness_delta: float = 0.2
    contrast_range: tuple[float, float] = (0.7, 1.3)
    saturation_range: tuple[float, float] = (0.7, 1.3)
    hole_probability: float = 0.3
    max_holes: int = 3
    hole_size_range: tuple[float, float] = (0.05, 0.25)


def augment_segment(frames01: torch.Tensor, rng: np.random.Generator, cfg: AugmentConfig,
                    fill_rgb: tuple[float, float, float] = (0.5, 0.5, 0.5)) -> torch.Tensor:
    """Augment one segment of float frames (L, 3, H, W) in [0, 1]; returns a new tensor in [0, 1]."""
    x = frames01.clone()
    luma = torch.tensor(_LUMA, dtype=x.dtype).reshape(1, 3, 1, 1)
    brightness = rng.uniform(-cfg.brightness_delta, cfg.brightness_delta)
    contrast = rng.uniform(*cfg.contrast_range)
    saturation = rng.uniform(*cfg.saturation_range)
    x = x + brightness
    grey_mean = (x * luma).sum(1, keepdim=True).mean(dim=(2, 3), keepdim=True)
    x = grey_mean + contrast * (x - grey_mean)
    grey = (x * luma).sum(1, keepdim=True)
    x = grey + saturation * (x - grey)
    x = x.clamp_(0.0, 1.0)
    _, _, h, w = x.shape
    fill = torch.tensor(fill_rgb, dtype=x.dtype).reshape(3, 1, 1)
    for i in range(x.shape[0]):
        if rng.random() >= cfg.hole_probability:
            continue
        for _ in range(int(rng.integers(1, cfg.max_holes + 1))):
            hh = max(1, int(round(h * rng.uniform(*cfg.hole_size_range))))
            ww = max(1, int(round(w * rng.uniform(*cfg.hole_size_range))))
            top = int(rng.integers(0, h - hh + 1))
            left = int(rng.integers(0, w - ww + 1))
            x[i, :, top:top + hh, left:left + ww] = fill
    return x
