"""The flight stack (simvo.flight): attitude, the gated inertial filter, sources, faults, references."""

from __future__ import annotations

import numpy as np
import pytest

from simvo import geometry as geo
from simvo.errors import ConfigError
from simvo.flight.attitude import MahonyAhrs, tilt_from_specific_force
from simvo.flight.faults import FaultSpec, parse_fault
from simvo.flight.filter import FilterNoise, InertialFilter
from simvo.flight.reference import ShaperLimits, VelocityShaper
from simvo.flight.sources import NavMeasurement, NoisyOdometrySource, SourceInputs
from simvo.sensors.imu import ImuNoiseModel, OnboardImu

yaw_of = geo.yaw_of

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


def test_the_ground_alignment_weighs_the_gyro_mean_against_its_datasheet():
    """1 s at rest (250 readings): a quiet gyroscope's mean is its bias; a noisy one's mean is mostly noise
    and the datasheet's small initial bias wins (the drawn bias is never read)."""
    from simvo.flight.attitude import gyro_bias_from_rest
    from simvo.sensors.imu import OnboardImu

    rng = np.random.default_rng(3)
    for noise_std, prior_std in ((1e-4, 1e-3), (0.024, 2e-5)):
        errors, raw = [], []
        for _ in range(200):
            bias = rng.normal(0.0, prior_std, 3)
            mean = bias + rng.normal(0.0, noise_std / np.sqrt(250), 3)
            errors.append(gyro_bias_from_rest(mean, 250, noise_std, prior_std) - bias)
            raw.append(mean - bias)
        rms, rms_raw = np.sqrt(np.mean(np.square(errors))), np.sqrt(np.mean(np.square(raw)))
        assert rms <= rms_raw * 1.01
        if noise_std > 0.01:  # the noisy case: the mean is 70x the prior, the posterior within 1.1x of it
            assert rms_raw > 50 * prior_std and rms < 1.1 * prior_std
    imu = OnboardImu(250.0, np.random.default_rng(0))
    noise, prior = imu.gyro_datasheet()
    assert noise == pytest.approx(imu.noise.gyr_noise_std * np.sqrt(2.5)) and prior == pytest.approx(10 * imu.noise.gyr_bias_walk_std)


def test_mahony_follows_a_rotation_with_the_gyroscope():
    ahrs = MahonyAhrs()
    ahrs.reset(0.0)
    w = np.array([0.0, 0.0, 0.5])  # yaw at 0.5 rad/s for 2 s, level
    for _ in range(500):
        ahrs.update(w, np.array([0, 0, G]), 1 / 250)
    assert yaw_of(ahrs.R_world_body) == pytest.approx(1.0, abs=1e-9)


DT = 1 / 250


def _fly_constant_acceleration(kf, a, bias, seconds, rng, *, every=10, sigma=0.02):
    """Predict with a biased acceleration at 250 Hz; every ``every`` steps a displacement measurement."""
    for k in range(1, int(250 * seconds) + 1):
        t = k * DT
        kf.predict(a + bias, DT)
        if k % every == 0:
            t0 = t - every * DT
            true_disp = 0.5 * a * (t * t - t0 * t0)
            kf.update_displacement(true_disp + rng.normal(0, sigma, 3), sigma ** 2)
            kf.clone()
    return t


def test_displacement_updates_track_a_constant_acceleration_with_a_biased_accelerometer():
    rng = np.random.default_rng(1)
    kf = InertialFilter()
    kf.reset(np.zeros(3))
    a, bias = np.array([0.5, -0.2, 0.1]), np.array([0.3, 0.0, -0.2])
    t = _fly_constant_acceleration(kf, a, bias, 10.0, rng)
    sd = np.sqrt(np.diag(kf.P))
    # within the filter's own 3 sigma (it is consistent), and the 0.3 m/s^2 bias is learnt
    assert np.all(np.abs(kf.velocity_xyz - a * t) <= 3 * sd[3:6]) and np.all(sd[3:6] < 0.15)
    assert np.all(np.abs(kf.accel_bias_xyz - bias) <= 3 * sd[6:9]) and abs(kf.accel_bias_xyz[0] - 0.3) < 0.05
    # relative measurements cannot observe the absolute position: it drifts, but within its 3 sigma
    err = kf.position_xyz - 0.5 * a * t * t
    assert np.all(np.abs(err) <= 3 * np.sqrt(np.diag(kf.position_cov_m2)))


