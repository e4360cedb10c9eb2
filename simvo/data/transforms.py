"""Deterministic frame transforms: resizing to the network input (normalisation is :mod:`simvo.data.normalization`)."""

from __future__ import annotations

import cv2
import numpy as np

#: Area interpolation: the right filter for the large downscales used here (1024 -> 128 / 608).
RESIZE_METHOD = "cv2.INTER_AREA"


def resize_rgb(rgb: np.ndarray, width_px: int, height_px: int) -> np.ndarray:
    """Resize an (H, W, 3) uint8 image to (height_px, width_px, 3) uint8 (no-op when already that size)."""
    if rgb.shape[:2] == (height_px, width_px):
        return np.ascontiguousarray(rgb)
    return cv2.resize(rgb, (int(width_px), int(height_px)), interpolation=cv2.INTER_AREA)
