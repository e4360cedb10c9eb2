"""``simvo/VONav-v0``: fly a mission in a MuJoCo scene with visual odometry as the navigation state."""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from simvo import geometry as geo
from simvo.errors import ConfigError, FormatError
from simvo.flight.sources import SourceInputs, camera_pose_from_body
from simvo.rates import MIDAIR_GT_RATE_HZ
from simvo.sensors.imu import ACCEL_RANGE_MPS2, GYRO_RANGE_RAD_S, OnboardImu

NAV_SOURCES = ("vo", "vo_tilt", "vio", "noisy", "groundtruth")
#: Seconds of IMU readings at rest before take-off that level the attitude estimate (:meth:`VONavEnv._ground_alignment`).
GROUND_ALIGNMENT_S = 1.0

#: The checkpoint ``nav_source="vo"`` uses when none is given (shipped with simvo).
DEFAULT_CHECKPOINT = ("ci", "selfattention_small.pt")

def default_checkpoint() -> Path:
    from simvo.resources import data_dir

    return data_dir("model").joinpath(*DEFAULT_CHECKPOINT)


class DepthFlight(NamedTuple):
    """One episode's depth and camera ground truth (:meth:`VONavEnv.depth_flight`).

    Attributes:
        range_m: N (H, W) float32 range depth frames of the onboard camera (Mid-Air's depth definition), metres.
        T_cam0_cam: (N, 4, 4) the camera's poses in the KITTI convention (camera-to-first-camera, x right,
            y down, z forward), as the recording's ``kitti_poses("color_left")`` gives.
        K: (3, 3) the camera's intrinsics, pixels.
    """

    range_m: list
    T_cam0_cam: np.ndarray
    K: np.ndarray


