"""Attitude estimation from the IMU: a Mahony complementary filter (heading from the gyroscope).

Mahony, Hamel & Pflimlin (2008), "Nonlinear complementary filters on the special orthogonal
group", the explicit complementary filter with bias estimation, in the body frame:

    v_hat = R^T e_z                      (estimated "up" in body axes)
    e     = (f / |f|) x v_hat            (tilt error between measured and estimated up)
    b_int <- b_int + k_i e dt            (gyroscope bias, integral of the error)
    R     <- R exp((w_gyro + k_p e + b_int) dt)

The accelerometer measures the specific force ``f``, which points "up" only in unaccelerated
flight; its correction is weighted down linearly to zero as ``|f|`` leaves ``g`` by more than
``accel_gate_frac`` (manoeuvres). Roll and pitch are observable this way, yaw is not (no
magnetometer): the flight stack (:mod:`simvo.flight.stack`) corrects it gently from the
navigation source's relative rotations, against the gyroscope's, and feeds the z-gyro bias.

Frames: z-up world, FLU body; rotations are body->world.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from simvo import geometry as geo

E_Z = np.array([0.0, 0.0, 1.0])


def _wrap(angle_rad: float) -> float:
    return float((angle_rad + np.pi) % (2.0 * np.pi) - np.pi)


def tilt_from_specific_force(f_body: np.ndarray) -> tuple[float, float]:
    """(roll, pitch) rad of a body at rest from its accelerometer reading (FLU, +g along body z level)."""
    f = np.asarray(f_body, float)
    return float(np.arctan2(f[1], f[2])), float(np.arctan2(-f[0], np.hypot(f[1], f[2])))


def gyro_bias_from_rest(mean_rad_s: np.ndarray, num_readings: int, noise_std_rad_s: float,
                        bias_prior_std_rad_s: float) -> np.ndarray:
    """The gyroscope bias (3,) rad/s from the mean of ``num_readings`` readings at rest, weighed against
    the sensor's datasheet: white noise ``noise_std_rad_s`` per reading and an initial bias of
    ``bias_prior_std_rad_s`` per axis (zero mean). The Gaussian posterior mean,
    ``mean * s_b^2 / (s_b^2 + s_n^2 / n)``: a noisy gyroscope's short mean says little about a small
    bias. Measured: an IMU with 0.024 rad/s noise per 250 Hz reading read 0.0022 rad/s of "bias" over
    1 s at rest against a true 6e-7; taken as the bias, the attitude estimate drifted and held a
    0.45-0.75 deg tilt error through the flight (0.1 m/s^2 of acceleration error in the VIO)."""
    m = np.asarray(mean_rad_s, float)
    var_mean = float(noise_std_rad_s) ** 2 / max(int(num_readings), 1)
    var_b = float(bias_prior_std_rad_s) ** 2
    return m * (var_b / (var_b + var_mean)) if var_b + var_mean > 0 else np.zeros(3)


@dataclass(frozen=True)
class MahonyGains:
    """Gains of :class:`MahonyAhrs`.

    Attributes:
        k_p_per_s: proportional gain on the accelerometer tilt error (1/s): the tilt estimate
            follows the accelerometer with a time constant of ``1 / k_p``. A quadrotor's
            accelerometer reads mostly the thrust direction while it accelerates, not gravity, so
            the time constant must be long against a manoeuvre: 10 s by default. Measured in
            ``simvo/VONav-v0`` (low_hover and low_right_turn, noisy nav, 2 seeds each): k_p = 1/s
            gave a mean tilt error of 4.5-6.7 deg (max 14) and the velocity loop oscillated around
            a hover waypoint until the time limit; 0.1/s gives 0.6-1.3 deg (max 2.9) and 0.08-0.14
            m/s mean velocity error, and every flight arrives.
        k_i_per_s2: integral gain (gyroscope bias estimation; bias time constant ``k_p / k_i``, 20 s).
        accel_gate_frac: the accelerometer correction fades out as ``| |f| - g | / g`` reaches this.
    """

    k_p_per_s: float = 0.1
    k_i_per_s2: float = 0.005
    accel_gate_frac: float = 0.2


class MahonyAhrs:
    """Attitude and gyroscope-bias estimator (module docstring).

    Args:
        gains: :class:`MahonyGains`.
        gravity_mps2: the magnitude the accelerometer reads at rest.
    """

    def __init__(self, gains: MahonyGains | None = None, gravity_mps2: float = 9.81):
        self.gains = gains or MahonyGains()
        self.gravity_mps2 = float(gravity_mps2)
        self.R_world_body = np.eye(3)
        self.gyro_bias_rad_s = np.zeros(3)
        self.rate_body_rad_s = np.zeros(3)

    def reset(self, yaw_rad: float, specific_force_body: np.ndarray | None = None,
              gyro_at_rest_rad_s: np.ndarray | None = None) -> None:
        """Start level-or-as-measured at a known heading: roll and pitch from the accelerometer at
        rest (level when none is given; give the mean of a ground alignment, one noisy reading
        tilts the estimate by its noise over g), yaw as given (the launch heading); the gyroscope's
        mean at rest, when given, is its initial bias."""
        roll, pitch = (0.0, 0.0) if specific_force_body is None else tilt_from_specific_force(specific_force_body)
        self.R_world_body = geo.rot_z(yaw_rad) @ geo.rot_y(pitch) @ geo.rot_x(roll)
        self.gyro_bias_rad_s = np.zeros(3) if gyro_at_rest_rad_s is None else np.asarray(gyro_at_rest_rad_s, float).copy()
        self.rate_body_rad_s = np.zeros(3)

    def update(self, gyro_body_rad_s: np.ndarray, specific_force_body_mps2: np.ndarray, dt_s: float,
               acceleration_world_mps2: np.ndarray | None = None) -> None:
        """One IMU sample: propagate with the gyroscope, correct tilt with the accelerometer.

        ``acceleration_world_mps2``: the acceleration the body is expected to have (e.g. the flight
        stack's own reference), removed from the specific force before it is taken for "up"
        (accelerometer compensation); without it, a sustained 1.5 m/s^2 pulls the tilt towards
        an 8.7 degree error with the filter's time constant.
        """
        g = self.gains
        f = np.asarray(specific_force_body_mps2, float)
        if acceleration_world_mps2 is not None:
            f = f - self.R_world_body.T @ np.asarray(acceleration_world_mps2, float)
        w = np.asarray(gyro_body_rad_s, float)
        norm = float(np.linalg.norm(f))
        weight = 0.0
        if norm > 1e-6:
            weight = max(0.0, 1.0 - abs(norm - self.gravity_mps2) / (g.accel_gate_frac * self.gravity_mps2))
        correction = np.zeros(3)
        if weight > 0.0:
            v_hat = self.R_world_body.T @ E_Z
            e = geo.cross3(f / norm, v_hat) * weight
            self.gyro_bias_rad_s = self.gyro_bias_rad_s - g.k_i_per_s2 * e * dt_s
            correction = g.k_p_per_s * e
        self.rate_body_rad_s = w - self.gyro_bias_rad_s
        self.R_world_body = self.R_world_body @ geo.so3_exp((self.rate_body_rad_s + correction) * dt_s)

    @property
    def quat_wxyz(self) -> np.ndarray:
        """(4,) estimated body->world quaternion."""
        return geo.rotmat_to_quat(self.R_world_body)
