"""Navigation sources for the closed-loop env: the pose measurement the onboard stack fuses.

A source answers once per camera frame: where is the drone's camera, in the navigation frame?
The navigation frame is the MuJoCo z-up world; the source is anchored at the mission's
*nominal* take-off pose (the launch point the drone is told; a displaced start stays unknown).
What each source may see is fixed by its ``needs_truth`` flag, which the env honours:

* ``vo`` (:class:`VOSource`): the streaming engine's composed pose on the onboard camera's
  frames alone, ``T_world_cam_est(i) = T_world_cam_nominal(0) @ P_vo(i)`` with ``P_vo(i)`` the
  engine's camera-to-first-camera pose (KITTI convention). GPS-free; no true state.
* ``vo_tilt`` (:class:`VOTiltAidedSource`): the engine's yaw and per-frame translation, with
  roll and pitch from the onboard attitude estimator (the Mahony filter on the IMU).
* ``noisy`` (:class:`NoisySource`): a *simulated* odometry sensor: the true motion with random
  errors composed frame by frame (``needs_truth``: it is a sensor model, not a navigation aid).
* ``groundtruth`` (:class:`GroundTruthSource`): the true pose; the privileged reference, with
  which the env also bypasses the onboard estimator (see :class:`simvo.envs.vonav_v0.VONavEnv`).

The onboard stack (:mod:`simvo.nav.onboard`) turns the measurement into position, velocity and
heading; sources never see the controller or the true state unless ``needs_truth``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np

from simvo import geometry as geo
from simvo.rates import MIDAIR_CAMERA_RATE_HZ

NavSource = Literal["vo", "vo_tilt", "groundtruth", "noisy"]

#: FLU body <- OpenCV camera (x right, y down, z forward) for the forward camera at the body origin.
R_FLU_CAM = geo.R_FRD_FLU.T @ geo.R_BODY_CAM


@dataclass
class NavState:
    """The navigation state the agent observes (z-up world, FLU body).

    Attributes:
        position_xyz: (3,) m. quat_wxyz: (4,) body->world. velocity_xyz: (3,) m/s, world axes.
    """

    position_xyz: np.ndarray
    quat_wxyz: np.ndarray
    velocity_xyz: np.ndarray


@dataclass
class SourceInputs:
    """What a source is given for one frame.

    Attributes:
        frame_rgb: (H, W, 3) uint8, the onboard camera's image.
        R_world_body_est: (3, 3) the onboard attitude estimate (FLU body -> z-up world).
        T_world_cam_true: (4, 4) the true camera pose, **only** for sources with ``needs_truth``
            (sensor models); None for every other source.
    """

    frame_rgb: np.ndarray | None
    R_world_body_est: np.ndarray
    T_world_cam_true: np.ndarray | None = None


def body_pose_from_camera(T_world_cam: np.ndarray) -> np.ndarray:
    """Body (FLU) pose of the forward camera's pose (camera at the body origin)."""
    return geo.se3_from_rt(T_world_cam[:3, :3] @ R_FLU_CAM.T, T_world_cam[:3, 3])


def camera_pose_from_body(T_world_body: np.ndarray) -> np.ndarray:
    """Forward camera (OpenCV axes) pose of a body (FLU) pose."""
    return geo.se3_from_rt(T_world_body[:3, :3] @ R_FLU_CAM, T_world_body[:3, 3])


class PoseSource(Protocol):
    """What the env asks of a navigation source: reset at take-off, then one update per frame."""

    needs_truth: bool

    def reset(self, T_world_cam0: np.ndarray, inputs: SourceInputs, rng: np.random.Generator) -> None:
        """Take-off: ``T_world_cam0`` is the nominal take-off pose (or the true one for truth sources)."""
        ...

    def update(self, inputs: SourceInputs) -> np.ndarray:
        """Return the measured ``T_world_cam`` (4, 4) after this frame."""
        ...


class GroundTruthSource:
    """The true camera pose (the ablation every VO result is compared against)."""

    needs_truth = True

    def reset(self, T_world_cam0, inputs: SourceInputs, rng) -> None:
        pass

    def update(self, inputs: SourceInputs) -> np.ndarray:
        return np.asarray(inputs.T_world_cam_true, dtype=np.float64).copy()


class NoisySource:
    """A simulated odometry sensor: the true motion with an error per frame, composed.

    Per frame, the true relative motion is perturbed by a rotation of ``rot_noise_rad`` std per
    axis and a translation error of ``trans_noise_frac`` times the step length (std per axis),
    then composed onto the previous estimate (eq. 2 of the paper), so the error drifts with
    distance as VO error does. It starts at the nominal take-off pose it is given, so a
    displaced start is an error it keeps. All noise comes from the env's ``np_random``.
    """

    needs_truth = True

    def __init__(self, trans_noise_frac: float = 0.05, rot_noise_rad: float = 0.002):
        self.trans_noise_frac = float(trans_noise_frac)
        self.rot_noise_rad = float(rot_noise_rad)

    def reset(self, T_world_cam0, inputs: SourceInputs, rng) -> None:
        self._rng = rng
        self._T_true_prev = np.asarray(inputs.T_world_cam_true, dtype=np.float64).copy()
        self._T_est = np.asarray(T_world_cam0, dtype=np.float64).copy()

    def update(self, inputs: SourceInputs) -> np.ndarray:
        T_true = np.asarray(inputs.T_world_cam_true, dtype=np.float64)
        rel = geo.se3_relative(self._T_true_prev, T_true)
        step = np.linalg.norm(rel[:3, 3])
        noise = geo.se3_from_rt(geo.so3_exp(self._rng.normal(0.0, self.rot_noise_rad, 3)),
                                self._rng.normal(0.0, self.trans_noise_frac * step, 3))
        self._T_est = self._T_est @ rel @ noise
        self._T_true_prev = T_true.copy()
        return self._T_est.copy()


