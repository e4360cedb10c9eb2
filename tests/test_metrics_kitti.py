"""KITTI drift: the devkit's numbers on a real pair, and analytic cases."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from simvo import geometry as geo
from simvo.errors import TrajectoryError
from simvo.metrics import KITTI_LENGTHS_M, kitti_drift, path_distances_m, truncate_at_path_length

FIXTURES = Path(__file__).resolve().parents[1].parent / "shared" / "fixtures"
KITTI07 = FIXTURES / "kitti07"


def kitti_like_poses(num_frames: int, *, speed_m_per_frame: float = 0.7, seed: int = 0) -> np.ndarray:
    """(N, 4, 4) camera poses of a car-like drive: forward along camera z, gentle random yaw."""
    rng = np.random.default_rng(seed)
    yaw_rate = 0.004 * np.sin(np.arange(num_frames) / 150.0) + 0.002 * rng.standard_normal(num_frames)
    T = np.empty((num_frames, 4, 4))
    T[0] = np.eye(4)
    for i in range(1, num_frames):
        step = np.eye(4)
        step[:3, :3] = geo.rot_y(yaw_rate[i])  # camera y is down: yaw about y
        step[2, 3] = speed_m_per_frame
        T[i] = T[i - 1] @ step
    return T


def scaled_positions(T: np.ndarray, scale: float) -> np.ndarray:
    out = T.copy()
    out[:, :3, 3] *= scale
    return out


# ----------------------------------------------------------------------------- devkit reference


@pytest.fixture(scope="module")
def kitti07():
    if not KITTI07.is_dir():
        pytest.skip(f"shared fixtures absent ({KITTI07}); the devkit comparison needs them")
    from simvo.io.poses import read_kitti_matrices

    gt = read_kitti_matrices(KITTI07 / "poses_gt.txt")
    est = read_kitti_matrices(KITTI07 / "poses_est.txt")
    expected = json.loads((KITTI07 / "expected.json").read_text())
    with (KITTI07 / "segment_errors.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    return gt, est, expected, rows


def test_devkit_overall_and_per_length(kitti07):
    gt, est, expected, _ = kitti07
    res = kitti_drift(gt, est, step_frames=10, rate_hz=10.0)
    assert res.t_rel_fraction == pytest.approx(expected["overall"]["t_err_fraction"], abs=1e-9, rel=0)
    assert res.r_rel_rad_per_m == pytest.approx(expected["overall"]["r_err_rad_per_m"], abs=1e-9, rel=0)
    assert res.t_rel_percent == pytest.approx(100 * expected["overall"]["t_err_fraction"], abs=1e-7, rel=0)
    assert set(expected["per_length"]) == {f"{x:g}" for x in KITTI_LENGTHS_M}
    for key, exp in expected["per_length"].items():
        got = res.per_length[float(key)]
        if exp is None:  # the devkit reports lengths with no segment as null
            assert got is None
            continue
        assert got.t_err_fraction == pytest.approx(exp["t_err_fraction"], abs=1e-9, rel=0)
        assert got.r_err_rad_per_m == pytest.approx(exp["r_err_rad_per_m"], abs=1e-9, rel=0)


def test_devkit_segments(kitti07):
    gt, est, _, rows = kitti07
    seg = kitti_drift(gt, est).segments  # defaults: step 10 frames at 10 Hz
    assert len(seg) == len(rows) == 316
    np.testing.assert_array_equal(seg.first_frame, [int(r["first_frame"]) for r in rows])
    np.testing.assert_array_equal(seg.length_m, [float(r["length_m"]) for r in rows])
    for name, col in (
        ("t_err_fraction", "t_err_fraction"),
        ("r_err_rad_per_m", "r_err_rad_per_m"),
        ("speed_m_per_s", "speed_m_per_s"),
    ):
        np.testing.assert_allclose(getattr(seg, name), [float(r[col]) for r in rows], rtol=0, atol=1e-9)


def test_devkit_truncation_changes_nothing_when_longer_than_path(kitti07):
    gt, est, expected, _ = kitti07
    res = kitti_drift(gt, est, max_length_m=1000.0)
    assert res.num_frames == len(gt)
    assert res.t_rel_fraction == pytest.approx(expected["overall"]["t_err_fraction"], abs=1e-9, rel=0)


# ----------------------------------------------------------------------------- analytic cases


def test_perfect_estimate_has_zero_drift():
    T = kitti_like_poses(1600)
    res = kitti_drift(T, T.copy())
    assert len(res.segments) > 0
    assert res.t_rel_fraction == pytest.approx(0.0, abs=1e-12)  # inv() round-off only
    assert res.r_rel_rad_per_m == pytest.approx(0.0, abs=1e-9)  # acos near 1 resolves ~1e-8 rad


def test_scale_error_of_ten_percent_gives_ten_percent_on_a_straight_line():
    T = np.tile(np.eye(4), (2500, 1, 1))
    T[:, 2, 3] = 0.5 * np.arange(2500)  # 0.5 m per frame along camera z
    res = kitti_drift(T, scaled_positions(T, 1.1))
    # last frame overshoots the length by < 0.5 m, so 10 % <= t_rel <= 10 % * (1 + 0.5/100)
    assert 10.0 <= res.t_rel_percent <= 10.05
    assert res.r_rel_deg_per_100m == pytest.approx(0.0, abs=1e-9)
    assert all(res.per_length[x] is not None for x in KITTI_LENGTHS_M)


def test_scale_error_on_a_curved_drive_is_ten_percent_of_the_chord():
    T = kitti_like_poses(1600)
    res = kitti_drift(T, scaled_positions(T, 1.1))
    s = res.segments
    chord_m = np.linalg.norm(T[s.last_frame, :3, 3] - T[s.first_frame, :3, 3], axis=1)
    np.testing.assert_allclose(s.t_err_fraction, 0.1 * chord_m / s.length_m, rtol=1e-9)
    assert 9.0 < res.t_rel_percent < 10.05  # chord / path < 1 on curves


def test_last_frame_is_first_beyond_the_length_and_speed_uses_rate():
    T = np.tile(np.eye(4), (301, 1, 1))
    T[:, 0, 3] = np.arange(301)  # 1 m per frame
    res = kitti_drift(T, T, lengths_m=(100.0,), step_frames=25, rate_hz=25.0)
    s = res.segments
    # start 200 would need frame 301 (> 300 m): skipped like the devkit does
    np.testing.assert_array_equal(s.first_frame, [0, 25, 50, 75, 100, 125, 150, 175])
    np.testing.assert_array_equal(s.last_frame - s.first_frame, 101)  # dist must exceed 100 m (devkit '>')
    np.testing.assert_allclose(s.speed_m_per_s, 100.0 / (102 / 25.0))


def test_default_step_is_one_second():
    T = kitti_like_poses(400)
    assert kitti_drift(T, T, rate_hz=25.0).step_frames == 25
    assert kitti_drift(T, T).step_frames == 10


def test_too_short_gives_nan_overall_and_no_lengths():
    T = kitti_like_poses(50)  # 35 m
    res = kitti_drift(T, T)
    assert np.isnan(res.t_rel_fraction) and np.isnan(res.r_rel_rad_per_m)
    assert all(v is None for v in res.per_length.values())


def test_truncation_at_max_length():
    T = kitti_like_poses(2000)  # ~1,400 m
    res = kitti_drift(T, T, max_length_m=1000.0)
    dist = path_distances_m(T)
    assert res.num_frames == int(np.sum(dist <= 1000.0))
    assert res.path_length_m <= 1000.0 < dist[res.num_frames]
    gt, est = truncate_at_path_length(T, T, None)
    assert len(gt) == len(est) == 2000


def test_mismatched_lengths_and_bad_input_raise():
    T = kitti_like_poses(200)
    with pytest.raises(TrajectoryError, match="200 poses but the estimate has 199"):
        kitti_drift(T, T[:-1])
    bad = T.copy()
    bad[5, 0, 0] = np.nan
    with pytest.raises(TrajectoryError, match="NaN"):
        kitti_drift(T, bad)
    with pytest.raises(TrajectoryError, match="step"):
        kitti_drift(T, T, step_frames=0)
