"""The drone's flight software as one object: estimators, measurement fusion, fault detection,
reference shaping and the controller.

:class:`FlightStack` is everything the drone runs on board. The env (``simvo/VONav-v0``) only
wires it to the simulator and to Gymnasium:

* every control period: :meth:`FlightStack.on_imu` (one IMU reading: the Mahony attitude
  estimator, :mod:`simvo.flight.attitude`, and the inertial filter's prediction,
  :mod:`simvo.flight.filter`), then :meth:`FlightStack.velocity_thrusts` or
  :meth:`FlightStack.rate_thrusts` (the cascaded controller, :mod:`simvo.flight.controller`, on
  the estimate, behind the acceleration- and jerk-limited reference, :mod:`simvo.flight.reference`);
* every camera frame: :meth:`FlightStack.on_frame` (the navigation source's measurements,
  :mod:`simvo.flight.sources`, fused as below).

Fusion of a measurement stamped ``t`` (its frame's time; a late one is fused at ``t``):

* ``motion`` (metric VO): the translation since the previous frame, rotated into the world by the
  *estimated* attitude at that frame, is a displacement update of the filter (chi-square gated);
  ``motion_over_height`` (a VO trained on translation over height) the same over the filter's own height
  above the level ground at ``ground_z_m`` (an extended Kalman update; not fused without that map);
* ``direction`` (monocular front end): the unit translation direction since the keyframe, rotated
  the same way, is a direction update (scale from the IMU), and its ``ground_ratio`` when it has
  one (distance over the keyframe's height above the ground at ``ground_z_m``) a height-ratio
  update (scale from the ground);
* the relative rotation of every measurement corrects the heading gently: the yaw increment
  the source saw against the gyroscope's over the same interval, weighted by their variances,
  gated at ``gate_sigma``; the gyroscope's z bias follows slowly. Roll and pitch come from the
  accelerometer alone. Not for a source whose ``corrects_heading`` is False (``vio``: it is handed
  the gyroscope's rotation and solves its directions with it held, so its own image rotations
  would only feed back what the images' translation bends them by: fused, they drove the z-gyro
  bias estimate to 0.023 rad/s on low_straight, 1.3 deg/s, against a true bias below 0.002, and
  that error went back into every held rotation).

**Fault detection**: when the filter finds the source's innovation sequence inconsistent with
the IMU (:attr:`~simvo.flight.filter.InertialFilter.inconsistent`), has rejected translation
measurements for longer than ``fault_after_s``, or none has been accepted for the source's ``max_silence_s``, the stack declares
a navigation fault (:attr:`FlightStack.fault`, with its reason): from then on the controller holds
(zero velocity, current heading) on the IMU alone, and the env ends the episode with the safe
outcome ``"nav fault"``.

``privileged=True`` (the ``groundtruth`` reference): the true state is handed in with
:meth:`FlightStack.set_true_state` and every loop closes on it.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from simvo import geometry as geo
from simvo.flight.attitude import MahonyAhrs, MahonyGains
from simvo.flight.controller import CascadedController, ControllerGains
from simvo.flight.estimate import NavEstimate
from simvo.flight.filter import FilterNoise, InertialFilter, UpdateResult
from simvo.flight.reference import ShaperLimits, VelocityShaper
from simvo.flight.sources import R_FLU_CAM, NavMeasurement, SourceInputs

E_Z = np.array([0.0, 0.0, 1.0])


def _wrap(a: float) -> float:
    return float((a + np.pi) % (2.0 * np.pi) - np.pi)


@dataclass(frozen=True)
class StackSettings:
    """Tuning of :class:`FlightStack`.

    Attributes:
        fault_after_s: rejected translation measurements for this long -> navigation fault.
        gyro_noise_rad_sqrt_s: the gyroscope's angle random walk the heading fusion assumes
            (datasheet-like; Mid-Air's model spans 1e-4..1e-2 rad/sqrt(s)).
        heading_gate_sigma: gate of the heading increments (standard deviations).
        gyro_bias_gain: fraction of a heading innovation's rate taken into the z-gyro bias.
        min_motion_dt_s: motion measurements closer in time than this are not fused.
        ground_z_m: the world height of the level ground a source's ``ground_ratio`` refers to (the
            map's: :meth:`simvo.sim.scene.SceneBundle.level_ground_z_m`, which the env sets), or None
            (the default: no map, or terrain that is not level): ground ratios are then not fused.
    """

    fault_after_s: float = 1.0
    gyro_noise_rad_sqrt_s: float = 0.003
    heading_gate_sigma: float = 5.0
    gyro_bias_gain: float = 0.05
    min_motion_dt_s: float = 1e-3
    ground_z_m: float | None = None
    ahrs: MahonyGains = field(default_factory=MahonyGains)
    filter: FilterNoise = field(default_factory=FilterNoise)
    shaper: ShaperLimits = field(default_factory=ShaperLimits)
    controller: ControllerGains = field(default_factory=ControllerGains)


@dataclass
class FusionLog:
    """What the fusion did so far: counts per measurement kind and outcome, and the NIS values."""

    accepted: dict = field(default_factory=dict)
    rejected: dict = field(default_factory=dict)
    skipped: int = 0
    nis: list = field(default_factory=list)

    def add(self, r: UpdateResult) -> None:
        book = self.accepted if r.accepted else self.rejected
        book[r.kind] = book.get(r.kind, 0) + 1
        self.nis.append((r.kind, r.nis, r.dof))


class FlightStack:
    """The onboard flight software (module docstring).

    Args:
        drone: the quadrotor's parameters (:class:`simvo.sim.drone.DroneModel`).
        control_rate_hz: rate of :meth:`on_imu` and the thrust calls.
        source: the navigation source (any object with ``reset(inputs, rng)`` and ``update(inputs)
            -> list[NavMeasurement]``, ``needs_truth`` and optionally ``max_silence_s``), or None
            with ``privileged``.
        privileged: close every loop on the true state (``set_true_state``).
        settings: :class:`StackSettings`.
    """

    def __init__(self, drone, control_rate_hz: float, source=None, *, privileged: bool = False,
                 settings: StackSettings | None = None):
        self.drone = drone
        self.settings = settings or StackSettings()
        self.control_rate_hz = float(control_rate_hz)
        self.source = source
        self.privileged = bool(privileged)
        self.ahrs = MahonyAhrs(self.settings.ahrs, drone.gravity_mps2)
        self.filter = InertialFilter(self.settings.filter)
        self.controller = CascadedController(drone, control_rate_hz, self.settings.controller)
        self.shaper = VelocityShaper(control_rate_hz, self.settings.shaper)
        self.max_silence_s = float(getattr(source, "max_silence_s", 2.0))
        self.fuses_heading = bool(getattr(source, "corrects_heading", True))

    # ------------------------------------------------------------------ lifecycle
    def reset(self, position_xyz, yaw_rad: float, specific_force_body, inputs: SourceInputs, rng,
              gyro_at_rest_rad_s=None, gyro_noise_density_rad_sqrt_s: float | None = None,
              accel_bias_noise: tuple[float, float] | None = None) -> None:
        """Take-off at the nominal pose (a displaced true start stays unknown), tilt from the
        accelerometer at rest (``specific_force_body``: the mean of a ground alignment) and the
        gyroscope's bias from its mean at rest (``gyro_at_rest_rad_s``, optional); the source
        starts on the first frame. ``accel_bias_noise``: ``(prior, walk)`` of the filter's
        acceleration-error state for this IMU (:func:`simvo.flight.filter.bias_noise_from_datasheet`;
        None: the settings' worst-case values)."""
        self.t_s = float(inputs.t_s)
        self.ahrs.reset(yaw_rad, specific_force_body, gyro_at_rest_rad_s)
        # the gyroscope's angle random walk (its datasheet's; the settings' assumption without one): the
        # sigma of the rotation handed to the source. (The heading fusion keeps the settings' value: the
        # learned VO's heading correction was tuned on it.)
        self.gyro_noise_density = float(gyro_noise_density_rad_sqrt_s if gyro_noise_density_rad_sqrt_s is not None
                                        else self.settings.gyro_noise_rad_sqrt_s)
        noise = self.settings.filter
        if accel_bias_noise is not None:
            noise = replace(noise, initial_bias_mps2=float(accel_bias_noise[0]),
                            sigma_bias_walk_mps2_sqrt_s=float(accel_bias_noise[1]))
        self.filter.noise = noise
        self.filter.reset(position_xyz, t_s=self.t_s)
        self.controller.reset()
        self.shaper.reset()
        self._yaw_sp = float(yaw_rad)
        self._true = None
        self.fault: str | None = None
        self.log = FusionLog()
        self._attitude_at: dict[float, np.ndarray] = {self.t_s: self.ahrs.R_world_body.copy()}
        self._clone_t = self.t_s
        self._frame_t = self.t_s
        self._R_gyro_since_frame = np.eye(3)  # the bias-corrected gyroscope's rotation since the last frame
        self._last_accept_t = self.t_s
        if self.source is not None:
            self.source.reset(replace(inputs, down_cam_est=self._down_cam()), rng)

    def set_true_state(self, state) -> None:
        """The true state, for ``privileged`` stacks only."""
        self._true = state

    # ------------------------------------------------------------------ sensors
    def on_imu(self, specific_force_body_mps2, gyro_body_rad_s, dt_s: float) -> None:
        """One IMU reading (FLU body): attitude update, then the filter's prediction over ``dt_s``."""
        self.t_s += float(dt_s)
        if self.privileged:
            return
        f = np.asarray(specific_force_body_mps2, float)
        # the reference's acceleration (what the stack asked the controller for) compensates the
        # accelerometer's "up" (zero in rate mode, where the stack commands no acceleration)
        self.ahrs.update(gyro_body_rad_s, f, dt_s, acceleration_world_mps2=self.shaper.acceleration_xyz)
        self._R_gyro_since_frame = self._R_gyro_since_frame @ geo.so3_exp(self.ahrs.rate_body_rad_s * float(dt_s))
        self.filter.predict(self.ahrs.R_world_body @ f - self.drone.gravity_mps2 * E_Z, dt_s)

    def on_frame(self, inputs: SourceInputs) -> list[UpdateResult]:
        """One camera frame: the source's measurements fused (module docstring); returns the
        filter's update results."""
        # the gyroscope's rotation since the previous frame (or reset: bias-corrected, integrated on its
        # own: the attitude estimate's accelerometer corrections are not rotations of the camera and
        # reached 0.01-0.02 deg per frame in decelerations), in camera axes (no truth)
        dt = max(float(inputs.t_s) - self._frame_t, 0.0)
        inputs = replace(inputs, R_prev_cur_cam_est=R_FLU_CAM.T @ self._R_gyro_since_frame @ R_FLU_CAM,
                         rot_sigma_prev_cur_rad=self.gyro_noise_density * float(np.sqrt(dt)),
                         down_cam_est=self._down_cam())
        self._R_gyro_since_frame = np.eye(3)
        self._frame_t = float(inputs.t_s)
        self._attitude_at[float(inputs.t_s)] = self.ahrs.R_world_body.copy()
        if len(self._attitude_at) > 400:
            for t in sorted(self._attitude_at)[:100]:
                del self._attitude_at[t]
        if self.source is None:
            return []
        measurements = self.source.update(inputs)
        if self.privileged or self.fault is not None:
            return []  # after a fault the stack holds on the IMU alone
        results = []
        for m in measurements:
            results += self._fuse(m)
        self._check_fault()
        return results

    def _down_cam(self) -> np.ndarray:
        """Gravity's direction in the camera's axes from the attitude estimate (no truth)."""
        return R_FLU_CAM.T @ (self.ahrs.R_world_body.T @ -E_Z)

    def _attitude(self, t_s: float) -> np.ndarray | None:
        R = self._attitude_at.get(float(t_s))
        if R is None and self._attitude_at:
            t = min(self._attitude_at, key=lambda k: abs(k - t_s))
            R = self._attitude_at[t] if abs(t - t_s) < 1e-6 else None
        return R

    def _fuse(self, m: NavMeasurement) -> list[UpdateResult]:
        out: list[UpdateResult] = []
        R_ref = self._attitude(m.t_ref_s)
        R_cur = self._attitude(m.t_s)
        if R_ref is None or R_cur is None:
            self.log.skipped += 1
            return out
        if self.fuses_heading and m.R_ref_cur is not None and m.rot_sigma_rad is not None:
            self._fuse_heading(m, R_ref, R_cur)
        if m.kind in ("motion", "motion_over_height", "direction") and m.translation_ref is not None:
            if m.t_ref_s > self._clone_t + 1e-6 and m.t_ref_s >= self.filter.history_start_s - 1e-9:
                # it starts at a frame the filter did not clone at (a keyframe renewed without a
                # direction, a dropped frame); nothing was fused after that frame: clone there
                self.filter.clone(t_meas_s=m.t_ref_s)
                self._clone_t = m.t_ref_s
            if abs(m.t_ref_s - self._clone_t) > 1e-6 or m.t_s - m.t_ref_s < self.settings.min_motion_dt_s:
                self.log.skipped += 1  # its start is older than the filter's clone (reordered, or beyond the history)
            elif m.kind == "motion_over_height" and self.settings.ground_z_m is None:
                self.log.skipped += 1  # no map of a level ground: no height to scale it by
            else:
                R_world_cam_ref = R_ref @ R_FLU_CAM
                t_world = R_world_cam_ref @ np.asarray(m.translation_ref, float)
                if m.kind in ("motion", "motion_over_height"):
                    cov = R_world_cam_ref @ np.asarray(m.translation_cov, float) @ R_world_cam_ref.T
                    if m.kind == "motion":
                        r = self.filter.update_displacement(t_world, cov, t_meas_s=m.t_s)
                    else:
                        r = self.filter.update_displacement_over_height(t_world, cov, ground_z_m=self.settings.ground_z_m,
                                                                        t_meas_s=m.t_s)
                else:
                    r = self.filter.update_direction(t_world, float(m.direction_sigma_rad), t_meas_s=m.t_s)
                self.log.add(r)
                out.append(r)
                if r.accepted:
                    self._last_accept_t = max(self._last_accept_t, m.t_s)
                if (m.kind == "direction" and r.accepted and m.ground_ratio is not None
                        and m.ground_ratio_sigma is not None and self.settings.ground_z_m is not None):
                    # the same span's distance over height (not after a direction the gate rejected)
                    r = self.filter.update_height_ratio(float(m.ground_ratio), float(m.ground_ratio_sigma),
                                                        ground_z_m=self.settings.ground_z_m, t_meas_s=m.t_s)
                    self.log.add(r)
                    out.append(r)
                    if r.accepted:
                        self._last_accept_t = max(self._last_accept_t, m.t_s)
            self.filter.clone(t_meas_s=m.t_s)
            self._clone_t = m.t_s
        return out

    def _fuse_heading(self, m: NavMeasurement, R_ref: np.ndarray, R_cur: np.ndarray) -> None:
        """Yaw increment of the source against the estimate's over the same interval (module docstring)."""
        s = self.settings
        R_vo_cur = R_ref @ R_FLU_CAM @ np.asarray(m.R_ref_cur, float) @ R_FLU_CAM.T
        dyaw_vo = _wrap(geo.yaw_of(R_vo_cur) - geo.yaw_of(R_ref))
        dyaw_est = _wrap(geo.yaw_of(R_cur) - geo.yaw_of(R_ref))
        e = _wrap(dyaw_vo - dyaw_est)
        dt = max(m.t_s - m.t_ref_s, 1e-6)
        var_gyro = s.gyro_noise_rad_sqrt_s ** 2 * dt
        var_src = float(m.rot_sigma_rad) ** 2
        if e * e > s.heading_gate_sigma ** 2 * (var_gyro + var_src):
            self.log.rejected["heading"] = self.log.rejected.get("heading", 0) + 1
            return
        self.log.accepted["heading"] = self.log.accepted.get("heading", 0) + 1
        w = var_gyro / (var_gyro + var_src)
        self.ahrs.R_world_body = geo.rot_z(w * e) @ self.ahrs.R_world_body
        e_body = self.ahrs.R_world_body.T @ (E_Z * (w * e / dt))
        self.ahrs.gyro_bias_rad_s = self.ahrs.gyro_bias_rad_s - s.gyro_bias_gain * e_body

    def _check_fault(self) -> None:
        if self.fault is not None:
            return
        if self.filter.inconsistent:
            self.fault = ("the navigation source is inconsistent with the IMU (innovations over "
                          f"{self.filter.noise.consistency_window_s:g} s beyond the chi-square gate)")
        elif self.filter.rejected_streak_s > self.settings.fault_after_s:
            self.fault = (f"navigation measurements rejected for {self.filter.rejected_streak_s:.1f} s "
                          f"(the IMU denies what the source reports)")
        elif self.t_s - self._last_accept_t > self.max_silence_s:
            self.fault = f"no navigation measurement accepted for {self.t_s - self._last_accept_t:.1f} s"

    # ------------------------------------------------------------------ estimate and control
    def estimate(self) -> NavEstimate:
        """The state every loop closes on (copies)."""
        if self.privileged:
            return NavEstimate.of(self._true)
        return NavEstimate(self.filter.position_xyz, self.ahrs.quat_wxyz, self.filter.velocity_xyz,
                           self.ahrs.rate_body_rad_s.copy())

    def velocity_thrusts(self, velocity_heading_flu_mps, yaw_rate_rad_s: float) -> np.ndarray:
        """Rotor thrusts (4,) N for a velocity command in the estimated heading frame (forward,
        left, up; m/s) and a yaw rate (rad/s), through the shaped reference. After a fault: hold."""
        from simvo.sim.planner import Setpoint

        est = self.estimate()
        yaw = est.yaw_rad
        cmd = geo.rot_z(yaw) @ np.asarray(velocity_heading_flu_mps, float)
        rate = float(yaw_rate_rad_s)
        if self.fault is not None:
            cmd, rate = np.zeros(3), 0.0
        v, a, j, yaw_rate = self.shaper.step(cmd, rate)
        self._yaw_sp += yaw_rate / self.control_rate_hz
        sp = Setpoint(np.array(est.position_xyz, float), v, a, j, float(self._yaw_sp), float(yaw_rate))
        return self.controller.compute(est, sp)

    def rate_thrusts(self, collective_n: float, rates_body_rad_s) -> np.ndarray:
        """Rotor thrusts (4,) N for a collective thrust and body rates (the rate loop alone, on the gyroscope)."""
        return self.controller.thrusts_for_rates(self.estimate(), collective_n, rates_body_rad_s)