class EngineTracker:
    """The streaming engine fed with RGB frames; ``push`` returns the newest frame's pose.

    Runs :class:`simvo.stream.engine.StreamingEngine` with ``emit="provisional"``, so every frame
    has an estimate at once (the partial window's, composed onto the last final pose) instead of
    waiting for its window to complete (up to 14 frames at window 30 / overlap 15): a controller
    cannot wait half a second for its position. Frames are preprocessed exactly as ``simvo
    evaluate`` does (resize + the checkpoint's normalisation).

    Args:
        checkpoint: a VO checkpoint.
        camera_rate_hz: the rate frames arrive at (their timestamps).
    """

    def __init__(self, checkpoint, *, window: int = 30, overlap: int = 15, precision: str = "fp32",
                 camera_rate_hz: float = MIDAIR_CAMERA_RATE_HZ):
        from simvo.stream.engine import StreamingEngine
        from simvo.stream.precision import PrecisionConfig
        from simvo.training.checkpoints import load_models

        (loaded,) = load_models([checkpoint], "cpu")
        self._preprocess = loaded.preprocess
        self.engine = StreamingEngine(loaded.model, window=window, overlap=overlap, emit="provisional",
                                      precision=PrecisionConfig(precision))
        self.camera_rate_hz = float(camera_rate_hz)
        self._t = 0

    def push(self, frame_rgb: np.ndarray) -> np.ndarray:
        poses = self.engine.push(self._preprocess(frame_rgb), self._t / self.camera_rate_hz)
        self._t += 1
        newest = max(poses, key=lambda p: p.index)
        return np.asarray(newest.T_world_cam, dtype=np.float64)


class VOSource:
    """The streaming VO engine's composed pose, anchored at the nominal take-off pose.

    Args:
        engine_factory: builds a fresh engine per episode (an :class:`EngineTracker`): its
            ``push(frame_rgb) -> (4, 4)`` is the camera-to-first-camera pose of the newest frame.
    """

    needs_truth = False

    def __init__(self, engine_factory):
        self._factory = engine_factory
        self.engine = None

    def reset(self, T_world_cam0, inputs: SourceInputs, rng) -> None:
        self.engine = self._factory()
        self._T_world_cam0 = np.asarray(T_world_cam0, dtype=np.float64).copy()
        self.engine.push(inputs.frame_rgb)

    def update(self, inputs: SourceInputs) -> np.ndarray:
        P = self.engine.push(inputs.frame_rgb)
        return self._T_world_cam0 @ P


class VOTiltAidedSource:
    """VO aided by the onboard attitude estimator's roll and pitch (still GPS-free).

    The flight stack's attitude estimator (the Mahony filter on gyroscope and accelerometer)
    observes roll and pitch, not yaw or position. This source keeps the engine's yaw and its
    per-frame translation (in the camera frame) and takes roll and pitch from that estimate
    (``inputs.R_world_body_est``), so a VO whose pitch drifts no longer turns forward flight
    into a climb:

        T_world_cam(i) = [Rz(yaw_vo) Ry(pitch_ahrs) Rx(roll_ahrs) R_FLU_CAM,
                          p(i-1) + R_world_cam(i-1) t_vo(i-1, i)]

    Args:
        engine_factory: as :class:`VOSource`.
    """

    needs_truth = False

    def __init__(self, engine_factory):
        self._factory = engine_factory
        self.engine = None

    def reset(self, T_world_cam0, inputs: SourceInputs, rng) -> None:
        self.engine = self._factory()
        self._T = np.asarray(T_world_cam0, dtype=np.float64).copy()
        self._R_vo = self._T[:3, :3].copy()  # VO's own composed attitude (for yaw)
        self._P_prev = self.engine.push(inputs.frame_rgb)

    def update(self, inputs: SourceInputs) -> np.ndarray:
        P = self.engine.push(inputs.frame_rgb)
        rel = geo.se3_relative(self._P_prev, P)
        self._P_prev = P
        self._R_vo = self._R_vo @ rel[:3, :3]
        position = self._T[:3, 3] + self._T[:3, :3] @ rel[:3, 3]
        roll, pitch, _ = geo.roll_pitch_yaw(inputs.R_world_body_est)
        yaw = geo.yaw_of(self._R_vo @ R_FLU_CAM.T)
        R_body = geo.rot_z(yaw) @ geo.rot_y(pitch) @ geo.rot_x(roll)
        self._T = geo.se3_from_rt(R_body @ R_FLU_CAM, position)
        return self._T.copy()
