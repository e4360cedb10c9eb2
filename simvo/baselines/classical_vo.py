"""A classical monocular visual-odometry baseline on OpenCV (frame-to-frame, essential matrix).

Per consecutive frame pair (i-1, i):

1. grey image, downscaled so its longer side is at most ``max_side_px`` (K scaled alike);
2. Shi-Tomasi corners (``cv2.goodFeaturesToTrack``) tracked with pyramidal Lucas-Kanade
   (``cv2.calcOpticalFlowPyrLK``), kept only if the backward track returns within
   ``fb_max_error_px``; new corners are detected (away from live tracks) whenever fewer than
   ``min_tracks`` survive;
3. ``cv2.findEssentialMat`` (five-point; by default USAC with local optimisation,
   ``cv2.USAC_ACCURATE``, threshold ``ransac_threshold_px``) with the camera K, then
   ``cv2.recoverPose`` (cheirality, with no depth limit so distant terrain counts) gives ``R, t``
   with ``X_i = R X_{i-1} + t`` and ``|t| = 1``; the motion is ``T_{i-1,i} = [R^T | -R^T t]``
   (KITTI camera axes);
4. fallbacks, never an exception: median track displacement below ``min_parallax_px`` (hover
   or pure rotation, E is ill-posed) -> rotation from a RANSAC homography ``H = K R K^-1`` and
   the previous translation direction; fewer than ``min_inliers`` inliers or too few tracks ->
   the previous motion again (constant velocity) or, with none yet, zero motion.

Tuning (on the real Mid-Air frames of ``shared/fixtures/midair``, 1024x1024, 0.8 m and ~0.2 deg per
frame): plain RANSAC gave 0.08-0.23 deg rotation error per frame, LMedS 0.02-0.03, USAC_ACCURATE
0.008 at full resolution (0.02 at 640 px), with translation-direction cosines of 1.000; the
default is therefore USAC_ACCURATE at up to 1024 px. The cost (~0.1 s per 1024 px frame on two
cores) is dominated by decoding, corner detection and tracking, not by the resolution.

Monocular scale is unobservable. The translations come out of unit length and a scale policy
(:data:`ScalePolicy`) makes them metric, using the ground truth:

* ``"oracle"`` (default): each step is scaled to the ground-truth step length
  ``|t_gt(i-1,i)|`` - the common practice for classical baselines in learned-VO papers (e.g.
  the KITTI mono-VO tutorials). Only rotation and translation *direction* are estimated, so its
  translation figures are optimistic: an upper bound for frame-to-frame classical VO.
* ``"sim3"``: unit steps, then one global scale (the Sim(3) Umeyama scale of the whole
  trajectory against the ground truth), as evo's ``--correct_scale``; varying speed then
  shows up as error.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Iterable, Literal, get_args

import numpy as np

from simvo import geometry as geo
from simvo.errors import ConfigError, TrajectoryError
from simvo.trajectory import Trajectory

NAME = "classical VO"
ScalePolicy = Literal["oracle", "sim3"]
SCALE_POLICIES: tuple[str, ...] = get_args(ScalePolicy)
#: Per-step outcome codes of :class:`ClassicalVOResult`.
StepStatus = Literal["essential", "rotation_only", "kept_last", "zero"]


#: OpenCV robust estimators by name (``usac_accurate``: USAC with local optimisation, OpenCV >= 4.5).
_METHODS = {"ransac": "RANSAC", "lmeds": "LMEDS", "usac_accurate": "USAC_ACCURATE", "usac_magsac": "USAC_MAGSAC"}
#: recoverPose's depth limit in baselines (unit |t|); its default of 50 rejects distant terrain.
_CHEIRALITY_DISTANCE = 1e6


@dataclass(frozen=True)
class ClassicalVOConfig:
    """Parameters of the classical baseline (pixel values refer to the working resolution).

    Attributes:
        max_side_px: images whose longer side exceeds this are downscaled (INTER_AREA) first.
        max_corners: corners detected per (re-)detection.
        quality_level: Shi-Tomasi quality relative to the best corner.
        min_distance_px: minimum spacing of corners (and from live tracks on re-detection).
        block_size_px: corner detector window.
        min_tracks: re-detect when fewer live tracks remain.
        lk_window_px: Lucas-Kanade window (square side).
        lk_levels: pyramid levels above the base.
        fb_max_error_px: forward-backward tracking consistency limit.
        ransac_threshold_px: epipolar (Sampson) distance for RANSAC inliers.
        ransac_confidence: RANSAC confidence.
        min_inliers: fewer RANSAC/cheirality inliers -> fallback.
        min_parallax_px: median track displacement below this -> rotation-only step.
        method: robust estimator of findEssentialMat: ransac, lmeds, usac_accurate, usac_magsac.
        seed: OpenCV's RNG seed (RANSAC sampling), set at the start of every run for repeatable results.
    """

    max_side_px: int = 1024
    max_corners: int = 1500
    quality_level: float = 0.01
    min_distance_px: float = 7.0
    block_size_px: int = 7
    min_tracks: int = 500
    lk_window_px: int = 21
    lk_levels: int = 3
    fb_max_error_px: float = 1.0
    ransac_threshold_px: float = 1.0
    ransac_confidence: float = 0.999
    min_inliers: int = 15
    min_parallax_px: float = 0.5
    method: str = "usac_accurate"
    seed: int = 0

    def __post_init__(self) -> None:
        if self.method not in _METHODS:
            raise ConfigError(f"unknown robust estimator {self.method!r}; choose from {', '.join(_METHODS)}")

    def describe(self) -> str:
        """One line of every parameter (for reports)."""
        return ", ".join(f"{k}={v}" for k, v in asdict(self).items())


@dataclass
class ClassicalVOResult:
    """Output of :func:`run_classical_vo`.

    Attributes:
        T_rel_unit: (N-1, 4, 4) motions ``T_{i-1,i}`` with unit (or zero) translation, KITTI camera axes.
        status: (N-1,) how each step was obtained (:data:`StepStatus`).
        num_tracks: (N-1,) tracks used for each step.
        num_inliers: (N-1,) RANSAC/cheirality inliers (0 for fallbacks).
    """

    T_rel_unit: np.ndarray
    status: list[str] = field(default_factory=list)
    num_tracks: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    num_inliers: np.ndarray = field(default_factory=lambda: np.zeros(0, int))

    def status_counts(self) -> dict[str, int]:
        """How many steps took each path."""
        return {s: self.status.count(s) for s in get_args(StepStatus)}


def _grey(rgb: np.ndarray, max_side_px: int) -> tuple[np.ndarray, float]:
    import cv2

    img = np.asarray(rgb)
    grey = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY) if img.ndim == 3 else img
    if grey.dtype != np.uint8:
        grey = np.clip(grey, 0, 255).astype(np.uint8)
    h, w = grey.shape
    s = min(1.0, max_side_px / max(h, w))
    if s < 1.0:
        grey = cv2.resize(grey, (max(1, round(w * s)), max(1, round(h * s))), interpolation=cv2.INTER_AREA)
    return grey, s


def _rotation_from_homography(H: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Closest rotation to ``K^-1 H K`` (pure rotation: ``H = K R K^-1`` up to scale)."""
    M = np.linalg.inv(K) @ H @ K
    U, _, Vt = np.linalg.svd(M)
    R = U @ Vt
    if np.linalg.det(R) < 0:
        R = -R
    return R