def test_the_gate_rejects_a_source_that_reports_motion_the_imu_denies():
    """At rest, a VO reporting 3.5 m/s (0.14 m per 25 Hz frame) with a 0.05 m sigma: the old blind
    filter went to 3.5 m/s; each 2.8-sigma innovation passes its own gate, but the sequence test finds
    it inconsistent within the first second, before the velocity has followed."""
    kf = InertialFilter()
    kf.reset(np.zeros(3))
    t_flag = None
    for k in range(1, 250 * 3 + 1):
        kf.predict(np.zeros(3), DT)
        if k % 10 == 0:
            r = kf.update_displacement([0.14, 0.0, 0.0], 0.05 ** 2)
            kf.clone()
            if kf.inconsistent and t_flag is None:
                t_flag, v_flag = kf.t_s, kf.velocity_xyz
    assert r.accepted and r.nis < 25  # no single gate catches it
    assert t_flag is not None and t_flag <= 0.3 and np.linalg.norm(v_flag) < 0.2
    # white errors of the claimed size do not trip it
    rng = np.random.default_rng(5)
    ok = InertialFilter()
    ok.reset(np.zeros(3))
    for k in range(1, 250 * 20 + 1):
        ok.predict(np.zeros(3), DT)
        if k % 10 == 0:
            ok.update_displacement(rng.normal(0, 0.05, 3), 0.05 ** 2)
            ok.clone()
    assert not ok.inconsistent
    # the gate's threshold is a 5-sigma tail: 25 for 1 dof, chi-square quantile of the same tail for 3
    assert FilterNoise().gate(1) == pytest.approx(25.0, rel=1e-6)
    assert FilterNoise().gate(3) == pytest.approx(31.81, abs=0.01)  # scipy chi2.ppf(1 - 5.7e-7, 3)


def test_a_held_jump_is_rejected_not_flown():
    kf = InertialFilter()
    kf.reset(np.zeros(3))
    for k in range(1, 250 * 2 + 1):
        kf.predict(np.zeros(3), DT)
        if k % 10 == 0:
            kf.update_displacement(np.zeros(3), 0.01 ** 2)
            kf.clone()
    r = kf.update_displacement([1.0, 0.0, 0.0], 0.05 ** 2)
    assert not r.accepted and r.nis > 100
    assert np.linalg.norm(kf.velocity_xyz) < 0.05 and np.linalg.norm(kf.position_xyz) < 0.05


def test_direction_updates_give_the_imu_scale_and_correct_the_cross_track_drift():
    """Direction-only (monocular) measurements: with an accelerometer bias across the track the
    cross-track velocity error is removed; the along-track speed stays the IMU's (scale)."""
    rng = np.random.default_rng(4)
    kf = InertialFilter()
    kf.reset(np.zeros(3), velocity_xyz=[2.0, 0.0, 0.0])
    bias = np.array([0.0, 0.1, 0.0])  # 0.1 m/s^2 across the track, unknown to the filter
    p_true = np.zeros(3)
    v_true = np.array([2.0, 0.0, 0.0])
    for k in range(1, 250 * 10 + 1):
        kf.predict(bias, DT)
        p_true = p_true + v_true * DT
        if k % 10 == 0:
            d = v_true / np.linalg.norm(v_true) + rng.normal(0, 0.03, 3)
            kf.update_direction(d, 0.03)
            kf.clone()
    assert abs(kf.velocity_xyz[1]) < 0.05
    blind = InertialFilter()
    blind.reset(np.zeros(3), velocity_xyz=[2.0, 0.0, 0.0])
    for _ in range(250 * 10):
        blind.predict(bias, DT)
    assert abs(blind.velocity_xyz[1]) == pytest.approx(1.0, abs=1e-6)  # 0.1 m/s^2 for 10 s
    assert abs(kf.position_xyz[1]) < 0.1 * abs(blind.position_xyz[1])


