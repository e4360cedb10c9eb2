"""A classical monocular visual-odometry front end on OpenCV (KLT tracks, keyframes, essential matrix).

One implementation serves two callers: :class:`ClassicalFrontEnd` (incremental, one
:class:`FrontEndStep` per pushed camera frame, no ground truth anywhere: what an onboard
visual-inertial filter calls) and :func:`run_classical_vo` (offline, a whole sequence, the
``simvo evaluate --baselines classical`` baseline, which pushes every frame through the same
front end and only then makes the translations metric with a ground-truth scale policy).

Per pushed frame ``i`` (grey, downscaled so its longer side is at most ``max_side_px``, K alike):

1. Shi-Tomasi corners tracked from frame ``i-1`` with pyramidal Lucas-Kanade, kept only if the
   backward track returns within ``fb_max_error_px``; every track remembers where it was in the
   **keyframe** (the last frame a translation direction was measured from). New corners are
   detected away from live tracks when fewer than ``min_tracks`` survive (they join the next
   keyframe).
2. Rotation-only fit (the pure-rotation test): on the tracks seen in the keyframe, the rotation
   ``R`` that best maps keyframe pixels to current ones through the infinite homography
   ``K R K^-1`` (robust least squares, pixel residuals). The median residual is the
   **derotated parallax** - the part of the flow that no rotation explains, i.e. what the
   translation shows.
3. Derotated parallax >= ``keyframe_parallax_mrad`` (an angle: pixels over the focal length):
   ``cv2.findEssentialMat`` (``method``) and ``cv2.recoverPose`` between keyframe and current
   frame, refined by least squares on the
   inliers' Sampson distances (5 parameters: rotation and the translation on the unit sphere);
   the refinement's covariance, scaled by measured calibration factors, gives ``rot_sigma_rad``
   and ``dir_sigma_rad``. The step reports ``R_kf_cur`` and ``t_dir_kf``; the current frame
   becomes the keyframe. Otherwise the keyframe is kept (the translation is not discarded: the
   baseline grows until the parallax suffices), and ``R_kf_cur`` is the 5-parameter fit with the
   translation direction held at its prediction (the last measured direction), or the
   rotation-only fit before any direction is known.
4. ``R_prev_cur = R_kf_prev^T R_kf_cur`` (consistent chain inside a keyframe span). Too few
   tracks: status ``"lost"``, the previous frame-to-frame rotation again with a large sigma,
   and a new keyframe without a direction.

Measured (low missions flown on ground truth at 128 px / 25 Hz and recorded, seed 0, then
``simvo evaluate --baselines classical --lengths 10``; per-pair errors of
:mod:`simvo.metrics.pair_errors`; ci_small with its noise-texture ground; 2-core AMD EPYC,
2026-12-23, with K moved to pixel centres, :class:`ClassicalFrontEnd`):

    mission          direction  rotation   t_rel 10 m  pairs with an essential-matrix direction
    low_straight     1.48 deg   0.054 deg   2.92 %     223 of 224
    low_left_turn    2.46 deg   0.062 deg   2.43 %     238 of 239
    low_start_west   3.16 deg   0.074 deg   3.77 %     214 of 215

(The high missions, ci_small_hop and high_survey from 14-15 m: 10.2 deg, 0.068 deg, 11.9 %.)

(Before: LK + RANSAC at 1 px and a rotation-only test that discarded the translation in 170 of
207 pairs: t_rel 34.6 % on low_straight.)

**A rotation from another sensor** (``push(frame, R_prev_cur_prior)``, the visual-inertial
source's gyroscope): the direction is then solved with that rotation held
(:func:`direction_with_known_rotation`) on every track, without an essential matrix (its inliers:
the tracks within 3 robust sigmas of the held epipolar constraint; the images' own rotation is
then refined with the direction held, 3 parameters). At 128 px the essential matrix's rotation
errs by 0.5-1.7 degrees in turns and its direction by 15-60 degrees with it (the
rotation-translation ambiguity; closed loop, low_left_turn); held, the directions are 0.3-4
degrees off (median 1.5 deg, 90th percentile 2.8 on low_straight in closed loop). Skipping LMedS
(24 ms of a 40 ms frame) took ``simvo bench env``'s VIO episode from 15 to 33 env steps per second
under a profiler (2-core EPYC). ``essential_with_prior=True`` keeps the older order (essential
matrix, then the held solve on its inliers). The sigma scales are calibrated in closed loop
(``--nav vio``, low_straight, low_left_turn, low_start_west, seed 0) so that the angle between the
reported and the true direction over the reported sigma is Rayleigh-distributed (median 1.18, 90th
percentile 2.15): the held solve on every track at a scale of 4 gave medians 0.76 / 0.89 / 0.91 and
90th percentiles 1.40 / 1.76 / 1.67, hence ``held_dir_sigma_scale`` 3 (on the essential matrix's
inliers the same solve needed 4: medians 1.12-1.21, 90th percentiles 2.06-2.39 - set it so with
``essential_with_prior``); the essential matrix's own refinement covariance gave medians of 3.3-3.5
and 90th percentiles of 8.4-8.9 (``dir_sigma_scale`` 4, the tails a gated Gaussian filter must not
read as inconsistency).

With ``fuse_image_rotation`` (default) the held rotation is first weighed against the images'
own (their 5-parameter refinement, by information): a poor gyroscope gives way to the images
instead of bending every direction by its error (config docstring).

**Gravity's direction from another sensor** (``push(frame, down_cam=...)``, the visual-inertial
source's attitude estimate) does two more things:

* no corner is born within ``horizon_band_deg`` of the horizon (translational parallax vanishes
  there, and ci_small's ground edge, an aliased staircase, lies there at altitude). Chosen on
  calibration seeds 10-12 (ci_small_hop, high_survey, low_straight, low_right_turn, 128 px, the
  closed loop on ``vio``, gravity from the stack's own estimate): bands of 0 / 3 / 6 / 10
  deg gave 2 / 3 / 2 / 4 of 12 flights, mean final true errors 2.99 / 3.52 / 2.79 / 2.22 m;
* each direction also carries ``|c| / h``, the distance flown since the keyframe over the keyframe's
  height above the level ground, from the homography the ground induces
  (:func:`ground_displacement_over_height`): the scale the directions lack, tied to a landmark the
  camera keeps seeing. Against the truth on calibration seeds 10-12 (low_straight, low_left_turn,
  low_start_west, ci_small_hop, high_survey; not fused while measured): at 128 px the low missions
  read -0.2 to -4.4 % (median per flight) with a spread of 2-4 % per ratio, the 14-16 m missions
  -1.5 to +14 % with 7-14 %; at 256 px the low missions -1.4 to +1.9 % (0.6-3 %), the high ones
  +0.5 to +9 % (2-10 %). The least-squares sigma alone was 3-9 times too small (errors common to
  the tracks); ``ground_ratio_sigma_scale`` and ``ground_ratio_floor`` are the maximum-likelihood
  fit over both resolutions (median |error| / sigma 0.54 at 128 px and 0.60 at 256 px, 95th
  percentile 1.45 / 2.39).

Monocular scale is unobservable. :func:`run_classical_vo` spreads each measured keyframe direction
over the frame pairs of its span (the direction held in the keyframe's axes, rotated into each
pair's first camera), gives pairs that no direction covers (a span cut short, the end of a
sequence) the last measured direction, and a scale policy (:data:`ScalePolicy`) makes them
metric using the ground truth:

* ``"oracle"`` (default): each step is scaled to the ground-truth step length
  ``|t_gt(i-1,i)|`` - the common practice for classical baselines in learned-VO papers (e.g.
  the KITTI mono-VO tutorials). Only rotation and translation *direction* are estimated, so its
  translation figures are optimistic: an upper bound for monocular classical VO.
* ``"sim3"``: unit steps, then one global scale (the Sim(3) Umeyama scale of the whole
  trajectory against the ground truth), as evo's ``--correct_scale``; varying speed then
  shows up as error.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from functools import lru_cache
from typing import Iterable, Literal, get_args

import numpy as np

from simvo import geometry as geo
from simvo.errors import ConfigError, TrajectoryError
from simvo.trajectory import Trajectory

NAME = "classical VO"
ScalePolicy = Literal["oracle", "sim3"]
SCALE_POLICIES: tuple[str, ...] = get_args(ScalePolicy)
#: Per-step outcome codes of :class:`ClassicalVOResult`: the pair's translation direction came from an
#: essential matrix (its keyframe span ended in one), was borrowed from the last measured direction
#: (``rotation_only``), or the frame was lost (``kept_last``: previous motion again; ``zero``: none yet).
StepStatus = Literal["essential", "rotation_only", "kept_last", "zero"]
#: Per-frame outcome codes of :class:`FrontEndStep`.
FrontEndStatus = Literal["direction", "rotation", "lost"]

#: OpenCV robust estimators by name (``usac_accurate``: USAC with local optimisation, OpenCV >= 4.5).
_METHODS = {"ransac": "RANSAC", "lmeds": "LMEDS", "usac_accurate": "USAC_ACCURATE", "usac_magsac": "USAC_MAGSAC"}
#: recoverPose's depth limit in baselines (unit |t|); its default of 50 rejects distant terrain.
_CHEIRALITY_DISTANCE = 1e6
#: 1-sigma (rad) reported for the rotation of a lost frame (no tracks: the rotation is a guess).
LOST_ROT_SIGMA_RAD = 0.05


@dataclass(frozen=True)
class ClassicalVOConfig:
    """Parameters of the classical front end (pixel values refer to the working resolution).

    Attributes:
        max_side_px: images whose longer side exceeds this are downscaled (INTER_AREA) first.
        upsample: integer factor the (downscaled) image is enlarged by (INTER_CUBIC) before
            corners and tracks (1: off); the pixel values below then refer to the enlarged image.
        max_corners: corners detected per (re-)detection.
        quality_level: Shi-Tomasi quality relative to the best corner.
        min_distance_px: minimum spacing of corners (and from live tracks on re-detection).
        block_size_px: corner detector window.
        min_tracks: re-detect when fewer live tracks remain.
        lk_window_px: Lucas-Kanade window (square side).
        lk_levels: pyramid levels above the base.
        lk_eps_px: Lucas-Kanade stopping step (pixels), at most ``lk_iterations`` iterations.
        fb_max_error_px: forward-backward tracking consistency limit.
        method: robust estimator of findEssentialMat: lmeds, ransac, usac_accurate, usac_magsac.
        ransac_threshold_px: epipolar inlier threshold of the RANSAC-type methods (LMedS needs none).
        ransac_confidence: RANSAC / LMedS confidence.
        min_inliers: fewer essential-matrix inliers (or tracks) -> no direction / lost.
        min_rotation_residual_px: the pure-rotation test: a translation direction is sought only when
            the median residual of the rotation-only fit against the keyframe reaches this (the flow
            no rotation explains rises above the tracking noise).
        keyframe_parallax_mrad: translational parallax since the keyframe (median flow left after the
            essential matrix's rotation, as an angle: pixels over the focal length, milliradians)
            needed to report a translation direction. An angle, not pixels: the keyframe baseline
            is then the same at every resolution (11.72 mrad is 0.75 px at 128 px and 90 deg, 1.5 px
            at 256 px). In pixels, 256 px images reported directions over half the baseline (one
            frame apart while decelerating) whose errors, correlated across tracks, the track
            statistics do not show: 12/27 suite flights at 256 px against 17/27 (``simvo fly
            --suite --nav vio --seeds 0,1,2 --resolution 256``, 2026-12-23; 14 against 7
            "inconsistent" nav faults). The noise thresholds above and below stay in pixels
            (tracking noise is).
        max_keyframe_frames: a keyframe older than this many frames without enough parallax is
            replaced by the current frame (no direction reported; hovering).
        min_keyframe_tracks: fewer tracks surviving since the keyframe -> new keyframe.
        rot_sigma_scale, dir_sigma_scale, held_dir_sigma_scale: calibration factors on the
            least-squares covariances (of the rotation, of the essential matrix's direction, of the
            direction solved with a held rotation)
            (measured, module docstring).
        rot_check_sigma_scale, rotation_gate_sigma: with a held rotation, the images' own rotation
            (refined with the held direction) must agree with it within a chi-square gate (3 dof) of
            the tail probability of a ``rotation_gate_sigma`` Gaussian (5: the filter's gate), the
            images' rotation sigma scaled by ``rot_check_sigma_scale`` (calibrated in closed loop:
            disagreement over the uncalibrated sigma had medians 5.5-7.2 on low_start_west,
            low_straight, ci_small_hop, low_left_turn, seed 0, against a chi(3) median of 1.54);
            else the span gives no direction (rejected: 2-3 per flight, those with 15-110 deg
            direction errors).
        essential_with_prior: with a rotation from another sensor (``push(frame, R_prev_cur_prior)``)
            still run the essential matrix first and solve the held direction on its inliers
            (False: the held solve on every track, its own inliers; no LMedS, which took 24 ms
            of a 40 ms frame in closed loop).
        horizon_band_deg: with the camera's down direction from another sensor
            (``push(frame, down_cam=...)``, the visual-inertial source's attitude estimate), no corner
            is detected on a ray within this angle of the horizon. There a static point's
            translational parallax vanishes (``b sin^2(theta) / h`` for a ground point ``theta``
            below the horizon, level flight at height ``h``, baseline ``b``: 50 times below the
            keyframe parallax at 6 deg from 15 m), so its corners carry rotation only, and the
            ones that do not hold still bias the direction: in ci_small the ground's edge against
            the sky, an aliased staircase that KLT slides along with a clean forward-backward
            check (flow errors of 8-34 px). 0 disables; without ``down_cam`` there is no band
            (the offline baseline). Chosen by measurement on calibration seeds (module docstring).
        fuse_image_rotation: on the held path, weigh the images' own rotation against the other
            sensor's by information before the direction is solved: the images' 5-parameter
            refinement (rotation and direction together, so its covariance carries the
            rotation-translation ambiguity; scaled by ``rot_check_sigma_scale``) against the held
            rotation's summed variance. A good gyroscope keeps its rotation (0.0024 rad/s per
            reading: the prior's variance is a small fraction of the images'); a poor one (0.10-0.12
            rad/s per reading, seeds 3 and 5) gives way to the images, and its directions are no
            longer bent by its error (``f sigma / parallax``). Measured on those seeds (all missions):
            128 px 8/18 -> 13/18 flights reached, 256 px 6/18 -> 16/18. (Weighed against the
            images' rotation with the direction held instead, 3 parameters whose covariance ignores
            the ambiguity: 0/18, every flight a nav fault within 2 s.)
        ground_ratio: with a held rotation and the keyframe's gravity direction, also read the
            distance flown over the keyframe's height from the ground's homography
            (:func:`ground_displacement_over_height`; ``FrontEndStep.ground_ratio``).
        ground_ratio_sigma_scale, ground_ratio_floor: its 1-sigma is
            ``hypot(scale x the least-squares sigma, floor x ratio)``: a maximum-likelihood fit to
            4,626 ratios against the truth on calibration seeds (module docstring); the floor is
            the error common to all the ground's tracks (a flow under-read of 1-3 %), which no
            per-track statistic shows.
        seed: OpenCV's RNG seed (robust sampling), set at every reset for repeatable results.
    """

    max_side_px: int = 1024
    upsample: int = 1
    max_corners: int = 1500
    quality_level: float = 0.01
    min_distance_px: float = 5.0
    block_size_px: int = 5
    min_tracks: int = 500
    lk_window_px: int = 15
    lk_levels: int = 3
    lk_eps_px: float = 0.01
    lk_iterations: int = 30
    fb_max_error_px: float = 0.5
    method: str = "lmeds"
    ransac_threshold_px: float = 0.3
    ransac_confidence: float = 0.999
    min_inliers: int = 15
    min_rotation_residual_px: float = 0.3
    keyframe_parallax_mrad: float = 11.72
    max_keyframe_frames: int = 25
    min_keyframe_tracks: int = 30
    rot_sigma_scale: float = 1.0
    dir_sigma_scale: float = 4.0
    held_dir_sigma_scale: float = 3.0
    essential_with_prior: bool = False
    rot_check_sigma_scale: float = 4.0
    rotation_gate_sigma: float = 5.0
    horizon_band_deg: float = 10.0
    fuse_image_rotation: bool = True
    ground_ratio: bool = True
    ground_ratio_sigma_scale: float = 5.65
    ground_ratio_floor: float = 0.0134
    seed: int = 0

    def __post_init__(self) -> None:
        if self.method not in _METHODS:
            raise ConfigError(f"unknown robust estimator {self.method!r}; choose from {', '.join(_METHODS)}")
        if not self.keyframe_parallax_mrad >= 0:
            raise ConfigError(f"keyframe parallax must be >= 0 mrad, got {self.keyframe_parallax_mrad}")
        if self.upsample < 1:
            raise ConfigError(f"upsample must be a factor >= 1, got {self.upsample}")
        if self.max_keyframe_frames < 1:
            raise ConfigError(f"max keyframe frames must be >= 1, got {self.max_keyframe_frames}")
        if not 0.0 <= self.horizon_band_deg < 90.0:
            raise ConfigError(f"horizon band must be in [0, 90) deg, got {self.horizon_band_deg}")
        if not (self.ground_ratio_sigma_scale > 0.0 and 0.0 <= self.ground_ratio_floor < 1.0):
            raise ConfigError(f"ground ratio sigma scale must be > 0 and its floor in [0, 1), got "
                              f"{self.ground_ratio_sigma_scale} and {self.ground_ratio_floor}")

    def describe(self) -> str:
        """One line of every parameter (for reports)."""
        return ", ".join(f"{k}={v}" for k, v in asdict(self).items())


@dataclass(frozen=True)
class FrontEndStep:
    """What the front end read from one pushed frame (KITTI/OpenCV camera axes: x right, y down, z forward).

    Attributes:
        frame_index: index of the pushed frame (the reset frame is 0).
        status: ``"direction"`` (a translation direction was measured against the keyframe),
            ``"rotation"`` (rotation only: too little parallax since the keyframe, or pure rotation),
            ``"lost"`` (too few tracks; the rotation is the previous one with a large sigma).
        R_prev_cur: (3, 3) rotation of the current camera in the previous camera's axes (the
            rotation part of ``T_{i-1,i}``).
        rot_sigma_rad: 1-sigma of ``R_prev_cur`` per axis (isotropic: covariance ``sigma^2 I3`` of
            the rotation-vector error).
        n_tracks: tracks followed from the previous frame.
        n_inliers: inliers of the estimate (essential matrix, or the rotation-only fit).
        parallax_px: derotated parallax since the keyframe (median, working-resolution pixels).
        keyframe_index: with a direction: the frame index of the keyframe it refers to.
        R_kf_cur: with a direction: (3, 3) rotation of the current camera in the keyframe camera's axes.
        t_dir_kf: with a direction: (3,) unit direction of the camera displacement from the keyframe
            to the current frame, in the keyframe camera's axes.
        dir_sigma_rad: with a direction: 1-sigma of ``t_dir_kf`` per tangent axis (isotropic on the sphere).
        new_keyframe: the current frame is the keyframe from now on (after a direction, a lost
            frame, or a keyframe that aged without parallax).
        ground_ratio, ground_ratio_sigma: with a direction, when the keyframe came with gravity's
            direction (``down_cam``): the length of the camera's displacement since the keyframe
            over the keyframe camera's height above the level ground, read from the homography the
            ground induces (:func:`ground_displacement_over_height`), and its 1-sigma
            (``hypot(ground_ratio_sigma_scale x the least-squares sigma, ground_ratio_floor x
            ratio)``); None otherwise.
    """

    frame_index: int
    status: str
    R_prev_cur: np.ndarray
    rot_sigma_rad: float
    n_tracks: int
    n_inliers: int
    parallax_px: float
    keyframe_index: int | None = None
    R_kf_cur: np.ndarray | None = None
    t_dir_kf: np.ndarray | None = None
    dir_sigma_rad: float | None = None
    new_keyframe: bool = False
    ground_ratio: float | None = None
    ground_ratio_sigma: float | None = None


# ----------------------------------------------------------------------------- image and tracks


def _grey(rgb: np.ndarray, max_side_px: int, upsample: int = 1) -> tuple[np.ndarray, float]:
    """(grey working image, scale from native pixels): downscaled to ``max_side_px``, then enlarged ``upsample`` x."""
    import cv2

    img = np.asarray(rgb)
    grey = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY) if img.ndim == 3 else img
    if grey.dtype != np.uint8:
        grey = np.clip(grey, 0, 255).astype(np.uint8)
    h, w = grey.shape
    s = min(1.0, max_side_px / max(h, w))
    if s < 1.0:
        grey = cv2.resize(grey, (max(1, round(w * s)), max(1, round(h * s))), interpolation=cv2.INTER_AREA)
    if upsample > 1:
        grey = cv2.resize(grey, None, fx=upsample, fy=upsample, interpolation=cv2.INTER_CUBIC)
        s *= upsample
    return grey, s


def _scaled_K(K: np.ndarray, s: float) -> np.ndarray:
    """Intrinsics of an image resized by ``s`` (cv2.resize maps pixel centres ``x -> s x + (s - 1) / 2``)."""
    A = np.array([[s, 0.0, (s - 1.0) / 2.0], [0.0, s, (s - 1.0) / 2.0], [0.0, 0.0, 1.0]])
    return A @ K


class _Tracker:
    """KLT tracks with forward-backward checking and re-detection."""

    def __init__(self, cfg: ClassicalVOConfig):
        import cv2

        self.cv2 = cv2
        self.cfg = cfg
        self.lk = dict(winSize=(cfg.lk_window_px, cfg.lk_window_px), maxLevel=cfg.lk_levels,
                       criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, cfg.lk_iterations, cfg.lk_eps_px))

    def detect(self, grey: np.ndarray, existing: np.ndarray | None = None,
               allowed: np.ndarray | None = None) -> np.ndarray:
        """Corners of ``grey`` away from ``existing`` tracks, only where ``allowed`` ((H, W) bool, or None: anywhere)."""
        cv2, cfg = self.cv2, self.cfg
        mask = np.full(grey.shape, 255, np.uint8) if allowed is None else np.where(allowed, 255, 0).astype(np.uint8)
        if existing is not None and len(existing):
            radius = int(cfg.min_distance_px)
            for x, y in np.rint(existing.reshape(-1, 2)).astype(int).tolist():  # round half to even, as round()
                cv2.circle(mask, (x, y), radius, 0, -1)
        want = cfg.max_corners - (0 if existing is None else len(existing))
        if want <= 0:
            return np.zeros((0, 2), np.float32)
        pts = cv2.goodFeaturesToTrack(grey, maxCorners=want, qualityLevel=cfg.quality_level,
                                      minDistance=cfg.min_distance_px, blockSize=cfg.block_size_px, mask=mask)
        return np.zeros((0, 2), np.float32) if pts is None else pts.reshape(-1, 2).astype(np.float32)

    def track(self, prev: np.ndarray, cur: np.ndarray, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(mask of kept points, positions of all points in cur), forward-backward checked."""
        cv2 = self.cv2
        if len(pts) == 0:
            return np.zeros(0, bool), pts
        p0 = pts.reshape(-1, 1, 2).astype(np.float32)
        p1, st1, _ = cv2.calcOpticalFlowPyrLK(prev, cur, p0, None, **self.lk)
        if p1 is None:
            return np.zeros(len(pts), bool), pts
        p0r, st2, _ = cv2.calcOpticalFlowPyrLK(cur, prev, p1, None, **self.lk)
        fb = np.linalg.norm((p0r - p0).reshape(-1, 2), axis=1)
        h, w = cur.shape
        q = p1.reshape(-1, 2)
        inside = (q[:, 0] >= 0) & (q[:, 0] <= w - 1) & (q[:, 1] >= 0) & (q[:, 1] <= h - 1)
        good = (st1.ravel() == 1) & (st2.ravel() == 1) & (fb < self.cfg.fb_max_error_px) & inside
        return good, q


