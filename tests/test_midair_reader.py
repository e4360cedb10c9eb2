"""The Mid-Air reader against the real file in ../shared/fixtures (FACTS section 1), and the tests
that need only *a* Mid-Air file also against one simvo's writer makes (they run without ../shared)."""

import h5py
import numpy as np
import pytest

from simvo import geometry as geo
from simvo.errors import FormatError
from simvo.io import midair
from simvo.io.images import read_color


def _written_climate(folder):
    """A climate folder written the way simvo generate writes one: a smooth climbing turn sampled at
    100 Hz in MuJoCo frames, through the sensor models and the record builder (trajectory_3000)."""
    from simvo.sensors.records import build_trajectory_record, sensors_for_flight

    t = np.arange(0, 6.0 + 1e-9, 0.01)
    pos = np.column_stack([8 * np.sin(0.4 * t), 8 * (1 - np.cos(0.4 * t)), 3 + 0.2 * t])
    yaw, roll = 0.4 * t, 0.1 * np.sin(1.3 * t)
    quats = np.array([geo.rotmat_to_quat(geo.rot_z(a) @ geo.rot_x(r)) for a, r in zip(yaw, roll)])
    gt, imu_r, gps_r = sensors_for_flight(pos, quats, seed=3)
    n_frames = (len(t) - 1) // 4 + 1
    rec = build_trajectory_record(gt, imu_r, gps_r, name="trajectory_3000", views=("color_left",), n_frames=n_frames,
                                  local_positions={})
    midair.write_trajectory(folder, "trajectory_3000", rec)
    return folder


@pytest.fixture(params=["real", "written"])
def any_climate(request, tmp_path):
    """The real Mid-Air climate (skipped without ../shared), then one simvo's writer makes."""
    if request.param == "real":
        return request.getfixturevalue("midair_fixture")
    return _written_climate(tmp_path / "written")


def test_real_file_lists_five_trajectories_with_expected_shapes(midair_fixture):
    with midair.open_climate(midair_fixture) as climate:
        assert climate.trajectory_names == [f"trajectory_{n}" for n in range(3000, 3005)]
        for traj in climate.trajectories():
            f, g = traj.num_frames, traj.num_gt_rows
            assert g in (4 * (f - 1) + 1, 4 * (f - 1) + 2)  # FACTS: G = 4(F-1)+1 or one more
            rec = traj.read_record()
            assert rec.position.shape == (g, 3) and rec.attitude_wxyz.shape == (g, 4)
            assert rec.imu.accelerometer.shape == (g, 3) and rec.imu.gyroscope_init_bias_est.shape == (1, 3)
            assert rec.gps.position.shape[1] == 3 and rec.gps.no_vis_sats.dtype == np.int32
            assert set(rec.camera_paths) == set(midair.VIEW_EXTENSIONS)
            np.testing.assert_array_equal(rec.camera_local_positions["color_right"], [0, 1, 0])
            cam = traj.groundtruth("camera")
            assert len(cam.trajectory) == f
            np.testing.assert_array_equal(cam.trajectory.positions_xyz, rec.position[::4][:f])
            np.testing.assert_allclose(cam.trajectory.timestamps_s[1], 0.04)


def test_file_conventions(any_climate):
    """Angular velocity in world axes, accelerometer in body axes, velocity = d(position)/dt: on the real
    file, and on ours (written through the same sensor models as simvo generate)."""
    with midair.open_climate(any_climate) as climate:
        for traj in climate.trajectories():
            gt = traj.groundtruth("imu")
            R = gt.trajectory.rotmats
            dt = 1.0 / midair.GT_RATE_HZ
            w_world = geo.so3_log(R[2:] @ np.swapaxes(R[:-2], 1, 2)) / (2 * dt)
            w_body = geo.so3_log(np.swapaxes(R[:-2], 1, 2) @ R[2:]) / (2 * dt)
            err_world = np.abs(gt.angular_velocity_world_xyz[1:-1] - w_world).max()
            err_body = np.abs(gt.angular_velocity_world_xyz[1:-1] - w_body).max()
            assert err_world < 1e-9 < err_body
            p = gt.trajectory.positions_xyz
            np.testing.assert_allclose(gt.velocity_xyz[1:-1], (p[2:] - p[:-2]) / (2 * dt), atol=1e-9)
            imu = traj.imu()
            f_body = np.einsum("nji,nj->ni", R, gt.acceleration_xyz - [0.0, 0.0, 9.81])
            f_world = gt.acceleration_xyz - [0.0, 0.0, 9.81]
            assert np.abs(imu.accelerometer - f_body).mean() < 0.1 < np.abs(imu.accelerometer - f_world).mean()


