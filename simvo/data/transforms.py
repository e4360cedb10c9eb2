"""Deterministic frame transforms: resizing to the network input and building model input tensors."""

from __future__ import annotations

from typing import Sequence

import cv2
import numpy as np
import torch

from simvo.data.normalization import Normalization

#: Area interpolation: the right filter for the large downscales used here (1024 -> 128 / 608).
RESIZE_METHOD = "cv2.INTER_AREA"


def resize_rgb(rgb: np.ndarray, width_px: int, height_px: int) -> np.ndarray:
    """Resize an (H, W, 3) uint8 image to (height_px, width_px, 3) uint8 (no-op when already that size)."""
    if rgb.shape[:2] == (height_px, width_px):
        return np.ascontiguousarray(rgb)
    return cv2.resize(rgb, (int(width_px), int(height_px)), interpolation=cv2.INTER_AREA)


def frames_to_input(images_rgb: Sequence[np.ndarray] | np.ndarray, width_px: int, height_px: int,
                    normalization: Normalization) -> torch.Tensor:
    """Raw RGB frames (N x (H, W, 3) uint8) -> a model input (1, N, 3, height_px, width_px) float32."""
    frames = np.stack([resize_rgb(np.asarray(im), width_px, height_px) for im in images_rgb])
    return normalization.apply_uint8(frames).unsqueeze(0)
