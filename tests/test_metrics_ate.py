"""Alignment, ATE and RPE: recovery of known transforms, degenerate input, agreement with evo."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from simvo import geometry as geo
from simvo.errors import SimvoError, TrajectoryError
from simvo.metrics import (
    AlignmentError,
    Sim3,
    align_poses,
    associate_timestamps,
    ate,
    rpe,
    rpe_pairs,
    umeyama_alignment,
)

evo_metrics = pytest.importorskip("evo.core.metrics", reason="evo is the reference for ATE/RPE")
from evo.core import sync  # noqa: E402
from evo.core.geometry import umeyama_alignment as evo_umeyama  # noqa: E402
from evo.core.trajectory import PoseTrajectory3D  # noqa: E402


def random_trajectory(rng: np.random.Generator, n: int = 60) -> np.ndarray:
    """(n, 4, 4) smooth random poses: a random walk in position and rotation vector."""
    rotvec = np.cumsum(0.1 * rng.standard_normal((n, 3)), axis=0)
    pos = np.cumsum(rng.normal(0.0, 1.0, (n, 3)) + [1.0, 0.2, 0.0], axis=0)
    return geo.se3_from_rt(geo.so3_exp(rotvec), pos)


def noisy_copy(rng: np.random.Generator, T: np.ndarray, sigma_m=0.3, sigma_rad=0.05) -> np.ndarray:
    noise = geo.se3_from_rt(geo.so3_exp(sigma_rad * rng.standard_normal((len(T), 3))),
                            sigma_m * rng.standard_normal((len(T), 3)))
    return T @ noise


def random_sim3(rng: np.random.Generator, with_scale: bool) -> Sim3:
    return Sim3(geo.so3_exp(rng.uniform(-np.pi, np.pi, 3) * 0.9), rng.normal(0, 20, 3),
                float(rng.uniform(0.3, 3.0)) if with_scale else 1.0)


def to_evo(T: np.ndarray) -> PoseTrajectory3D:
    return PoseTrajectory3D(poses_se3=[p.copy() for p in T], timestamps=np.arange(len(T)) * 0.1)


def evo_ape(gt, est, relation, align):
    ref, e = to_evo(gt), to_evo(est)
    if align != "none":
        e.align(ref, correct_scale=(align == "sim3"))
    m = evo_metrics.APE(relation)
    m.process_data((ref, e))
    return m.get_statistic(evo_metrics.StatisticsType.rmse), m.error


def evo_rpe(gt, est, relation, align, delta, all_pairs):
    ref, e = to_evo(gt), to_evo(est)
    if align != "none":
        e.align(ref, correct_scale=(align == "sim3"))
    m = evo_metrics.RPE(relation, delta=delta, delta_unit=evo_metrics.Unit.frames, all_pairs=all_pairs)
    m.process_data((ref, e))
    return m.get_statistic(evo_metrics.StatisticsType.rmse), m.error


def estimate_in_other_frame(seed: int):
    """Ground truth, and a noisy estimate expressed in a random Sim(3)-transformed world."""
    rng = np.random.default_rng(seed)
    gt = random_trajectory(rng)
    est = random_sim3(rng, with_scale=True).apply_poses(noisy_copy(rng, gt))
    return gt, est


# ----------------------------------------------------------------------------- alignment


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("with_scale", [False, True])
def test_umeyama_recovers_random_transform(seed, with_scale):
    rng = np.random.default_rng(seed)
    x = rng.normal(0, 10, (50, 3))
    true = random_sim3(rng, with_scale)
    y = true.apply_points(x)
    got = umeyama_alignment(x, y, with_scale=with_scale)
    np.testing.assert_allclose(got.rotation, true.rotation, atol=1e-10)
    np.testing.assert_allclose(got.translation_m, true.translation_m, atol=1e-9)
    assert got.scale == pytest.approx(true.scale, rel=1e-12)
    np.testing.assert_allclose(got.apply_points(x), y, atol=1e-9)


@pytest.mark.parametrize("seed", [3, 4])
@pytest.mark.parametrize("with_scale", [False, True])
def test_umeyama_matches_evo_on_noisy_points(seed, with_scale):
    rng = np.random.default_rng(seed)
    x = rng.normal(0, 5, (40, 3))
    y = random_sim3(rng, True).apply_points(x) + rng.normal(0, 0.5, x.shape)
    r, t, s = evo_umeyama(x.T, y.T, with_scale)
    got = umeyama_alignment(x, y, with_scale=with_scale)
    np.testing.assert_allclose(got.rotation, r, atol=1e-12)
    np.testing.assert_allclose(got.translation_m, t, atol=1e-10)
    assert got.scale == pytest.approx(s, rel=1e-12)


def test_align_poses_recovers_se3_of_whole_trajectory():
    rng = np.random.default_rng(5)
    gt = random_trajectory(rng)
    true = random_sim3(rng, with_scale=False)
    inverse = Sim3(true.rotation.T, -true.rotation.T @ true.translation_m)
    est = inverse.apply_poses(gt)  # the estimate lives in another world frame
    aligned, got = align_poses(est, gt, "se3")
    np.testing.assert_allclose(aligned, gt, atol=1e-9)
    np.testing.assert_allclose(got.as_matrix(), true.as_matrix(), atol=1e-9)
    assert ate(gt, est, align="se3").trans_rmse_m == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize(
    "x, message",
    [
        (np.zeros((2, 3)), "at least 3"),
        (np.ones((10, 3)), "degenerate"),
        (np.outer(np.arange(10.0), [1.0, 2.0, -0.5]), "degenerate"),  # collinear
        (np.where(np.eye(10, 3) > 0, np.nan, 1.0) + np.arange(30.0).reshape(10, 3), "NaN"),
    ],
    ids=["too-few", "constant", "collinear", "nan"],
)
@pytest.mark.parametrize("with_scale", [False, True])
def test_degenerate_alignment_raises_clear_error(x, message, with_scale):
    y = np.random.default_rng(6).normal(size=x.shape)
    if message == "degenerate" and x.std() == 0 and not with_scale:
        pytest.skip("constant points align rigidly (test_constant_estimate_aligns_by_its_centroid)")
    with pytest.raises(AlignmentError, match=message) as info:
        umeyama_alignment(x, y, with_scale=with_scale)
    assert isinstance(info.value, TrajectoryError) and isinstance(info.value, SimvoError)


def test_constant_estimate_aligns_by_its_centroid():
    """Zero motion (all positions equal) is SE(3)-aligned like every estimate: any rotation is optimal,
    so the identity with the centroids matched; its ATE is the spread of the truth about its centroid."""
    rng = np.random.default_rng(8)
    y = rng.normal(size=(20, 3)) * 4.0
    x = np.tile([1.0, -2.0, 0.5], (20, 1))
    t = umeyama_alignment(x, y, with_scale=False)
    np.testing.assert_allclose(t.rotation, np.eye(3))
    np.testing.assert_allclose(t.translation_m, y.mean(0) - x[0])
    # no other rigid transform does better
    for _ in range(20):
        R = geo.so3_exp(rng.normal(size=3))
        cost = np.sum((y - (x @ R.T + (y.mean(0) - R @ x[0]))) ** 2)
        assert cost >= np.sum((y - (x + t.translation_m)) ** 2) - 1e-9
    T_gt = np.tile(np.eye(4), (20, 1, 1))
    T_gt[:, :3, 3] = y
    T_est = np.tile(np.eye(4), (20, 1, 1))
    res = ate(T_gt, T_est, align="se3")
    assert res.trans_rmse_m == pytest.approx(float(np.sqrt(np.mean(np.sum((y - y.mean(0)) ** 2, axis=1)))))


def test_unknown_alignment_and_shape_mismatch():
    T = random_trajectory(np.random.default_rng(7), 10)
    with pytest.raises(AlignmentError, match="unknown alignment"):
        align_poses(T, T, "scale")  # type: ignore[arg-type]
    with pytest.raises(AlignmentError, match="equal shape"):
        umeyama_alignment(np.zeros((5, 3)), np.zeros((4, 3)))
    with pytest.raises(TrajectoryError, match="10 poses but the estimate has 9"):
        ate(T, T[:9])


# ----------------------------------------------------------------------------- ATE / RPE vs evo


@pytest.mark.parametrize("seed", [10, 11, 12])
@pytest.mark.parametrize("align", ["none", "se3", "sim3"])
def test_ate_matches_evo(seed, align):
    gt, est = estimate_in_other_frame(seed)
    res = ate(gt, est, align=align)
    trans_rmse, trans_err = evo_ape(gt, est, evo_metrics.PoseRelation.translation_part, align)
    rot_rmse, rot_err = evo_ape(gt, est, evo_metrics.PoseRelation.rotation_angle_deg, align)
    assert res.trans_rmse_m == pytest.approx(trans_rmse, abs=1e-6, rel=0)
    assert res.rot_rmse_deg == pytest.approx(rot_rmse, abs=1e-6, rel=0)
    np.testing.assert_allclose(res.trans_errors_m, trans_err, rtol=0, atol=1e-6)
    np.testing.assert_allclose(res.rot_errors_deg, rot_err, rtol=0, atol=1e-6)
    if align == "sim3":  # a similarity undoes the estimate's frame and scale; others cannot do better
        assert res.trans_rmse_m < 1.5
        assert res.trans_rmse_m <= ate(gt, est, align="se3").trans_rmse_m <= ate(gt, est, align="none").trans_rmse_m


@pytest.mark.parametrize("seed", [20, 21])
@pytest.mark.parametrize("align", ["none", "se3", "sim3"])
@pytest.mark.parametrize("delta, all_pairs", [(1, False), (5, False), (7, True)])
def test_rpe_matches_evo(seed, align, delta, all_pairs):
    gt, est = estimate_in_other_frame(seed)
    res = rpe(gt, est, delta_frames=delta, all_pairs=all_pairs, align=align)
    for got, relation in (
        (res.trans_errors_m, evo_metrics.PoseRelation.translation_part),
        (res.rot_errors_deg, evo_metrics.PoseRelation.rotation_angle_deg),
        (res.full_errors, evo_metrics.PoseRelation.full_transformation),
    ):
        rmse, err = evo_rpe(gt, est, relation, align, delta, all_pairs)
        assert got.shape == err.shape
        np.testing.assert_allclose(got, err, rtol=0, atol=1e-6)
        assert np.sqrt(np.mean(got**2)) == pytest.approx(rmse, abs=1e-6, rel=0)
    assert res.trans_rmse_m == pytest.approx(np.sqrt(np.mean(res.trans_errors_m**2)))


def test_rpe_pairs_follow_evo():
    np.testing.assert_array_equal(rpe_pairs(11, 3), [[0, 3], [3, 6], [6, 9]])
    np.testing.assert_array_equal(rpe_pairs(6, 4, all_pairs=True), [[0, 4], [1, 5]])
    assert rpe_pairs(3, 5).shape == (0, 2)
    with pytest.raises(TrajectoryError, match="no pair"):
        T = random_trajectory(np.random.default_rng(0), 3)
        rpe(T, T, delta_frames=5)


def test_perfect_estimate_has_zero_ate_and_rpe():
    gt = random_trajectory(np.random.default_rng(30))
    for align in ("none", "se3", "sim3"):
        a = ate(gt, gt.copy(), align=align)
        assert a.trans_rmse_m == pytest.approx(0.0, abs=1e-9)
        assert a.rot_rmse_deg == pytest.approx(0.0, abs=1e-9)
        r = rpe(gt, gt.copy(), delta_frames=2, align=align)
        assert r.trans_rmse_m == pytest.approx(0.0, abs=1e-9)
        assert r.rot_rmse_deg == pytest.approx(0.0, abs=1e-9)


def test_sim3_alignment_removes_a_pure_scale_error():
    gt = random_trajectory(np.random.default_rng(31))
    est = gt.copy()
    est[:, :3, 3] *= 0.5
    assert ate(gt, est, align="se3").trans_rmse_m > 1.0
    res = ate(gt, est, align="sim3")
    assert res.transform.scale == pytest.approx(2.0, rel=1e-12)
    assert res.trans_rmse_m == pytest.approx(0.0, abs=1e-9)


# ----------------------------------------------------------------------------- association


def test_association_matches_evo():
    rng = np.random.default_rng(40)
    t_gt = np.cumsum(rng.uniform(0.03, 0.05, 200))
    t_est = np.sort(rng.choice(t_gt, 120, replace=False)) + rng.uniform(-0.012, 0.012, 120)
    t_est = t_est[np.concatenate([[True], np.diff(t_est) > 0])]
    idx_gt, idx_est = associate_timestamps(t_gt, t_est, max_diff_s=0.01)
    gt = random_trajectory(rng, 200)
    est = noisy_copy(rng, gt[:len(t_est)])
    ref_e = PoseTrajectory3D(poses_se3=list(gt), timestamps=t_gt)
    est_e = PoseTrajectory3D(poses_se3=list(est), timestamps=t_est)
    ref_s, est_s = sync.associate_trajectories(copy.deepcopy(ref_e), copy.deepcopy(est_e), max_diff=0.01)
    np.testing.assert_array_equal(t_gt[idx_gt], ref_s.timestamps)
    np.testing.assert_array_equal(t_est[idx_est], est_s.timestamps)
    assert 0 < len(idx_gt) < len(t_est)  # some estimates are off by more than 10 ms


def test_association_without_overlap_raises():
    with pytest.raises(TrajectoryError, match="no timestamps"):
        associate_timestamps([0.0, 1.0, 2.0], [10.0, 11.0])
