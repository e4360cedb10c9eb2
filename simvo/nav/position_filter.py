"""Position and velocity from the IMU and a pose measurement: a linear Kalman filter per world axis.

State per axis: position p (m), velocity v (m/s) and accelerometer bias b (m/s^2, world axes,
which also takes up the tilt estimate's error). The IMU drives the prediction at the control
rate with the world acceleration ``u = R_est f - g e_z``:

    p <- p + v dt + (u - b) dt^2 / 2,   v <- v + (u - b) dt,   b <- b

with process noise from a continuous white acceleration error of density ``accel_noise_density``
and a bias random walk ``sigma_bias_walk`` (both per square-root second, so the filter behaves the
same at any control rate). A pose measurement (the navigation source's position, e.g. VO at the
camera rate) corrects it with measurement noise ``sigma_position``. The axes are independent
(the same 3-state filter three times, vectorised); a flight stack's EKF (PX4's, for instance)
adds attitude to the state, which the Mahony estimator covers here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PositionFilterNoise:
    """Noise model of :class:`PositionVelocityFilter` (standard deviations).

    Attributes:
        accel_noise_density_mps2_sqrt_s: density of the white acceleration error of the prediction
            (accelerometer noise, tilt error times g, thrust transients), m/s^2 per sqrt(Hz):
            0.0316 is 0.5 m/s^2 (a 3 degree tilt error) per 250 Hz sample.
        sigma_bias_walk_mps2_sqrt_s: random walk of the world-axes bias, per sqrt(s).
        sigma_position_m: noise of one position measurement.
        initial_position_m, initial_velocity_mps, initial_bias_mps2: prior std at reset (the
            take-off point is known to this accuracy).
    """

    accel_noise_density_mps2_sqrt_s: float = 0.5 / np.sqrt(250.0)
    sigma_bias_walk_mps2_sqrt_s: float = 0.05
    sigma_position_m: float = 0.1
    initial_position_m: float = 0.5
    initial_velocity_mps: float = 0.1
    initial_bias_mps2: float = 0.2


class PositionVelocityFilter:
    """The filter of the module docstring. ``x`` is (3 axes, 3 states: p, v, b); ``P`` (3, 3, 3)."""

    def __init__(self, noise: PositionFilterNoise | None = None):
        self.noise = noise or PositionFilterNoise()
        self.reset(np.zeros(3))

    def reset(self, position_xyz: np.ndarray, velocity_xyz: np.ndarray | None = None) -> None:
        """Start at a known position (and velocity, default at rest) with the prior of the noise model."""
        n = self.noise
        self.x = np.zeros((3, 3))
        self.x[:, 0] = np.asarray(position_xyz, float)
        if velocity_xyz is not None:
            self.x[:, 1] = np.asarray(velocity_xyz, float)
        P0 = np.diag([n.initial_position_m ** 2, n.initial_velocity_mps ** 2, n.initial_bias_mps2 ** 2])
        self.P = np.repeat(P0[None], 3, axis=0)
        self._F_dt = None

    def _matrices(self, dt_s: float):
        if self._F_dt is None or self._F_dt[0] != dt_s:
            n = self.noise
            F = np.array([[1.0, dt_s, -0.5 * dt_s * dt_s], [0.0, 1.0, -dt_s], [0.0, 0.0, 1.0]])
            B = np.array([0.5 * dt_s * dt_s, dt_s, 0.0])
            qa, qb = n.accel_noise_density_mps2_sqrt_s ** 2, n.sigma_bias_walk_mps2_sqrt_s ** 2
            Q = np.array([[qa * dt_s ** 3 / 3, qa * dt_s ** 2 / 2, 0.0],  # white acceleration, integrated
                          [qa * dt_s ** 2 / 2, qa * dt_s, 0.0],
                          [0.0, 0.0, qb * dt_s]])
            self._F_dt = (dt_s, F, B, Q)
        return self._F_dt[1:]

    def predict(self, acceleration_world_mps2: np.ndarray, dt_s: float) -> None:
        """Propagate by ``dt_s`` with a measured world acceleration (3,) (gravity removed)."""
        F, B, Q = self._matrices(float(dt_s))
        u = np.asarray(acceleration_world_mps2, float)
        self.x = self.x @ F.T + u[:, None] * B[None, :]
        self.P = F @ self.P @ F.T + Q

    def update_position(self, position_xyz: np.ndarray, sigma_m: float | None = None) -> None:
        """Correct with one measured position (3,) m."""
        r = (self.noise.sigma_position_m if sigma_m is None else float(sigma_m)) ** 2
        z = np.asarray(position_xyz, float)
        innovation = z - self.x[:, 0]
        S = self.P[:, 0, 0] + r  # (3,)
        K = self.P[:, :, 0] / S[:, None]  # (3 axes, 3 states)
        self.x = self.x + K * innovation[:, None]
        self.P = self.P - K[:, :, None] * self.P[:, 0, :][:, None, :]

    @property
    def position_xyz(self) -> np.ndarray:
        return self.x[:, 0].copy()

    @property
    def velocity_xyz(self) -> np.ndarray:
        return self.x[:, 1].copy()

    @property
    def accel_bias_xyz(self) -> np.ndarray:
        return self.x[:, 2].copy()