# ----------------------------------------------------------------------------- two-view geometry


def _normalised(K_inv: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """(n, 3) homogeneous normalised image coordinates ``K^-1 [u, v, 1]`` of pixels (n, 2)."""
    h = np.concatenate([pts, np.ones((len(pts), 1))], axis=1)
    return h @ K_inv.T


def _rotation_residuals_px(R_cur_kf: np.ndarray, x_kf: np.ndarray, x_cur: np.ndarray, f_px: float) -> np.ndarray:
    """(n,) pixel distance between the current points and the keyframe points moved by the infinite homography."""
    y = x_kf @ R_cur_kf.T
    y = y[:, :2] / np.maximum(y[:, 2:3], 1e-9)
    return f_px * np.linalg.norm(y - x_cur[:, :2] / x_cur[:, 2:3], axis=1)


def _huber_cost(r: np.ndarray, f_scale: float) -> float:
    """Huber's cost of residuals ``r`` with threshold ``f_scale`` (scipy's ``loss="huber"`` scaled the same)."""
    a = np.abs(r)
    m = np.minimum(a, f_scale)  # m (a - m / 2): r^2 / 2 inside, f (|r| - f / 2) beyond, the same floats
    return float(np.sum(m * (a - 0.5 * m)))


def huber_gauss_newton(res, n_params: int, f_scale: float, *, max_iterations: int = 20,
                        step: float = 1e-7, jac=None) -> tuple[np.ndarray, np.ndarray]:
    """Minimise ``sum huber(res(x))`` from ``x = 0`` by Levenberg-damped Gauss-Newton with
    iteratively reweighted residuals; returns ``(x, J)`` with ``J`` the Jacobian at the solution
    with the rows beyond ``f_scale`` zeroed (what scipy's ``least_squares(loss="huber")`` reports
    as its "modified" Jacobian, so ``s^2 (J^T J)^-1`` covariances read the same).

    Why by hand: the front end solves 3-5 parameter problems on a few hundred residuals twice per
    frame; ``scipy.optimize.least_squares`` (trust region, finite differences through its
    wrappers) spent ~8 ms per call of the 40 ms a frame took (profile of ``simvo bench env``),
    this loop ~0.5 ms for the same minimum (tests compare the two).

    Args:
        res: ``x (n_params,) -> residuals (m,)``.
        f_scale: Huber's threshold, in the residuals' units.
        step: forward-difference step of the Jacobian (the parameters are small angles).
        jac: ``(x, r) -> J (m, n_params)``, the analytic Jacobian at ``x`` (``r = res(x)``);
            None: forward differences (``n_params`` more residual evaluations per iteration).
    """
    def cost(r):
        return _huber_cost(r, f_scale)

    def forward_differences(x, r):
        J = np.empty((len(r), n_params))
        for k in range(n_params):
            dx = np.zeros(n_params)
            dx[k] = step
            J[:, k] = (res(x + dx) - r) / step
        return J

    jac = jac or forward_differences

    x = np.zeros(n_params)
    r = res(x)
    c = cost(r)
    lam = 1e-4
    for _ in range(max_iterations):
        J = jac(x, r)
        w = np.minimum(1.0, f_scale / np.maximum(np.abs(r), 1e-300))
        A = J.T @ (J * w[:, None])
        g = J.T @ (w * r)
        improved = False
        for _ in range(8):
            try:
                dx = -np.linalg.solve(A + lam * np.diag(np.diag(A) + 1e-18), g)
            except np.linalg.LinAlgError:
                break
            r_new = res(x + dx)
            c_new = cost(r_new)
            if np.isfinite(c_new) and c_new <= c:
                x, r, improved = x + dx, r_new, c - c_new > 1e-12 * max(c, 1e-30)
                c = c_new
                lam = max(lam / 10.0, 1e-9)
                break
            lam *= 10.0
        if not improved or np.max(np.abs(dx)) < 1e-12:
            break
    J = jac(x, r)
    J[np.abs(r) > f_scale] *= np.sqrt(np.finfo(float).eps)
    return x, J


def fit_rotation_only(x_kf: np.ndarray, x_cur: np.ndarray, f_px: float, R0: np.ndarray | None = None):
    """Robust rotation-only fit: ``R_cur_kf`` minimising the infinite-homography pixel residuals.

    Args:
        x_kf, x_cur: (n, 3) normalised homogeneous coordinates of the same points.
        f_px: focal length (pixels) that scales residuals to pixels.
        R0: initial guess (default: the Kabsch rotation of the bearings).

    Returns:
        ``(R_cur_kf (3, 3), residuals_px (n,), inlier mask (n,), covariance of the rotation vector (3, 3))``.
    """
    b1 = x_kf / np.linalg.norm(x_kf, axis=1, keepdims=True)
    b2 = x_cur / np.linalg.norm(x_cur, axis=1, keepdims=True)
    if R0 is None:
        U, _, Vt = np.linalg.svd(b2.T @ b1)
        R0 = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
    inl = np.ones(len(b1), bool)
    R = R0
    cov = np.full((3, 3), np.nan)
    for _ in range(2):
        R, J_sol, r_sol = _rotation_gauss_newton(R, x_kf[inl], x_cur[inl], f_px, 0.5)
        r = _rotation_residuals_px(R, x_kf, x_cur, f_px)
        s = 1.4826 * np.median(r[inl]) + 1e-6
        inl = r < max(3.0 * s, 0.05)
        if inl.sum() < 3:
            inl = np.ones(len(b1), bool)
        cov = _covariance(J_sol, r_sol, 3)
    return R, _rotation_residuals_px(R, x_kf, x_cur, f_px), inl, cov


def _rotation_gauss_newton(R0: np.ndarray, x_a: np.ndarray, x_b: np.ndarray, f_px: float, f_scale: float,
                           max_iterations: int = 10):
    """``R`` (3, 3) minimising the Huber cost of the pixel residuals ``f (pi(R x_a) - pi(x_b))`` from ``R0``:
    Gauss-Newton on a left perturbation ``R <- exp(d) R`` with the analytic Jacobian
    ``f Dpi(y) (-[y]x)`` (``y = R x_a``), reweighted per residual, step halved while the cost rises.
    Returns ``(R, J, r)``: the Jacobian at the solution with the rows beyond ``f_scale`` zeroed (as
    :func:`huber_gauss_newton`) and the (2n,) residuals. The rotation-only fit runs on every frame: by
    hand and analytic, 0.3 ms instead of the 4 ms of finite differences through the generic solver."""
    xb = x_b[:, :2] / x_b[:, 2:3]

    def residuals(R):
        y = x_a @ R.T
        z = np.maximum(y[:, 2], 1e-9)
        return y, z, (f_px * (y[:, :2] / z[:, None] - xb)).ravel()

    def cost(r):
        return _huber_cost(r, f_scale)

    def jacobian(y, z):
        return f_px * _rotational_flow_jacobian(y[:, 0] / z, y[:, 1] / z)  # f Dpi(y) (-[y]x)

    R = R0
    y, z, r = residuals(R)
    c = cost(r)
    for _ in range(max_iterations):
        J = jacobian(y, z)
        w = np.minimum(1.0, f_scale / np.maximum(np.abs(r), 1e-300))
        try:
            d = -np.linalg.solve(J.T @ (J * w[:, None]), J.T @ (w * r))
        except np.linalg.LinAlgError:
            break
        for _ in range(6):
            R_new = geo.so3_exp(d) @ R
            y_new, z_new, r_new = residuals(R_new)
            c_new = cost(r_new)
            if c_new <= c:
                break
            d = d / 2.0
        else:
            break
        R, y, z, r, c = R_new, y_new, z_new, r_new, c_new
        if np.max(np.abs(d)) < 1e-10:
            break
    J = jacobian(y, z)
    J[np.abs(r) > f_scale] *= np.sqrt(np.finfo(float).eps)
    return R, J, r


def _rotational_flow_jacobian(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(2n, 3) derivative of the normalised image point (a, b) (n each) under a small rotation
    ``y <- exp(w) y`` of its ray, rows (da, db) per point interleaved:
    ``[-ab, 1 + a^2, -b]`` and ``[-(1 + b^2), ab, a]`` (times f: the rotational flow in pixels)."""
    ab = a * b
    J = np.empty((len(a), 2, 3))
    J[:, 0, 0], J[:, 0, 1], J[:, 0, 2] = -ab, 1.0 + a * a, -b
    J[:, 1, 0], J[:, 1, 1], J[:, 1, 2] = -(1.0 + b * b), ab, a
    return J.reshape(2 * len(a), 3)


def _covariance(J: np.ndarray, r: np.ndarray, n_params: int) -> np.ndarray:
    """Gauss-Newton covariance ``s^2 (J^T J)^-1`` with ``s^2`` the residual variance."""
    dof = max(len(r) - n_params, 1)
    s2 = float(r @ r) / dof
    try:
        return s2 * np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        return np.full((n_params, n_params), np.nan)


def _sampson_px(R: np.ndarray, t: np.ndarray, x1: np.ndarray, x2: np.ndarray, f_px: float) -> np.ndarray:
    """(n,) signed Sampson distances (pixels) of ``x2^T [t]x R x1 = 0`` for normalised points (n, 3)."""
    E = geo.skew(t) @ R
    Ex1 = x1 @ E.T
    Etx2 = x2 @ E
    num = np.sum(x2 * Ex1, axis=1)
    den = np.sqrt(Ex1[:, 0] ** 2 + Ex1[:, 1] ** 2 + Etx2[:, 0] ** 2 + Etx2[:, 1] ** 2) + 1e-15
    return f_px * num / den


def _sampson_jacobian_px(R: np.ndarray, t: np.ndarray, dR: np.ndarray, dt: np.ndarray, x1: np.ndarray,
                         x2: np.ndarray, f_px: float) -> np.ndarray:
    """(n, k) derivatives of :func:`_sampson_px` along k directions of ``(R, t)``: ``dR`` (k, 3, 3)
    and ``dt`` (k, 3) the derivatives of ``R`` and ``t`` per direction (quotient rule on
    ``f num / den`` with ``dE = [dt]x R + [t]x dR``)."""
    E = geo.skew(t) @ R
    dE = geo.skew(dt) @ R + geo.skew(t) @ dR  # (k, 3, 3)
    Ex1, Etx2 = x1 @ E.T, x2 @ E
    dEx1 = x1 @ dE.transpose(0, 2, 1)  # (k, n, 3)
    dEtx2 = x2 @ dE
    num = np.sum(x2 * Ex1, axis=1)
    den = np.sqrt(Ex1[:, 0] ** 2 + Ex1[:, 1] ** 2 + Etx2[:, 0] ** 2 + Etx2[:, 1] ** 2) + 1e-15
    dnum = np.sum(x2 * dEx1, axis=2)
    dden = (Ex1[:, 0] * dEx1[..., 0] + Ex1[:, 1] * dEx1[..., 1]
            + Etx2[:, 0] * dEtx2[..., 0] + Etx2[:, 1] * dEtx2[..., 1]) / den
    return (f_px * (dnum / den - num * dden / den ** 2)).T


def refine_relative_pose(R0: np.ndarray, t0: np.ndarray, x1: np.ndarray, x2: np.ndarray, f_px: float,
                         fix_direction: bool = False):
    """Least-squares refinement of ``X2 = R X1 + t`` (|t| = 1) on Sampson distances, with its covariance.

    Args:
        R0, t0: initial rotation (3, 3) and unit translation (3,) (the change of basis from camera 1 to 2).
        x1, x2: (n, 3) normalised homogeneous coordinates of inlier correspondences.
        f_px: focal length scaling residuals to pixels.
        fix_direction: hold ``t`` at ``t0`` (3 parameters: a rotation fit that lets a known
            translation explain its part of the flow).

    Returns:
        ``(R, t, residuals_px, cov_rot (3, 3), cov_dir (2, 2) or None)``; the covariances are of
        the left-multiplied rotation-vector correction and of ``t``'s tangent-plane angles.
    """
    t0 = t0 / np.linalg.norm(t0)
    B = geo.normal_basis(t0).T  # (3, 2): the tangent plane's axes as columns

    def unpack(p):
        R = geo.so3_exp(p[:3]) @ R0
        if fix_direction:
            return R, t0
        d = B @ p[3:5]
        th = np.linalg.norm(d)
        t = t0 * np.cos(th) + (d / th * np.sin(th) if th > 1e-12 else d)
        return R, t

    def res(p):
        R, t = unpack(p)
        return _sampson_px(R, t, x1, x2, f_px)

    def jac(p, r):
        # R = exp(w) R0: dR/dw_k = [J_l(w) e_k]x R; t = cos|d| t0 + sin|d| d/|d| with d = B q
        R, t = unpack(p)
        Jl = geo.so3_left_jacobian(p[:3])
        dR = geo.skew(Jl.T) @ R  # row k of Jl.T is the column J_l e_k
        dt = np.zeros((3, 3))
        if not fix_direction:
            d = B @ p[3:5]
            th = float(np.linalg.norm(d))
            if th > 1e-12:
                u = d / th
                dt_dd = (-np.sin(th) * np.outer(t0, u) + np.sin(th) / th * (np.eye(3) - np.outer(u, u))
                         + np.cos(th) * np.outer(u, u))
            else:
                dt_dd = np.eye(3)
            dR = np.concatenate([dR, np.zeros((2, 3, 3))])
            dt = np.concatenate([dt, (dt_dd @ B).T])
        return _sampson_jacobian_px(R, t, dR, dt, x1, x2, f_px)

    n_par = 3 if fix_direction else 5
    p_sol, J_sol = huber_gauss_newton(res, n_par, 0.3, jac=jac)
    R, t = unpack(p_sol)
    r = res(p_sol)
    cov = _covariance(J_sol, r, n_par)
    return R, t, r, cov[:3, :3], (None if fix_direction else cov[3:5, 3:5])


def direction_with_known_rotation(R_cur_kf: np.ndarray, x_kf: np.ndarray, x_cur: np.ndarray, f_px: float,
                                  iterations: int = 5) -> tuple[np.ndarray, float] | None:
    """The unit translation ``t`` (``X_cur = R X_kf + t``, current camera axes) of an epipolar geometry
    whose rotation ``R_cur_kf`` is known, from normalised rays (n, 3) of the same points in both frames,
    and its 1-sigma per tangent axis (rad); None when ill-posed.

    With the rotation held the epipolar constraint ``t . (R x_kf  x  x_cur) = 0`` is linear in ``t``:
    ``t`` is the null vector of the stacked ``a_i = R x_kf,i x x_cur,i`` (each residual has a noise
    of about the tracking noise over the focal length), solved with Cauchy-weighted iterations
    (scale: 1.4826 x the median residual); the sign puts most points in front of both cameras.
    The covariance is the weighted least squares one on the unit sphere."""
    Rx1 = x_kf @ R_cur_kf.T
    a = geo.cross_rows(Rx1, x_cur)
    if len(a) < 8 or not np.all(np.isfinite(a)):
        return None
    w = np.ones(len(a))
    for _ in range(iterations):
        _, _, vt = np.linalg.svd(a * np.sqrt(w)[:, None], full_matrices=False)
        t = vt[-1]
        r = a @ t
        s = 1.4826 * float(np.median(np.abs(r))) + 1e-12
        w = 1.0 / (1.0 + (r / (2.5 * s)) ** 2)
    # cheirality: depth along x_kf of each point, lambda1 = -(x2 x t).(x2 x R x1) / |x2 x R x1|^2
    c = geo.cross_rows(x_cur, Rx1)
    depth = -np.einsum("ij,ij->i", geo.cross_rows(x_cur, t), c) / np.maximum(np.einsum("ij,ij->i", c, c), 1e-18)
    if np.sum(depth > 0) < np.sum(depth < 0):
        t = -t
    J = a @ geo.normal_basis(t).T  # (n, 2)
    try:
        cov = s ** 2 * np.linalg.inv((J * w[:, None]).T @ J)
    except np.linalg.LinAlgError:
        return None
    sig = _sigma_from_cov(cov, 2)
    return (t, sig) if np.isfinite(sig) else None


def ground_displacement_over_height(R_cur_kf: np.ndarray, down_kf: np.ndarray, x_kf: np.ndarray, x_cur: np.ndarray,
                                    f_px: float, *, min_points: int = 15, f_scale_px: float = 0.5
                                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The camera's displacement from the keyframe over the keyframe's height above a level ground plane,
    from the homography the ground induces, with the rotation held: ``(c / h (3,), cov (3, 3), inlier mask)``
    or None when ill-posed.

    Points on the plane ``down . X_kf = h`` (``down_kf``: unit gravity in the keyframe camera's axes;
    ``h``: the keyframe camera's height above the plane) map as ``X_cur ~ R x_kf + w (down . x_kf)``
    with ``w = t / h`` (``X_cur = R X_kf + t``, ``t = -R c``, ``c``: the current camera in keyframe
    axes): three unknowns, linear given ``R_cur_kf``. Only rays at least a little below the horizon
    (``down . x_kf > 0``) can be on the ground; a linear solve of ``x_cur x (R x_kf + w s) = 0`` starts
    a Huber-weighted Gauss-Newton on the pixel residuals (``f_scale_px``), the inliers are the points
    whose residual norm is within 3 x 1.4826 x the median norm (points off the plane - obstacles,
    trees - have other flows), and the inliers' fit gives ``w`` and its covariance
    ``s^2 (J^T J)^-1`` (``J`` the Huber-modified Jacobian, rows beyond ``f_scale_px`` zeroed as in
    :func:`huber_gauss_newton`; ``s``: 1.4826 x their median
    residual). Returned as ``c / h = -R^T w`` with the covariance rotated alike.

    Why: a direction says nothing about the distance flown, and the accelerometer alone lets the
    along-track speed random-walk in cruise; the ground is a landmark the camera keeps seeing, so
    ``|c| / h`` holds the scale to the height (a monocular optical-flow sensor's ``v / h``) without
    a chain of relative scales whose errors add up.
    """
    d = np.asarray(down_kf, float)
    d = d / np.linalg.norm(d)
    s = x_kf @ d
    below = s > 1e-3
    if int(below.sum()) < min_points:
        return None
    Rx = x_kf @ np.asarray(R_cur_kf, float).T
    xn = x_cur / x_cur[:, 2:3]

    def fit(sel, w0):
        xk, xc, ss = Rx[sel], xn[sel], s[sel]

        def res(dw):
            q = xk + np.outer(ss, w0 + dw)
            return (f_px * (q[:, :2] / q[:, 2:3] - xc[:, :2])).ravel()

        def jac(dw, r):
            q = xk + np.outer(ss, w0 + dw)
            iz = 1.0 / q[:, 2]
            J = np.zeros((len(q), 2, 3))
            J[:, 0, 0] = J[:, 1, 1] = iz
            J[:, 0, 2] = -q[:, 0] * iz * iz
            J[:, 1, 2] = -q[:, 1] * iz * iz
            return (f_px * ss[:, None, None] * J).reshape(-1, 3)

        dw, J = huber_gauss_newton(res, 3, f_scale_px, jac=jac)
        return w0 + dw, res(dw).reshape(-1, 2), J

    # linear start: s [x_cur]_x w = -[x_cur]_x R x_kf (two independent rows of the cross product per point)
    xc = xn[below]
    sb = s[below]
    zero = np.zeros(len(xc))
    A = np.concatenate([np.stack([zero, -sb, sb * xc[:, 1]], 1), np.stack([sb, zero, -sb * xc[:, 0]], 1)])
    rhs_v = geo.cross_rows(xc, Rx[below])
    b = -np.concatenate([rhs_v[:, 0], rhs_v[:, 1]])
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(b))):
        return None
    w0 = np.linalg.lstsq(A, b, rcond=None)[0]
    w, r2, _ = fit(below, w0)
    e = np.linalg.norm(r2, axis=1)
    idx = np.flatnonzero(below)
    keep = e <= 3.0 * 1.4826 * float(np.median(e)) + 1e-12
    if int(keep.sum()) < min_points:
        return None
    inl = np.zeros(len(x_kf), bool)
    inl[idx[keep]] = True
    w, r2, J = fit(inl, w)
    scale = 1.4826 * float(np.median(np.abs(r2)))
    try:
        cov_w = scale ** 2 * np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        return None
    Rt = np.asarray(R_cur_kf, float).T
    c_over_h = -Rt @ w
    cov = Rt @ cov_w @ Rt.T
    if not (np.all(np.isfinite(c_over_h)) and np.all(np.isfinite(cov))):
        return None
    return c_over_h, cov, inl