def test_directions_a_few_degrees_off_do_not_change_the_along_track_speed():
    """A direction is a bearing: it says nothing about the distance. 25 directions with 5 degree errors
    over 3 s of straight flight at 2.5 m/s (IMU exact) leave the speed along the track where the IMU has
    it; the linear form of the constraint (``basis (p - c) = 0`` with a metric noise) pulled it down to
    2.0-2.1 m/s here, and to 1.8 m/s at a true 9 m/s in closed loop."""
    for seed in range(5):
        rng = np.random.default_rng(seed)
        kf = InertialFilter()
        kf.reset(np.zeros(3), velocity_xyz=[2.5, 0.0, 0.0])
        for _ in range(25):
            for _ in range(30):  # 0.12 s between keyframes
                kf.predict(np.zeros(3), DT)
            e = np.radians(5.0) * rng.normal(size=2)
            assert kf.update_direction(np.array([1.0, e[0], e[1]]), np.radians(5.0)).accepted
            kf.clone()
        assert kf.velocity_xyz[0] == pytest.approx(2.5, abs=0.05)


def biased_takeoff(kf: InertialFilter, seconds: float, on_step) -> tuple[np.ndarray, np.ndarray]:
    """A hover 3 m up, then 2.5 s at 1 m/s^2 forward (x) and cruise, for ``seconds``, predicted by ``kf`` at
    250 Hz with an accelerometer bias of 0.1 m/s^2 along the track; ``on_step(k, p_true)`` after every
    prediction (the measurements). Returns the true position and velocity at the end."""
    bias = np.array([0.1, 0.0, 0.0])
    p_true, v_true = np.array([0.0, 0.0, 3.0]), np.zeros(3)
    for k in range(1, int(250 * seconds) + 1):
        a_true = np.array([1.0, 0.0, 0.0]) if k <= 250 * 2.5 else np.zeros(3)
        kf.predict(a_true + bias, DT)
        p_true = p_true + v_true * DT + 0.5 * a_true * DT * DT
        v_true = v_true + a_true * DT
        on_step(k, p_true)
    return p_true, v_true


def test_height_ratios_hold_the_along_track_speed_that_directions_leave_to_the_imu():
    """Take-off from a hover 3 m up (believed 3.3 m: the height is known only to its prior), 2.5 s of
    acceleration to 2.5 m/s, then 10 s of cruise, with an accelerometer bias of 0.1 m/s^2 along the
    track: directions alone let the speed drift by the bias (about 1 m/s); with the ground's
    ``|p - c| / h`` every keyframe (3 % noise) the bias is learned and the speed stays within 0.3 m/s.
    (Speed and height together are a scale the ratios cannot see in cruise - only the acceleration
    fixes it - so the height is not learned better than its prior here: it stays within it.)"""
    def fly(with_ratio, seed=0):
        rng = np.random.default_rng(seed)
        kf = InertialFilter(FilterNoise(initial_position_m=0.3))
        kf.reset(np.array([0.0, 0.0, 3.0 + 0.3]))
        clone = {"c": np.array([0.0, 0.0, 3.0])}

        def on_step(k, p_true):
            c_true = clone["c"]
            if k % 30 == 0 and np.linalg.norm(p_true - c_true) > 0.05:  # a keyframe every 0.12 s once moving
                u = (p_true - c_true) / np.linalg.norm(p_true - c_true)
                kf.update_direction(u + rng.normal(0, 0.02, 3), 0.02)
                if with_ratio:
                    ratio = np.linalg.norm(p_true - c_true) / c_true[2] * (1 + rng.normal(0, 0.03))
                    kf.update_height_ratio(ratio, 0.03 * ratio)
                kf.clone()
                clone["c"] = p_true.copy()

        _, v_true = biased_takeoff(kf, 12.5, on_step)
        return kf, v_true

    blind, v_true = fly(False)
    assert v_true[0] == pytest.approx(2.5)
    assert blind.velocity_xyz[0] > 2.5 + 0.8  # the bias, integrated over 12.5 s
    for seed in range(3):
        kf, _ = fly(True, seed)
        assert kf.velocity_xyz[0] == pytest.approx(2.5, abs=0.3)
        assert kf.accel_bias_xyz[0] == pytest.approx(0.1, abs=0.05)


