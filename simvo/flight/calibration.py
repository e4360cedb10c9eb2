"""A learned VO's measurement noise, measured on validation flights (what the filter weighs it by).

:func:`motion_noise_from_pairs` turns per-pair relative poses (estimated and true, KITTI camera
axes) into a :class:`~simvo.flight.sources.MotionNoise`: the RMS translation error per camera axis
(m per frame pair) and the RMS rotation error per axis (rad). :func:`load_motion_noise` reads the
figures stored beside a checkpoint (``NAME.nav_noise.json``, written by
``python -m simvo.jobs.calibrate_nav``); a checkpoint without one is an error, since a VO fused
with an invented covariance is the blind fusion this module exists to avoid.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from simvo import geometry as geo
from simvo.errors import ConfigError
from simvo.flight.sources import MotionNoise

SUFFIX = ".nav_noise.json"


def motion_noise_from_pairs(T_rel_est: np.ndarray, T_rel_gt: np.ndarray, translation_unit: str = "m") -> MotionNoise:
    """(N, 4, 4) estimated and true relative poses per frame pair -> the RMS errors per axis (their translations
    in ``translation_unit``: metres, or heights above the ground)."""
    est, gt = np.asarray(T_rel_est, float), np.asarray(T_rel_gt, float)
    if est.shape != gt.shape or est.ndim != 3 or est.shape[1:] != (4, 4) or len(est) < 2:
        raise ConfigError(f"need (N >= 2, 4, 4) relative poses of the same shape, got {est.shape} and {gt.shape}")
    dt = est[:, :3, 3] - gt[:, :3, 3]
    rot = np.stack([geo.so3_log(gt[i, :3, :3].T @ est[i, :3, :3]) for i in range(len(est))])
    sig_t = np.sqrt(np.mean(dt ** 2, axis=0))
    sig_r = float(np.sqrt(np.mean(rot ** 2)))
    return MotionNoise(tuple(float(max(v, 1e-4)) for v in sig_t), max(sig_r, 1e-5), translation_unit)


def noise_path(checkpoint) -> Path:
    p = Path(checkpoint)
    return p.with_name(p.stem + SUFFIX)


#: The JSON key of the translation sigmas per unit (a metric VO's, a VO of translation over height's).
_SIGMA_KEYS = {"m": "translation_sigma_m", "height": "translation_sigma_over_height"}


def write_motion_noise(checkpoint, noise: MotionNoise, *, measured_on: str, pairs: int) -> Path:
    from simvo.io.atomic import atomic_write_text

    doc = {_SIGMA_KEYS[noise.translation_unit]: list(noise.translation_sigma_m),
           "rotation_sigma_rad": noise.rotation_sigma_rad,
           "axes": "KITTI camera (x right, y down, z forward), per frame pair", "measured_on": measured_on,
           "pairs": int(pairs)}
    path = noise_path(checkpoint)
    atomic_write_text(path, json.dumps(doc, indent=2) + "\n")
    return path


def load_motion_noise(checkpoint) -> MotionNoise:
    """The calibrated noise stored beside ``checkpoint`` (ConfigError when absent or malformed)."""
    path = noise_path(checkpoint)
    if not path.is_file():
        raise ConfigError(f"{checkpoint}: no measurement noise beside it ({path.name}); measure it on validation "
                          f"flights first: python -m simvo.jobs.calibrate_nav --checkpoint {checkpoint} --data VAL")
    try:
        doc = json.loads(path.read_text())
        unit = "height" if _SIGMA_KEYS["height"] in doc else "m"
        sig_t = tuple(float(v) for v in doc[_SIGMA_KEYS[unit]])
        sig_r = float(doc["rotation_sigma_rad"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ConfigError(f"{path}: not a navigation noise file ({exc.__class__.__name__}: {exc})") from None
    if len(sig_t) != 3 or not all(np.isfinite(v) and v > 0 for v in (*sig_t, sig_r)):
        raise ConfigError(f"{path}: sigmas must be three positive translations and a positive rotation")
    return MotionNoise(sig_t, sig_r, unit)
