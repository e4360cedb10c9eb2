"""Procedural textures: the CI ground keeps contrast at every mipmap level and tiles seamlessly."""

from __future__ import annotations

import cv2
import numpy as np

from simvo.sim import textures


def _luminance(name: str) -> np.ndarray:
    png = textures.texture_assets()[f"textures/{name}.png"]
    return cv2.cvtColor(cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2GRAY) / 255.0


def _mip_levels(lum: np.ndarray, smallest_px: int = 16) -> list[np.ndarray]:
    """Box-filtered halvings, as OpenGL builds mipmaps."""
    levels = [lum]
    while levels[-1].shape[0] > smallest_px:
        levels.append(cv2.resize(levels[-1], None, fx=0.5, fy=0.5, interpolation=cv2.INTER_AREA))
    return levels


def test_ci_ground_keeps_contrast_at_every_mipmap_level():
    """A camera at grazing angles samples coarse mip levels. Measured: the detail texture's luminance
    std goes 0.17 -> 0.09 from full size down to 16 texels per 8 m tile (0.5 m a texel), the outdoor
    ground's soft 1/f noise 0.07 -> 0.015; the detail texture has at least 2x its contrast at every
    level (each octave's layer keeps its hard edges until the mipmap averages that octave away)."""
    detail = [float(level.std()) for level in _mip_levels(_luminance("ground_detail"))]
    noise = [float(level.std()) for level in _mip_levels(_luminance("ground"))]
    assert len(detail) == 7 and detail[0] >= 0.15 and min(detail) >= 0.08, detail
    assert all(d > 2.0 * n for d, n in zip(detail, noise)), (detail, noise)


def test_octave_noise_is_band_limited_and_tileable():
    rng = np.random.default_rng(0)
    field = textures.octave_noise(rng, (256, 256), wavelength_px=16)
    assert abs(field.mean()) < 1e-9 and abs(field.std() - 1.0) < 1e-9
    power = np.abs(np.fft.rfft2(field)) ** 2
    f = np.hypot(np.fft.fftfreq(256)[:, None], np.fft.rfftfreq(256)[None, :])
    in_octave = (f > 1 / 32) & (f < 1 / 8)
    assert power[in_octave].sum() / power.sum() > 0.8
    # periodic: the step across the wrap-around is like any step inside
    wrap = np.abs(field[0] - field[-1]).mean()
    inside = np.abs(np.diff(field, axis=0)).mean()
    assert wrap < 1.5 * inside