def test_the_height_ratio_update_is_linearised_right_gated_and_needs_a_baseline():
    """Its Jacobian is the finite difference of ``|p - c| / (c_z - ground)``; twice the true ratio is
    rejected by the gate; hovering (no baseline) or a clone at the ground fuses nothing and counts no
    rejection."""
    kf = InertialFilter()
    kf.reset(np.array([1.0, 2.0, 4.0]), velocity_xyz=[2.0, 0.5, 0.1])
    for _ in range(40):
        kf.predict(np.zeros(3), DT)
    x0, P0 = kf.x.copy(), kf.P.copy()
    captured = {}
    real = kf._gated
    kf._gated = lambda H, y, R, kind: captured.update(H=H.copy(), y=y.copy()) or real(H, y, R, kind)
    ratio_true = np.linalg.norm(x0[0:3] - x0[9:12]) / (x0[11] - 0.5)
    kf.update_height_ratio(ratio_true + 0.01, 1.0, ground_z_m=0.5)
    assert captured["y"][0] == pytest.approx(0.01, abs=1e-12)

    def h(x):
        return np.linalg.norm(x[0:3] - x[9:12]) / (x[11] - 0.5)

    J = np.array([(h(x0 + e * 1e-6) - h(x0 - e * 1e-6)) / 2e-6 for e in np.eye(len(x0))])
    np.testing.assert_allclose(captured["H"][0], J, atol=1e-7)
    kf.x, kf.P = x0.copy(), P0.copy()
    kf._gated = real
    tight = 0.01 * ratio_true
    assert not kf.update_height_ratio(2 * ratio_true, tight, ground_z_m=0.5).accepted
    assert kf.update_height_ratio(ratio_true * 1.01, tight, ground_z_m=0.5).accepted
    kf.reset(np.array([0.0, 0.0, 3.0]))
    for _ in range(40):
        kf.predict(np.zeros(3), DT)  # hovering
    r = kf.update_height_ratio(0.1, 0.01)
    assert not r.accepted and r.kind == "height-ratio-baseline" and kf.rejected_streak_s == 0.0
    kf.reset(np.array([0.0, 0.0, 0.1]), velocity_xyz=[2.0, 0.0, 0.0])
    for _ in range(40):
        kf.predict(np.zeros(3), DT)
    assert kf.update_height_ratio(3.0, 0.1).kind == "height-ratio-baseline"  # 10 cm up: no height to scale


def test_a_bearing_over_a_displacement_within_its_own_uncertainty_is_not_fused():
    """Hovering: the displacement since the keyframe is smaller than three of its own standard deviations,
    so its direction is undefined for the filter: not fused, not counted as a rejection; once the drone
    has moved well beyond its uncertainty the same kind of direction is fused."""
    kf = InertialFilter()
    kf.reset(np.zeros(3), velocity_xyz=[0.2, 0.0, 0.0])
    for _ in range(50):  # 0.2 s: 4 cm moved (above the 2 cm floor), the displacement's sigma 2 cm
        kf.predict(np.zeros(3), DT)
    assert 0.02 < np.linalg.norm(kf.position_xyz) < 3 * np.sqrt(kf.P[0, 0] + kf.P[9, 9] - 2 * kf.P[0, 9])
    r = kf.update_direction(np.array([1.0, 0.0, 0.0]), np.radians(3.0))
    assert not r.accepted and r.kind == "direction-baseline" and kf.rejected_streak_s == 0.0
    kf.reset(np.zeros(3), velocity_xyz=[2.5, 0.0, 0.0])
    for _ in range(50):  # 0.5 m
        kf.predict(np.zeros(3), DT)
    assert kf.update_direction(np.array([1.0, 0.0, 0.0]), np.radians(3.0)).accepted
    # cruising with the speed uncertain (along-track velocity sigma 1 m/s: the IMU's scale drifted) but the
    # direction known: the length's uncertainty does not make the direction undefined - fused
    kf.reset(np.zeros(3), velocity_xyz=[2.5, 0.0, 0.0])
    kf.P[3, 3] = 1.0
    for _ in range(40):  # 0.16 s, 0.4 m: along sigma 0.16 m (more than a third of it), across 0.008 m
        kf.predict(np.zeros(3), DT)
    assert 3 * np.sqrt(kf.P[0, 0] + kf.P[9, 9] - 2 * kf.P[0, 9]) > np.linalg.norm(kf.position_xyz - kf.x[9:12])
    assert kf.update_direction(np.array([1.0, 0.02, 0.0]), np.radians(3.0)).accepted


