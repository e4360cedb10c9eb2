"""The onboard estimators (simvo.nav): attitude from the IMU, position/velocity from IMU + pose."""

from __future__ import annotations

import numpy as np
import pytest

from simvo import geometry as geo
from simvo.nav.attitude import MahonyAhrs, tilt_from_specific_force

yaw_of = geo.yaw_of
from simvo.nav.onboard import OnboardNavigator
from simvo.nav.position_filter import PositionVelocityFilter
from simvo.sensors.imu import ImuNoiseModel, OnboardImu

G = 9.81


def _tilt_error_rad(R_est, R_true) -> float:
    """Angle between the estimated and the true "up" in body axes (blind to a heading error)."""
    up_est, up_true = R_est.T @ np.array([0, 0, 1.0]), R_true.T @ np.array([0, 0, 1.0])
    return float(np.arccos(np.clip(up_est @ up_true, -1, 1)))


def test_tilt_from_specific_force_inverts_the_accelerometer_at_rest():
    R = geo.rot_z(0.7) @ geo.rot_y(0.2) @ geo.rot_x(-0.3)
    roll, pitch = tilt_from_specific_force(R.T @ np.array([0, 0, G]))
    assert roll == pytest.approx(-0.3, abs=1e-12) and pitch == pytest.approx(0.2, abs=1e-12)


@pytest.mark.slow
def test_mahony_corrects_a_tilt_error_and_learns_the_gyro_bias():
    """At rest tilted 10 deg with a biased gyroscope (2 mrad/s, twice the largest initial bias the
    Mid-Air model draws), the estimate starts level and converges within 2 minutes."""
    rng = np.random.default_rng(0)
    R_true = geo.rot_z(0.4) @ geo.rot_x(np.deg2rad(10))
    imu = OnboardImu(250, rng, ImuNoiseModel(2e-2, 1e-3, 0.0, 0.0))
    imu.gyr_bias = np.array([0.001, -0.002, 0.0005])
    imu.acc_bias = np.zeros(3)
    ahrs = MahonyAhrs()
    ahrs.reset(0.4)  # level: 10 deg off
    assert _tilt_error_rad(ahrs.R_world_body, R_true) == pytest.approx(np.deg2rad(10), abs=1e-6)
    for _ in range(250 * 120):
        f, w = imu.sample(R_true, np.zeros(3), np.zeros(3))
        ahrs.update(w, f, 1 / 250)
    assert _tilt_error_rad(ahrs.R_world_body, R_true) < np.deg2rad(0.2)
    np.testing.assert_allclose(ahrs.gyro_bias_rad_s[:2], imu.gyr_bias[:2], atol=2e-4)


def test_mahony_follows_a_rotation_with_the_gyroscope():
    ahrs = MahonyAhrs()
    ahrs.reset(0.0)
    w = np.array([0.0, 0.0, 0.5])  # yaw at 0.5 rad/s for 2 s, level
    for _ in range(500):
        ahrs.update(w, np.array([0, 0, G]), 1 / 250)
    assert yaw_of(ahrs.R_world_body) == pytest.approx(1.0, abs=1e-9)


def test_heading_aid_pulls_yaw_to_the_measurement():
    ahrs = MahonyAhrs()
    ahrs.reset(0.0)
    for _ in range(40):
        ahrs.correct_heading(0.5, 0.04)
    assert yaw_of(ahrs.R_world_body) == pytest.approx(0.5, abs=1e-3)


def test_position_filter_tracks_a_constant_acceleration_with_a_biased_accelerometer():
    """Predicted with a biased acceleration at 250 Hz, corrected at 25 Hz with noisy positions."""
    rng = np.random.default_rng(1)
    kf = PositionVelocityFilter()
    kf.reset(np.zeros(3))
    a = np.array([0.5, -0.2, 0.1])
    bias = np.array([0.3, 0.0, -0.2])
    dt = 1 / 250
    for k in range(1, 250 * 10 + 1):
        t = k * dt
        kf.predict(a + bias, dt)
        if k % 10 == 0:
            kf.update_position(0.5 * a * t * t + rng.normal(0, 0.05, 3))
    t = 10.0
    np.testing.assert_allclose(kf.position_xyz, 0.5 * a * t * t, atol=0.1)
    np.testing.assert_allclose(kf.velocity_xyz, a * t, atol=0.05)
    np.testing.assert_allclose(kf.accel_bias_xyz, bias, atol=0.05)


def test_onboard_navigator_at_rest_holds_its_take_off_estimate():
    rng = np.random.default_rng(2)
    imu = OnboardImu(250, rng)
    nav = OnboardNavigator()
    R = geo.rot_z(1.0)
    f0, _ = imu.sample(R, np.zeros(3), np.zeros(3))
    nav.reset(np.array([1.0, 2.0, 3.0]), 1.0, f0)
    T = geo.se3_from_rt(R, [1.0, 2.0, 3.0])
    for k in range(250 * 5):
        nav.on_imu(*imu.sample(R, np.zeros(3), np.zeros(3)), 1 / 250)
        if k % 10 == 9:
            nav.on_pose(T, 0.04)
    est = nav.estimate()
    np.testing.assert_allclose(est.position_xyz, [1, 2, 3], atol=0.01)
    # at rest the velocity error stays within the filter's own 3-sigma
    assert np.all(np.abs(est.velocity_xyz) <= 3 * np.sqrt(nav.filter.P[:, 1, 1]))
    assert np.all(np.abs(est.velocity_xyz) < 0.1)  # a hover on this estimate drifts < 10 cm/s
    assert est.yaw_rad == pytest.approx(1.0, abs=0.01)


def test_onboard_imu_noise_keeps_the_midair_density_at_another_rate():
    noise = ImuNoiseModel(0.02, 0.001, 0.0, 0.0)
    rng = np.random.default_rng(3)
    imu = OnboardImu(400, rng, noise)
    imu.acc_bias[:] = 0.0
    imu.gyr_bias[:] = 0.0
    f = np.array([imu.sample(np.eye(3), np.zeros(3), np.zeros(3))[0] for _ in range(20000)])
    assert np.std(f[:, 0]) == pytest.approx(0.02 * 2.0, rel=0.05)  # sqrt(400 / 100)
    assert np.mean(f[:, 2]) == pytest.approx(G, abs=1e-3)


def test_the_filter_and_the_heading_aid_do_not_depend_on_the_rates():
    """Continuous noise models: the same flight stack at another control or camera rate keeps its
    steady-state uncertainty and its heading time constant."""
    stds = []
    for rate in (100, 250, 1000):
        kf = PositionVelocityFilter()
        kf.reset(np.zeros(3))
        for k in range(rate * 20):
            kf.predict(np.zeros(3), 1.0 / rate)
            if k % (rate // 25) == 0:
                kf.update_position(np.zeros(3))
        stds.append(np.sqrt(kf.P[0, 1, 1]))
    assert max(stds) / min(stds) < 1.05
    yaws = []
    for camera_hz in (20, 50):
        ahrs = MahonyAhrs()
        ahrs.reset(0.0)
        for _ in range(camera_hz):  # one second of heading measurements
            ahrs.correct_heading(1.0, 1.0 / camera_hz)
        yaws.append(yaw_of(ahrs.R_world_body))
    assert yaws[0] == pytest.approx(yaws[1], abs=1e-9) and yaws[0] == pytest.approx(1 - np.exp(-5.6), abs=1e-9)
