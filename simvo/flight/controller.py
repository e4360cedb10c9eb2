"""Cascaded quadrotor controller: position -> velocity -> attitude -> body rates -> rotor thrusts.

The loops (all run at the control rate, numpy only):

1. position P: ``v_cmd = v_ref + Kp (p_ref - p)``;
2. velocity PI: ``a_cmd = a_ref + Kv (v_cmd - v) + Ki int(v_cmd - v)`` (the integral takes up
   aerodynamic drag and model errors), tilt limited;
3. attitude from acceleration and yaw (differential flatness, Mellinger & Kumar 2011): the body z
   axis points along the desired force ``m (a_cmd + g e_z)``, the body x axis is the yaw heading
   projected into the plane normal to it, so roll and pitch follow the acceleration; collective
   thrust is that force projected on the current body z axis;
4. attitude P on the geometric error ``e_R = vee(R_d^T R - R^T R_d) / 2`` (Lee et al. 2010),
   plus feed-forward body rates from the reference jerk and yaw rate: ``w_cmd = -K_att e_R + w_ff``;
5. rate P with gyroscopic compensation: ``tau = J K_rate (w_cmd - w) + w x J w``;
6. mixer inverse (:meth:`DroneModel.thrusts_from_wrench`), yaw given up first at saturation.

Frames: z-up world, FLU body. Gains are in :class:`ControllerGains`; the defaults were tuned
on ``flights/ci_small_short.yaml`` at 250 Hz (see tests/test_controller.py for the bound).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from simvo import geometry as geo

if TYPE_CHECKING:  # the controller needs the drone's parameters and a setpoint, not the simulator
    from simvo.sim.drone import DroneModel, DroneState
    from simvo.sim.planner import Setpoint

E_Z = np.array([0.0, 0.0, 1.0])


def _vec(*v: float):
    return field(default_factory=lambda: np.array(v, dtype=float))


@dataclass(frozen=True)
class ControllerGains:
    """Gains of the cascade, per axis (x, y, z world for translation; roll, pitch, yaw body).

    Attributes:
        position_p_per_s: velocity command per metre of position error (1/s).
        velocity_p_per_s: acceleration command per m/s of velocity error (1/s).
        velocity_i_per_s2: acceleration per m of integrated velocity error (1/s^2).
        velocity_i_limit_mps2: bound on the integral's acceleration contribution.
        max_velocity_correction_mps: bound on the position loop's velocity correction.
        attitude_p_per_s: body-rate command per radian of attitude error (1/s).
        rate_p_per_s: angular acceleration per rad/s of rate error (1/s).
        max_rate_rad_s: body-rate command limits.
        max_tilt_rad: largest angle between the thrust and the vertical.
    """

    position_p_per_s: np.ndarray = _vec(2.5, 2.5, 3.0)
    velocity_p_per_s: np.ndarray = _vec(5.0, 5.0, 6.0)
    velocity_i_per_s2: np.ndarray = _vec(2.0, 2.0, 3.0)
    velocity_i_limit_mps2: float = 3.0
    max_velocity_correction_mps: float = 4.0
    attitude_p_per_s: np.ndarray = _vec(14.0, 14.0, 6.0)
    rate_p_per_s: np.ndarray = _vec(55.0, 55.0, 25.0)
    max_rate_rad_s: np.ndarray = _vec(8.0, 8.0, 3.0)
    max_tilt_rad: float = 0.75


def attitude_from_acceleration(acceleration_xyz, yaw_rad: float, gravity_mps2: float = 9.81) -> np.ndarray:
    """Body(FLU)->world rotation (3, 3) whose z axis carries ``acceleration + g e_z`` at heading yaw.

    Used for the controller's desired attitude and to start a flight in the attitude its
    reference asks for.
    """
    f = np.asarray(acceleration_xyz, float) + gravity_mps2 * E_Z
    norm = np.linalg.norm(f)
    z_b = f / norm if norm > 1e-9 else E_Z
    x_c = np.array([np.cos(yaw_rad), np.sin(yaw_rad), 0.0])
    y_b = geo.cross3(z_b, x_c)
    n = np.linalg.norm(y_b)
    if n < 1e-6:  # thrust horizontal along the heading: keep the previous convention (y = left)
        y_b = np.array([-np.sin(yaw_rad), np.cos(yaw_rad), 0.0])
    else:
        y_b /= n
    x_b = geo.cross3(y_b, z_b)
    return np.column_stack([x_b, y_b, z_b])


class CascadedController:
    """The cascade of the module docstring for one quadrotor.

    Args:
        drone: parameters from :func:`simvo.sim.drone.drone_from_model`.
        control_rate_hz: rate :meth:`compute` is called at (for the integral).
        gains: :class:`ControllerGains`.

    After each :meth:`compute`, ``last`` holds the intermediate commands (desired rotation,
    collective thrust N, body-rate command rad/s, torque N m) for inspection.
    """

    def __init__(self, drone: "DroneModel", control_rate_hz: float = 250.0, gains: ControllerGains | None = None):
        self.drone = drone
        self.gains = gains or ControllerGains()
        self.dt_s = 1.0 / float(control_rate_hz)
        self.inertia_kgm2 = np.asarray(drone.inertia_kgm2, float)
        self.reset()

    def reset(self) -> None:
        """Clear the integral state."""
        self.velocity_integral_m = np.zeros(3)
        self.last: dict[str, np.ndarray | float] = {}

    def compute(self, state: "DroneState", setpoint: "Setpoint") -> np.ndarray:
        """Rotor thrusts (4,) N, in :data:`simvo.sim.drone.MOTOR_NAMES` order, for one control period."""
        g = self.gains
        m, grav = self.drone.mass_kg, self.drone.gravity_mps2
        R = state.rotation

        # 1-2. position P -> velocity PI -> acceleration command (world)
        correction = g.position_p_per_s * (setpoint.position_xyz - state.position_xyz)
        cn = np.linalg.norm(correction)
        if cn > g.max_velocity_correction_mps:
            correction *= g.max_velocity_correction_mps / cn
        v_err = setpoint.velocity_xyz + correction - state.velocity_xyz
        limit = g.velocity_i_limit_mps2 / np.maximum(g.velocity_i_per_s2, 1e-9)
        self.velocity_integral_m = np.clip(self.velocity_integral_m + v_err * self.dt_s, -limit, limit)
        acc = setpoint.acceleration_xyz + g.velocity_p_per_s * v_err + g.velocity_i_per_s2 * self.velocity_integral_m

        # tilt limit: keep the vertical part, shrink the horizontal part
        acc[2] = max(acc[2], -0.8 * grav)
        horiz = np.hypot(acc[0], acc[1])
        max_horiz = (acc[2] + grav) * np.tan(g.max_tilt_rad)
        if horiz > max_horiz:
            acc[:2] *= max_horiz / horiz

        # 3. desired attitude and collective thrust
        R_des = attitude_from_acceleration(acc, setpoint.yaw_rad, grav)
        force_world = m * (acc + grav * E_Z)
        collective_n = float(force_world @ R[:, 2])
        thrust_max = float(np.sum(self.drone.thrust_range_n[:, 1]))
        collective_n = min(max(collective_n, 0.05 * m * grav), thrust_max)

        # 4. feed-forward rates from jerk and yaw rate (in the desired body frame)
        x_d, y_d, z_d = R_des[:, 0], R_des[:, 1], R_des[:, 2]
        jerk = setpoint.jerk_xyz
        h = m / max(float(force_world @ z_d), 1e-3) * (jerk - (z_d @ jerk) * z_d)
        w_ff_des = np.array([-h @ y_d, h @ x_d, setpoint.yaw_rate_rad_s * z_d[2]])
        w_ff = R.T @ R_des @ w_ff_des
        E = R_des.T @ R - R.T @ R_des
        e_R = 0.5 * np.array([E[2, 1], E[0, 2], E[1, 0]])
        w_cmd = np.clip(-g.attitude_p_per_s * e_R + w_ff, -g.max_rate_rad_s, g.max_rate_rad_s)

        # 5-6. rate loop and mixer inverse
        thrusts = self.thrusts_for_rates(state, collective_n, w_cmd)
        self.last.update({"R_des": R_des, "acc_cmd_mps2": acc, "attitude_error": e_R})
        return thrusts

    def thrusts_for_rates(self, state: "DroneState", collective_n: float, rate_cmd_rad_s) -> np.ndarray:
        """The cascade's inner loop alone: body-rate command (3,) rad/s and collective thrust (N)
        -> rotor thrusts (4,) N. Used by :meth:`compute` and by rate-level (acro) control."""
        g = self.gains
        w_cmd = np.clip(np.asarray(rate_cmd_rad_s, float), -g.max_rate_rad_s, g.max_rate_rad_s)
        w = state.angular_velocity_body_xyz
        J = self.inertia_kgm2
        torque = J * (g.rate_p_per_s * (w_cmd - w)) + geo.cross3(w, J * w)
        thrusts = self.drone.thrusts_from_wrench(float(collective_n), torque)
        self.last = {"collective_n": float(collective_n), "rate_cmd_rad_s": w_cmd, "torque_nm": torque}
        return thrusts