def test_the_stack_gives_the_source_gravity_in_camera_axes_from_its_own_attitude():
    """Where the horizon lies, for the front end: gravity in the camera's axes (x right, y down, z
    forward) from the stack's tilt estimate, at reset and every frame; level: straight down the image;
    nose pitched down 10 deg (the accelerometer at rest says so): gravity gains a forward part."""
    from simvo.flight.stack import FlightStack
    from simvo.sim.drone import drone_from_model
    from simvo.sim.scene import build_scene

    seen = []

    class Spy:
        needs_truth = False

        def reset(self, inputs, rng):
            seen.append(inputs.down_cam_est)

        def update(self, inputs):
            seen.append(inputs.down_cam_est)
            return []

    drone = drone_from_model(build_scene("ci_small", render_size=(32, 32)).model)
    for pitch_deg in (0.0, 10.0):
        seen.clear()
        R_world_body = geo.so3_exp([0.0, np.radians(pitch_deg), 0.0])  # FLU: +pitch about y (left) is nose-down
        assert (R_world_body @ [1.0, 0, 0])[2] <= 0
        f_body = R_world_body.T @ np.array([0, 0, 9.81])
        stack = FlightStack(drone, 250, Spy())
        stack.reset(np.zeros(3), 0.0, f_body, SourceInputs(0.0, None), np.random.default_rng(0))
        for k in range(1, 4):
            for _ in range(10):
                stack.on_imu(f_body, np.zeros(3), DT)
            stack.on_frame(SourceInputs(k * 10 * DT, None))
        expected = np.array([0.0, np.cos(np.radians(pitch_deg)), np.sin(np.radians(pitch_deg))])
        assert len(seen) == 4
        for d in seen:
            np.testing.assert_allclose(d, expected, atol=1e-3)


def test_the_stack_gives_the_source_its_own_rotation_between_frames():
    """What a visual-inertial front end holds as its rotation: the stack's attitude estimate between the
    previous frame and this one, in camera axes (from the gyroscope; no true state)."""
    from simvo.flight.sources import R_FLU_CAM
    from simvo.flight.stack import FlightStack
    from simvo.sim.drone import drone_from_model
    from simvo.sim.scene import build_scene

    seen = []

    class Spy:
        needs_truth = False

        def reset(self, inputs, rng):
            pass

        def update(self, inputs):
            seen.append(inputs.R_prev_cur_cam_est)
            return []

    drone = drone_from_model(build_scene("ci_small", render_size=(32, 32)).model)
    stack = FlightStack(drone, 250, Spy())
    stack.reset(np.zeros(3), 0.0, np.array([0, 0, 9.81]), SourceInputs(0.0, None), np.random.default_rng(0))
    yaw_rate = 0.5  # rad/s, level
    for k in range(1, 4):
        for _ in range(10):
            stack.on_imu(np.array([0, 0, 9.81]), np.array([0.0, 0.0, yaw_rate]), DT)
        stack.on_frame(SourceInputs(k * 10 * DT, None))
    R_cam = R_FLU_CAM.T @ geo.rot_z(yaw_rate * 10 * DT) @ R_FLU_CAM  # 2 deg left per frame, camera axes
    for R in seen:
        assert np.degrees(geo.rotation_angle(R.T @ R_cam)) < 0.01


