"""The IMU model (one, with Mid-Air's noise model; FACTS section 1; numpy only).

:class:`Imu` is the sensor: per reading, the true specific force and angular rate in its own
(body) axes plus a bias random walk and white noise, saturating at the sensor's range. Both
users read it: the drone's flight stack online at the control rate (:class:`OnboardImu`, FLU
body, z-up world) and ``simvo generate`` over a whole flight at 100 Hz in Mid-Air's file
conventions (:func:`simulate_imu`); the env's recordings write the readings the drone flew on
(:func:`simvo.sensors.records.imu_record_from_readings`).

Per file, the official Mid-Air generator draws (U uniform):

* accelerometer white noise std ``2 * 10**-U(1, 3)`` m/s^2 per sample,
* gyroscope white noise std ``10**-U(1, 3)`` rad/s per sample,
* accelerometer bias random-walk std ``2 * 10**-U(3, 6)`` per sample,
* gyroscope bias random-walk std ``10**-U(4, 6)`` per sample.

The initial bias is drawn from N(0, (10 * walk_std)^2) per axis (our choice: the public record
does not state it; this gives the 1e-5 to 1e-3 magnitudes of the real file's ``init_bias_est``)
and ``init_bias_est`` is written as that true initial bias, as a perfect pre-flight calibration
would report it.

The noise parameters are stated per 100 Hz sample; at another rate the same noise densities
hold: white noise std scales with ``sqrt(rate_hz / 100)``, bias random-walk steps with
``sqrt(100 / rate_hz)``. Reading k has bias ``b_0 + sum of k walk steps`` (reading 0 reads the
initial bias ``b_0``).

:func:`simulate_imu` writes the real file's conventions exactly:
``accelerometer = R^T (a - g) + b_a + n_a`` in body axes with ``g = [0, 0, 9.81]`` (NED), and
``gyroscope = R (omega_body + b_g + n_g) = omega_world + R (b_g + n_g)``: the body-axes reading
rotated into **world** axes (Mid-Air's quirk); its ``gyr_bias`` is ``R b_g`` (file axes).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

GRAVITY_NED = np.array([0.0, 0.0, 9.81])
#: The initial bias std per axis, in random-walk steps (per 100 Hz sample) of the same sensor (module docstring).
INITIAL_BIAS_WALK_STEPS = 10.0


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


#: A consumer MEMS IMU's full-scale ranges (e.g. +-16 g and +-2000 deg/s): readings saturate there.
ACCEL_RANGE_MPS2 = 16.0 * 9.81
GYRO_RANGE_RAD_S = float(np.deg2rad(2000.0))


@dataclass
class ImuReadings:
    """accelerometer (G, 3) m/s^2 body axes; gyroscope (G, 3) rad/s world axes; biases (G, 3) in the
    same axes as the readings and the initial bias estimates (1, 3) (Mid-Air's file conventions)."""

    accelerometer: np.ndarray
    gyroscope: np.ndarray
    acc_bias: np.ndarray
    gyr_bias: np.ndarray
    acc_init_bias_est: np.ndarray
    gyr_init_bias_est: np.ndarray


class Imu:
    """The IMU: readings of true specific force and angular rate in the sensor's (body) axes.

    Each reading adds the current biases (random walks) and white noise of the Mid-Air model
    (:class:`ImuNoiseModel`, per 100 Hz sample, carried to ``rate_hz`` with the same densities:
    see the module docstring) and saturates at :data:`ACCEL_RANGE_MPS2` / :data:`GYRO_RANGE_RAD_S`.
    The body axes are the caller's (FLU onboard, FRD in Mid-Air's files): the model is the same.

    Args:
        rate_hz: sampling rate.
        rng: the only source of randomness.
        noise: the noise parameters; default: drawn from ``rng`` as the Mid-Air generator does.

    Attributes:
        acc_bias, gyr_bias: (3,) the biases of the next reading (writable, e.g. in tests).
        acc_init_bias, gyr_init_bias: (3,) the biases of the first reading (what a perfect
            pre-flight calibration reports: Mid-Air's ``init_bias_est``). The initial bias is drawn
            from N(0, (10 x walk std per 100 Hz sample)^2) per axis.
    """

    def __init__(self, rate_hz: float, rng: np.random.Generator, noise: ImuNoiseModel | None = None):
        self.rate_hz = float(rate_hz)
        self.rng = rng
        self.noise = noise if noise is not None else ImuNoiseModel.sample(rng)
        white = np.sqrt(self.rate_hz / 100.0)
        walk = np.sqrt(100.0 / self.rate_hz)
        self._acc_std, self._gyr_std = self.noise.acc_noise_std * white, self.noise.gyr_noise_std * white
        self._acc_walk, self._gyr_walk = self.noise.acc_bias_walk_std * walk, self.noise.gyr_bias_walk_std * walk
        self.acc_bias = rng.normal(0.0, INITIAL_BIAS_WALK_STEPS * self.noise.acc_bias_walk_std, 3)
        self.gyr_bias = rng.normal(0.0, INITIAL_BIAS_WALK_STEPS * self.noise.gyr_bias_walk_std, 3)
        self.acc_init_bias, self.gyr_init_bias = self.acc_bias.copy(), self.gyr_bias.copy()

    def accel_datasheet(self) -> tuple[float, float, float]:
        """``(white noise std per reading at this rate (m/s^2), initial-bias std per axis (m/s^2), bias
        random walk (m/s^2 per sqrt(s)))``: the accelerometer's specification, not its drawn bias."""
        return (float(self._acc_std), float(INITIAL_BIAS_WALK_STEPS * self.noise.acc_bias_walk_std),
                float(self._acc_walk * np.sqrt(self.rate_hz)))

    def gyro_datasheet(self) -> tuple[float, float]:
        """``(white noise std per reading at this rate, initial-bias std per axis)``, rad/s: the
        gyroscope's specification (what an Allan-variance calibration states), not its drawn bias."""
        return float(self._gyr_std), float(INITIAL_BIAS_WALK_STEPS * self.noise.gyr_bias_walk_std)

    def read_many(self, specific_force_mps2: np.ndarray, angular_rate_rad_s: np.ndarray):
        """N consecutive readings of (N, 3) true specific force and (N, 3) angular rate, sensor axes.

        Returns:
            ``(accelerometer, gyroscope, acc_bias, gyr_bias)``, (N, 3) each: the readings
            (saturated) and the biases they carry. One call of N rows draws the same process as N
            calls of one row (with one row, exactly the same numbers).
        """
        f = np.asarray(specific_force_mps2, float).reshape(-1, 3)
        w = np.asarray(angular_rate_rad_s, float).reshape(-1, 3)
        n = len(f)
        rng = self.rng
        acc_steps = rng.normal(0.0, self._acc_walk, (n, 3))
        gyr_steps = rng.normal(0.0, self._gyr_walk, (n, 3))
        zero = np.zeros((1, 3))
        b_acc = self.acc_bias + np.concatenate([zero, np.cumsum(acc_steps[:-1], axis=0)])
        b_gyr = self.gyr_bias + np.concatenate([zero, np.cumsum(gyr_steps[:-1], axis=0)])
        self.acc_bias, self.gyr_bias = b_acc[-1] + acc_steps[-1], b_gyr[-1] + gyr_steps[-1]
        acc = f + b_acc + rng.normal(0.0, self._acc_std, (n, 3))
        gyr = w + b_gyr + rng.normal(0.0, self._gyr_std, (n, 3))
        return (np.clip(acc, -ACCEL_RANGE_MPS2, ACCEL_RANGE_MPS2), np.clip(gyr, -GYRO_RANGE_RAD_S, GYRO_RANGE_RAD_S),
                b_acc, b_gyr)


def simulate_imu(R_world_body: np.ndarray, acceleration_world: np.ndarray, angular_velocity_world: np.ndarray,
                 noise: ImuNoiseModel, rng: np.random.Generator) -> ImuReadings:
    """The :class:`Imu` at 100 Hz over a whole flight, written in Mid-Air's file conventions.

    Args:
        R_world_body: (G, 3, 3) body(FRD)->world(NED) rotations.
        acceleration_world: (G, 3) kinematic acceleration in world axes, m/s^2.
        angular_velocity_world: (G, 3) rad/s in world axes.
        noise: the file's noise parameters.
        rng: the only source of randomness.
    """
    R = np.asarray(R_world_body, float)
    imu = Imu(100.0, rng, noise)
    f_body = np.einsum("nji,nj->ni", R, np.asarray(acceleration_world, float) - GRAVITY_NED)
    w_body = np.einsum("nji,nj->ni", R, np.asarray(angular_velocity_world, float))
    acc, gyr_body, b_acc, b_gyr_body = imu.read_many(f_body, w_body)
    gyr = np.einsum("nij,nj->ni", R, gyr_body)  # Mid-Air: the gyroscope in world axes
    b_gyr = np.einsum("nij,nj->ni", R, b_gyr_body)
    return ImuReadings(acc, gyr, b_acc, b_gyr, imu.acc_init_bias.reshape(1, 3), b_gyr[:1].copy())


class OnboardImu(Imu):
    """The drone's :class:`Imu` sampled online at the control rate, in the FLU body (the flight stack's frames).

    Unlike :func:`simulate_imu` (whole flights, Mid-Air's file conventions: FRD body, gyroscope in
    *world* axes), this is the sensor as the onboard estimator reads it: specific force and
    angular rate in **body** axes (FLU), one sample per call.

    Attributes:
        log: the readings taken with a ``time_s`` (the flight log a recording writes):
            ``(time_s, specific_force_body_mps2, gyro_body_rad_s)`` tuples, FLU, in call order.
    """

    def __init__(self, rate_hz: float, rng: np.random.Generator, noise: ImuNoiseModel | None = None):
        super().__init__(rate_hz, rng, noise)
        self.log: list[tuple[float, np.ndarray, np.ndarray]] = []

    def sample(self, R_world_body: np.ndarray, acceleration_world_mps2: np.ndarray,
               angular_velocity_body_rad_s: np.ndarray, gravity_mps2: float = 9.81,
               time_s: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """One reading from the true state (z-up world, FLU body).

        Args:
            R_world_body: (3, 3) body(FLU) -> world(z-up) rotation.
            acceleration_world_mps2: (3,) kinematic acceleration of the body origin, world axes.
            angular_velocity_body_rad_s: (3,) body rates, FLU.
            time_s: when given, the reading is appended to :attr:`log` with this time.

        Returns:
            ``(specific_force_body_mps2, gyro_body_rad_s)``: (3,) each, FLU; at rest level the
            accelerometer reads ``+g`` along body z (up).
        """
        f = np.asarray(R_world_body).T @ (np.asarray(acceleration_world_mps2, float) + np.array([0.0, 0.0, gravity_mps2]))
        acc, gyr, _, _ = self.read_many(f, angular_velocity_body_rad_s)
        acc, gyr = acc[0], gyr[0]
        if time_s is not None:
            self.log.append((float(time_s), acc.copy(), gyr.copy()))
        return acc, gyr
