"""Navigation sources: what the flight stack is told about its motion, once per camera frame.

A source answers each frame with zero or more :class:`NavMeasurement` objects, each stamped with
the time its frame was taken and carrying **its own covariance**, so the filter
(:mod:`simvo.flight.filter`) can weigh and gate it. Sources report what they measure:

* ``vo`` (:class:`LearnedVOSource`): the streaming engine's motion between consecutive frames
  (metric translation in the earlier camera's axes, relative rotation), with the covariance
  calibrated on validation flights (:mod:`simvo.flight.calibration`). GPS-free; no true state.
* ``vo_tilt``: the same; kept as a name for scripts (the filter never used VO's tilt: roll and
  pitch come from the accelerometer, the translation is rotated by the estimated attitude).
* ``vio`` (:class:`ClassicalVIOSource`): the classical front end
  (:class:`simvo.baselines.classical_vo.ClassicalFrontEnd`): relative rotation each frame and the
  up-to-scale translation direction between keyframes, solved with the stack's own rotation
  between the frames held (:attr:`SourceInputs.R_prev_cur_cam_est`, the gyroscope's), no corners
  near the horizon (:attr:`SourceInputs.down_cam_est`, the attitude estimate's gravity); metric
  scale comes from the IMU in the filter (direction updates) and from the ground: each direction
  carries the distance over the keyframe's height that the ground's homography gives (height-ratio
  updates against the filter's own height). No ground truth anywhere, scale included (the ground's
  height is the map's level ground, ``StackSettings.ground_z_m``; none over terrain).
* ``noisy`` (:class:`NoisyOdometrySource`): a *simulated* odometry sensor: the true motion between
  frames plus white noise per step **and** a velocity bias that random-walks in time, so it drifts
  while hovering too (``needs_truth``: it is a sensor model, not a navigation aid).
* ``groundtruth``: the privileged reference; the stack then bypasses its estimator.

What each source may see is fixed by its ``needs_truth`` flag, which the env honours
(:class:`SourceInputs`). Frames: OpenCV camera axes (x right, y down, z forward) for camera
quantities, z-up world and FLU body elsewhere.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from simvo import geometry as geo

#: FLU body <- OpenCV camera (x right, y down, z forward) for the forward camera at the body origin.
R_FLU_CAM = geo.R_FRD_FLU.T @ geo.R_BODY_CAM

MeasurementKind = Literal["motion", "motion_over_height", "direction", "rotation"]


@dataclass(frozen=True)
class NavMeasurement:
    """One measurement of a navigation source.

    Attributes:
        t_s: when its (later) frame was taken, on the flight stack's clock (s since take-off).
        kind: ``motion``: metric translation since the previous frame; ``motion_over_height``: the
            translation since the previous frame over that frame's height above the ground (dimensionless:
            a VO trained with ``--translation-target ground-height``); ``direction``: the unit
            direction of the translation since the keyframe taken at ``t_ref_s``; ``rotation``:
            the relative rotation only.
        t_ref_s: the earlier frame's time (the previous frame, or the keyframe).
        R_ref_cur: (3, 3) rotation of the current camera in the earlier camera's axes, or None.
        rot_sigma_rad: 1-sigma per axis of ``R_ref_cur`` (rad).
        translation_ref: (3,) translation (``motion``: metres; ``motion_over_height``: heights;
            ``direction``: unit) in the earlier camera's axes, or None.
        translation_cov: (3, 3) covariance of a ``motion`` (m^2) or ``motion_over_height`` (heights^2)
            translation (camera axes).
        direction_sigma_rad: 1-sigma of a ``direction`` (rad, per normal axis).
        ground_ratio, ground_ratio_sigma: with a ``direction``, optionally: the translation's length
            over the earlier camera's height above the level ground (a ground homography's), and its
            1-sigma; None without.
        source: the source's name (for reports).
    """

    t_s: float
    kind: MeasurementKind
    t_ref_s: float
    R_ref_cur: np.ndarray | None = None
    rot_sigma_rad: float | None = None
    translation_ref: np.ndarray | None = None
    translation_cov: np.ndarray | None = None
    direction_sigma_rad: float | None = None
    ground_ratio: float | None = None
    ground_ratio_sigma: float | None = None
    source: str = ""

    def delayed(self, **changes) -> "NavMeasurement":
        return replace(self, **changes)


@dataclass
class SourceInputs:
    """What a source is given for one frame.

    Attributes:
        t_s: the frame's time (s since take-off).
        frame_rgb: (H, W, 3) uint8, the onboard camera's image.
        T_world_cam_true: (4, 4) the true camera pose, **only** for sources with ``needs_truth``
            (sensor models); None for every other source.
        R_prev_cur_cam_est: (3, 3) the current camera's rotation in the previous frame's camera
            axes from the flight stack's own attitude estimate (gyroscope), or None (first frame,
            or a caller without a stack): what a visual-inertial front end uses as its rotation.
        rot_sigma_prev_cur_rad: 1-sigma per axis (rad) of ``R_prev_cur_cam_est`` from the
            gyroscope's datasheet (its angle random walk over the frame interval), or None.
        down_cam_est: (3,) unit direction of gravity in the current camera's axes from the flight
            stack's attitude estimate (its tilt: gyroscope and accelerometer), or None (a caller
            without a stack): where the horizon lies in the image.
    """

    t_s: float
    frame_rgb: np.ndarray | None
    T_world_cam_true: np.ndarray | None = None
    R_prev_cur_cam_est: np.ndarray | None = None
    rot_sigma_prev_cur_rad: float | None = None
    down_cam_est: np.ndarray | None = None


def body_pose_from_camera(T_world_cam: np.ndarray) -> np.ndarray:
    """Body (FLU) pose of the forward camera's pose (camera at the body origin)."""
    return geo.se3_from_rt(T_world_cam[:3, :3] @ R_FLU_CAM.T, T_world_cam[:3, 3])