def pair_rotation_sigma_rad(x_cur: np.ndarray, noise_px: float, f_px: float) -> float:
    """Per-axis 1-sigma (rad) of a rotation read from points ``x_cur`` (n, 3, normalised) with ``noise_px`` of flow noise.

    The Gauss-Newton information of the rotational flow (:func:`_rotational_flow_jacobian` at each
    point) over the points, ``cov = noise^2 (J^T J)^-1``;
    ``sqrt(trace(cov) / 3)``.
    """
    J = _rotational_flow_jacobian(x_cur[:, 0] / x_cur[:, 2], x_cur[:, 1] / x_cur[:, 2])
    try:
        cov = (noise_px / f_px) ** 2 * np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        return float("nan")
    return float(np.sqrt(max(np.trace(cov), 0.0) / 3))


@lru_cache(maxsize=8)
def _chi3_limit(gate_sigma: float) -> float:
    """The norm a 3-D standard normal exceeds with the two-sided tail probability of ``gate_sigma``."""
    from scipy.stats import chi2, norm

    return float(np.sqrt(chi2.ppf(1.0 - 2.0 * norm.sf(gate_sigma), 3)))


def _sigma_from_cov(cov: np.ndarray | None, dims: int) -> float:
    if cov is None or not np.all(np.isfinite(cov)):
        return float("nan")
    return float(np.sqrt(max(np.trace(cov), 0.0) / dims))


