"""Navigation-state sources for the closed-loop env: VO, ground truth, or ground truth with drift.

Every source answers one question per camera frame: where is the drone's camera, in the
navigation frame? The navigation frame is the MuJoCo z-up world: the take-off pose is known
(the launch point), and everything after it comes from the source alone. For ``vo`` that is
the streaming engine's composed pose, so navigation is GPS-free:

    T_world_cam_est(i) = T_world_cam(0) @ P_vo(i)

where ``P_vo(i)`` is the engine's camera-to-first-camera pose (KITTI convention). Velocity is
the finite difference of estimated positions over the last camera period (a VO system has no
other velocity), attitude the estimated camera attitude turned back into the FLU body.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np

from simvo import geometry as geo

NavSource = Literal["vo", "vo_tilt", "groundtruth", "noisy"]

#: FLU body <- OpenCV camera (x right, y down, z forward) for the forward camera at the body origin.
R_FLU_CAM = geo.R_FRD_FLU.T @ geo.R_BODY_CAM


@dataclass
class NavState:
    """Estimated navigation state in the z-up world (FLU body).

    Attributes:
        position_xyz: (3,) m. quat_wxyz: (4,) body->world. velocity_xyz: (3,) m/s, world axes.
    """

    position_xyz: np.ndarray
    quat_wxyz: np.ndarray
    velocity_xyz: np.ndarray


def body_pose_from_camera(T_world_cam: np.ndarray) -> np.ndarray:
    """Body (FLU) pose of the forward camera's pose (camera at the body origin)."""
    return geo.se3_from_rt(T_world_cam[:3, :3] @ R_FLU_CAM.T, T_world_cam[:3, 3])


def camera_pose_from_body(T_world_body: np.ndarray) -> np.ndarray:
    """Forward camera (OpenCV axes) pose of a body (FLU) pose."""
    return geo.se3_from_rt(T_world_body[:3, :3] @ R_FLU_CAM, T_world_body[:3, 3])


class PoseSource(Protocol):
    """What the env asks of a navigation source: reset at take-off, then one update per frame."""

    def reset(self, T_world_cam0: np.ndarray, frame_rgb: np.ndarray, rng: np.random.Generator) -> None: ...

    def update(self, frame_rgb: np.ndarray, T_world_cam_true: np.ndarray) -> np.ndarray:
        """Return the estimated ``T_world_cam`` (4, 4) after this frame."""
        ...


class GroundTruthSource:
    """The true camera pose (the ablation every VO result is compared against)."""

    def reset(self, T_world_cam0, frame_rgb, rng) -> None:
        pass

    def update(self, frame_rgb, T_world_cam_true) -> np.ndarray:
        return np.asarray(T_world_cam_true, dtype=np.float64).copy()


class NoisySource:
    """Ground truth corrupted like odometry: each frame-to-frame motion gets a random error.

    Per frame, the true relative motion is perturbed by a rotation of ``rot_noise_rad`` std per
    axis and a translation error of ``trans_noise_frac`` times the step length (std per axis),
    then composed (eq. 2), so the error drifts with distance as VO error does. All noise comes
    from the env's ``np_random``.
    """

    def __init__(self, trans_noise_frac: float = 0.05, rot_noise_rad: float = 0.002):
        self.trans_noise_frac = float(trans_noise_frac)
        self.rot_noise_rad = float(rot_noise_rad)

    def reset(self, T_world_cam0, frame_rgb, rng) -> None:
        self._rng = rng
        self._T_true_prev = np.asarray(T_world_cam0, dtype=np.float64).copy()
        self._T_est = self._T_true_prev.copy()

    def update(self, frame_rgb, T_world_cam_true) -> np.ndarray:
        T_true = np.asarray(T_world_cam_true, dtype=np.float64)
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
    """

    def __init__(self, checkpoint, *, window: int = 30, overlap: int = 15, precision: str = "fp32"):
        from simvo.evaluate import load_models
        from simvo.stream.engine import StreamingEngine
        from simvo.stream.precision import PrecisionConfig

        (loaded,) = load_models([checkpoint], "cpu")
        self._preprocess = loaded.preprocess
        self.engine = StreamingEngine(loaded.model, window=window, overlap=overlap, emit="provisional",
                                      precision=PrecisionConfig(precision))
        self._t = 0

    def push(self, frame_rgb: np.ndarray) -> np.ndarray:
        poses = self.engine.push(self._preprocess(frame_rgb), self._t / 25.0)
        self._t += 1
        newest = max(poses, key=lambda p: p.index)
        return np.asarray(newest.T_world_cam, dtype=np.float64)


class VOSource:
    """The streaming VO engine's composed pose, anchored at the known take-off pose.

    Args:
        engine_factory: builds a fresh engine per episode (an :class:`EngineTracker`): its
            ``push(frame_rgb) -> (4, 4)`` is the camera-to-first-camera pose of the newest frame.
    """

    def __init__(self, engine_factory):
        self._factory = engine_factory
        self.engine = None

    def reset(self, T_world_cam0, frame_rgb, rng) -> None:
        self.engine = self._factory()
        self._T_world_cam0 = np.asarray(T_world_cam0, dtype=np.float64).copy()
        self.engine.push(frame_rgb)

    def update(self, frame_rgb, T_world_cam_true) -> np.ndarray:
        P = self.engine.push(frame_rgb)
        return self._T_world_cam0 @ P


def _tilt_of(R_world_flu: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) in radians of a body (FLU) -> z-up world rotation, ``R = Rz Ry Rx``."""
    R = np.asarray(R_world_flu, dtype=np.float64)
    return (float(np.arctan2(R[2, 1], R[2, 2])), float(-np.arcsin(np.clip(R[2, 0], -1.0, 1.0))),
            float(np.arctan2(R[1, 0], R[0, 0])))