class _Tracker:
    """KLT tracks with forward-backward checking and re-detection."""

    def __init__(self, cfg: ClassicalVOConfig):
        import cv2

        self.cv2 = cv2
        self.cfg = cfg
        self.lk = dict(winSize=(cfg.lk_window_px, cfg.lk_window_px), maxLevel=cfg.lk_levels,
                       criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01))

    def detect(self, grey: np.ndarray, existing: np.ndarray | None = None) -> np.ndarray:
        cv2, cfg = self.cv2, self.cfg
        mask = np.full(grey.shape, 255, np.uint8)
        if existing is not None and len(existing):
            for x, y in existing.reshape(-1, 2):
                cv2.circle(mask, (int(round(x)), int(round(y))), int(cfg.min_distance_px), 0, -1)
        want = cfg.max_corners - (0 if existing is None else len(existing))
        if want <= 0:
            return np.zeros((0, 2), np.float32)
        pts = cv2.goodFeaturesToTrack(grey, maxCorners=want, qualityLevel=cfg.quality_level,
                                      minDistance=cfg.min_distance_px, blockSize=cfg.block_size_px, mask=mask)
        return np.zeros((0, 2), np.float32) if pts is None else pts.reshape(-1, 2).astype(np.float32)

    def track(self, prev: np.ndarray, cur: np.ndarray, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(kept points in prev, their positions in cur), forward-backward checked."""
        cv2 = self.cv2
        if len(pts) == 0:
            return pts, pts
        p0 = pts.reshape(-1, 1, 2)
        p1, st1, _ = cv2.calcOpticalFlowPyrLK(prev, cur, p0, None, **self.lk)
        if p1 is None:
            return np.zeros((0, 2), np.float32), np.zeros((0, 2), np.float32)
        p0r, st2, _ = cv2.calcOpticalFlowPyrLK(cur, prev, p1, None, **self.lk)
        fb = np.linalg.norm((p0r - p0).reshape(-1, 2), axis=1)
        h, w = cur.shape
        q = p1.reshape(-1, 2)
        inside = (q[:, 0] >= 0) & (q[:, 0] <= w - 1) & (q[:, 1] >= 0) & (q[:, 1] <= h - 1)
        good = (st1.ravel() == 1) & (st2.ravel() == 1) & (fb < self.cfg.fb_max_error_px) & inside
        return pts.reshape(-1, 2)[good], q[good]


def run_classical_vo(frames_rgb: Iterable[np.ndarray], K, config: ClassicalVOConfig | None = None) -> ClassicalVOResult:
    """Frame-to-frame monocular VO over a sequence of images (see the module docstring).

    Args:
        frames_rgb: images (H, W, 3) uint8 RGB (or (H, W) grey), in order; all the same size.
        K: (3, 3) intrinsics at the images' native resolution, pixels.
        config: parameters (defaults: :class:`ClassicalVOConfig`).

    Returns:
        A :class:`ClassicalVOResult` with N-1 unit-translation motions.
    """
    import cv2

    cfg = config or ClassicalVOConfig()
    cv2.setRNGSeed(int(cfg.seed))
    K = np.asarray(K, dtype=np.float64)
    if K.shape != (3, 3):
        raise ConfigError(f"camera K must be 3x3, got {K.shape}")
    tracker = _Tracker(cfg)
    motions, status, ntracks, ninl = [], [], [], []
    prev = None
    pts = np.zeros((0, 2), np.float32)
    K_work = None
    last = None  # last estimated (R_cur_prev, t_cur_prev unit) or None
    for rgb in frames_rgb:
        grey, s = _grey(rgb, cfg.max_side_px)
        if K_work is None:
            K_work = np.diag([s, s, 1.0]) @ K
            shape = grey.shape
        elif grey.shape != shape:
            raise TrajectoryError(f"frame size changed from {shape} to {grey.shape} within a sequence")
        if prev is None:
            prev, pts = grey, tracker.detect(grey)
            continue
        p0, p1 = tracker.track(prev, grey, pts)
        step, n_in, keep = _estimate_step(cv2, p0, p1, K_work, cfg, last)
        kind, R, t = step
        if kind in ("essential", "rotation_only"):
            last = (R, t)
        motions.append(_motion(R, t))
        status.append(kind)
        ntracks.append(len(p0))
        ninl.append(n_in)
        pts = p1[keep] if keep is not None else p1
        if len(pts) < cfg.min_tracks:
            pts = np.concatenate([pts, tracker.detect(grey, pts)], axis=0)
        prev = grey
    if prev is None:
        raise TrajectoryError("classical VO got no frames")
    T = np.stack(motions) if motions else np.zeros((0, 4, 4))
    return ClassicalVOResult(T, status, np.asarray(ntracks, int), np.asarray(ninl, int))


def _motion(R_cur_prev: np.ndarray, t_cur_prev: np.ndarray) -> np.ndarray:
    """``T_{prev,cur} = inv([R | t])`` from the change of basis ``X_cur = R X_prev + t``."""
    return geo.se3_inverse(geo.se3_from_rt(R_cur_prev, t_cur_prev))


def _estimate_step(cv2, p0, p1, K, cfg: ClassicalVOConfig, last):
    """((kind, R, t), inliers, keep-mask or None) for one pair of tracked point sets."""
    fallback = ("kept_last", *last) if last is not None else ("zero", np.eye(3), np.zeros(3))
    n = len(p0)
    if n < max(cfg.min_inliers, 8):
        return fallback, 0, None
    parallax = float(np.median(np.linalg.norm(p1 - p0, axis=1)))
    p0d, p1d = p0.astype(np.float64), p1.astype(np.float64)
    if parallax < cfg.min_parallax_px:
        H, mask = cv2.findHomography(p0d, p1d, cv2.RANSAC, cfg.ransac_threshold_px)
        if H is None or mask is None or int(mask.sum()) < cfg.min_inliers:
            return fallback, 0, None
        t_dir = last[1] if last is not None else np.zeros(3)
        return ("rotation_only", _rotation_from_homography(H, K), t_dir), int(mask.sum()), mask.ravel() > 0
    E, mask = cv2.findEssentialMat(p0d, p1d, K, method=getattr(cv2, _METHODS[cfg.method]), prob=cfg.ransac_confidence,
                                   threshold=cfg.ransac_threshold_px)
    if E is None or mask is None or E.shape != (3, 3):  # several stacked solutions or none: ill-posed
        return fallback, 0, None
    n_in = int(mask.sum())
    # cheirality: far points (terrain at hundreds of baselines) still count, hence the large distance limit
    n_front, R, t, _, _ = cv2.recoverPose(E, p0d, p1d, K, distanceThresh=_CHEIRALITY_DISTANCE,
                                          mask=mask.copy())
    if n_in < cfg.min_inliers or int(n_front) < cfg.min_inliers // 2 or not np.all(np.isfinite(R)) \
            or not np.all(np.isfinite(t)):
        return fallback, n_in, None
    t = t.ravel()
    t = t / max(np.linalg.norm(t), 1e-12)
    return ("essential", R, t), int(n_in), mask.ravel() > 0


def scale_motions(T_rel_unit, policy: ScalePolicy = "oracle", *, T_gt=None) -> tuple[np.ndarray, float | None]:
    """Make unit-translation motions metric with a :data:`ScalePolicy`, using ground truth.

    Args:
        T_rel_unit: (N-1, 4, 4) motions from :func:`run_classical_vo`.
        policy: ``"oracle"`` (per-step ground-truth step length) or ``"sim3"`` (one global scale).
        T_gt: (N, 4, 4) ground-truth poses of the same frames (KITTI convention).

    Returns:
        ``(T_rel_metric (N-1, 4, 4), global scale or None)``; ``sim3`` on a degenerate estimate
        (all steps zero, collinear) keeps unit steps and returns None.
    """
    from simvo.metrics import AlignmentError, umeyama_alignment

    if policy not in SCALE_POLICIES:
        raise ConfigError(f"unknown classical-VO scale policy {policy!r}; choose {', '.join(SCALE_POLICIES)}")
    T = np.array(T_rel_unit, dtype=np.float64, copy=True)
    T_gt = np.asarray(T_gt, dtype=np.float64)
    if T_gt.shape != (T.shape[0] + 1, 4, 4):
        raise TrajectoryError(f"{T.shape[0]} motions need {T.shape[0] + 1} ground-truth poses, got {T_gt.shape}")
    if policy == "oracle":
        step_m = np.linalg.norm(geo.relative_motions(T_gt)[:, :3, 3], axis=1)
        norm = np.linalg.norm(T[:, :3, 3], axis=1)
        T[:, :3, 3] *= (step_m / np.where(norm > 0, norm, 1.0))[:, None]
        return T, None
    est = geo.compose_relative_motions(T)
    try:
        scale = umeyama_alignment(est[:, :3, 3], T_gt[:, :3, 3], with_scale=True).scale
    except AlignmentError:
        return T, None
    T[:, :3, 3] *= scale
    return T, float(scale)


def classical_vo_trajectory(frames_rgb: Iterable[np.ndarray], K, T_gt, timestamps_s, *,
                            scale: ScalePolicy = "oracle",
                            config: ClassicalVOConfig | None = None) -> tuple[Trajectory, ClassicalVOResult, float | None]:
    """Run the baseline and compose a metric trajectory (KITTI convention, first pose identity).

    Returns:
        ``(trajectory, raw result, global scale or None)``.
    """
    res = run_classical_vo(frames_rgb, K, config)
    T_rel, s = scale_motions(res.T_rel_unit, scale, T_gt=T_gt)
    return Trajectory.from_relative(T_rel, timestamps_s), res, s
