"""Per-pair translation-direction and rotation errors (simvo.metrics.pair_errors) on synthetic poses."""

import numpy as np
import pytest

from simvo import geometry as geo
from simvo.errors import TrajectoryError
from simvo.metrics.pair_errors import pair_errors, pool_pair_errors


def poses_from_steps(R_steps, t_steps):
    rel = np.stack([geo.se3_from_rt(R, t) for R, t in zip(R_steps, t_steps)])
    return geo.compose_relative_motions(rel)


def test_exact_angles_on_synthetic_pairs():
    # truth: 4 pairs, forward 0.1 m each, no rotation except pair 2 (yaw 1 deg)
    R_gt = [np.eye(3), np.eye(3), geo.rot_y(np.radians(1.0)), np.eye(3)]
    t_gt = [[0, 0, 0.1], [0, 0, 0.1], [0, 0, 0.1], [0, 0, 0.005]]
    # estimate: pair 0 exact; pair 1 direction tilted 30 deg to the right (any length); pair 2 rotation 1.5 deg
    # (0.5 deg too much) and direction exact; pair 3 below the 0.01 m threshold
    R_est = [np.eye(3), np.eye(3), geo.rot_y(np.radians(1.5)), geo.rot_x(np.radians(0.2))]
    t_est = [[0, 0, 7.0], [np.sin(np.radians(30)), 0, np.cos(np.radians(30))], [0, 0, 1.0], [1.0, 0, 0]]
    pe = pair_errors(poses_from_steps(R_gt, t_gt), poses_from_steps(R_est, t_est), min_step_m=0.01)
    np.testing.assert_allclose(pe.rot_err_deg, [0.0, 0.0, 0.5, 0.2], atol=1e-9)
    np.testing.assert_allclose(pe.dir_err_deg[:3], [0.0, 30.0, 0.0], atol=1e-9)
    assert np.isnan(pe.dir_err_deg[3])
    s = pe.summary()
    assert s["num_pairs"] == 4 and s["num_direction_pairs"] == 3 and s["num_pairs_without_direction"] == 0
    assert s["dir_err_median_deg"] == pytest.approx(0.0, abs=1e-9)
    assert s["dir_err_mean_deg"] == pytest.approx(10.0, abs=1e-9)
    assert s["rot_err_median_deg"] == pytest.approx(0.1, abs=1e-9)
    assert s["rot_err_mean_deg"] == pytest.approx(0.7 / 4, abs=1e-9)


def test_opposite_direction_is_180_and_zero_translation_has_none():
    t_gt = [[0.2, 0, 0]] * 3
    T_gt = poses_from_steps([np.eye(3)] * 3, t_gt)
    back = pair_errors(T_gt, poses_from_steps([np.eye(3)] * 3, [[-1.0, 0, 0]] * 3))
    np.testing.assert_allclose(back.dir_err_deg, 180.0, atol=1e-9)
    zero = pair_errors(T_gt, np.broadcast_to(np.eye(4), (4, 4, 4)))
    s = zero.summary()
    assert s["num_direction_pairs"] == 0 and s["num_pairs_without_direction"] == 3
    assert s["dir_err_median_deg"] is None and s["rot_err_median_deg"] == 0.0


def test_errors_do_not_depend_on_the_world_frame(rng):
    rv = rng.normal(size=(20, 3)) * 0.02
    tt = rng.normal(size=(20, 3)) * 0.1
    T_gt = poses_from_steps(geo.so3_exp(rv), tt)
    T_est = poses_from_steps(geo.so3_exp(rv + rng.normal(size=(20, 3)) * 0.002), tt + rng.normal(size=(20, 3)) * 0.01)
    a = pair_errors(T_gt, T_est)
    G = geo.se3_from_rt(geo.so3_exp([0.3, -1.0, 2.0]), [5.0, -3.0, 1.0])
    b = pair_errors(G @ T_gt, G @ T_est)
    np.testing.assert_allclose(a.rot_err_deg, b.rot_err_deg, atol=1e-7)
    np.testing.assert_allclose(a.dir_err_deg, b.dir_err_deg, atol=1e-7)


def test_pooling_and_bad_shapes():
    T = poses_from_steps([np.eye(3)] * 2, [[0, 0, 0.1]] * 2)
    a = pair_errors(T, T)
    b = pair_errors(T, poses_from_steps([np.eye(3)] * 2, [[0, 1.0, 0]] * 2))
    pooled = pool_pair_errors([a, b]).summary()
    assert pooled["num_pairs"] == 4 and pooled["dir_err_median_deg"] == pytest.approx(45.0)
    assert pooled["dir_err_mean_deg"] == pytest.approx(45.0)
    assert pool_pair_errors([]).summary()["rot_err_median_deg"] is None
    with pytest.raises(TrajectoryError):
        pair_errors(T, T[:2])
    with pytest.raises(TrajectoryError):
        pool_pair_errors([a, pair_errors(T, T, min_step_m=0.5)])