class VONavEnv(gym.Env):
    """Navigate a quadrotor through a mission's waypoints on its onboard navigation estimate.

    The drone flies in MuJoCo physics at ``physics_rate_hz``; its flight stack runs at
    ``control_rate_hz`` and its forward camera at ``camera_rate_hz``. One env step is one
    camera period, ``dt = 1 / camera_rate_hz``. For every ``nav_source`` but ``groundtruth``
    **no true state reaches the policy or any control loop**: everything the drone flies on
    comes from its own sensors through its flight stack (:class:`simvo.flight.stack.FlightStack`);
    the env only wires the simulator, the stack and Gymnasium:

    | loop / signal | rate | fed by (``vo``, ``vio``, ``noisy``) | ``groundtruth`` |
    |---|---|---|---|
    | IMU (accelerometer, gyroscope) | control | at the end of each control period: the true specific force and the mean body rate over the period (a delta-angle IMU) + Mid-Air noise model (:class:`~simvo.sensors.imu.OnboardImu`) | same |
    | attitude estimate | control | Mahony filter on the IMU, levelled and gyro-bias-calibrated on 1 s of readings at rest before take-off (the bias weighed against the IMU's datasheet); heading: gyroscope, gently corrected by the source's relative rotations (gated; not ``vio``'s, which holds the gyroscope's) | true attitude |
    | position, velocity, accel bias | control | Kalman filter (:mod:`simvo.flight.filter`): IMU prediction; each frame the source's *motion* (``vo``, ``noisy``: metric translation since the last frame; a ``vo`` checkpoint trained with ``--translation-target ground-height``: that translation over the height above the level ground, made metric by the filter's own height) or *direction* (``vio``: up-to-scale translation since the keyframe, scale from the IMU and from the ground's distance-over-height ratio where the map's ground is level), rotated by the estimated attitude, chi-square gated (5 sigma), fused at its frame's time | true state |
    | nav source | camera | ``vo``/``vo_tilt``: the learned VO on the camera frames, covariance calibrated on validation flights (a ground-height checkpoint only over a scene whose ground is level); ``vio``: the classical front end on the frames, its translation directions solved with the stack's own rotation between frames (gyroscope), each with the distance over the keyframe's height that the ground's homography gives (gravity from the stack's attitude estimate; no corners within 10 deg of the horizon); ``noisy``: simulated odometry (truth + white noise + a time-driven bias walk); ``fault``: any of them with an injected fault (:mod:`simvo.flight.faults`) | - |
    | fault detection | camera | rejected measurements for 1 s, an innovation sequence inconsistent with its covariances over 1 s, or none accepted for the source's silence limit -> hold on the IMU, outcome ``nav fault`` | - |
    | velocity reference | control | the action, acceleration- and jerk-limited (:mod:`simvo.flight.reference`) | same |
    | position loop (P) | control | estimated position (velocity mode holds the current estimate) | true |
    | velocity loop (PI) | control | estimated velocity | true |
    | attitude loop (P) | control | estimated attitude | true |
    | rate loop (P) | control | gyroscope minus its estimated bias | true rates |
    | observation, waypoint switching | camera | the estimate | true |
    | reward, success, geofence, crash, graded figures | camera | **true state** (judging only) | true |

    The estimate starts at the mission's *nominal* take-off pose: ``start_jitter_m`` displaces
    the true start and stays unknown to the drone.

    **Action** (``action_mode="velocity"``), ``Box(-1, 1, (4,))`` scaled by the limits:

    | index | meaning | unit | limit |
    |---|---|---|---|
    | 0 | forward velocity in the (estimated) heading frame | m/s | ``max_speed_mps`` |
    | 1 | leftward velocity in the heading frame | m/s | ``max_speed_mps`` |
    | 2 | upward velocity | m/s | ``max_climb_mps`` |
    | 3 | yaw rate (counter-clockwise) | rad/s | ``max_yaw_rate_rad_s`` |

    ``action_mode="thrust_rates"`` instead takes collective thrust (-1..1 maps to 0..2 x hover)
    and body rates (x ``max_rate_rad_s``), applied by the rate loop alone (on the gyroscope).

    **Observation** (``Dict``, float64, z-up world / FLU body, all *estimated*):

    | key | shape | meaning |
    |---|---|---|
    | ``position`` | (3,) | estimated position, m |
    | ``attitude`` | (4,) | estimated body->world quaternion w, x, y, z |
    | ``velocity`` | (3,) | estimated velocity, world axes, m/s |
    | ``goal`` | (3,) | current waypoint relative to the estimated position, estimated heading frame (forward, left, up), m |
    | ``imu`` | (6,) | only with ``observe_imu``: the last IMU reading, specific force (m/s^2) and body rates (rad/s), FLU, noisy, saturating at the sensor's range |

    **Waypoints**: the current waypoint advances when the *estimated* distance is within
    ``goal_radius_m`` (pass-through waypoints) or has stayed within ``arrival_radius_m`` for the
    waypoint's ``hold_s`` (hover waypoints). At the last one, within ``arrival_radius_m``, the
    drone believes it has arrived and the episode terminates; it is a success when the *true*
    distance to the goal is within ``goal_radius_m`` (``outcome="goal"``), else ``"missed"``.

    **Reward** (uses the true state; the drone never sees it): the sum of ``info["reward_terms"]``
    (exactly, in that order): ``progress`` = ``w_progress`` x decrease of the *true* distance to
    the current waypoint; ``time`` = ``-w_time`` per step; ``effort`` = ``-w_effort |a|^2``;
    ``waypoint`` = ``w_waypoint`` when a waypoint is passed with the true position within its
    radius; ``goal`` = ``w_goal`` on success; ``crash`` = ``-w_crash`` on a collision;
    ``geofence`` = ``-w_geofence`` when leaving the scene's flyable box.

    **Episode end**: terminated on arrival (success or miss), a collision, leaving the
    geofence or a navigation fault (``"nav fault"``: the stack holds on the IMU); truncated at the mission's time limit (``max_steps``). ``step()`` after the end
    raises ``gymnasium.error.ResetNeeded``.

    **Info**: ``true_position``, ``true_quat_wxyz``, ``est_position``, ``nav_error_m`` (|estimated
    - true position|), ``nav_fault`` (the stack's fault reason or None), ``est_distance_to_waypoint_m``,
    ``true_distance_to_waypoint_m``, ``distance_to_goal_m`` (true), ``waypoint_index``,
    ``reward_terms``, ``collision`` (message or None), ``outcome`` (None while flying, else one of
    ``goal``, ``missed``, ``crash``, ``geofence``, ``nav fault``, ``time limit``), ``is_success``, ``time_s``, ``distance_flown_m`` (true path length).

    **Arguments**: see ``__init__``; ``checkpoint`` defaults to the shipped CI checkpoint.
    ``render_mode="rgb_array"`` returns the last onboard frame; ``render_fps`` is the camera rate.

    **Recording**: with ``record_dir`` the episode is written at its end as a Mid-Air-format trajectory
    (:meth:`write_recording`), with each frame's range depth when ``record_depth``. ``collect_depth``
    keeps that range depth in memory instead, writing nothing: :meth:`depth_flight` gives the episode's
    depth frames and camera poses as its recording would hold them (for ``simvo fly --flow``).

    :meth:`graded` gives the graded figures of the flight (time to the first 1 m / 3 m navigation
    error, fraction of the distance flown within 1 m / 3 m of the planned path, mean NEES per axis).

    **Version history**: v0, the first version (the flight stack's fusion changed within v0:
    relative motion with covariances and gates instead of composed positions).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(
        self,
        scene: str | None = None,
        condition: str | None = None,
        season: str = "summer",
        mission: str = "ci_small_hop",
        checkpoint: str | None = None,
        resolution_px: int = 128,
        physics_rate_hz: int = 500,
        control_rate_hz: int = 250,
        camera_rate_hz: int = 25,
        nav_source: str = "vo",
        action_mode: str = "velocity",
        observe_imu: bool = False,
        max_speed_mps: float = 5.0,
        max_climb_mps: float = 2.0,
        max_yaw_rate_rad_s: float = 1.0,
        max_rate_rad_s: float = 3.0,
        start_jitter_m: float = 0.0,
        noisy_trans_frac: float = 0.05,
        noisy_rot_rad: float = 0.002,
        noisy_bias_walk_mps: float = 0.02,
        fault: str | None = None,
        w_progress: float = 1.0,
        w_time: float = 0.01,
        w_effort: float = 0.001,
        w_waypoint: float = 5.0,
        w_goal: float = 20.0,
        w_crash: float = 20.0,
        w_geofence: float = 20.0,
        vo_window: int = 30,
        vo_overlap: int = 15,
        vo_precision: str = "fp32",
        record_dir: str | None = None,
        record_depth: bool = False,
        collect_depth: bool = False,
        render_mode: str | None = None,
    ):
        from simvo.sim.flight_spec import check_rates, load_mission
        from simvo.sim.physics import DroneSim
        from simvo.sim.scene import build_scene

        self.mission = load_mission(mission)
        scene = scene or self.mission.scene
        condition = condition or self.mission.condition
        check_rates(physics_rate_hz, control_rate_hz, int(MIDAIR_GT_RATE_HZ), camera_rate_hz, where="VONav rates")
        if physics_rate_hz % camera_rate_hz or control_rate_hz % camera_rate_hz:
            raise ConfigError("the camera rate must divide the physics and control rates")
        if nav_source not in NAV_SOURCES:
            raise ConfigError(f"nav_source must be one of {', '.join(NAV_SOURCES)}, not {nav_source!r}")
        from simvo.flight.faults import FaultSpec, parse_fault

        self.fault = None if fault is None else (fault if isinstance(fault, FaultSpec) else parse_fault(fault))
        if self.fault is not None and nav_source == "groundtruth":
            raise ConfigError("a fault needs a navigation source the stack fuses (not the privileged groundtruth)")
        if action_mode not in ("velocity", "thrust_rates"):
            raise ConfigError(f"action_mode must be velocity or thrust_rates, not {action_mode!r}")
        if render_mode not in (None, "rgb_array"):
            raise ConfigError(f"render_mode must be None or 'rgb_array', not {render_mode!r}")
        if nav_source in ("vo", "vo_tilt") and not checkpoint:
            checkpoint = str(default_checkpoint())
            if not Path(checkpoint).is_file():
                raise ConfigError(f"nav_source={nav_source!r} needs a checkpoint; the default {checkpoint} is missing")

        self.scene_name, self.condition, self.season = scene, condition, season
        self.bundle = build_scene(scene, condition=condition, season=season, seed=0,
                                  render_size=(resolution_px, resolution_px))
        # the map's level ground (the VIO's ground ratios refer to it), or None over terrain: once, the
        # scene does not change between episodes
        self._level_ground_z_m = self.bundle.level_ground_z_m()
        self.sim = DroneSim(self.bundle.model, physics_rate_hz=physics_rate_hz, control_rate_hz=control_rate_hz,
                            raise_on_collision=False)
        # the GL context is made on first use (reset), not here: a context made before a fork is
        # unusable in the child (Mesa's llvmpipe blocks), and AsyncVectorEnv builds an env in the
        # parent first
        self.renderer = None
        self.resolution_px = int(resolution_px)
        self.physics_rate_hz, self.control_rate_hz, self.camera_rate_hz = physics_rate_hz, control_rate_hz, camera_rate_hz
        self.frame_skip = physics_rate_hz // camera_rate_hz
        self.steps_per_control = physics_rate_hz // control_rate_hz
        self.steps_per_gt = physics_rate_hz // int(MIDAIR_GT_RATE_HZ)
        self.dt = self.frame_skip / physics_rate_hz
        self.max_steps = int(np.ceil(self.mission.time_limit_s / self.dt - 1e-9))
        self.metadata = {**type(self).metadata, "render_fps": camera_rate_hz}
        self.nav_source, self.action_mode, self.observe_imu = nav_source, action_mode, observe_imu
        self.privileged = nav_source == "groundtruth"
        self.limits = np.array([max_speed_mps, max_speed_mps, max_climb_mps, max_yaw_rate_rad_s])
        self.max_rate_rad_s = float(max_rate_rad_s)
        self.start_jitter_m = float(start_jitter_m)
        self.weights = dict(progress=w_progress, time=w_time, effort=w_effort, waypoint=w_waypoint, goal=w_goal,
                            crash=w_crash, geofence=w_geofence)
        self.checkpoint = checkpoint
        self.record_dir = record_dir
        if record_depth and not record_dir:
            raise ConfigError("record_depth needs record_dir (the depth is written with the recording)")
        #: views written by :meth:`write_recording`: the onboard colour, and depth when asked (for
        #: measuring the optical flow of the flight: ``simvo stats --flow``)
        self.record_views = ("color_left", "depth") if record_depth else ("color_left",)
        #: each frame's range depth is rendered and kept (for the recording's depth view or :meth:`depth_flight`)
        self.collect_depth = bool(record_depth or collect_depth)
        if self.collect_depth:
            from simvo.sim.cameras import FOV_DEG

            self._K_depth = geo.intrinsics_from_fov(resolution_px, resolution_px, FOV_DEG)  # range from z-depth
        self.render_mode = render_mode
        self._noisy = (noisy_trans_frac, noisy_rot_rad, noisy_bias_walk_mps)
        self._vo = (vo_window, vo_overlap, vo_precision)
        self._vo_translation_target: str | None = None  # the checkpoint's, read on the first reset
        self._frame = None
        self._done = True

        self.action_space = spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)
        big = np.inf
        obs = {
            "position": spaces.Box(-big, big, (3,), np.float64),
            "attitude": spaces.Box(-1.0, 1.0, (4,), np.float64),
            "velocity": spaces.Box(-big, big, (3,), np.float64),
            "goal": spaces.Box(-big, big, (3,), np.float64),
        }
        if observe_imu:
            hi = np.array([ACCEL_RANGE_MPS2] * 3 + [GYRO_RANGE_RAD_S] * 3)
            obs["imu"] = spaces.Box(-hi, hi, (6,), np.float64)
        self.observation_space = spaces.Dict(obs)

    # ------------------------------------------------------------------ helpers
    def _make_source(self):
        from simvo.flight import sources

        if self.nav_source == "groundtruth":
            return None
        if self.nav_source == "noisy":
            trans, rot, walk = self._noisy
            src = sources.NoisyOdometrySource(trans, rot, walk)
        elif self.nav_source == "vio":
            from simvo.sim.cameras import FOV_DEG

            from simvo.baselines.classical_vo import ClassicalFrontEnd

            K = geo.intrinsics_from_fov(self.resolution_px, self.resolution_px, FOV_DEG)
            src = sources.ClassicalVIOSource(lambda: ClassicalFrontEnd(K))
        else:
            from simvo.flight.calibration import load_motion_noise
            from simvo.stream.tracker import EngineTracker
            from simvo.training.checkpoints import checkpoint_translation_target

            window, overlap, precision = self._vo

            def factory():
                return EngineTracker(self.checkpoint, window=window, overlap=overlap, precision=precision,
                                             camera_rate_hz=self.camera_rate_hz)

            noise = load_motion_noise(self.checkpoint)
            if self._vo_translation_target is None:  # once: reading it loads the checkpoint file
                self._vo_translation_target = checkpoint_translation_target(self.checkpoint)
            unit = None
            if self._vo_translation_target == "ground-height":
                from simvo.data.ground_heights import GROUND_HEIGHT_UNIT_M

                if self._level_ground_z_m is None:
                    raise ConfigError(f"{self.checkpoint} predicts translation over the height above the ground; "
                                      f"scene {self.scene_name!r} has no level ground to take that height from")
                unit = GROUND_HEIGHT_UNIT_M
            if noise.translation_unit != ("m" if unit is None else "height"):
                raise ConfigError(f"{self.checkpoint}: its noise file was measured for another translation unit "
                                  f"({noise.translation_unit}); measure it again: python -m simvo.jobs.calibrate_nav "
                                  f"--checkpoint {self.checkpoint} --data VAL")
            src = sources.LearnedVOSource(factory, noise, over_height_unit_m=unit)
        return self.fault.wrap(src) if self.fault is not None else src

    def _ensure_renderer(self):
        """The onboard camera's renderer, made on first use (so a fork before it is safe)."""
        from simvo.sim.render import OffscreenRenderer

        if self.renderer is None:
            self.renderer = OffscreenRenderer(self.bundle.model, self.resolution_px, self.resolution_px)
        return self.renderer

    def _render(self) -> np.ndarray:
        """The onboard colour frame; with ``record_depth`` or ``collect_depth`` its range depth is logged beside it."""
        want_depth = self.collect_depth
        view = self._ensure_renderer().render(self.sim.data, "color_left", color=True, depth=want_depth)
        if want_depth:
            from simvo.sensors.camera import range_from_zdepth

            self._depth_log.append(range_from_zdepth(view.depth_m, self._K_depth).astype(np.float32))
        return view.color_rgb

    def _true_T_world_cam(self) -> np.ndarray:
        s = self.sim.state
        return camera_pose_from_body(geo.se3_from_quat_pos(s.quat_wxyz, s.position_xyz))

    @property
    def _alignment_readings(self) -> int:
        """IMU readings of the ground alignment (:data:`GROUND_ALIGNMENT_S` at the control rate)."""
        return max(1, int(round(GROUND_ALIGNMENT_S * self.control_rate_hz)))

    def _ground_alignment(self) -> tuple[np.ndarray, np.ndarray]:
        """The mean accelerometer reading and the gyroscope bias over :data:`GROUND_ALIGNMENT_S` at
        rest before take-off (not logged: before t = 0), as flight stacks level and calibrate on the
        ground: a single reading tilts the attitude estimate by its noise over g (Mid-Air's
        accelerometer noise reaches 0.3 m/s^2 per 250 Hz sample: 1.7 degrees, a 0.3 m/s^2 error
        in every later acceleration); the mean of 250 does not. The gyroscope's mean is weighed
        against the IMU's datasheet (its noise per reading and initial-bias spread, the sensor
        model's parameters, not its drawn bias: :func:`simvo.flight.attitude.gyro_bias_from_rest`)."""
        from simvo.flight.attitude import gyro_bias_from_rest

        n = self._alignment_readings
        f_rest = self.sim.state.rotation.T @ np.array([0.0, 0.0, self.sim.drone.gravity_mps2])
        acc, gyr, _, _ = self.imu.read_many(np.tile(f_rest, (n, 1)), np.zeros((n, 3)))
        return acc.mean(axis=0), gyro_bias_from_rest(gyr.mean(axis=0), n, *self.imu.gyro_datasheet())

    def _sample_imu(self, instantaneous: bool = False):
        """One IMU reading of the true motion (a sensor: the only way the truth enters the stack), at
        the end of the control period just simulated: the accelerometer's specific force then, and
        the gyroscope's **mean** body rate over the period (its attitude change over the period, as
        MEMS IMUs give it: they integrate the rate internally at kHz and output the delta angle per
        sample). A point sample of the rate at the period's start, integrated forward, erred by up to
        0.15 deg per camera frame in a waypoint turn (angular accelerations of ~30 rad/s^2; ci_small_hop),
        and the visual-inertial front end holds that rotation to solve its directions.
        ``instantaneous``: the rate at this instant (the first reading, t = 0)."""
        s = self.sim.state
        adr = self.sim.drone.qvel_adr
        acc_world = self.sim.data.qacc[adr:adr + 3]
        R = s.rotation
        if instantaneous or self._R_imu_start is None:
            w_body = s.angular_velocity_body_xyz
        else:
            w_body = geo.so3_log(self._R_imu_start.T @ R) * self.control_rate_hz
        self._R_imu_start = R.copy()
        self._imu_reading = self.imu.sample(R, acc_world, w_body, self.sim.drone.gravity_mps2,
                                            time_s=self.sim.time_s)  # logged
        return self._imu_reading

    def _estimate(self):
        """The state the drone believes it is in (the true one only for ``groundtruth``)."""
        if self.privileged:
            self.stack.set_true_state(self.sim.state)
        return self.stack.estimate()

    def _source_inputs(self) -> SourceInputs:
        source = self.stack.source
        truth = self._true_T_world_cam() if source is not None and source.needs_truth else None
        return SourceInputs(self._t_step * self.dt, self._frame, truth)

    def _observation(self) -> dict:
        """The observation: a function of the onboard estimate and the mission alone."""
        nav = self._estimate()
        yaw = nav.yaw_rad
        rel_world = self.mission.waypoints_xyz[self._wp] - nav.position_xyz
        obs = {
            "position": nav.position_xyz.astype(np.float64),
            "attitude": nav.quat_wxyz.astype(np.float64),
            "velocity": nav.velocity_xyz.astype(np.float64),
            "goal": (geo.rot_z(-yaw) @ rel_world).astype(np.float64),
        }
        if self.observe_imu:
            obs["imu"] = np.concatenate(self._imu_reading).astype(np.float64)
        return obs

    def _true_distance(self) -> float:
        return float(np.linalg.norm(self.sim.state.position_xyz - self.mission.waypoints_xyz[self._wp]))

    def _est_distance(self) -> float:
        return float(np.linalg.norm(self._estimate().position_xyz - self.mission.waypoints_xyz[self._wp]))

    def _outside_geofence(self, p: np.ndarray) -> bool:
        return not bool(self.bundle.bounds.contains(p))

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        from simvo.sim.drone import DroneState

        if self.spec is not None and self.spec.max_episode_steps is not None and self.spec.max_episode_steps < self.max_steps:
            gym.logger.warn(f"max_episode_steps={self.spec.max_episode_steps} cuts mission {self.mission.name!r} "
                            f"short of its {self.max_steps} steps; pass max_episode_steps={self.max_steps} to gym.make")
        m = self.mission
        start_true = m.start_xyz + self.np_random.uniform(-1.0, 1.0, 3) * self.start_jitter_m
        self.sim.reset(DroneState.at_rest(start_true, m.start_yaw_rad))
        self._wp = 0
        self._hold_elapsed_s = 0.0
        self._t_step = 0
        self._distance_flown = 0.0
        self._prev_true_pos = self.sim.state.position_xyz.copy()
        self.imu = OnboardImu(self.control_rate_hz, self.np_random)
        f_rest, w_rest = self._ground_alignment()
        self._R_imu_start = None
        self._sample_imu(instantaneous=True)  # the first logged reading (t = 0)
        self._depth_log: list[np.ndarray] = []
        self._frame = self._render()
        from simvo.flight.stack import FlightStack, StackSettings

        settings = StackSettings(ground_z_m=self._level_ground_z_m)
        self.stack = FlightStack(self.sim.drone, self.control_rate_hz, self._make_source(), privileged=self.privileged,
                                 settings=settings)
        # the nominal start: the jitter is unknown to the drone
        from simvo.flight.filter import bias_noise_from_datasheet

        gyro_std_per_reading, _ = self.imu.gyro_datasheet()
        gyro_density = gyro_std_per_reading / np.sqrt(self.control_rate_hz)
        acc_noise, acc_bias0, acc_walk = self.imu.accel_datasheet()
        n_align = self._alignment_readings
        self.stack.reset(m.start_xyz, m.start_yaw_rad, f_rest, self._source_inputs(), self.np_random, w_rest,
                         gyro_noise_density_rad_sqrt_s=gyro_density,
                         accel_bias_noise=bias_noise_from_datasheet(acc_noise, n_align, acc_bias0, acc_walk, gyro_density,
                                                                    self.sim.drone.gravity_mps2))
        self._grades = {"nees": [], "t_1m": None, "t_3m": None, "within_1m": 0.0, "within_3m": 0.0}
        self._plan_xyz = np.vstack([m.start_xyz[None], m.waypoints_xyz])
        self._prev_dist = self._true_distance()
        self._log = {"gt_pos": [], "gt_quat": [], "frames": [self._frame]}
        self._record_gt()
        self._done = False
        info = self._info({}, collision=None, outcome=None)
        return self._observation(), info

    def _record_gt(self) -> None:
        s = self.sim.state
        self._log["gt_pos"].append(s.position_xyz.copy())
        self._log["gt_quat"].append(s.quat_wxyz.copy())

    def _imu_step(self) -> None:
        """The control period just simulated, as the flight stack hears it: its IMU reading."""
        f, w = self._sample_imu()
        self.stack.on_imu(f, w, 1.0 / self.control_rate_hz)

    def _control(self, a: np.ndarray) -> None:
        """One control period's flight software: the estimate (IMU up to now) -> rotor thrusts."""
        if self.privileged:
            self.stack.set_true_state(self.sim.state)
        if self.action_mode == "velocity":
            thrusts = self.stack.velocity_thrusts(self.limits[:3] * a[:3], float(self.limits[3] * a[3]))
        else:
            collective = (float(a[0]) + 1.0) * 4.0 * self.sim.drone.hover_thrust_n
            thrusts = self.stack.rate_thrusts(collective, self.max_rate_rad_s * a[1:4])
        self.sim.apply_thrusts(thrusts)

    def step(self, action):
        if self._done:
            raise gym.error.ResetNeeded("the episode has ended: call reset() before step()")
        a = np.asarray(action, dtype=np.float64).reshape(4)
        if not np.all(np.isfinite(a)):
            raise ConfigError(f"action must be finite, got {action!r}")
        a = np.clip(a, -1.0, 1.0)
        for k in range(self.frame_skip):
            if k % self.steps_per_control == 0:
                self._control(a)
            self.sim.step_physics()
            if (k + 1) % self.steps_per_control == 0:
                self._imu_step()
            if (k + 1) % self.steps_per_gt == 0:
                self._record_gt()
            if self.sim.collision is not None:
                break
        self._t_step += 1
        p = self.sim.state.position_xyz
        self._distance_flown += float(np.linalg.norm(p - self._prev_true_pos))
        self._prev_true_pos = p.copy()
        self._frame = self._render()
        self._log["frames"].append(self._frame)
        self.stack.on_frame(self._source_inputs())
        self._grade()

        w = self.weights
        terms = {"progress": 0.0, "time": -w["time"], "effort": -w["effort"] * float(a @ a),
                 "waypoint": 0.0, "goal": 0.0, "crash": 0.0, "geofence": 0.0}
        dist = self._true_distance()
        terms["progress"] = w["progress"] * (self._prev_dist - dist)
        terminated, outcome = False, None
        radius = self.mission.goal_radius_m
        if self._est_distance() <= self.mission.switch_radius_m(self._wp):
            self._hold_elapsed_s += self.dt
            if self._hold_elapsed_s >= float(self.mission.hold_s[self._wp]) - 1e-9:
                true_inside = dist <= radius
                if self._wp == len(self.mission.waypoints_xyz) - 1:
                    terminated, outcome = True, ("goal" if true_inside else "missed")
                    terms["goal"] = w["goal"] if true_inside else 0.0
                else:
                    terms["waypoint"] = w["waypoint"] if true_inside else 0.0
                    self._wp += 1
                    self._hold_elapsed_s = 0.0
                    dist = self._true_distance()
        else:
            self._hold_elapsed_s = 0.0
        self._prev_dist = dist
        collision = self.sim.collision.message() if self.sim.collision is not None else None
        if collision is not None:
            terms["crash"] = -w["crash"]
            terminated, outcome = True, "crash"
        elif not terminated and self._outside_geofence(p):
            terms["geofence"] = -w["geofence"]
            terminated, outcome = True, "geofence"
        elif not terminated and self.stack.fault is not None:
            terminated, outcome = True, "nav fault"  # the stack holds on the IMU: a safe end, no penalty
        truncated = (not terminated) and self._t_step >= self.max_steps
        if truncated:
            outcome = "time limit"
        reward = 0.0
        for v in terms.values():
            reward += v
        info = self._info(terms, collision=collision, outcome=outcome)
        self._done = terminated or truncated
        if self._done and self.record_dir:
            info["recorded"] = str(self.write_recording(self.record_dir))
        return self._observation(), float(reward), terminated, truncated, info

    def _grade(self) -> None:
        """Graded figures of the flight so far (judging: uses the true state): time to the first 1 m
        and 3 m navigation error, distance flown within 1 m / 3 m of the planned path, NEES."""
        g = self._grades
        p = self.sim.state.position_xyz
        est = self._estimate()
        err = est.position_xyz - p
        nav_err = float(np.linalg.norm(err))
        t = self._t_step * self.dt
        if g["t_1m"] is None and nav_err >= 1.0:
            g["t_1m"] = t
        if g["t_3m"] is None and nav_err >= 3.0:
            g["t_3m"] = t
        step = float(np.linalg.norm(p - self._log["gt_pos"][-self.frame_skip // self.steps_per_gt - 1]))
        dev = _distance_to_polyline(p, self._plan_xyz)
        g["within_1m"] += step * (dev <= 1.0)
        g["within_3m"] += step * (dev <= 3.0)
        if not self.privileged:
            cov = self.stack.filter.position_cov_m2
            try:
                g["nees"].append(float(err @ np.linalg.solve(cov, err)) / 3.0)
            except np.linalg.LinAlgError:
                pass

    def graded(self) -> dict:
        """The graded closed-loop figures of the episode so far (see :meth:`_grade`)."""
        g = self._grades
        flown = max(self._distance_flown, 1e-9)
        return {"time_to_1m_nav_error_s": g["t_1m"], "time_to_3m_nav_error_s": g["t_3m"],
                "path_within_1m_frac": g["within_1m"] / flown if self._distance_flown > 0 else 1.0,
                "path_within_3m_frac": g["within_3m"] / flown if self._distance_flown > 0 else 1.0,
                "mean_nees": float(np.mean(g["nees"])) if g["nees"] else None}

    def _info(self, terms: dict, *, collision, outcome) -> dict:
        s = self.sim.state
        est = self._estimate().position_xyz
        nav_error = float(np.linalg.norm(est - s.position_xyz))
        return {
            "true_position": s.position_xyz.copy(), "true_quat_wxyz": s.quat_wxyz.copy(),
            "est_position": est.copy(), "nav_error_m": nav_error, "nav_fault": self.stack.fault,
            "est_distance_to_waypoint_m": self._est_distance(), "true_distance_to_waypoint_m": self._true_distance(),
            "distance_to_goal_m": float(np.linalg.norm(s.position_xyz - self.mission.goal_xyz)),
            "waypoint_index": int(self._wp), "reward_terms": dict(terms), "collision": collision,
            "outcome": outcome, "is_success": outcome == "goal", "time_s": self._t_step * self.dt,
            "distance_flown_m": self._distance_flown,
        }

    def render(self):
        if self.render_mode == "rgb_array":
            return None if self._frame is None else self._frame.copy()
        return None

    def write_recording(self, root) -> Path:
        """Write the episode so far as a Mid-Air-format trajectory under ``root/<scene>/<climate>/``.

        Ground truth is written at 100 Hz and frame j is row ``j * 100 / camera_rate_hz`` (4j at
        Mid-Air's 25 Hz; at other camera rates the file records the rate, see
        :mod:`simvo.io.midair`). The IMU rows hold the readings the drone flew on (logged at the
        control rate; row r is the latest reading at or before t = r / 100 s:
        :func:`simvo.sensors.records.imu_record_from_readings`). Written through the one Mid-Air
        writer (:func:`simvo.io.midair.commit_trajectory`, the settings record of ``simvo
        generate``) and left self-contained (:func:`simvo.io.midair.finish_climate`). Closed-loop recordings take the first free number from
        ``CLIMATE_DIGIT * 1000 + 900`` on, so they never clash with generated flights (numbered
        from 0 in each climate's block).
        """
        from simvo.io import images, midair
        from simvo.io.staging import ImageFolders
        from simvo.sensors.records import build_trajectory_record, recording_sensors
        from simvo.sim.cameras import camera_local_positions

        climate = self.condition if self.season == "summer" else self.season
        climate_dir = Path(root) / self.scene_name / climate
        n_frames, g_rows = self._recorded_frames()
        pos = np.array(self._log["gt_pos"][:g_rows])
        quat = np.array(self._log["gt_quat"][:g_rows])
        seed = int(self.np_random.integers(1 << 31))
        # the IMU rows are the readings the drone flew on (sample-and-hold at 100 Hz, see recording_sensors)
        gt, imu_r, gps_r = recording_sensors(pos, quat, self.imu, seed)
        local = camera_local_positions(self.bundle.model)
        baseline_m = float(np.linalg.norm(local.get("color_right", np.array([0.0, 1.0, 0.0])) - local["color_left"]))
        settings = self.recording_settings(climate)
        # number, image folders and HDF5 group under the climate lock, through the one commit path
        with midair.climate_lock(climate_dir):
            number = midair.CLIMATE_DIGIT[climate] * 1000 + 900
            while midair.has_trajectory(climate_dir, midair.trajectory_name(number)):
                number += 1
            if number // 1000 != midair.CLIMATE_DIGIT[climate]:  # x900-x999 are the climate's recording numbers
                raise FormatError(f"{climate_dir}: all 100 closed-loop recording numbers of climate {climate!r} "
                                  f"({number // 1000 * 1000 - 100}-{number // 1000 * 1000 - 1}) are used; "
                                  "record into another folder")
            name = midair.trajectory_name(number)
            rec = build_trajectory_record(gt, imu_r, gps_r, name=name, views=self.record_views, n_frames=n_frames,
                                          local_positions=local, camera_rate_hz=self.camera_rate_hz)
            folders = ImageFolders(climate_dir, name, self.record_views)
            with folders as tmp:
                for i, frame in enumerate(self._log["frames"][:n_frames]):
                    images.write_color_jpeg(tmp["color_left"] / f"{i:06d}.JPEG", frame)
                if "depth" in self.record_views:
                    for i, range_m in enumerate(self._depth_log[:n_frames]):
                        images.write_depth_png(tmp["depth"] / f"{i:06d}.PNG", range_m)
                flight = {"mission": self.mission.name, "nav_source": self.nav_source,
                          "checkpoint": self.checkpoint, "episode_seed": seed}
                midair.commit_trajectory(
                    climate_dir, name, rec, folders, dataset_settings=settings, trajectory_settings=flight,
                    sidecar=midair.scene_sidecar(settings, class_names=self.bundle.class_names,
                                                 stereo_baseline_m=baseline_m, generator=settings["source"]))
            midair.finish_climate(climate_dir, lock=False)  # the recording is complete: a self-contained file
        return climate_dir / name

    def _recorded_frames(self) -> tuple[int, int]:
        """``(frames, ground-truth rows)`` of the episode so far that a recording holds."""
        from simvo.io import midair

        rows_per_frame = midair.gt_rows_per_frame(self.camera_rate_hz)
        # a collision ends the step early: keep only frames with all their ground-truth rows
        n_frames = min(len(self._log["frames"]), (len(self._log["gt_pos"]) - 1) // rows_per_frame + 1)
        return n_frames, rows_per_frame * (n_frames - 1) + 1

    def depth_flight(self) -> DepthFlight:
        """The episode so far as its recording's depth and ground truth, in memory (nothing is written).

        The frames and poses are those :meth:`write_recording` would write and
        :meth:`simvo.io.midair.MidAirTrajectory.kitti_poses` read back: the same frames (a collision's
        last partial step dropped), the range depth before its float16 storage
        (:func:`simvo.io.images.depth_as_stored` gives the stored values), and the onboard camera's poses
        from the same ground-truth conversion (:func:`simvo.sensors.groundtruth.midair_groundtruth`, then
        :func:`simvo.io.midair.kitti_camera_poses`).

        Raises:
            ConfigError: the env keeps no depth (make it with ``collect_depth=True`` or ``record_depth=True``).
        """
        from simvo.io import midair
        from simvo.sensors.groundtruth import midair_groundtruth
        from simvo.sim.cameras import camera_local_positions
        from simvo.trajectory import Trajectory

        if not self.collect_depth:
            raise ConfigError("depth_flight needs the env made with collect_depth=True (or record_depth=True)")
        n_frames, g_rows = self._recorded_frames()
        gt = midair_groundtruth(np.array(self._log["gt_pos"][:g_rows]), np.array(self._log["gt_quat"][:g_rows]),
                                MIDAIR_GT_RATE_HZ)
        rows = np.arange(n_frames) * midair.gt_rows_per_frame(self.camera_rate_hz)
        at_camera = Trajectory(np.arange(n_frames) / float(self.camera_rate_hz), gt.position_ned[rows],
                               gt.attitude_wxyz[rows])
        local_frd_m = camera_local_positions(self.bundle.model)["color_left"]
        return DepthFlight(range_m=self._depth_log[:n_frames],
                           T_cam0_cam=midair.kitti_camera_poses(at_camera, local_frd_m).as_matrices(),
                           K=self._K_depth.copy())

    def recording_settings(self, climate: str) -> dict:
        """What every closed-loop recording of one climate folder shares (see :mod:`simvo.io.midair`):
        a folder of generated flights, or of recordings made with another camera, refuses them."""
        from simvo import __version__
        from simvo.io.midair import settings_record
        from simvo.sim.cameras import FOV_DEG

        return settings_record(scene=self.scene_name, climate=climate, resolution_px=self.resolution_px,
                               views=self.record_views, quality="full", fov_deg=FOV_DEG,
                               camera_rate_hz=self.camera_rate_hz, simvo_version=__version__,
                               source="simvo/VONav-v0 closed-loop recording")

    def close(self):
        if getattr(self, "renderer", None) is not None:
            self.renderer.close()
            self.renderer = None


def _distance_to_polyline(p: np.ndarray, points_xyz: np.ndarray) -> float:
    """Distance (m) from ``p`` (3,) to the polyline through ``points_xyz`` (N, 3)."""
    a, b = points_xyz[:-1], points_xyz[1:]
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12), 0.0, 1.0)
    return float(np.min(np.linalg.norm(a + t[:, None] * ab - p, axis=1)))