# ----------------------------------------------------------------------------- the front end


class ClassicalFrontEnd:
    """Incremental classical front end (module docstring): push one camera frame at a time.

    Uses no ground truth. ``reset(frame)`` starts a sequence (the frame is index 0 and the first
    keyframe); each ``push(frame)`` returns a :class:`FrontEndStep` for that frame.

    Args:
        K: (3, 3) intrinsics of the frames it is pushed (native resolution, pixels), in simvo's
            pixel convention (pixel corners at integers: :func:`simvo.geometry.intrinsics_from_fov`,
            Mid-Air's ``cx = W/2``). OpenCV's corners and tracks have pixel centres at integers,
            so the front end moves the principal point by -0.5 px
            (:func:`simvo.geometry.intrinsics_to_pixel_centres`). Used as given, that half pixel
            put the focus of expansion of a straight forward flight 0.5 px off: directions 0.21-0.30
            deg off at 256 px (ci_small rendered, 5-20 cm steps; 0.03-0.12 deg converted: the
            test), a bias of half a claimed sigma in the closed-loop directions at 256 px.
        config: :class:`ClassicalVOConfig` (defaults when None).
    """

    def __init__(self, K, config: ClassicalVOConfig | None = None):
        K = np.asarray(K, dtype=np.float64)
        if K.shape != (3, 3):
            raise ConfigError(f"camera K must be 3x3, got {K.shape}")
        self.K = K
        self.K_pixel_centres = geo.intrinsics_to_pixel_centres(K)
        self.cfg = config or ClassicalVOConfig()
        self._tracker = _Tracker(self.cfg)
        self._started = False

    # state: prev grey, pts (n,2) in prev, kf_pts (n,2) NaN where born after the keyframe
    def reset(self, frame_rgb, down_cam=None) -> None:
        """Start a new sequence at ``frame_rgb`` ((H, W, 3) uint8 RGB or (H, W) grey): frame 0, the keyframe.
        ``down_cam``: as in :meth:`push`."""
        import cv2

        cv2.setRNGSeed(int(self.cfg.seed))
        grey, s = _grey(frame_rgb, self.cfg.max_side_px, self.cfg.upsample)
        self.K_work = _scaled_K(self.K_pixel_centres, s)
        self.K_inv = np.linalg.inv(self.K_work)
        self.f_px = float(np.sqrt(self.K_work[0, 0] * self.K_work[1, 1]))
        self.shape = grey.shape
        self.prev = grey
        self._rays = None
        self._down_cur = None if down_cam is None else np.asarray(down_cam, float).reshape(3).copy()
        self.kf_down = self._down_cur
        self.pts = self._tracker.detect(grey, allowed=self._away_from_horizon(down_cam))
        self.kf_pts = self.pts.astype(np.float64).copy()
        self.index = 0
        self.kf_index = 0
        self.R_kf_prev = np.eye(3)
        self.R_kf_cur_prior = np.eye(3)
        self.kf_prior_var = 0.0
        self.rejected_spans = 0  # keyframe spans whose images disagreed with the held rotation
        self.last_R_prev_cur = None
        self.last_dir_kf = None  # last measured direction, expressed in the current keyframe's axes
        self.last_dir_frames = 1
        self._started = True

    def push(self, frame_rgb, R_prev_cur_prior=None, prior_sigma_rad: float | None = None,
             down_cam=None) -> FrontEndStep:
        """Read the next frame; returns its :class:`FrontEndStep` (never raises on bad imagery).

        ``R_prev_cur_prior``: (3, 3) the rotation since the previous frame from another sensor (a
        visual-inertial caller's gyroscope, camera axes), or None. While every frame since the
        keyframe has one, a measured translation direction is solved with that rotation held
        (:func:`direction_with_known_rotation`) instead of the essential matrix's: at small fields
        of view and baselines a rotation error of a degree turns into tens of degrees of direction
        (the rotation-translation ambiguity); the reported rotations stay the images' own.
        ``prior_sigma_rad``: that rotation's 1-sigma per axis (the gyroscope's angle random walk
        over the frame interval); summed in variance over the keyframe span, it enters the held
        direction's sigma as the direction error a rotation error gives, ``f sigma / parallax``
        (a rotation error shifts the flow by ``f sigma`` pixels against ``parallax`` pixels of
        translational flow).
        ``down_cam``: (3,) the direction of gravity in this frame's camera axes (x right, y down, z
        forward) from another sensor (the visual-inertial caller's attitude estimate): new corners
        are then detected only outside ``horizon_band_deg`` of the horizon, and a direction whose
        keyframe had one also reads the ground's ``ground_ratio``; None: neither. A non-finite or
        zero ``down_cam`` raises :class:`~simvo.errors.TrajectoryError` (a caller's bug, not
        imagery)."""
        if not self._started:
            raise TrajectoryError("ClassicalFrontEnd.push before reset(first frame)")
        cfg = self.cfg
        grey, _ = _grey(frame_rgb, cfg.max_side_px, cfg.upsample)
        if grey.shape != self.shape:
            raise TrajectoryError(f"frame size changed from {self.shape} to {grey.shape} within a sequence")
        self.index += 1
        self._down_cur = None if down_cam is None else np.asarray(down_cam, float).reshape(3).copy()
        self.R_kf_cur_prior = (None if R_prev_cur_prior is None or self.R_kf_cur_prior is None
                               else self.R_kf_cur_prior @ np.asarray(R_prev_cur_prior, float))
        self.kf_prior_var += 0.0 if prior_sigma_rad is None else float(prior_sigma_rad) ** 2
        good, q = self._tracker.track(self.prev, grey, self.pts)
        n_tracks = int(good.sum())
        pts, kf_pts = q[good], self.kf_pts[good]
        seen = np.all(np.isfinite(kf_pts), axis=1)
        step = self._estimate(pts[seen], kf_pts[seen], n_tracks)
        if step.new_keyframe:
            kf_pts = pts.astype(np.float64).copy()
        if len(pts) < cfg.min_tracks:
            new = self._tracker.detect(grey, pts, allowed=self._away_from_horizon(down_cam))
            pts = np.concatenate([pts, new], axis=0)
            # corners found now are seen in the keyframe only if the current frame is the keyframe
            kf_new = new.astype(np.float64) if step.new_keyframe else np.full((len(new), 2), np.nan)
            kf_pts = np.concatenate([kf_pts, kf_new], axis=0)
        self.pts, self.kf_pts, self.prev = pts.astype(np.float32), kf_pts, grey
        return step

    def _away_from_horizon(self, down_cam) -> np.ndarray | None:
        """(H, W) bool: the working image's pixels whose rays are at least ``horizon_band_deg`` above or
        below the horizon given ``down_cam`` (None without it, or with the band off)."""
        band = float(self.cfg.horizon_band_deg)
        if down_cam is None or band <= 0.0:
            return None
        d = np.asarray(down_cam, dtype=np.float64).reshape(3)
        n = float(np.linalg.norm(d))
        if not np.isfinite(n) or n < 1e-9:
            raise TrajectoryError(f"down_cam must be a finite non-zero 3-vector, got {d}")
        if self._rays is None:  # unit rays of the pixel centres (OpenCV's integer pixel positions)
            h, w = self.shape
            u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
            rays = np.stack([u, v, np.ones_like(u)], axis=-1) @ self.K_inv.T
            self._rays = rays / np.linalg.norm(rays, axis=-1, keepdims=True)
        return np.abs(self._rays @ (d / n)) >= np.sin(np.radians(band))

    def _new_keyframe(self) -> None:
        self.kf_index = self.index
        self.kf_down = self._down_cur
        self.R_kf_prev = np.eye(3)
        self.R_kf_cur_prior = np.eye(3)
        self.kf_prior_var = 0.0

    def _estimate(self, p_cur: np.ndarray, p_kf: np.ndarray, n_tracks: int) -> FrontEndStep:
        import cv2

        cfg, i = self.cfg, self.index
        n = len(p_cur)
        if n < max(cfg.min_inliers, 8):
            R_pc = self.last_R_prev_cur if self.last_R_prev_cur is not None else np.eye(3)
            self._rotate_direction(self.R_kf_prev @ R_pc)
            self._new_keyframe()
            return FrontEndStep(i, "lost", R_pc.copy(), LOST_ROT_SIGMA_RAD, n_tracks, 0, float("nan"), new_keyframe=True)
        x_kf, x_cur = _normalised(self.K_inv, p_kf.astype(np.float64)), _normalised(self.K_inv, p_cur.astype(np.float64))
        # pure-rotation test: the flow that no rotation explains must rise above the tracking noise ...
        R_rot, r_rot, inl_rot, cov_rot = fit_rotation_only(x_kf, x_cur, self.f_px, R0=self.R_kf_prev.T)
        parallax = float(np.median(r_rot))
        found = None
        held_path = self.R_kf_cur_prior is not None and not cfg.essential_with_prior
        if parallax >= cfg.min_rotation_residual_px:
            found = self._held(x_kf, x_cur) if held_path else self._essential(cv2, p_kf, p_cur, x_kf, x_cur)
        if found is not None:
            # cov_d: the essential matrix's direction covariance, or on the held path (sigma, rotation, variance)
            R_cur_kf, t_cur_kf, n_in, cov_r, cov_d, inl, noise_px = found
            # ... and the flow the translation explains (what the essential matrix's rotation leaves) must
            # give a baseline: sideways motion is largely absorbed by a rotation-only fit, not by this
            parallax = float(np.median(_rotation_residuals_px(R_cur_kf, x_kf[inl], x_cur[inl], self.f_px)))
            if parallax >= cfg.keyframe_parallax_mrad * 1e-3 * self.f_px:
                R_kf_cur = R_cur_kf.T
                t_dir = -R_kf_cur @ t_cur_kf  # camera displacement kf -> cur in kf axes
                t_dir /= np.linalg.norm(t_dir)
                R_pc = self.R_kf_prev.T @ R_kf_cur
                sig_r = cfg.rot_sigma_scale * pair_rotation_sigma_rad(x_cur[inl], noise_px, self.f_px)
                if held_path:
                    sig_held, R_held_cur_kf, held_var = cov_d
                    held, sig_d = (t_cur_kf, sig_held), float("nan")
                else:
                    sig_d = cfg.dir_sigma_scale * _sigma_from_cov(cov_d, 2)
                    R_held_cur_kf = None if self.R_kf_cur_prior is None else self.R_kf_cur_prior.T
                    held_var = self.kf_prior_var
                    held = (None if R_held_cur_kf is None else
                            direction_with_known_rotation(R_held_cur_kf, x_kf[inl], x_cur[inl], self.f_px))
                if held is not None:  # the other sensor's rotation resolves the ambiguity
                    t_cur_kf_held, sig_held = held
                    t_dir = -R_held_cur_kf.T @ t_cur_kf_held
                    t_dir /= np.linalg.norm(t_dir)
                    sig_d = cfg.held_dir_sigma_scale * sig_held
                    if held_var > 0.0:  # what the held rotation's own error bends the direction by
                        sig_d = float(np.hypot(sig_d, self.f_px * np.sqrt(held_var) / max(parallax, 1e-6)))
                ratio, ratio_sig = self._ground_ratio(x_kf, x_cur, R_held_cur_kf)
                kf = self.kf_index
                self.last_dir_kf = R_cur_kf @ t_dir  # the same direction in the new keyframe's axes
                self.last_dir_frames = max(i - kf, 1)
                self.last_R_prev_cur = R_pc
                self._new_keyframe()
                return FrontEndStep(i, "direction", R_pc, sig_r, n_tracks, n_in, parallax, keyframe_index=kf,
                                    R_kf_cur=R_kf_cur, t_dir_kf=t_dir, dir_sigma_rad=sig_d, new_keyframe=True,
                                    ground_ratio=ratio, ground_ratio_sigma=ratio_sig)
        R_cur_kf, n_in = R_rot, int(inl_rot.sum())
        noise_px = float(np.median(r_rot[inl_rot])) / 1.1774  # median |2-D Gaussian| = 1.1774 sigma
        if self.last_dir_kf is not None:
            # the translation since the keyframe is predicted along the last measured direction: let it
            # explain its share of the flow instead of biasing the rotation
            t_pred_cur = -(R_rot @ self.last_dir_kf)  # X_cur = R X_kf + t, t = -R c
            Rf, _, r_f, _, _ = refine_relative_pose(R_rot, t_pred_cur, x_kf[inl_rot], x_cur[inl_rot], self.f_px,
                                                    fix_direction=True)
            R_cur_kf, noise_px = Rf, 1.4826 * float(np.median(np.abs(r_f)))
        R_kf_cur = R_cur_kf.T
        R_pc = self.R_kf_prev.T @ R_kf_cur
        sig_r = cfg.rot_sigma_scale * pair_rotation_sigma_rad(x_cur[inl_rot], noise_px, self.f_px)
        self.R_kf_prev = R_kf_cur
        self.last_R_prev_cur = R_pc
        aged = i - self.kf_index >= cfg.max_keyframe_frames or n < cfg.min_keyframe_tracks
        if aged:
            self._rotate_direction(R_kf_cur)  # carry the last direction into the new keyframe's axes
            self._new_keyframe()
        return FrontEndStep(i, "rotation", R_pc, sig_r, n_tracks, n_in, parallax, new_keyframe=aged)

    def _ground_ratio(self, x_kf, x_cur, R_cur_kf) -> tuple[float | None, float | None]:
        """``(|c| / h, its sigma)`` from the ground's homography with the held rotation ``R_cur_kf`` (the
        keyframe's gravity direction needed), or ``(None, None)``."""
        cfg = self.cfg
        if not cfg.ground_ratio or self.kf_down is None or R_cur_kf is None:
            return None, None
        out = ground_displacement_over_height(R_cur_kf, self.kf_down, x_kf, x_cur, self.f_px,
                                              min_points=cfg.min_inliers)
        if out is None:
            return None, None
        c_over_h, cov, _ = out
        ratio = float(np.linalg.norm(c_over_h))
        if not ratio > 0.0:
            return None, None
        u = c_over_h / ratio
        sig = float(np.hypot(cfg.ground_ratio_sigma_scale * np.sqrt(max(u @ cov @ u, 0.0)),
                             cfg.ground_ratio_floor * ratio))
        return (ratio, sig) if np.isfinite(sig) and sig > 0 else (None, None)

    def _rotate_direction(self, R_kf_newkf: np.ndarray) -> None:
        if self.last_dir_kf is not None:
            self.last_dir_kf = R_kf_newkf.T @ self.last_dir_kf

    def _held(self, x_kf, x_cur):
        """The :meth:`_essential` tuple without an essential matrix, where every frame since the
        keyframe came with another sensor's rotation: the direction solved with that rotation held
        (:func:`direction_with_known_rotation`, on every track, Cauchy-weighted), its inliers the
        tracks within 3 robust sigmas of the epipolar constraint, then the images' own rotation
        refined with the direction held. In ``cov_d``'s place: ``(sigma, R_cur_kf, variance)``, the
        held solve's sigma and the rotation it held with its per-axis variance (the other sensor's,
        or with ``fuse_image_rotation`` weighed against the images'). None when ill-posed."""
        cfg = self.cfg
        R_prior_cur_kf = self.R_kf_cur_prior.T
        held = direction_with_known_rotation(R_prior_cur_kf, x_kf, x_cur, self.f_px)
        if held is None:
            return None
        t, sig = held
        r = geo.cross_rows(x_kf @ R_prior_cur_kf.T, x_cur) @ t
        inl = np.abs(r) <= 3.0 * 1.4826 * float(np.median(np.abs(r))) + 1e-15
        n_in = int(inl.sum())
        if n_in < cfg.min_inliers:
            return None
        R, _, res_px, cov_r, _ = refine_relative_pose(R_prior_cur_kf, t, x_kf[inl], x_cur[inl], self.f_px,
                                                      fix_direction=True)
        if not np.all(np.isfinite(R)):
            return None
        # the images must agree with the rotation they were solved with: tracks that a rotation other than
        # the gyroscope's explains better (a bad keyframe span) give no direction
        noise_px = 1.4826 * float(np.median(np.abs(res_px)))
        sig_img = cfg.rot_check_sigma_scale * pair_rotation_sigma_rad(x_cur[inl], noise_px, self.f_px)
        disagreement = geo.rotation_angle(R.T @ R_prior_cur_kf)
        if disagreement > _chi3_limit(cfg.rotation_gate_sigma) * float(np.hypot(sig_img, np.sqrt(self.kf_prior_var))):
            self.rejected_spans += 1
            return None
        R_held, var_held = R_prior_cur_kf, self.kf_prior_var
        if cfg.fuse_image_rotation and self.kf_prior_var > 0.0:
            # the images' own rotation (5 parameters: rotation and direction together, so its covariance
            # carries the rotation-translation ambiguity), weighed against the gyroscope's by information
            Rj, _, _, cov_j, _ = refine_relative_pose(R_prior_cur_kf, t, x_kf[inl], x_cur[inl], self.f_px)
            if np.all(np.isfinite(Rj)) and np.all(np.isfinite(cov_j)):
                S_img = cfg.rot_check_sigma_scale ** 2 * cov_j
                try:
                    info_img = np.linalg.inv(S_img)
                    S_f = np.linalg.inv(np.eye(3) / self.kf_prior_var + info_img)
                except np.linalg.LinAlgError:
                    S_f = None
                if S_f is not None:
                    d = S_f @ info_img @ geo.so3_log(Rj @ R_prior_cur_kf.T)
                    R_f = geo.so3_exp(d) @ R_prior_cur_kf
                    again = direction_with_known_rotation(R_f, x_kf, x_cur, self.f_px)
                    if again is not None:
                        t, sig = again
                        R_held, var_held = R_f, float(np.trace(S_f)) / 3.0
        return R, t, n_in, cov_r, (sig, R_held, var_held), inl, noise_px

    def _essential(self, cv2, p_kf, p_cur, x_kf, x_cur):
        """(R_cur_kf, unit t_cur_kf, inlier count, cov_rot, cov_dir, inlier mask, noise_px) from an essential
        matrix (noise_px: robust scale of the refined Sampson distances), or None."""
        cfg = self.cfg
        p0d, p1d = p_kf.astype(np.float64), p_cur.astype(np.float64)
        E, mask = cv2.findEssentialMat(p0d, p1d, self.K_work, method=getattr(cv2, _METHODS[cfg.method]),
                                       prob=cfg.ransac_confidence, threshold=cfg.ransac_threshold_px)
        if E is None or mask is None or E.shape != (3, 3):  # several stacked solutions or none: ill-posed
            return None
        n_in = int(mask.sum())
        if n_in < cfg.min_inliers:
            return None
        # cheirality: far points (terrain at hundreds of baselines) still count, hence the large distance limit
        n_front, R, t, _, _ = cv2.recoverPose(E, p0d, p1d, self.K_work, distanceThresh=_CHEIRALITY_DISTANCE,
                                              mask=mask.copy())
        if int(n_front) < cfg.min_inliers // 2 or not np.all(np.isfinite(R)) or not np.all(np.isfinite(t)):
            return None
        inl = mask.ravel() > 0
        t = t.ravel() / max(np.linalg.norm(t), 1e-12)
        R, t, r, cov_r, cov_d = refine_relative_pose(R, t, x_kf[inl], x_cur[inl], self.f_px)
        if not (np.all(np.isfinite(R)) and np.all(np.isfinite(t))):
            return None
        return R, t, n_in, cov_r, cov_d, inl, 1.4826 * float(np.median(np.abs(r)))


