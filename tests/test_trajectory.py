"""The Trajectory type: validation, conversions, path length, truncation."""

import numpy as np
import pytest

from simvo import geometry as geo
from simvo.errors import TrajectoryError
from simvo.trajectory import Trajectory


def test_matrices_roundtrip_and_relative(rng):
    q = rng.normal(size=(20, 4))
    traj = Trajectory(np.arange(20) * 0.04, rng.normal(size=(20, 3)), q)
    T = traj.as_matrices()
    back = Trajectory.from_matrices(T, traj.timestamps_s)
    np.testing.assert_allclose(back.quats_wxyz, traj.quats_wxyz, atol=1e-12)
    again = Trajectory.from_relative(traj.relative_motions(), traj.timestamps_s, T_w_0=T[0])
    np.testing.assert_allclose(again.as_matrices(), T, atol=1e-9)
    assert np.all(traj.quats_wxyz[:, 0] >= 0)


def test_validation_errors():
    with pytest.raises(TrajectoryError, match="shapes disagree"):
        Trajectory(np.arange(3.0), np.zeros((2, 3)), np.tile([1.0, 0, 0, 0], (3, 1)))
    with pytest.raises(TrajectoryError, match="NaN"):
        Trajectory(np.arange(2.0), np.array([[0, 0, np.nan], [0, 0, 0]]), np.tile([1.0, 0, 0, 0], (2, 1)))
    with pytest.raises(TrajectoryError, match="increasing"):
        Trajectory(np.zeros(2), np.zeros((2, 3)), np.tile([1.0, 0, 0, 0], (2, 1)))


def test_path_length_and_truncation():
    p = np.column_stack([np.arange(11.0) * 100, np.zeros(11), np.zeros(11)])
    traj = Trajectory(np.arange(11.0), p, np.tile([1.0, 0, 0, 0], (11, 1)))
    np.testing.assert_allclose(traj.path_lengths_m()[-1], 1000.0)
    assert len(traj.truncated_at_length(450.0)) == 5
    assert len(traj.truncated_at_length(1000.0)) == 11
    reb = traj[3:].rebased()
    np.testing.assert_allclose(reb.as_matrices()[0], np.eye(4))
    np.testing.assert_allclose(reb.positions_xyz[-1], [700, 0, 0])
    assert len(traj[2]) == 1 and len(traj[-1]) == 1


def test_transformed():
    traj = Trajectory(np.arange(2.0), [[0, 0, 0], [1, 0, 0]], np.tile([1.0, 0, 0, 0], (2, 1)))
    T = geo.se3_from_rt(geo.rot_z(np.pi / 2), [0, 0, 1])
    np.testing.assert_allclose(traj.transformed(T).positions_xyz[1], [0, 1, 1], atol=1e-12)