@pytest.mark.parametrize("corrects", [True, False])
def test_a_source_that_holds_the_gyro_rotation_does_not_steer_the_heading(corrects):
    """A source whose rotations are 0.2 deg/frame off in yaw (a front end whose rotation absorbs its
    translation): fused into the heading they pull the yaw and the z-gyro bias; a source that says it was
    handed the gyroscope's rotation (``corrects_heading = False``, the VIO) leaves both to the gyroscope."""
    from simvo.flight.stack import FlightStack
    from simvo.sim.drone import drone_from_model
    from simvo.sim.scene import build_scene

    class Biased:
        needs_truth = False
        corrects_heading = corrects

        def reset(self, inputs, rng):
            self.t = 0.0

        def update(self, inputs):
            m = NavMeasurement(t_s=inputs.t_s, kind="rotation", t_ref_s=self.t,
                               R_ref_cur=geo.so3_exp([0.0, np.radians(0.2), 0.0]), rot_sigma_rad=np.radians(0.05))
            self.t = inputs.t_s
            return [m]

    drone = drone_from_model(build_scene("ci_small", render_size=(32, 32)).model)
    stack = FlightStack(drone, 250, Biased())
    stack.reset(np.zeros(3), 0.0, np.array([0, 0, 9.81]), SourceInputs(0.0, None), np.random.default_rng(0))
    for k in range(1, 51):  # 2 s, level, not rotating
        for _ in range(10):
            stack.on_imu(np.array([0, 0, 9.81]), np.zeros(3), DT)
        stack.on_frame(SourceInputs(k * 10 * DT, None))
    yaw_deg = abs(np.degrees(yaw_of(stack.ahrs.R_world_body)))
    if corrects:
        assert yaw_deg > 1.0 and abs(stack.ahrs.gyro_bias_rad_s[2]) > 1e-3
    else:
        assert yaw_deg < 1e-6 and abs(stack.ahrs.gyro_bias_rad_s[2]) < 1e-9


def test_a_delayed_measurement_is_fused_at_its_own_time():
    """Fusing a measurement 0.2 s late at its stamp equals fusing it on time (linear filter)."""
    def run(delay_steps):
        kf = InertialFilter()
        kf.reset(np.zeros(3))
        pending = []
        for k in range(1, 251):
            kf.predict(np.array([0.2, 0.0, 0.0]), DT)
            if k == 100:
                pending.append((k + delay_steps, kf.t_s))
            for due, stamp in list(pending):
                if k == due:
                    kf.update_position([0.3, 0.0, 0.0], 0.01, t_meas_s=stamp)
                    pending.remove((due, stamp))
        return kf.x.copy(), kf.P.copy()

    x0, P0 = run(0)
    x1, P1 = run(50)
    np.testing.assert_allclose(x1, x0, atol=1e-9)
    np.testing.assert_allclose(P1, P0, atol=1e-12)
    kf = InertialFilter()
    kf.reset(np.zeros(3))
    kf.predict(np.zeros(3), 1.0)
    with pytest.raises(ConfigError, match="older than the filter's history"):
        kf.update_position(np.zeros(3), 0.01, t_meas_s=-5.0)


def test_noisy_odometry_drifts_while_hovering():
    """The simulated odometry's bias walks in time: standing still, its composed position wanders."""
    src = NoisyOdometrySource(trans_noise_frac=0.0, rot_noise_rad=0.0, bias_walk_mps_sqrt_s=0.05, trans_floor_m=1e-4)
    T = np.eye(4)
    src.reset(SourceInputs(0.0, None, T), np.random.default_rng(0))
    pos = np.zeros(3)
    for k in range(1, 25 * 20 + 1):
        (m,) = src.update(SourceInputs(k / 25, None, T))
        pos = pos + m.translation_ref
    assert np.linalg.norm(pos) > 0.2  # a random walk of 0.05 m/s/sqrt(s) for 20 s: ~0.6 m expected
    assert m.translation_cov[0, 0] == pytest.approx(1e-8)