def test_real_images_resolve_and_decode(midair_fixture):
    with midair.open_climate(midair_fixture) as climate:
        paths = climate.trajectory("trajectory_3000").image_paths("color_left")
        assert paths[0] == midair_fixture / "color_left" / "trajectory_3000" / "000000.JPEG"
        img = read_color(paths[4])
        assert img.shape == (1024, 1024, 3) and img.dtype == np.uint8


def test_kitti_poses_start_at_identity_and_fly_forward(midair_fixture):
    with midair.open_climate(midair_fixture) as climate:
        P = climate.trajectory(3004).kitti_poses().as_matrices()
    np.testing.assert_allclose(P[0], np.eye(4), atol=1e-12)
    # trajectory_3004 flies forward at ~10 m/s with near-level attitude: +z in camera axes
    assert P[-1, 2, 3] > 50 and abs(P[-1, 0, 3]) < 0.3 * P[-1, 2, 3]


def _copy_with(tmp_path, source_climate, edit):
    dst = tmp_path / "climate"
    dst.mkdir()
    with h5py.File(source_climate / "sensor_records.hdf5", "r") as src, h5py.File(dst / "sensor_records.hdf5", "w") as out:
        src.copy("trajectory_3000", out, expand_external=True)
        edit(out["trajectory_3000"])
    return dst


@pytest.mark.parametrize("edit, message", [
    (lambda g: g.__delitem__("groundtruth/attitude"), "missing dataset 'attitude'"),
    (lambda g: (g["groundtruth"].__delitem__("position"),
                g["groundtruth"].create_dataset("position", data=np.zeros((10, 2)))), "shape"),
    (lambda g: g["groundtruth/velocity"].__setitem__((5, 0), np.nan), "'velocity' row 5 is NaN"),
    (lambda g: g["groundtruth/position"].__setitem__((7, 2), 1e300), "'groundtruth/position' row 7 is absurd"),
    (lambda g: g.__delitem__("imu"), "missing group 'imu'"),
])
def test_malformed_files_raise_format_error(tmp_path, any_climate, edit, message):
    climate = midair.open_climate(_copy_with(tmp_path, any_climate, edit))
    with pytest.raises(FormatError, match=message):
        climate.trajectory("trajectory_3000").read_record()


def test_unsafe_image_paths_are_rejected(tmp_path, any_climate):
    def edit(g):
        del g["camera_data/color_left"]
        g["camera_data"].create_dataset("color_left", data=np.array([b"../../etc/passwd", b"/abs.JPEG"], dtype=object),
                                        dtype=h5py.string_dtype("utf-8"))
    climate = midair.open_climate(_copy_with(tmp_path, any_climate, edit))
    with pytest.raises(FormatError, match="unsafe image path"):
        climate.trajectory(3000).image_paths("color_left")


def test_corrupt_or_missing_file(tmp_path):
    with pytest.raises(FormatError, match="not a Mid-Air climate folder"):
        midair.open_climate(tmp_path)
    (tmp_path / "sensor_records.hdf5").write_bytes(b"not hdf5 at all" * 10)
    with pytest.raises(FormatError, match="not a readable HDF5 file"):
        midair.open_climate(tmp_path)
