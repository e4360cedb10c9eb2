"""Sensor models: Mid-Air ground-truth conventions, IMU noise model, GPS layout, camera products."""

import numpy as np

from simvo import geometry as geo
from simvo.sensors import camera, gps, groundtruth, imu


def helix_flight(rate_hz=100.0, seconds=4.0):
    """An analytic flight in MuJoCo frames: a climbing turn with roll, yaw following the path."""
    t = np.arange(int(seconds * rate_hz) + 1) / rate_hz
    pos = np.column_stack([20 * np.sin(0.3 * t) + 5, -20 * np.cos(0.3 * t) + 20 + 1, 2 + 0.5 * t])
    yaw = 0.3 * t + 0.4
    R = geo.rot_z(yaw) @ geo.rot_x(0.15 * np.sin(t))
    return t, pos, geo.rotmat_to_quat(R)


def test_groundtruth_starts_at_origin_with_zero_yaw_and_matches_derivatives():
    t, pos, quat = helix_flight()
    gt = groundtruth.midair_groundtruth(pos, quat, 100.0)
    np.testing.assert_allclose(gt.position_ned[0], 0.0, atol=1e-12)
    R = gt.rotmats
    assert abs(geo.yaw_of(R[0])) < 1e-12
    # velocity is the central difference, acceleration the second central difference
    p, dt = gt.position_ned, 0.01
    np.testing.assert_allclose(gt.velocity_ned[1:-1], (p[2:] - p[:-2]) / (2 * dt), atol=1e-9)
    np.testing.assert_allclose(gt.acceleration_ned[1:-1], (p[2:] - 2 * p[1:-1] + p[:-2]) / dt**2, atol=1e-6)
    # angular velocity in world axes: log(R_{k+1} R_{k-1}^T) / 2dt
    w = geo.so3_log(R[2:] @ np.swapaxes(R[:-2], 1, 2)) / (2 * dt)
    np.testing.assert_allclose(gt.angular_velocity_world[1:-1], w, atol=1e-9)
    # climbing in z-up is negative z in NED
    assert gt.position_ned[-1, 2] < -1.9
    # T_start_zup maps Mid-Air coordinates back into the MuJoCo world
    back = geo.se3_apply(gt.T_start_zup, gt.position_ned)
    np.testing.assert_allclose(back, pos, atol=1e-9)


def test_imu_matches_groundtruth_within_noise(rng):
    t, pos, quat = helix_flight()
    gt = groundtruth.midair_groundtruth(pos, quat, 100.0)
    noise = imu.ImuNoiseModel.sample(rng)
    assert 2e-3 <= noise.acc_noise_std <= 0.2 and 1e-3 <= noise.gyr_noise_std <= 0.1
    r = imu.simulate_imu(gt.rotmats, gt.acceleration_ned, gt.angular_velocity_world, noise, rng)
    f_body = np.einsum("nji,nj->ni", gt.rotmats, gt.acceleration_ned - imu.GRAVITY_NED)
    res_acc = r.accelerometer - f_body - r.acc_bias
    res_gyr = r.gyroscope - gt.angular_velocity_world - r.gyr_bias
    np.testing.assert_allclose(res_acc.std(), noise.acc_noise_std, rtol=0.1)
    np.testing.assert_allclose(res_gyr.std(), noise.gyr_noise_std, rtol=0.1)
    np.testing.assert_array_equal(r.acc_init_bias_est[0], r.acc_bias[0])
    # hovering level reads -9.81 on the body z axis (specific force points up, FRD)
    hover = imu.simulate_imu(np.eye(3)[None].repeat(5, 0), np.zeros((5, 3)), np.zeros((5, 3)),
                             imu.ImuNoiseModel(0, 0, 0, 0), rng)
    np.testing.assert_allclose(hover.accelerometer, np.tile([0, 0, -9.81], (5, 1)), atol=1e-12)


def test_imu_is_seeded():
    t, pos, quat = helix_flight(seconds=1)
    gt = groundtruth.midair_groundtruth(pos, quat, 100.0)
    a = [imu.simulate_imu(gt.rotmats, gt.acceleration_ned, gt.angular_velocity_world,
                          imu.ImuNoiseModel.sample(np.random.default_rng(s)), np.random.default_rng(s)).accelerometer
         for s in (1, 1, 2)]
    np.testing.assert_array_equal(a[0], a[1])
    assert not np.array_equal(a[0], a[2])


def test_gps_layout_and_no_fix_rows(rng):
    t, pos, quat = helix_flight(seconds=13.0)
    gt = groundtruth.midair_groundtruth(pos, quat, 100.0)
    r = gps.simulate_gps(gt.position_ned, gt.velocity_ned, 100.0, rng)
    assert r.position.shape == (14, 3) and r.no_vis_sats.shape == (14, 1) and r.no_vis_sats.dtype == np.int32
    fix = r.no_vis_sats[:, 0] >= 4
    err = r.position[fix] - gt.position_ned[::100][fix]
    assert np.all(np.abs(err[:, :2]) < 15) and np.all(np.abs(err[:, 2]) < 40)
    np.testing.assert_allclose(r.velocity[fix], gt.velocity_ned[::100][fix], atol=0.01)
    assert np.all(np.isnan(r.position[~fix])) and np.all(np.isnan(r.HDOP[~fix]))
    np.testing.assert_allclose(r.PDOP[fix], np.hypot(r.HDOP, r.VDOP)[fix])


def test_disparity_occlusion_normals_on_a_plane_with_a_box():
    K = geo.intrinsics_from_fov(64, 64, 90.0)
    depth = np.full((64, 64), 10.0, np.float32)
    d = camera.disparity_from_depth(depth, K[0, 0], 1.0)
    np.testing.assert_allclose(d, 3.2)
    # a fronto-parallel plane has normals (0, 0, -1) facing the camera
    n = camera.normals_from_depth(depth, K)
    np.testing.assert_allclose(n[5:-5, 5:-5], np.broadcast_to([0, 0, -1], (54, 54, 3)), atol=1e-6)
    # a ground plane 2 m below the camera (y down): normal points up, i.e. -y
    v = np.arange(64) + 0.5
    rows = v > 33
    ground = np.full((64, 64), 1000.0)
    ground[rows] = (2.0 * K[1, 1] / (v[rows] - K[1, 2]))[:, None]
    ng = camera.normals_from_depth(ground, K)
    np.testing.assert_allclose(ng[40:60, 10:50], np.broadcast_to([0, -1, 0], (20, 40, 3)), atol=1e-3)
    occ = camera.stereo_occlusion(depth, depth, K[0, 0], 1.0)
    assert occ[:, :3].all() and not occ[:, 10:].any()  # only the left border leaves the right view
