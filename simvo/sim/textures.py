"""Procedural PNG textures of the scenes, generated in memory with numpy + OpenCV.

MuJoCo's builtin textures are single-scale (checker, random dots), which leaves rolling terrain
and foliage nearly flat once mipmapped; visual odometry needs contrast at every scale. These
textures are tileable 1/f ("fractal") noise made by filtering white noise in the Fourier domain
(periodic by construction), and window grids for facades.

They come from one fixed seed (:data:`TEXTURE_SEED`), not the scene seed, so every scene and
season shares them and a scene's XML still depends only on its own seed. Natural textures are
near-grey luminance patterns that the season materials tint through ``rgba`` (MuJoCo multiplies
texture and material colours), so a season only changes colours in ``scenes/common/seasons/``.
The bytes are PNG files under the names ``textures/<name>.png`` that ``scenes/common/materials.xml``
references; :func:`texture_assets` returns them for ``MjModel.from_xml_string``'s assets.
"""

from __future__ import annotations

import functools

import cv2
import numpy as np

#: Seed of every procedural texture (fixed: textures are part of the scene definitions).
TEXTURE_SEED = 20190524


def fractal_noise(rng: np.random.Generator, shape: tuple[int, int], beta: float) -> np.ndarray:
    """Tileable noise (H, W) in [0, 1] with power spectrum 1/f^beta (beta 0: white, 2: cloudy)."""
    h, w = shape
    fy = np.fft.fftfreq(h)[:, None]
    fx = np.fft.rfftfreq(w)[None, :]
    f = np.hypot(fx, fy)
    f[0, 0] = np.inf
    field = np.fft.irfft2(np.fft.rfft2(rng.standard_normal(shape)) / f ** (beta / 2), s=shape)
    # the field is Gaussian: mean +- 2.33 sigma spans its 1st to 99th percentile
    mean, sigma = field.mean(), field.std()
    return np.clip((field - mean) / (4.66 * sigma) + 0.5, 0.0, 1.0)


def _png(rgb01: np.ndarray) -> bytes:
    img = np.clip(np.rint(rgb01 * 255.0), 0, 255).astype(np.uint8)
    ok, buf = cv2.imencode(".png", cv2.cvtColor(img, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_PNG_COMPRESSION, 1])
    if not ok:
        raise RuntimeError("OpenCV failed to encode a PNG texture")
    return buf.tobytes()


def _mix(a, b, t) -> np.ndarray:
    t = np.asarray(t)[..., None]
    return np.asarray(a, float) * (1 - t) + np.asarray(b, float) * t


def ground_texture(rng: np.random.Generator, size: int = 1024) -> np.ndarray:
    """Grass/dirt luminance (size, size, 3): patches of bare earth, clumps, fine grain."""
    patches = fractal_noise(rng, (size, size), 2.6)
    clumps = fractal_noise(rng, (size, size), 1.4)
    grain = fractal_noise(rng, (size, size), 0.3)
    dirt = np.clip((patches - 0.62) / 0.12, 0.0, 1.0)
    base = _mix([0.80, 0.95, 0.70], [0.95, 0.82, 0.66], dirt)  # grass-ish vs earth-ish tint ratio
    lum = 0.50 + 0.35 * clumps + 0.15 * grain
    return base * lum[..., None]


def octave_noise(rng: np.random.Generator, shape: tuple[int, int], wavelength_px: float) -> np.ndarray:
    """Tileable band-pass noise (H, W), zero mean, unit std, with power around one wavelength (one octave wide)."""
    h, w = shape
    f = np.hypot(np.fft.fftfreq(h)[:, None], np.fft.rfftfreq(w)[None, :])
    f0 = 1.0 / wavelength_px
    band = np.exp(-0.5 * (np.log2(np.maximum(f, 1e-9) / f0) / 0.5) ** 2)
    band[0, 0] = 0.0
    field = np.fft.irfft2(np.fft.rfft2(rng.standard_normal(shape)) * band, s=shape)
    return (field - field.mean()) / field.std()


def ground_detail_texture(rng: np.random.Generator, size: int = 1024,
                          wavelengths_px: tuple[float, ...] = (512, 256, 128, 64, 32, 16)) -> np.ndarray:
    """High-contrast grass/earth luminance (size, size, 3) with contrast at every scale (CI ground).

    A sum of hard-edged blob layers, one per octave (each a band-pass noise field thresholded at 0):
    a mipmap level averages away the octaves finer than its texels but keeps the full-contrast
    edges of every coarser one, so the camera finds texture to track at every distance and at
    grazing angles (where the isotropic mipmap picks a coarse level), as a checker's edges do, but
    at many scales and without its straight lines (the aperture problem). Earth patches (a coarse
    layer) are brighter than grass. Grey with a mild green/earth ratio: the season tints it. On the
    8 m tile of ci_small the wavelengths are 4 m down to 12 cm.
    """
    layers = [octave_noise(rng, (size, size), wl) > 0.0 for wl in wavelengths_px]
    lum = 0.12 + 0.88 * np.mean(layers, axis=0)
    earth = layers[0]
    base = np.where(earth[..., None], np.array([1.0, 0.92, 0.84]), np.array([0.88, 1.0, 0.84]))
    return base * lum[..., None]