def camera_pose_from_body(T_world_body: np.ndarray) -> np.ndarray:
    """Forward camera (OpenCV axes) pose of a body (FLU) pose."""
    return geo.se3_from_rt(T_world_body[:3, :3] @ R_FLU_CAM, T_world_body[:3, 3])


@dataclass(frozen=True)
class MotionNoise:
    """A source's 1-sigma errors per frame pair: translation per camera axis and rotation (rad).

    ``translation_unit``: ``"m"`` (metric VO: ``translation_sigma_m`` in metres) or ``"height"`` (a VO of
    translation over height: ``translation_sigma_m`` then holds sigmas in heights above the ground,
    dimensionless)."""

    translation_sigma_m: tuple[float, float, float]
    rotation_sigma_rad: float
    translation_unit: str = "m"

    @property
    def translation_cov_m2(self) -> np.ndarray:
        """(3, 3) diagonal covariance, in ``translation_unit`` squared."""
        return np.diag(np.square(self.translation_sigma_m))


class NoisyOdometrySource:
    """A simulated odometry sensor (module docstring): per frame, the true camera motion with

    * white translation noise of ``trans_noise_frac`` x the step length plus ``trans_floor_m``
      (std per axis) and white rotation noise ``rot_noise_rad`` (std per axis);
    * a velocity bias (camera axes) that random-walks with ``bias_walk_mps_sqrt_s`` per sqrt(s):
      ``bias * dt`` is added to every step, so the error grows with **time**, hovering included.

    It reports the white part as its covariance (what its datasheet would say); the bias is the
    drift a consistency test (NEES) shows. All noise comes from the env's ``np_random``.
    """

    needs_truth = True
    name = "noisy"

    def __init__(self, trans_noise_frac: float = 0.05, rot_noise_rad: float = 0.002,
                 bias_walk_mps_sqrt_s: float = 0.02, trans_floor_m: float = 0.005):
        self.trans_noise_frac = float(trans_noise_frac)
        self.rot_noise_rad = float(rot_noise_rad)
        self.bias_walk = float(bias_walk_mps_sqrt_s)
        self.trans_floor_m = float(trans_floor_m)

    def reset(self, inputs: SourceInputs, rng: np.random.Generator) -> None:
        self._rng = rng
        self._T_prev = np.asarray(inputs.T_world_cam_true, float).copy()
        self._t_prev = float(inputs.t_s)
        self.bias_mps = np.zeros(3)

    def update(self, inputs: SourceInputs) -> list[NavMeasurement]:
        T = np.asarray(inputs.T_world_cam_true, float)
        dt = float(inputs.t_s) - self._t_prev
        rel = geo.se3_relative(self._T_prev, T)
        step = float(np.linalg.norm(rel[:3, 3]))
        sigma_t = self.trans_noise_frac * step + self.trans_floor_m
        self.bias_mps = self.bias_mps + self._rng.normal(0.0, self.bias_walk * np.sqrt(max(dt, 0.0)), 3)
        t = rel[:3, 3] + self._rng.normal(0.0, sigma_t, 3) + self.bias_mps * dt
        R = rel[:3, :3] @ geo.so3_exp(self._rng.normal(0.0, self.rot_noise_rad, 3))
        m = NavMeasurement(t_s=float(inputs.t_s), kind="motion", t_ref_s=self._t_prev, R_ref_cur=R,
                           rot_sigma_rad=self.rot_noise_rad, translation_ref=t,
                           translation_cov=np.eye(3) * sigma_t ** 2, source=self.name)
        self._T_prev, self._t_prev = T.copy(), float(inputs.t_s)
        return [m]