# ----------------------------------------------------------------------------- offline baseline


@dataclass
class ClassicalVOResult:
    """Output of :func:`run_classical_vo`.

    Attributes:
        T_rel_unit: (N-1, 4, 4) motions ``T_{i-1,i}`` with unit (or zero) translation, KITTI camera axes.
        status: (N-1,) how each step's translation was obtained (:data:`StepStatus`).
        num_tracks: (N-1,) tracks followed into each frame.
        num_inliers: (N-1,) inliers of each frame's estimate (0 when lost).
        steps: the front end's :class:`FrontEndStep` of frames 1..N-1.
    """

    T_rel_unit: np.ndarray
    status: list[str] = field(default_factory=list)
    num_tracks: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    num_inliers: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    steps: list[FrontEndStep] = field(default_factory=list)

    def status_counts(self) -> dict[str, int]:
        """How many steps took each path."""
        return {s: self.status.count(s) for s in get_args(StepStatus)}

    def keyframe_spans(self) -> list[int]:
        """Frames spanned by each measured direction."""
        return [s.frame_index - s.keyframe_index for s in self.steps if s.status == "direction"]


def motions_from_steps(steps: list[FrontEndStep]) -> tuple[np.ndarray, list[str]]:
    """(N-1, 4, 4) unit-translation motions ``T_{i-1,i}`` and their :data:`StepStatus` from front-end steps.

    Each measured direction is spread over the pairs of its keyframe span: pair ``(j-1, j)`` gets
    ``R_{j-1,kf} t_dir_kf`` (the direction held in the keyframe's axes). Pairs no direction covers
    get the last measured direction (held in the world axes of the chained rotations), or zero
    translation before any.
    """
    n = len(steps)
    R_w = [np.eye(3)]  # chained camera orientations, frame 0 = identity
    for s in steps:
        R_w.append(R_w[-1] @ s.R_prev_cur)
    T = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
    for j, s in enumerate(steps):
        T[j, :3, :3] = s.R_prev_cur
    dir_w = np.full((n, 3), np.nan)  # world-axes direction of each pair's translation
    status = ["rotation_only"] * n
    for s in steps:
        if s.status == "direction":
            kf, cur = s.keyframe_index, s.frame_index
            d_w = R_w[kf] @ s.t_dir_kf
            dir_w[kf:cur] = d_w  # pairs kf+1..cur are steps kf..cur-1
            for j in range(kf, cur):
                status[j] = "essential"
    last = None
    estimated_before = False  # any frame before this one that was not lost
    for j, s in enumerate(steps):
        if status[j] == "essential":
            last = dir_w[j]
        elif last is not None:
            dir_w[j] = last
        if s.status == "lost" and status[j] != "essential":
            status[j] = "kept_last" if estimated_before else "zero"
        estimated_before = estimated_before or s.status != "lost"
    # pairs before the first direction: take the first one measured (the flight's opening direction)
    first = next((d for d in dir_w if np.all(np.isfinite(d))), None)
    for j in range(n):
        if not np.all(np.isfinite(dir_w[j])):
            if first is None:
                continue
            dir_w[j] = first
        T[j, :3, 3] = R_w[j].T @ dir_w[j]
    return T, status


def run_classical_vo(frames_rgb: Iterable[np.ndarray], K, config: ClassicalVOConfig | None = None) -> ClassicalVOResult:
    """Monocular VO over a sequence of images: every frame through :class:`ClassicalFrontEnd`.

    Args:
        frames_rgb: images (H, W, 3) uint8 RGB (or (H, W) grey), in order; all the same size.
        K: (3, 3) intrinsics at the images' native resolution, pixels.
        config: parameters (defaults: :class:`ClassicalVOConfig`).

    Returns:
        A :class:`ClassicalVOResult` with N-1 unit-translation motions (:func:`motions_from_steps`).
    """
    fe = ClassicalFrontEnd(K, config)
    steps: list[FrontEndStep] = []
    for k, rgb in enumerate(frames_rgb):
        if k == 0:
            fe.reset(rgb)
        else:
            steps.append(fe.push(rgb))
    if not fe._started:
        raise TrajectoryError("classical VO got no frames")
    T, status = motions_from_steps(steps)
    return ClassicalVOResult(T, status, np.asarray([s.n_tracks for s in steps], int),
                             np.asarray([s.n_inliers for s in steps], int), steps)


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
