"""Which motions a VO estimate gets right: per-pair errors grouped by the motion flown.

Given the true and estimated camera poses of one flight (KITTI convention: (F, 4, 4)
camera-to-world of the first camera, camera axes x right, y down, z forward) and a label per
frame pair (the motion primitive active at that pair, e.g. ``"hover"``, ``"climb"``, from
:mod:`simvo.sim.motion_flight`), :func:`motion_breakdown` gives, per label, the mean true and
predicted translation per pair, the per-axis RMSE and uncentred correlation of the predicted
translation and rotation with the truth, and the pair count. Uncentred (about zero, not about
the mean) so that a constant prediction scores what it deserves on motions that average zero.
Pairs from several flights are pooled with :func:`pool`. Numpy only.
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from simvo import geometry as geo

#: Camera axes of the per-pair motion (KITTI camera frame).
AXES = ("x right", "y down", "z forward")


def pair_motions(T_w_cam: np.ndarray) -> np.ndarray:
    """(F, 4, 4) camera poses -> (F-1, 6) per-pair motion in the earlier camera's frame:
    translation (m, x right, y down, z forward) then rotation vector (rad, same axes)."""
    T = np.asarray(T_w_cam, float)
    if T.ndim != 3 or T.shape[1:] != (4, 4) or len(T) < 2:
        raise ValueError(f"expected (F >= 2, 4, 4) poses, got {T.shape}")
    out = np.empty((len(T) - 1, 6))
    for i in range(len(T) - 1):
        rel = geo.se3_relative(T[i], T[i + 1])
        out[i, :3] = rel[:3, 3]
        out[i, 3:] = geo.so3_log(rel[:3, :3])
    return out


def _uncentred_corr(a: np.ndarray, b: np.ndarray) -> float | None:
    den = float(np.sqrt(np.sum(a * a) * np.sum(b * b)))
    return None if den < 1e-18 else float(np.sum(a * b) / den)


def motion_breakdown(true6: np.ndarray, pred6: np.ndarray, labels: Sequence) -> dict[str, dict]:
    """Per-label figures of per-pair motions (see the module docstring).

    Args:
        true6, pred6: (P, 6) per-pair motions (:func:`pair_motions`).
        labels: P labels (str); None marks a pair to leave out.

    Returns:
        ``label -> {"pairs", "true_trans_m", "pred_trans_m", "trans_rmse_m": [x, y, z],
        "trans_corr": [x, y, z], "rot_rmse_deg": [x, y, z], "rot_corr": [x, y, z]}`` (means per
        pair; correlations None where both are all zero), labels in first-seen order, plus
        ``"all"`` over every labelled pair.
    """
    t, p = np.asarray(true6, float), np.asarray(pred6, float)
    labels = list(labels)
    if t.shape != p.shape or t.ndim != 2 or t.shape[1] != 6 or len(labels) != len(t):
        raise ValueError(f"expected two (P, 6) arrays and P labels, got {t.shape}, {p.shape}, {len(labels)}")
    order = list(dict.fromkeys(lb for lb in labels if lb is not None))
    lab = np.array([lb if lb is not None else "" for lb in labels], dtype=object)
    out = {}
    for name in order + ["all"]:
        m = (lab != "") if name == "all" else (lab == name)
        if not m.any():
            continue
        tt, pp = t[m], p[m]
        out[name] = {
            "pairs": int(m.sum()),
            "true_trans_m": float(np.linalg.norm(tt[:, :3], axis=1).mean()),
            "pred_trans_m": float(np.linalg.norm(pp[:, :3], axis=1).mean()),
            "trans_rmse_m": [float(v) for v in np.sqrt(np.mean((pp[:, :3] - tt[:, :3]) ** 2, axis=0))],
            "trans_corr": [_uncentred_corr(pp[:, k], tt[:, k]) for k in range(3)],
            "rot_rmse_deg": [float(v) for v in np.degrees(np.sqrt(np.mean((pp[:, 3:] - tt[:, 3:]) ** 2, axis=0)))],
            "rot_corr": [_uncentred_corr(pp[:, 3 + k], tt[:, 3 + k]) for k in range(3)],
        }
    return out


def pool(parts: Sequence[tuple[np.ndarray, np.ndarray, Sequence]]) -> tuple[np.ndarray, np.ndarray, list]:
    """Concatenate (true6, pred6, labels) of several flights."""
    if not parts:
        return np.zeros((0, 6)), np.zeros((0, 6)), []
    return (np.concatenate([a for a, _, _ in parts]), np.concatenate([b for _, b, _ in parts]),
            [lb for _, _, ls in parts for lb in ls])


def breakdown_table(rows: Mapping[str, dict]) -> str:
    """Markdown: one row per motion, the per-axis correlations of translation and rotation."""
    def c(v):
        return "-" if v is None else f"{v:+.2f}"

    lines = ["| motion | pairs | true m/pair | predicted m/pair | corr. t x / y / z | RMSE t x / y / z (m) | "
             "corr. rot x / y / z | RMSE rot x / y / z (deg) |", "|---|---|---|---|---|---|---|---|"]
    for name, r in rows.items():
        lines.append(f"| {name} | {r['pairs']} | {r['true_trans_m']:.3f} | {r['pred_trans_m']:.3f} | "
                     f"{' / '.join(c(v) for v in r['trans_corr'])} | "
                     f"{' / '.join(f'{v:.3f}' for v in r['trans_rmse_m'])} | "
                     f"{' / '.join(c(v) for v in r['rot_corr'])} | "
                     f"{' / '.join(f'{v:.2f}' for v in r['rot_rmse_deg'])} |")
    return "\n".join(lines) + "\n"
