"""KITTI and TUM pose files and KITTI sequence folders: round trips and clear errors."""

import numpy as np
import pytest

from simvo import geometry as geo
from simvo.errors import FormatError
from simvo.io import poses
from simvo.trajectory import Trajectory


def random_traj(rng, n=50):
    q = rng.normal(size=(n, 4))
    return Trajectory(np.cumsum(rng.uniform(0.01, 0.2, n)), rng.normal(size=(n, 3)) * 30, q)


def test_kitti_roundtrip(tmp_path, rng):
    traj = random_traj(rng)
    path = poses.write_kitti_poses(tmp_path / "est.txt", traj)
    back = poses.read_kitti_poses(path, rate_hz=10.0)
    np.testing.assert_allclose(back.as_matrices(), traj.as_matrices(), atol=1e-8)
    np.testing.assert_allclose(back.timestamps_s, np.arange(len(traj)) / 10.0)
    lines = path.read_text().splitlines()
    assert len(lines) == len(traj) and len(lines[0].split()) == 12


def test_kitti_reads_real_file(shared_fixtures):
    traj = poses.read_kitti_poses(shared_fixtures / "kitti07" / "poses_gt.txt")
    assert len(traj) == 1085
    np.testing.assert_allclose(traj.as_matrices()[0], np.eye(4), atol=1e-6)
    raw = poses.read_kitti_matrices(shared_fixtures / "kitti07" / "poses_gt.txt")
    assert raw.shape == (1085, 4, 4)


def test_tum_roundtrip(tmp_path, rng):
    traj = random_traj(rng)
    path = poses.write_tum_trajectory(tmp_path / "est.tum", traj)
    first = path.read_text().splitlines()[0].split()
    # on disk: t tx ty tz qx qy qz qw
    assert float(first[7]) == pytest.approx(traj.quats_wxyz[0, 0], abs=1e-9)
    back = poses.read_tum_trajectory(path)
    np.testing.assert_allclose(back.timestamps_s, traj.timestamps_s, atol=1e-9)
    np.testing.assert_allclose(back.positions_xyz, traj.positions_xyz, rtol=1e-9)
    np.testing.assert_allclose(back.quats_wxyz, traj.quats_wxyz, atol=1e-9)


def test_tum_and_kitti_agree_with_evo(tmp_path, rng):
    file_interface = pytest.importorskip("evo.tools.file_interface")
    traj = random_traj(rng)
    poses.write_tum_trajectory(tmp_path / "a.tum", traj)
    poses.write_kitti_poses(tmp_path / "a.kitti", traj)
    t_evo = file_interface.read_tum_trajectory_file(str(tmp_path / "a.tum"))
    np.testing.assert_allclose(t_evo.positions_xyz, traj.positions_xyz, rtol=1e-9)
    np.testing.assert_allclose(np.abs(np.sum(t_evo.orientations_quat_wxyz * traj.quats_wxyz, axis=1)), 1.0, atol=1e-9)
    k_evo = file_interface.read_kitti_poses_file(str(tmp_path / "a.kitti"))
    np.testing.assert_allclose(np.array(k_evo.poses_se3), traj.as_matrices(), atol=1e-8)


@pytest.mark.parametrize("text, message", [
    ("1 2 3\n", "has 3 numbers, expected 12"),
    ("1 0 0 0 0 1 0 0 0 0 1 x\n", "not numeric"),
    ("1 0 0 0 0 1 0 0 0 0 1 nan\n", "NaN"),
    ("2 0 0 0 0 1 0 0 0 0 1 0\n", "not a rotation"),
    ("", "no poses"),
])
def test_malformed_kitti(tmp_path, text, message):
    p = tmp_path / "bad.txt"
    p.write_text(text)
    with pytest.raises(FormatError, match=message):
        poses.read_kitti_poses(p)


@pytest.mark.parametrize("text, message", [
    ("0 1 2 3 0 0 0\n", "expected 8"),
    ("0 1 2 3 0 0 0 1\n0 1 2 3 0 0 0 1\n", "strictly increasing"),
    ("0 1 2 3 0 0 0 0\n", "zero quaternion"),
])
def test_malformed_tum(tmp_path, text, message):
    p = tmp_path / "bad.tum"
    p.write_text(text)
    with pytest.raises(FormatError, match=message):
        poses.read_tum_trajectory(p)


def test_missing_file(tmp_path):
    with pytest.raises(FormatError, match="not found"):
        poses.read_kitti_poses(tmp_path / "nope.txt")


def test_kitti_sequence_folder(tmp_path, rng):
    import cv2

    root = tmp_path / "dataset"
    seq = root / "sequences" / "07"
    (seq / "image_2").mkdir(parents=True)
    for i in range(4):
        cv2.imwrite(str(seq / "image_2" / f"{i:06d}.png"), rng.integers(0, 255, (8, 12, 3), dtype=np.uint8))
    (seq / "times.txt").write_text("".join(f"{i * 0.1:.6e}\n" for i in range(4)))
    (root / "poses").mkdir()
    T = geo.se3_from_rt(np.broadcast_to(np.eye(3), (4, 3, 3)), np.column_stack([np.zeros(4), np.zeros(4), np.arange(4.0)]))
    poses.write_kitti_poses(root / "poses" / "07.txt", T)
    s = poses.read_kitti_sequence(seq)
    assert s.name == "07" and len(s.image_paths) == 4 and s.image_paths[0].name == "000000.png"
    np.testing.assert_allclose(s.poses.positions_xyz[:, 2], np.arange(4.0))
    poses.write_kitti_poses(root / "poses" / "07.txt", T[:3])
    with pytest.raises(FormatError, match="3 poses but 4 images"):
        poses.read_kitti_sequence(seq)
    with pytest.raises(FormatError, match="not a KITTI sequence"):
        poses.read_kitti_sequence(root)
