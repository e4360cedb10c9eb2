"""Motion diagnostics: does a VO model read motion from the pixels or replay its training prior?

Pure numpy on pose6 motions (``[theta_y, theta_x, theta_z, t_x, t_y, t_z]``: the paper's
intrinsic y-x'-z'' angles in radians and the translation in metres, in the camera frame of the
earlier frame of each pair; KITTI camera axes x right, y down, z forward). The driver that runs
a network on the clips is :mod:`simvo.inference.diagnostics`.

From a flight, clips of ``L`` frames are cut at a start frame ``s``; each clip kind is a list of
frame indices into the flight (:func:`clip_frame_indices`):

* ``moving``: frames ``s, s+1, ..., s+L-1`` (the flight as recorded);
* ``static``: frame ``s`` repeated ``L`` times (no motion at all: every true motion is the identity);
* ``reversed``: the moving clip backwards, ``s+L-1, ..., s`` (every true motion is the inverse of a
  recorded one, in reverse order: a forward flight becomes a backward one);
* ``stride2``: every other frame, ``s, s+2, ..., s+2(L-1)`` (true motions about twice as long).

The true motions of any clip are those of its re-ordered ground-truth poses
(:func:`clip_true_pose6`). Figures over a set of clips (:func:`score_motion_clips`); "translation
per pair" is the mean Euclidean norm of the translation over every pair of every clip of a kind:

* ``static_fraction``: predicted translation per pair on the static clips / predicted translation
  per pair on the moving clips. A model that reads motion predicts ~0 (issue 14's target <= 0.10);
  one that replays a prior predicts the same motion whatever it sees (~1.0), whatever the scale
  of that prior. Undefined (None) when nothing is predicted on the moving clips.
* ``reversed_corr_translation`` (and ``_rotation``): the *uncentred* correlation coefficient
  ``sum_k p_k . q_k / sqrt(sum_k |p_k|^2 sum_k |q_k|^2)`` of the predicted motions ``p_k`` with the
  true motions ``q_k`` of the reversed clips (the inverted recorded motions), over every pair and
  axis: 1 for a perfect model, negative for one that keeps reporting forward flight. It is not
  centred on purpose: the mean (forward vs backward) is the very thing a prior replays, and a
  Pearson correlation would subtract it. Undefined (None) when either side is all zero.
* ``stride2_ratio``: predicted translation per pair on the stride-2 clips / true translation per
  pair on the moving clips: about 2 for a model that reads motion (exactly
  ``stride2_true_ratio``, reported beside it, for a perfect one; issue 14's target 1.6-2.4), about
  1 for a prior of the right scale, 0 for zero motion.

Reference predictors scored the same way (:func:`reference_predictions`): ``zero motion`` (the
identity for every pair: static fraction and reversed correlation undefined, stride-2 ratio 0) and
``mean motion`` (the mean true pose6 of the moving clips for every pair of every clip: the
strongest prior-replaying model, static fraction exactly 1, reversed correlation negative on
forward flight, stride-2 ratio ~1). A model whose figures sit beside ``mean motion`` replays its
prior.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from simvo import geometry as geo

#: The clip kinds, in report order.
CLIP_KINDS: tuple[str, ...] = ("moving", "static", "reversed", "stride2")
#: Default clip length (frames) and clips per flight; 60 frames as in issue 14's measurement.
DEFAULT_CLIP_FRAMES = 60
DEFAULT_CLIPS_PER_TRAJECTORY = 3
#: Frames skipped at both ends of a flight before clips are placed (random flights start and end at rest).
DEFAULT_EDGE_FRAMES = 25
#: Names of the reference predictors.
ZERO_NAME = "zero motion"
MEAN_NAME = "mean motion"


def clip_frame_indices(start: int, num_frames: int, kind: str) -> np.ndarray:
    """Frame indices (num_frames,) int64 of one clip kind starting at frame ``start`` (module docstring)."""
    if num_frames < 2:
        raise ValueError(f"a clip needs at least 2 frames, got {num_frames}")
    k = np.arange(int(num_frames), dtype=np.int64)
    s = int(start)
    if kind == "moving":
        return s + k
    if kind == "static":
        return np.full(int(num_frames), s, dtype=np.int64)
    if kind == "reversed":
        return s + k[::-1]
    if kind == "stride2":
        return s + 2 * k
    raise ValueError(f"unknown clip kind {kind!r}; choose from {', '.join(CLIP_KINDS)}")


def clip_span_frames(num_frames: int) -> int:
    """Frames of the flight one set of clips (all kinds) spans from its start: the stride-2 clip's."""
    return 2 * (int(num_frames) - 1) + 1