def foliage_texture(rng: np.random.Generator, size: int = 256) -> np.ndarray:
    """Leaf clumps: strong blotchy contrast (dark gaps between lit clumps)."""
    clumps = fractal_noise(rng, (size, size), 1.2)
    leaves = fractal_noise(rng, (size, size), 0.2)
    lum = 0.35 + 0.45 * np.clip((clumps - 0.25) / 0.6, 0, 1) + 0.2 * leaves
    return np.repeat(lum[..., None], 3, axis=2)


def bark_texture(rng: np.random.Generator, size: int = 128) -> np.ndarray:
    """Vertical furrows: noise stretched along the texture's v axis."""
    n = fractal_noise(rng, (size, size), 1.0)
    n = cv2.resize(cv2.resize(n, (size, size // 8), interpolation=cv2.INTER_AREA), (size, size),
                   interpolation=cv2.INTER_CUBIC)
    lum = 0.45 + 0.55 * np.clip(n, 0, 1)
    return np.repeat(lum[..., None], 3, axis=2)


def rock_texture(rng: np.random.Generator, size: int = 256) -> np.ndarray:
    """Lichen-spotted stone."""
    n = fractal_noise(rng, (size, size), 1.8)
    spots = fractal_noise(rng, (size, size), 0.8) > 0.8
    lum = 0.55 + 0.45 * n
    rgb = np.repeat(lum[..., None], 3, axis=2)
    rgb[spots] *= np.array([0.9, 0.95, 0.7])
    return rgb


def facade_texture(rng: np.random.Generator, *, wall_rgb, window_rgb, frame_rgb, bays: int = 4,
                   floors: int = 4, px_per_bay: int = 128, window_w: float = 0.55, window_h: float = 0.55,
                   band: bool = False) -> np.ndarray:
    """A facade tile of ``bays`` x ``floors`` windows (H, W, 3); each window has its own shade.

    The tile is meant to span ``bays`` x 3 m by ``floors`` x 3.5 m (see materials.xml texrepeat).
    ``band`` draws continuous glass bands (office curtain wall) instead of punched windows.
    """
    bay_px, floor_px = px_per_bay, int(round(px_per_bay * 3.5 / 3.0))
    h, w = floors * floor_px, bays * bay_px
    grime = fractal_noise(rng, (h, w), 1.6)
    img = np.asarray(wall_rgb, float) * (0.85 + 0.25 * grime)[..., None]
    ww, wh = int(bay_px * window_w), int(floor_px * window_h)
    for f in range(floors):
        for b in range(bays):
            shade = rng.uniform(0.6, 1.4)
            x0 = b * bay_px + (bay_px - ww) // 2 if not band else b * bay_px
            x1 = x0 + ww if not band else (b + 1) * bay_px
            y0 = f * floor_px + (floor_px - wh) // 2
            img[y0 - 3:y0 + wh + 3, max(x0 - 3, 0):x1 + 3] = frame_rgb
            img[y0:y0 + wh, x0:x1] = np.clip(np.asarray(window_rgb, float) * shade, 0, 1)
            if not band:  # mullion
                xm = (x0 + x1) // 2
                img[y0:y0 + wh, xm - 2:xm + 2] = frame_rgb
    return img


@functools.lru_cache(maxsize=1)
def texture_assets() -> dict[str, bytes]:
    """Every procedural texture as ``{"textures/<name>.png": PNG bytes}`` (cached, deterministic)."""
    rng = np.random.default_rng(TEXTURE_SEED)
    tex = {
        "ground": ground_texture(rng),
        "foliage": foliage_texture(rng),
        "bark": bark_texture(rng),
        "rock": rock_texture(rng),
        "facade_concrete": facade_texture(rng, wall_rgb=[0.74, 0.72, 0.68], window_rgb=[0.20, 0.25, 0.32],
                                          frame_rgb=[0.55, 0.55, 0.55]),
        "facade_brick": facade_texture(rng, wall_rgb=[0.58, 0.30, 0.22], window_rgb=[0.18, 0.20, 0.24],
                                       frame_rgb=[0.85, 0.83, 0.78], window_w=0.45, window_h=0.6),
        "facade_glass": facade_texture(rng, wall_rgb=[0.45, 0.50, 0.55], window_rgb=[0.28, 0.40, 0.52],
                                       frame_rgb=[0.30, 0.32, 0.35], window_h=0.75, band=True),
        "facade_plaster": facade_texture(rng, wall_rgb=[0.86, 0.80, 0.66], window_rgb=[0.22, 0.22, 0.25],
                                         frame_rgb=[0.95, 0.95, 0.92], window_w=0.4, window_h=0.5),
        # drawn last so that adding it left every texture above unchanged
        "ground_detail": ground_detail_texture(rng),
    }
    return {f"textures/{name}.png": _png(img) for name, img in tex.items()}