def test_faults_change_what_the_source_reports():
    def measurements(fault, seconds=4.0):
        src = NoisyOdometrySource(0.0, 0.0, 0.0, 1e-4)
        src = FaultSpec(*fault).wrap(src) if fault else src
        src.reset(SourceInputs(0.0, None, np.eye(4)), np.random.default_rng(0))
        out = []
        for k in range(1, int(25 * seconds) + 1):
            T = geo.se3_from_rt(np.eye(3), [0.0, 0.0, 0.04 * k])  # 1 m/s forward (camera z)
            out.append((k / 25, src.update(SourceInputs(k / 25, None, T))))
        return out

    base = measurements(None)
    assert all(len(ms) == 1 for _, ms in base)
    scaled = measurements(("scale", 2.0))
    assert scaled[10][1][0].translation_ref[2] == pytest.approx(2 * base[10][1][0].translation_ref[2])
    late = measurements(("latency", 0.2))
    assert late[0][1] == [] and late[5][1][0].t_s == pytest.approx(base[0][1][0].t_s)  # 5 frames late, stamped
    dropped = measurements(("dropout", 1.0))
    assert [len(ms) for t, ms in dropped if 1.0 <= t < 2.0] == [0] * 25
    assert all(len(ms) == 1 for t, ms in dropped if t < 1.0 or 2.0 <= t < 3.0)
    jump = measurements(("jump", 1.0))
    steps = [ms[0].translation_ref[0] for _, ms in jump]
    assert max(steps) == pytest.approx(1.0, abs=1e-3) and sum(s > 0.5 for s in steps) == 1
    frozen = measurements(("freeze", 0.0))
    assert all(np.all(ms[0].translation_ref == 0) for t, ms in frozen if t >= 2.0)
    diverge = measurements(("diverge", 0.2))
    assert diverge[-1][1][0].translation_ref[0] > diverge[30][1][0].translation_ref[0] > 0

    class Directions:  # a monocular source: a unit direction and the ground's distance over height
        needs_truth = False

        def __init__(self, ratio=0.05):
            self.ratio = ratio

        def reset(self, inputs, rng):
            pass

        def update(self, inputs):
            return [NavMeasurement(t_s=inputs.t_s, kind="direction", t_ref_s=inputs.t_s - 0.04,
                                   translation_ref=np.array([0.0, 0.0, 1.0]), direction_sigma_rad=0.02,
                                   ground_ratio=self.ratio, ground_ratio_sigma=0.04 * self.ratio)]

    # fused as height ratios only where the map's ground is level: cruising north 3 m up at 1.25 m/s,
    # 5 cm a frame, and the source says so (0.05 m / 3 m); three times that is gated out
    from simvo.flight.stack import FlightStack, StackSettings
    from simvo.sim.drone import drone_from_model
    from simvo.sim.scene import build_scene

    drone = drone_from_model(build_scene("ci_small", render_size=(32, 32)).model)
    for ground_z, ratio in ((0.0, 0.05 / 3.0), (None, 0.05 / 3.0), (0.0, 0.15 / 3.0)):
        stack = FlightStack(drone, 250, Directions(ratio), settings=StackSettings(ground_z_m=ground_z))
        stack.reset(np.array([0.0, 0.0, 3.0]), 0.0, np.array([0, 0, 9.81]), SourceInputs(0.0, None),
                    np.random.default_rng(0))
        stack.filter.x[3:6] = [1.25, 0.0, 0.0]  # moving along the camera's forward axis (yaw 0: north)
        ratios = []
        for k in range(1, 26):
            for _ in range(10):
                stack.on_imu(np.array([0, 0, 9.81]), np.zeros(3), DT)
            ratios += [r for r in stack.on_frame(SourceInputs(k * 10 * DT, None)) if r.kind.startswith("height-ratio")]
        accepted = sum(r.accepted and r.kind == "height-ratio" for r in ratios)
        if ground_z is None:
            assert ratios == []
        elif ratio < 0.02:
            assert accepted >= 20, ratios
        else:
            assert accepted == 0 and sum(r.kind == "height-ratio" for r in ratios) >= 10, ratios

    src = FaultSpec("scale", 1.5).wrap(Directions())
    src.reset(SourceInputs(0.0, None), None)
    (m,) = src.update(SourceInputs(1.0, None))
    assert m.ground_ratio == pytest.approx(0.075) and m.ground_ratio_sigma == pytest.approx(0.003)
    np.testing.assert_array_equal(m.translation_ref, [0.0, 0.0, 1.0])  # a direction has no scale
    src = FaultSpec("freeze", 0.0).wrap(Directions())
    src.reset(SourceInputs(0.0, None), None)
    assert src.update(SourceInputs(1.0, None))[0].ground_ratio == 0.05
    frozen = src.update(SourceInputs(2.5, None))[0]
    assert frozen.ground_ratio == 0.0  # no motion