def clip_starts(trajectory_frames: int, *, clip_frames: int = DEFAULT_CLIP_FRAMES,
                clips_per_trajectory: int = DEFAULT_CLIPS_PER_TRAJECTORY,
                edge_frames: int = DEFAULT_EDGE_FRAMES) -> list[int]:
    """Start frames of the clips cut from one flight of ``trajectory_frames`` frames.

    Starts are spread evenly (rounded down) over ``[edge, F - 1 - edge - 2 (L - 1)]`` so that every kind,
    the stride-2 clip included, stays ``edge_frames`` away from both ends. A flight too short for
    that gets the edges shrunk to fit, and [] when even the bare span does not fit.
    """
    n, span = int(trajectory_frames), clip_span_frames(clip_frames)
    if span > n or clips_per_trajectory < 1:
        return []
    edge = min(int(edge_frames), (n - span) // 2)
    lo, hi = edge, n - edge - span
    if clips_per_trajectory == 1:
        return [lo + (hi - lo) // 2]
    return sorted({lo + (hi - lo) * i // (clips_per_trajectory - 1) for i in range(clips_per_trajectory)})


def clip_true_pose6(T_w_cam, frame_indices) -> np.ndarray:
    """True motions (L-1, 6) of a clip: ``se3_to_pose6_yxz(inv(P_a) P_b)`` for each consecutive pair
    ``(a, b)`` of ``frame_indices`` into the (F, 4, 4) KITTI-convention camera poses ``T_w_cam``."""
    T = np.asarray(T_w_cam, dtype=np.float64)[np.asarray(frame_indices, dtype=np.int64)]
    return geo.se3_to_pose6_yxz(geo.relative_motions(T))


def _stack(arrays: Sequence[np.ndarray]) -> np.ndarray:
    if not len(arrays):
        return np.zeros((0, 6))
    out = np.concatenate([np.asarray(a, dtype=np.float64).reshape(-1, 6) for a in arrays])
    if not np.all(np.isfinite(out)):
        raise ValueError("motions must be finite")
    return out


def _mean_norm(x: np.ndarray) -> float:
    return float(np.linalg.norm(x, axis=1).mean()) if len(x) else float("nan")


def _ratio(num: float, den: float) -> float | None:
    return float(num / den) if den > 0 and np.isfinite(num) and np.isfinite(den) else None


def uncentred_correlation(predicted, truth) -> float | None:
    """``sum p.q / sqrt(sum |p|^2 sum |q|^2)`` over every row and column of two (N, D) arrays; None if
    either is all zero. 1 when ``predicted`` is a positive multiple of ``truth``, -1 when a negative one."""
    p = np.asarray(predicted, dtype=np.float64).reshape(-1)
    q = np.asarray(truth, dtype=np.float64).reshape(-1)
    if p.shape != q.shape:
        raise ValueError(f"shapes differ: {np.shape(predicted)} vs {np.shape(truth)}")
    den = float(np.sqrt(np.dot(p, p) * np.dot(q, q)))
    return float(np.dot(p, q) / den) if den > 0 else None


@dataclass(frozen=True)
class MotionClips:
    """The motions of a set of clips, per kind: ``motions[kind]`` is a list (one per clip) of (L-1, 6)."""

    motions: Mapping[str, Sequence[np.ndarray]]

    def stacked(self, kind: str) -> np.ndarray:
        """Every pair of every clip of ``kind`` as one (M, 6) float64 array."""
        return _stack(self.motions.get(kind, ()))


def score_motion_clips(predicted: MotionClips, truth: MotionClips) -> dict:
    """The diagnostics figures of one estimator (module docstring); JSON-ready (undefined -> None).

    Args:
        predicted: the estimator's motions on the clips (every kind of :data:`CLIP_KINDS`).
        truth: the true motions of the same clips, same order and shapes.

    Returns:
        {num_clips, num_pairs, moving_pred_trans_m, moving_true_trans_m, static_pred_trans_m,
        static_fraction, reversed_corr_translation, reversed_corr_rotation,
        reversed_pred_forward_m, reversed_true_forward_m, stride2_pred_trans_m, stride2_true_trans_m,
        stride2_ratio, stride2_true_ratio}; ``*_trans_m`` are mean translation norms per pair (m),
        ``*_forward_m`` mean t_z per pair (m, camera forward; negative = backward).
    """
    p = {k: predicted.stacked(k) for k in CLIP_KINDS}
    q = {k: truth.stacked(k) for k in CLIP_KINDS}
    for k in CLIP_KINDS:
        if p[k].shape != q[k].shape:
            raise ValueError(f"{k} clips: predicted {p[k].shape} vs true {q[k].shape} motions")
        if not len(q[k]):
            raise ValueError(f"no {k} clips to score")
    moving_pred, moving_true = _mean_norm(p["moving"][:, 3:]), _mean_norm(q["moving"][:, 3:])
    static_pred = _mean_norm(p["static"][:, 3:])
    s2_pred, s2_true = _mean_norm(p["stride2"][:, 3:]), _mean_norm(q["stride2"][:, 3:])
    return {
        "num_clips": len(truth.motions["moving"]),
        "num_pairs": int(len(q["moving"])),
        "moving_pred_trans_m": moving_pred,
        "moving_true_trans_m": moving_true,
        "static_pred_trans_m": static_pred,
        "static_fraction": _ratio(static_pred, moving_pred),
        "reversed_corr_translation": uncentred_correlation(p["reversed"][:, 3:], q["reversed"][:, 3:]),
        "reversed_corr_rotation": uncentred_correlation(p["reversed"][:, :3], q["reversed"][:, :3]),
        "reversed_pred_forward_m": float(p["reversed"][:, 5].mean()),
        "reversed_true_forward_m": float(q["reversed"][:, 5].mean()),
        "stride2_pred_trans_m": s2_pred,
        "stride2_true_trans_m": s2_true,
        "stride2_ratio": _ratio(s2_pred, moving_true),
        "stride2_true_ratio": _ratio(s2_true, moving_true),
    }


def reference_predictions(truth: MotionClips) -> dict[str, MotionClips]:
    """The zero-motion and mean-motion predictors on the clips of ``truth`` (module docstring).

    ``mean motion`` predicts, for every pair of every clip, the mean true pose6 of the moving clips
    (an oracle of the evaluated flights' own mean motion: what a model that learned the mean motion
    of flights like these predicts).
    """
    mean = truth.stacked("moving").mean(axis=0)
    zero = {k: [np.zeros_like(np.asarray(m, dtype=np.float64)) for m in truth.motions[k]] for k in CLIP_KINDS}
    const = {k: [np.broadcast_to(mean, np.shape(m)).copy() for m in truth.motions[k]] for k in CLIP_KINDS}
    return {ZERO_NAME: MotionClips(zero), MEAN_NAME: MotionClips(const)}


#: Issue 14's targets for a model that reads motion: figure -> (lowest, highest) allowed, None = open.
TARGETS: dict[str, tuple[float | None, float | None]] = {
    "static_fraction": (None, 0.10),
    "reversed_corr_translation": (0.8, None),
    "stride2_ratio": (1.6, 2.4),
}


def targets_met(figures: Mapping) -> dict[str, bool]:
    """Figure -> whether it meets :data:`TARGETS` (an undefined figure meets none)."""
    out = {}
    for key, (lo, hi) in TARGETS.items():
        v = figures.get(key)
        out[key] = v is not None and (lo is None or v >= lo) and (hi is None or v <= hi)
    return out


#: Figures of the report table: (key, header, format).
REPORT_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("moving_pred_trans_m", "moving: pred m/pair", ".4f"),
    ("moving_true_trans_m", "moving: true m/pair", ".4f"),
    ("static_fraction", "static / moving (target <= 0.10)", ".3f"),
    ("reversed_corr_translation", "reversed corr. t (target >= 0.8)", ".3f"),
    ("reversed_corr_rotation", "reversed corr. rot", ".3f"),
    ("reversed_pred_forward_m", "reversed: pred forward m/pair", "+.4f"),
    ("stride2_ratio", "stride 2 / true moving (target 1.6-2.4)", ".3f"),
)


def format_figure(value, fmt: str) -> str:
    """A figure for a table: ``-`` for None (undefined)."""
    return "-" if value is None else format(value, fmt)


def diagnostics_table(rows: Mapping[str, Mapping]) -> str:
    """A markdown table of estimator name -> figures (:func:`score_motion_clips`), one row each."""
    head = "| estimator | " + " | ".join(h for _, h, _ in REPORT_COLUMNS) + " |"
    sep = "|---|" + "---|" * len(REPORT_COLUMNS)
    body = [f"| {name} | " + " | ".join(format_figure(fig.get(k), f) for k, _, f in REPORT_COLUMNS) + " |"
            for name, fig in rows.items()]
    return "\n".join([head, sep, *body]) + "\n"
