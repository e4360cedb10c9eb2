"""``simvo/VONav-v0``: fly a mission in a MuJoCo scene with visual odometry as the navigation state."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from simvo import geometry as geo
from simvo.envs.navigation import (GroundTruthSource, NavEstimator, NavState, NoisySource, VOSource,
                                   VOTiltAidedSource, camera_pose_from_body)
from simvo.errors import ConfigError


def _yaw_of_quat(quat_wxyz: np.ndarray) -> float:
    R = geo.quat_to_rotmat(quat_wxyz)
    return float(np.arctan2(R[1, 0], R[0, 0]))


class VONavEnv(gym.Env):
    """Navigate a quadrotor through a mission's waypoints using only a visual-odometry pose.

    The drone flies in MuJoCo physics at ``physics_rate_hz`` under the built-in cascaded
    controller at ``control_rate_hz``. Its forward camera renders at ``camera_rate_hz`` into the
    navigation source; one env step is one camera period, so ``dt = 1 / camera_rate_hz``
    (``physics_rate_hz / camera_rate_hz`` physics steps per env step). With ``nav_source="vo"``
    the streaming VO engine's composed pose, anchored at the known take-off pose, is the
    navigation state: the agent never sees the true position (GPS-free).

    **Action** (``action_mode="velocity"``), ``Box(-1, 1, (4,))`` scaled by the limits:

    | index | meaning | unit | limit |
    |---|---|---|---|
    | 0 | forward velocity in the heading frame | m/s | ``max_speed_mps`` |
    | 1 | leftward velocity in the heading frame | m/s | ``max_speed_mps`` |
    | 2 | upward velocity | m/s | ``max_climb_mps`` |
    | 3 | yaw rate (counter-clockwise) | rad/s | ``max_yaw_rate_rad_s`` |

    The controller tracks the commanded velocity with the drone's velocity and attitude
    feedback (standing for the onboard IMU-based velocity and attitude estimators a real
    flight stack has); position is never fed back. ``action_mode="thrust_rates"`` instead takes
    collective thrust (-1..1 maps to 0..2 x hover) and body rates (x ``max_rate_rad_s``),
    applied by the rate loop alone.

    **Observation** (``Dict``, float64, z-up world / FLU body, all *estimated*):

    | key | shape | meaning |
    |---|---|---|
    | ``position`` | (3,) | estimated position, m |
    | ``attitude`` | (4,) | estimated body->world quaternion w, x, y, z |
    | ``velocity`` | (3,) | estimated velocity (finite difference of estimated positions), m/s |
    | ``goal`` | (3,) | current waypoint relative to the estimated pose, heading frame (forward, left, up), m |
    | ``imu`` | (6,) | only with ``observe_imu``: specific force (m/s^2) and body rates (rad/s), FLU, noise-free |

    **Navigation sources** (``nav_source``, :mod:`simvo.envs.navigation`): ``vo`` the engine's
    composed pose; ``vo_tilt`` the engine's yaw and translation with roll and pitch from the
    onboard attitude estimator (true tilt + 0.5 deg bias + 0.2 deg noise); ``groundtruth``;
    ``noisy`` ground truth with odometry-like drift (``noisy_trans_frac``, ``noisy_rot_rad``).

    **Reward**: the sum of ``info["reward_terms"]`` (exactly, in that order): ``progress`` =
    ``w_progress`` x decrease of the *true* distance to the current waypoint; ``time`` =
    ``-w_time`` per step; ``effort`` = ``-w_effort |a|^2``; ``waypoint`` = ``w_waypoint`` when a
    waypoint is reached; ``goal`` = ``w_goal`` when the last one is; ``crash`` = ``-w_crash`` on a
    collision; ``geofence`` = ``-w_geofence`` when leaving the scene's flyable box.

    **Starting state**: at rest at the mission's start (heading ``start_yaw``), displaced by
    ``start_jitter_m`` uniform noise per axis from ``np_random``.

    **Episode end**: terminated when the goal is reached (judged on the *true* position), on a
    collision, or on leaving the geofence; truncated at the mission's time limit.

    **Info**: ``true_position``, ``true_quat_wxyz``, ``est_position``, ``vo_error_m`` (estimated
    minus true position), ``distance_to_goal_m`` (true), ``waypoint_index``, ``reward_terms``,
    ``collision`` (message or None), ``is_success``, ``time_s``, ``distance_flown_m``.

    **Arguments**: see ``__init__``. ``render_mode="rgb_array"`` returns the last onboard frame.

    **Version history**: v0, the first version.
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
        render_mode: str | None = None,
    ):
        from simvo.sim.flight_spec import check_rates, load_mission
        from simvo.sim.physics import DroneSim
        from simvo.sim.render import OffscreenRenderer
        from simvo.sim.scene import build_scene

        self.mission = load_mission(mission)
        scene = scene or self.mission.scene
        condition = condition or self.mission.condition
        check_rates(physics_rate_hz, control_rate_hz, 100, camera_rate_hz, where="VONav rates")
        if physics_rate_hz % camera_rate_hz or control_rate_hz % camera_rate_hz:
            raise ConfigError("the camera rate must divide the physics and control rates")
        if nav_source not in ("vo", "vo_tilt", "groundtruth", "noisy"):
            raise ConfigError(f"nav_source must be vo, vo_tilt, groundtruth or noisy, not {nav_source!r}")
        if action_mode not in ("velocity", "thrust_rates"):
            raise ConfigError(f"action_mode must be velocity or thrust_rates, not {action_mode!r}")
        if render_mode not in (None, "rgb_array"):
            raise ConfigError(f"render_mode must be None or 'rgb_array', not {render_mode!r}")
        if nav_source in ("vo", "vo_tilt") and not checkpoint:
            raise ConfigError(f"nav_source={nav_source!r} needs a checkpoint (e.g. model/ci/selfattention_small.pt)")

        self.scene_name, self.condition, self.season = scene, condition, season
        self.bundle = build_scene(scene, condition=condition, season=season, seed=0,
                                  render_size=(resolution_px, resolution_px))
        self.sim = DroneSim(self.bundle.model, physics_rate_hz=physics_rate_hz, control_rate_hz=control_rate_hz,
                            raise_on_collision=False)
        self.renderer = OffscreenRenderer(self.bundle.model, resolution_px, resolution_px)
        self.resolution_px = int(resolution_px)
        self.physics_rate_hz, self.control_rate_hz, self.camera_rate_hz = physics_rate_hz, control_rate_hz, camera_rate_hz
        self.frame_skip = physics_rate_hz // camera_rate_hz
        self.dt = self.frame_skip / physics_rate_hz
        self.nav_source, self.action_mode, self.observe_imu = nav_source, action_mode, observe_imu
        self.limits = np.array([max_speed_mps, max_speed_mps, max_climb_mps, max_yaw_rate_rad_s])
        self.max_rate_rad_s = float(max_rate_rad_s)
        self.start_jitter_m = float(start_jitter_m)
        self.weights = dict(progress=w_progress, time=w_time, effort=w_effort, waypoint=w_waypoint, goal=w_goal,
                            crash=w_crash, geofence=w_geofence)
        self.checkpoint = checkpoint
        self.record_dir = record_dir
        self.render_mode = render_mode
        self._noisy = (noisy_trans_frac, noisy_rot_rad)
        self._vo = (vo_window, vo_overlap, vo_precision)
        self._episode = 0

        self.action_space = spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)
        big = np.inf
        obs = {
            "position": spaces.Box(-big, big, (3,), np.float64),
            "attitude": spaces.Box(-1.0, 1.0, (4,), np.float64),
            "velocity": spaces.Box(-big, big, (3,), np.float64),
            "goal": spaces.Box(-big, big, (3,), np.float64),
        }
        if observe_imu:
            obs["imu"] = spaces.Box(-big, big, (6,), np.float64)
        self.observation_space = spaces.Dict(obs)
        self._frame = None

    # ------------------------------------------------------------------ helpers
    def _make_source(self):
        if self.nav_source == "groundtruth":
            return GroundTruthSource()
        if self.nav_source == "noisy":
            return NoisySource(*self._noisy)
        from simvo.envs.navigation import EngineTracker

        window, overlap, precision = self._vo

        def factory():
            return EngineTracker(self.checkpoint, window=window, overlap=overlap, precision=precision)

        if self.nav_source == "vo_tilt":
            return VOTiltAidedSource(factory)
        return VOSource(factory)

    def _render(self) -> np.ndarray:
        return self.renderer.render(self.sim.data, "color_left", color=True, depth=False).color_rgb

    def _true_T_world_cam(self) -> np.ndarray:
        s = self.sim.state
        return camera_pose_from_body(geo.se3_from_quat_pos(s.quat_wxyz, s.position_xyz))

    def _observation(self, nav: NavState) -> dict:
        yaw = _yaw_of_quat(nav.quat_wxyz)
        rel_world = self.mission.waypoints_xyz[self._wp] - nav.position_xyz
        obs = {
            "position": nav.position_xyz.astype(np.float64),
            "attitude": nav.quat_wxyz.astype(np.float64),
            "velocity": nav.velocity_xyz.astype(np.float64),
            "goal": (geo.rot_z(-yaw) @ rel_world).astype(np.float64),
        }
        if self.observe_imu:
            s = self.sim.state
            R = geo.quat_to_rotmat(s.quat_wxyz)
            acc_world = self.sim.data.qacc[self.sim.drone.qvel_adr:self.sim.drone.qvel_adr + 3]
            f_body = R.T @ (acc_world + np.array([0.0, 0.0, self.sim.drone.gravity_mps2]))
            obs["imu"] = np.concatenate([f_body, s.angular_velocity_body_xyz]).astype(np.float64)
        return obs

    def _true_distance(self) -> float:
        return float(np.linalg.norm(self.sim.state.position_xyz - self.mission.waypoints_xyz[self._wp]))

    def _outside_geofence(self, p: np.ndarray) -> bool:
        return not bool(self.bundle.bounds.contains(p))

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        from simvo.sim.drone import DroneState

        m = self.mission
        start = m.start_xyz + self.np_random.uniform(-1.0, 1.0, 3) * self.start_jitter_m
        self.sim.reset(DroneState.at_rest(start, m.start_yaw_rad))
        self._yaw_sp = m.start_yaw_rad
        self._wp = 0
        self._t_step = 0
        self._distance_flown = 0.0
        self._prev_true_pos = self.sim.state.position_xyz.copy()
        self._frame = self._render()
        self.nav = NavEstimator(self._make_source(), self.camera_rate_hz)
        T0 = self._true_T_world_cam()
        self._nav_state = self.nav.reset(T0, self._frame, self.np_random)
        self._prev_dist = self._true_distance()
        self._log = {"qpos": [self.sim.data.qpos.copy()], "gt_pos": [], "gt_quat": [], "frames": [self._frame]}
        self._record_gt()
        info = self._info({}, collision=None, success=False)
        return self._observation(self._nav_state), info

    def _record_gt(self) -> None:
        s = self.sim.state
        self._log["gt_pos"].append(s.position_xyz.copy())
        self._log["gt_quat"].append(s.quat_wxyz.copy())

    def _setpoint(self, a: np.ndarray):
        from simvo.sim.planner import Setpoint

        s = self.sim.state
        yaw = _yaw_of_quat(s.quat_wxyz)
        v = self.limits[:3] * a[:3]
        v_world = geo.rot_z(yaw) @ v
        yaw_rate = float(self.limits[3] * a[3])
        self._yaw_sp += yaw_rate / self.control_rate_hz
        z = np.zeros(3)
        return Setpoint(s.position_xyz.copy(), v_world, z, z.copy(), float(self._yaw_sp), yaw_rate)

    def _thrust_rates(self, a: np.ndarray) -> np.ndarray:
        drone = self.sim.drone
        collective = (float(a[0]) + 1.0) * 4.0 * drone.hover_thrust_n
        return self.sim.controller.thrusts_for_rates(self.sim.state, collective, self.max_rate_rad_s * a[1:4])

    def step(self, action):
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(4), -1.0, 1.0)
        if not np.all(np.isfinite(a)):
            raise ConfigError(f"action must be finite, got {action!r}")
        steps_per_control = self.physics_rate_hz // self.control_rate_hz
        steps_per_gt = self.physics_rate_hz // 100
        for k in range(self.frame_skip):
            if k % steps_per_control == 0:
                if self.action_mode == "velocity":
                    self.sim.set_setpoint(self._setpoint(a))
                else:
                    self.sim.data.ctrl[self.sim.drone.actuator_ids] = self._thrust_rates(a)
            self.sim.step_physics()
            if (k + 1) % steps_per_gt == 0:
                self._record_gt()
            if self.sim.collision is not None:
                break
        self._t_step += 1
        p = self.sim.state.position_xyz
        self._distance_flown += float(np.linalg.norm(p - self._prev_true_pos))
        self._prev_true_pos = p.copy()
        self._frame = self._render()
        self._log["qpos"].append(self.sim.data.qpos.copy())
        self._log["frames"].append(self._frame)
        self._nav_state = self.nav.update(self._frame, self._true_T_world_cam())

        w = self.weights
        terms = {"progress": 0.0, "time": -w["time"], "effort": -w["effort"] * float(a @ a),
                 "waypoint": 0.0, "goal": 0.0, "crash": 0.0, "geofence": 0.0}
        dist = self._true_distance()
        terms["progress"] = w["progress"] * (self._prev_dist - dist)
        terminated, success = False, False
        if dist <= self.mission.goal_radius_m:
            if self._wp == len(self.mission.waypoints_xyz) - 1:
                terms["goal"] = w["goal"]
                terminated = success = True
            else:
                terms["waypoint"] = w["waypoint"]
                self._wp += 1
                dist = self._true_distance()
        self._prev_dist = dist
        collision = self.sim.collision.message() if self.sim.collision is not None else None
        if collision is not None:
            terms["crash"] = -w["crash"]
            terminated = True
        elif self._outside_geofence(p):
            terms["geofence"] = -w["geofence"]
            terminated = True
        truncated = (not terminated) and self._t_step * self.dt >= self.mission.time_limit_s - 1e-9
        reward = 0.0
        for v in terms.values():
            reward += v
        info = self._info(terms, collision=collision, success=success)
        if (terminated or truncated) and self.record_dir:
            info["recorded"] = str(self.write_recording(self.record_dir))
        return self._observation(self._nav_state), float(reward), terminated, truncated, info

    def _info(self, terms: dict, *, collision, success: bool) -> dict:
        s = self.sim.state
        est = self._nav_state.position_xyz
        return {
            "true_position": s.position_xyz.copy(), "true_quat_wxyz": s.quat_wxyz.copy(),
            "est_position": est.copy(), "vo_error_m": float(np.linalg.norm(est - s.position_xyz)),
            "distance_to_goal_m": float(np.linalg.norm(s.position_xyz - self.mission.goal_xyz)),
            "waypoint_index": int(self._wp), "reward_terms": dict(terms), "collision": collision,
            "is_success": bool(success), "time_s": self._t_step * self.dt, "distance_flown_m": self._distance_flown,
        }

    def render(self):
        if self.render_mode == "rgb_array":
            return None if self._frame is None else self._frame.copy()
        return None

    def write_recording(self, root) -> Path:
        """Write the episode so far as a Mid-Air-format trajectory under ``root/<scene>/<climate>/``.

        Closed-loop recordings take the first free number from ``CLIMATE_DIGIT * 1000 + 900`` on,
        so they never clash with generated flights (numbered from 0 in each climate's block).
        """
        from simvo.generate import CLIMATE_DIGIT, ImageFolders, build_trajectory_record, camera_local_positions, \
            sensors_for_flight
        from simvo.io import images, midair

        climate = self.condition if self.season == "summer" else self.season
        climate_dir = Path(root) / self.scene_name / climate
        # a collision ends the step early: keep only frames with their four ground-truth rows
        n_frames = min(len(self._log["frames"]), (len(self._log["gt_pos"]) - 1) // 4 + 1)
        g_rows = 4 * (n_frames - 1) + 1
        pos = np.array(self._log["gt_pos"][:g_rows])
        quat = np.array(self._log["gt_quat"][:g_rows])
        number = CLIMATE_DIGIT[climate] * 1000 + 900
        while midair.has_trajectory(climate_dir, midair.trajectory_name(number)):
            number += 1
        name = midair.trajectory_name(number)
        seed = int(self.np_random.integers(1 << 31))
        gt, imu_r, gps_r = sensors_for_flight(pos, quat, seed)
        folders = ImageFolders(climate_dir, name, ("color_left",))
        with folders as tmp:
            for i, frame in enumerate(self._log["frames"][:n_frames]):
                images.write_color_jpeg(tmp["color_left"] / f"{i:06d}.JPEG", frame)
            folders.commit()
        rec = build_trajectory_record(gt, imu_r, gps_r, name=name, views=("color_left",), n_frames=n_frames,
                                      local_positions=camera_local_positions(self.bundle.model))
        midair.write_trajectory(climate_dir, name, rec)
        return climate_dir / name

    def close(self):
        if getattr(self, "renderer", None) is not None:
            self.renderer.close()
            self.renderer = None