class VOTiltAidedSource:
    """VO aided by the onboard attitude estimator's roll and pitch (still GPS-free).

    A flight stack's attitude estimator (gyroscope + accelerometer against gravity) observes roll
    and pitch, not yaw or position; the env's controller already flies on it. This source keeps
    the engine's yaw and its per-frame translation (in the camera frame) and takes roll and pitch
    from that estimator, so a VO whose pitch drifts no longer turns forward flight into a climb:

        T_world_cam(i) = [Rz(yaw_vo) Ry(pitch_ahrs) Rx(roll_ahrs) R_FLU_CAM,
                          p(i-1) + R_world_cam(i-1) t_vo(i-1, i)]

    The estimator is modelled as the true tilt plus a per-episode bias (``tilt_bias_rad`` std
    per axis) and per-frame noise (``tilt_noise_rad`` std), drawn from the env's ``np_random``;
    the defaults (0.5 deg bias, 0.2 deg noise) are a consumer-grade AHRS in steady flight.

    Args:
        engine_factory: as :class:`VOSource`.
    """

    def __init__(self, engine_factory, tilt_bias_rad: float = np.deg2rad(0.5), tilt_noise_rad: float = np.deg2rad(0.2)):
        self._factory = engine_factory
        self.tilt_bias_rad, self.tilt_noise_rad = float(tilt_bias_rad), float(tilt_noise_rad)
        self.engine = None

    def reset(self, T_world_cam0, frame_rgb, rng) -> None:
        self.engine = self._factory()
        self._rng = rng
        self._bias = rng.normal(0.0, self.tilt_bias_rad, 2)
        self._T = np.asarray(T_world_cam0, dtype=np.float64).copy()
        self._R_vo = self._T[:3, :3].copy()  # VO's own composed attitude (for yaw)
        self._P_prev = self.engine.push(frame_rgb)

    def update(self, frame_rgb, T_world_cam_true) -> np.ndarray:
        P = self.engine.push(frame_rgb)
        rel = geo.se3_relative(self._P_prev, P)
        self._P_prev = P
        self._R_vo = self._R_vo @ rel[:3, :3]
        position = self._T[:3, 3] + self._T[:3, :3] @ rel[:3, 3]
        roll, pitch, _ = _tilt_of(np.asarray(T_world_cam_true)[:3, :3] @ R_FLU_CAM.T)
        roll, pitch = np.array([roll, pitch]) + self._bias + self._rng.normal(0.0, self.tilt_noise_rad, 2)
        yaw = _tilt_of(self._R_vo @ R_FLU_CAM.T)[2]
        R_body = geo.rot_z(yaw) @ geo.rot_y(pitch) @ geo.rot_x(roll)
        self._T = geo.se3_from_rt(R_body @ R_FLU_CAM, position)
        return self._T.copy()


class NavEstimator:
    """Turns a pose source's camera poses into the :class:`NavState` the agent observes."""

    def __init__(self, source: PoseSource, camera_rate_hz: float):
        self.source = source
        self.dt_s = 1.0 / camera_rate_hz
        self.T_world_cam: np.ndarray | None = None
        self._prev_position = None

    def reset(self, T_world_cam0: np.ndarray, frame_rgb: np.ndarray, rng: np.random.Generator) -> NavState:
        self.source.reset(T_world_cam0, frame_rgb, rng)
        self.T_world_cam = np.asarray(T_world_cam0, dtype=np.float64).copy()
        self._prev_position = self.T_world_cam[:3, 3].copy()
        return self.state(np.zeros(3))

    def update(self, frame_rgb: np.ndarray, T_world_cam_true: np.ndarray) -> NavState:
        self.T_world_cam = self.source.update(frame_rgb, T_world_cam_true)
        p = self.T_world_cam[:3, 3]
        velocity = (p - self._prev_position) / self.dt_s
        self._prev_position = p.copy()
        return self.state(velocity)

    def state(self, velocity_xyz: np.ndarray) -> NavState:
        T_body = body_pose_from_camera(self.T_world_cam)
        return NavState(T_body[:3, 3].copy(), geo.rotmat_to_quat(T_body[:3, :3]), np.asarray(velocity_xyz, float))