class LearnedVOSource:
    """The learned VO's motion between consecutive frames, with its calibrated noise.

    Args:
        engine_factory: builds a fresh engine per episode (e.g. :class:`simvo.stream.tracker.EngineTracker`):
            its ``push(frame_rgb) -> (4, 4)`` is the camera-to-first-camera pose of the newest frame.
        noise: the VO's per-pair errors (:class:`MotionNoise`), measured on validation flights.
        over_height_unit_m: None for a metric VO (``motion`` measurements); for a VO of translation over
            height, the unit its translations are in (``simvo.data.ground_heights.GROUND_HEIGHT_UNIT_M``):
            its measurements are then ``motion_over_height``, the translation divided by it, and ``noise``
            must be in heights.
    """

    needs_truth = False
    name = "vo"

    def __init__(self, engine_factory, noise: MotionNoise, over_height_unit_m: float | None = None):
        expected = "m" if over_height_unit_m is None else "height"
        if noise.translation_unit != expected:
            raise ValueError(f"the VO's noise is in {noise.translation_unit!r}, its translations in {expected!r}")
        self._factory = engine_factory
        self.noise = noise
        self.over_height_unit_m = None if over_height_unit_m is None else float(over_height_unit_m)
        self.engine = None

    def reset(self, inputs: SourceInputs, rng) -> None:
        self.engine = self._factory()
        self._P_prev = self.engine.push(inputs.frame_rgb)
        self._t_prev = float(inputs.t_s)

    def update(self, inputs: SourceInputs) -> list[NavMeasurement]:
        P = self.engine.push(inputs.frame_rgb)
        rel = geo.se3_relative(self._P_prev, P)
        t = rel[:3, 3].copy()
        kind = "motion"
        if self.over_height_unit_m is not None:
            t, kind = t / self.over_height_unit_m, "motion_over_height"
        m = NavMeasurement(t_s=float(inputs.t_s), kind=kind, t_ref_s=self._t_prev, R_ref_cur=rel[:3, :3],
                           rot_sigma_rad=self.noise.rotation_sigma_rad, translation_ref=t,
                           translation_cov=self.noise.translation_cov_m2, source=self.name)
        self._P_prev, self._t_prev = P, float(inputs.t_s)
        return [m]


class ClassicalVIOSource:
    """The classical front end's rotation each frame and translation direction between keyframes.

    Args:
        front_end_factory: builds a fresh front end per episode
            (:class:`simvo.baselines.classical_vo.ClassicalFrontEnd` on the onboard camera's K):
            ``reset(frame_rgb)``, then ``push(frame_rgb)`` -> a step with ``R_prev_cur``,
            ``rot_sigma_rad`` and, when a translation direction is observed, ``keyframe_index``,
            ``R_kf_cur``, ``t_dir_kf`` and ``dir_sigma_rad`` (camera axes).
        max_silence_s: how long the stack may go without an accepted direction (hovering gives
            none: too little parallax) before it declares a fault.
    """

    needs_truth = False
    name = "vio"
    #: its rotations are the images' re-reading of the gyroscope's (held) rotation: the stack keeps
    #: the heading on the gyroscope (:mod:`simvo.flight.stack`, heading fusion)
    corrects_heading = False

    def __init__(self, front_end_factory, max_silence_s: float = 8.0):
        self._factory = front_end_factory
        self.max_silence_s = float(max_silence_s)

    def reset(self, inputs: SourceInputs, rng) -> None:
        self.front_end = self._factory()
        self.front_end.reset(inputs.frame_rgb, down_cam=inputs.down_cam_est)
        self._times = [float(inputs.t_s)]

    def update(self, inputs: SourceInputs) -> list[NavMeasurement]:
        step = self.front_end.push(inputs.frame_rgb, R_prev_cur_prior=inputs.R_prev_cur_cam_est,
                                   prior_sigma_rad=inputs.rot_sigma_prev_cur_rad, down_cam=inputs.down_cam_est)
        t = float(inputs.t_s)
        t_prev = self._times[-1]
        self._times.append(t)
        out = [NavMeasurement(t_s=t, kind="rotation", t_ref_s=t_prev, R_ref_cur=np.asarray(step.R_prev_cur, float),
                              rot_sigma_rad=float(step.rot_sigma_rad), source=self.name)]
        if step.t_dir_kf is not None:
            out.append(NavMeasurement(t_s=t, kind="direction", t_ref_s=self._times[int(step.keyframe_index)],
                                      translation_ref=np.asarray(step.t_dir_kf, float),
                                      direction_sigma_rad=float(step.dir_sigma_rad),
                                      ground_ratio=None if step.ground_ratio is None else float(step.ground_ratio),
                                      ground_ratio_sigma=(None if step.ground_ratio_sigma is None
                                                          else float(step.ground_ratio_sigma)),
                                      source=self.name))
        return out