def test_fault_specs_parse_and_bound_their_parameter():
    assert parse_fault("latency:0.1") == FaultSpec("latency", 0.1)
    assert parse_fault("scale") == FaultSpec("scale", 1.5)
    for bad, what in (("warp", "unknown fault"), ("scale:x", "not a number"), ("latency:5", "outside"),
                      ("scale:nan", "outside")):
        with pytest.raises(ConfigError, match=what):
            parse_fault(bad)


def test_the_velocity_reference_is_acceleration_and_jerk_limited():
    lim = ShaperLimits(accel_max_mps2=1.5, jerk_max_mps3=4.0)
    shaper = VelocityShaper(250, lim)
    vs, accs, jerks = [], [], []
    for _ in range(250 * 4):
        v, a, j, _ = shaper.step([2.5, 0.0, 0.0], 0.0)
        vs.append(v[0]), accs.append(a[0]), jerks.append(j[0])
    assert max(np.abs(accs)) <= 1.5 + 1e-9 and max(np.abs(jerks)) <= 4.0 + 1e-9
    assert vs[24] < 0.05 and vs[-1] == pytest.approx(2.5, abs=0.02)  # 0.1 s in: still slow; 4 s: at speed
    np.testing.assert_allclose(np.diff(vs) * 250, accs[1:], atol=1e-9)


def test_onboard_imu_noise_keeps_the_midair_density_at_another_rate():
    noise = ImuNoiseModel(0.02, 0.001, 0.0, 0.0)
    rng = np.random.default_rng(3)
    imu = OnboardImu(400, rng, noise)
    imu.acc_bias[:] = 0.0
    imu.gyr_bias[:] = 0.0
    f = np.array([imu.sample(np.eye(3), np.zeros(3), np.zeros(3))[0] for _ in range(20000)])
    assert np.std(f[:, 0]) == pytest.approx(0.02 * 2.0, rel=0.05)  # sqrt(400 / 100)
    assert np.mean(f[:, 2]) == pytest.approx(G, abs=1e-3)


def test_the_filters_acceleration_error_state_follows_the_imus_datasheet():
    """The bias state's prior is the accelerometer's initial-bias spread and the tilt the ground alignment's
    mean leaves (noise over sqrt(n), as an acceleration); its walk the accelerometer's bias walk and the
    gyroscope's angle random walk times g. The env hands the stack its own IMU's figures (not its biases)."""
    import gymnasium as gym

    import simvo.envs  # noqa: F401
    from simvo.flight.filter import bias_noise_from_datasheet

    prior, walk = bias_noise_from_datasheet(0.2, 250, 0.005, 0.001, 1e-3, 9.81)
    assert prior == pytest.approx(np.hypot(0.005, 0.2 / np.sqrt(250)), rel=1e-12)  # 0.0136 m/s^2
    assert walk == pytest.approx(np.hypot(0.001, 9.81e-3), rel=1e-12)
    env = gym.make("simvo/VONav-v0", nav_source="noisy", resolution_px=32).unwrapped
    env.reset(seed=4)
    acc_noise, acc_bias0, acc_walk = env.imu.accel_datasheet()
    gyro_density = env.imu.gyro_datasheet()[0] / np.sqrt(env.control_rate_hz)
    n = env.stack.filter.noise
    from simvo.envs.vonav_v0 import GROUND_ALIGNMENT_S

    n_align = round(GROUND_ALIGNMENT_S * env.control_rate_hz)
    expected = bias_noise_from_datasheet(acc_noise, n_align, acc_bias0, acc_walk, gyro_density)
    assert (n.initial_bias_mps2, n.sigma_bias_walk_mps2_sqrt_s) == pytest.approx(expected, rel=1e-9)
    assert n.initial_bias_mps2 != FilterNoise().initial_bias_mps2
    env.close()
