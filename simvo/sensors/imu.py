"""IMU simulation with Mid-Air's noise model (FACTS section 1; numpy only).

Per file, the official Mid-Air generator draws (U uniform):

* accelerometer white noise std ``2 * 10**-U(1, 3)`` m/s^2 per sample,
* gyroscope white noise std ``10**-U(1, 3)`` rad/s per sample,
* accelerometer bias random-walk std ``2 * 10**-U(3, 6)`` per sample,
* gyroscope bias random-walk std ``10**-U(4, 6)`` per sample.

The initial bias is drawn from N(0, (10 * walk_std)^2) per axis (our choice: the public record
does not state it; this gives the 1e-5 to 1e-3 magnitudes of the real file's ``init_bias_est``)
and ``init_bias_est`` is written as that true initial bias, as a perfect pre-flight calibration
would report it.

Readings follow the real file's conventions exactly:
``accelerometer = R^T (a - g) + b_a + n_a`` in body axes with ``g = [0, 0, 9.81]`` (NED), and
``gyroscope = omega_world + b_g + n_g`` in **world** axes (Mid-Air's quirk).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

GRAVITY_NED = np.array([0.0, 0.0, 9.81])


@dataclass(frozen=True)
class ImuNoiseModel:
    """Per-file IMU noise parameters (standard deviations per 100 Hz sample)."""

    acc_noise_std: float
    gyr_noise_std: float
    acc_bias_walk_std: float
    gyr_bias_walk_std: float

    @classmethod
    def sample(cls, rng: np.random.Generator) -> "ImuNoiseModel":
        """Draw the parameters as the Mid-Air generator does."""
        return cls(
            acc_noise_std=2.0 * 10.0 ** -rng.uniform(1, 3),
            gyr_noise_std=10.0 ** -rng.uniform(1, 3),
            acc_bias_walk_std=2.0 * 10.0 ** -rng.uniform(3, 6),
            gyr_bias_walk_std=10.0 ** -rng.uniform(4, 6),
        )


@dataclass
class ImuReadings:
    """accelerometer (G, 3) m/s^2 body axes; gyroscope (G, 3) rad/s world axes; biases (G, 3) and
    the initial bias estimates (1, 3)."""

    accelerometer: np.ndarray
    gyroscope: np.ndarray
    acc_bias: np.ndarray
    gyr_bias: np.ndarray
    acc_init_bias_est: np.ndarray
    gyr_init_bias_est: np.ndarray


def _random_walk(rng: np.random.Generator, n: int, walk_std: float, start: np.ndarray) -> np.ndarray:
    steps = rng.normal(0.0, walk_std, size=(n, 3))
    steps[0] = 0.0
    return start + np.cumsum(steps, axis=0)


def simulate_imu(R_world_body: np.ndarray, acceleration_world: np.ndarray, angular_velocity_world: np.ndarray,
                 noise: ImuNoiseModel, rng: np.random.Generator) -> ImuReadings:
    """IMU readings for ground truth at 100 Hz in Mid-Air's frames.

    Args:
        R_world_body: (G, 3, 3) body(FRD)->world(NED) rotations.
        acceleration_world: (G, 3) kinematic acceleration in world axes, m/s^2.
        angular_velocity_world: (G, 3) rad/s in world axes.
        noise: the file's noise parameters.
        rng: the only source of randomness.
    """
    n = len(R_world_body)
    b_acc0 = rng.normal(0.0, 10.0 * noise.acc_bias_walk_std, size=3)
    b_gyr0 = rng.normal(0.0, 10.0 * noise.gyr_bias_walk_std, size=3)
    b_acc = _random_walk(rng, n, noise.acc_bias_walk_std, b_acc0)
    b_gyr = _random_walk(rng, n, noise.gyr_bias_walk_std, b_gyr0)
    specific_force_body = np.einsum("nji,nj->ni", R_world_body, acceleration_world - GRAVITY_NED)
    acc = specific_force_body + b_acc + rng.normal(0.0, noise.acc_noise_std, size=(n, 3))
    gyr = angular_velocity_world + b_gyr + rng.normal(0.0, noise.gyr_noise_std, size=(n, 3))
    return ImuReadings(acc, gyr, b_acc, b_gyr, b_acc0.reshape(1, 3), b_gyr0.reshape(1, 3))


#: A consumer MEMS IMU's full-scale ranges (e.g. +-16 g and +-2000 deg/s): readings saturate there.
ACCEL_RANGE_MPS2 = 16.0 * 9.81
GYRO_RANGE_RAD_S = float(np.deg2rad(2000.0))


class OnboardImu:
    """The drone's IMU sampled online at the control rate, in the FLU body (the flight stack's frames).

    Unlike :func:`simulate_imu` (whole flights, Mid-Air's file conventions: FRD body, gyroscope in
    *world* axes), this is the sensor as the onboard estimator reads it: specific force and
    angular rate in **body** axes (FLU), one sample per call. The noise follows the Mid-Air
    model drawn per episode (:class:`ImuNoiseModel`, stated per 100 Hz sample) carried to the
    sampling rate ``rate_hz`` with the same noise densities: white noise std scales with
    ``sqrt(rate_hz / 100)``, bias random-walk steps with ``sqrt(100 / rate_hz)``. Readings
    saturate at :data:`ACCEL_RANGE_MPS2` and :data:`GYRO_RANGE_RAD_S`.

    Args:
        rate_hz: sampling rate (the control rate).
        rng: the only source of randomness (the env's ``np_random``).
        noise: the noise parameters; default: drawn from ``rng`` as the Mid-Air generator does.
    """

    def __init__(self, rate_hz: float, rng: np.random.Generator, noise: ImuNoiseModel | None = None):
        self.rate_hz = float(rate_hz)
        self.rng = rng
        self.noise = noise if noise is not None else ImuNoiseModel.sample(rng)
        white = np.sqrt(self.rate_hz / 100.0)
        walk = np.sqrt(100.0 / self.rate_hz)
        self._acc_std, self._gyr_std = self.noise.acc_noise_std * white, self.noise.gyr_noise_std * white
        self._acc_walk, self._gyr_walk = self.noise.acc_bias_walk_std * walk, self.noise.gyr_bias_walk_std * walk
        self.acc_bias = rng.normal(0.0, 10.0 * self.noise.acc_bias_walk_std, 3)
        self.gyr_bias = rng.normal(0.0, 10.0 * self.noise.gyr_bias_walk_std, 3)

    def sample(self, R_world_body: np.ndarray, acceleration_world_mps2: np.ndarray,
               angular_velocity_body_rad_s: np.ndarray, gravity_mps2: float = 9.81) -> tuple[np.ndarray, np.ndarray]:
        """One reading from the true state (z-up world, FLU body).

        Args:
            R_world_body: (3, 3) body(FLU) -> world(z-up) rotation.
            acceleration_world_mps2: (3,) kinematic acceleration of the body origin, world axes.
            angular_velocity_body_rad_s: (3,) body rates, FLU.

        Returns:
            ``(specific_force_body_mps2, gyro_body_rad_s)``: (3,) each, FLU; at rest level the
            accelerometer reads ``+g`` along body z (up).
        """
        self.acc_bias = self.acc_bias + self.rng.normal(0.0, self._acc_walk, 3)
        self.gyr_bias = self.gyr_bias + self.rng.normal(0.0, self._gyr_walk, 3)
        f = np.asarray(R_world_body).T @ (np.asarray(acceleration_world_mps2, float) + np.array([0.0, 0.0, gravity_mps2]))
        acc = f + self.acc_bias + self.rng.normal(0.0, self._acc_std, 3)
        gyr = np.asarray(angular_velocity_body_rad_s, float) + self.gyr_bias + self.rng.normal(0.0, self._gyr_std, 3)
        return (np.clip(acc, -ACCEL_RANGE_MPS2, ACCEL_RANGE_MPS2), np.clip(gyr, -GYRO_RANGE_RAD_S, GYRO_RANGE_RAD_S))
