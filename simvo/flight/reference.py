"""Smooth velocity references: what a mission planner sends the controller.

A policy's velocity command may step (the waypoint follower asks for cruise speed at once); the
controller is given a reference that reaches it with bounded acceleration and jerk, with the
acceleration and jerk as feed-forward (the controller's differential-flatness attitude and rate
terms). Per control period ``dt``, vectors in world axes:

    a_want = clip_norm((v_cmd - v_ref) / tau, a_max)        (a first-order approach, at most a_max)
    j      = clip_norm((a_want - a_ref) / dt, j_max)
    a_ref += j dt;  v_ref += a_ref dt

and the yaw rate moves towards its command at most ``yaw_accel_max`` rad/s^2. Missions start from a
hover (``reset`` at rest), so the first second's pitch rate is the shaper's, not a step's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ShaperLimits:
    """Limits of :class:`VelocityShaper` (m/s^2, m/s^3, s, rad/s^2)."""

    accel_max_mps2: float = 1.5
    jerk_max_mps3: float = 4.0
    tau_s: float = 0.6
    yaw_accel_max_rad_s2: float = 2.0


def _clip_norm(v: np.ndarray, limit: float) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v * (limit / n) if n > limit else v


class VelocityShaper:
    """Acceleration- and jerk-limited velocity reference (module docstring)."""

    def __init__(self, control_rate_hz: float, limits: ShaperLimits | None = None):
        self.dt_s = 1.0 / float(control_rate_hz)
        self.limits = limits or ShaperLimits()
        self.reset()

    def reset(self, velocity_xyz=None) -> None:
        self.velocity_xyz = np.zeros(3) if velocity_xyz is None else np.asarray(velocity_xyz, float).copy()
        self.acceleration_xyz = np.zeros(3)
        self.jerk_xyz = np.zeros(3)
        self.yaw_rate_rad_s = 0.0

    def step(self, velocity_cmd_xyz, yaw_rate_cmd_rad_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """One control period: (velocity, acceleration, jerk, yaw rate) of the reference."""
        lim, dt = self.limits, self.dt_s
        a_want = _clip_norm((np.asarray(velocity_cmd_xyz, float) - self.velocity_xyz) / lim.tau_s, lim.accel_max_mps2)
        self.jerk_xyz = _clip_norm((a_want - self.acceleration_xyz) / dt, lim.jerk_max_mps3)
        self.acceleration_xyz = self.acceleration_xyz + self.jerk_xyz * dt
        self.velocity_xyz = self.velocity_xyz + self.acceleration_xyz * dt
        dyaw = float(np.clip(float(yaw_rate_cmd_rad_s) - self.yaw_rate_rad_s, -lim.yaw_accel_max_rad_s2 * dt,
                             lim.yaw_accel_max_rad_s2 * dt))
        self.yaw_rate_rad_s += dyaw
        return self.velocity_xyz.copy(), self.acceleration_xyz.copy(), self.jerk_xyz.copy(), self.yaw_rate_rad_s
