"""``simvo metrics``: table and JSON output on files the test writes, clear errors on bad files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from simvo import geometry as geo
from simvo.cli import main
from simvo.io.poses import write_kitti_poses, write_tum_trajectory
from simvo.metrics import ate, kitti_drift
from simvo.trajectory import Trajectory

REQUIRED_KEYS = {"t_rel_percent", "r_rel_deg_per_100m", "per_length", "ate_trans_m", "ate_rot_deg",
                 "rpe_trans_m", "rpe_rot_deg"}


def drive(num_frames: int = 1600, seed: int = 0) -> np.ndarray:
    """(N, 4, 4) KITTI-like camera poses: 0.73 m per frame forward (camera z), slow random yaw.

    0.73 m keeps segment ends away from exact ties (k * step == length), where the devkit's
    ">" flips by one frame on a 1e-9 change of the positions.
    """
    rng = np.random.default_rng(seed)
    yaw = np.cumsum(0.004 * np.sin(np.arange(num_frames) / 150.0) + 0.002 * rng.standard_normal(num_frames))
    R = geo.rot_y(yaw)
    steps = np.einsum("nij,j->ni", R, [0.0, 0.0, 0.73])
    return geo.se3_from_rt(R, np.cumsum(steps, axis=0) - steps[0])


def estimate_of(gt: np.ndarray, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    noise = geo.se3_from_rt(geo.so3_exp(0.01 * rng.standard_normal((len(gt), 3))), rng.normal(0, 0.5, (len(gt), 3)))
    est = gt @ noise
    est[:, :3, 3] *= 1.05
    return est


@pytest.fixture()
def kitti_pair(tmp_path):
    gt, est = drive(), estimate_of(drive())
    write_kitti_poses(tmp_path / "gt.txt", gt)
    write_kitti_poses(tmp_path / "est.txt", est)
    return tmp_path / "gt.txt", tmp_path / "est.txt", gt, est


def test_table_output(kitti_pair, capsys):
    gt_path, est_path, _, _ = kitti_pair
    assert main(["metrics", str(gt_path), str(est_path)]) == 0
    out = capsys.readouterr().out
    assert "KITTI drift" in out and "overall" in out and "ATE after se3 alignment" in out
    for length in range(100, 900, 100):
        assert f"{length:>12}" in out
    assert "truncation 1000 m" in out


def test_json_output_has_the_keys_and_the_library_numbers(kitti_pair, capsys):
    gt_path, est_path, gt, est = kitti_pair
    assert main(["metrics", str(gt_path), str(est_path), "--json", "--max-length", "none", "--align", "sim3"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert REQUIRED_KEYS <= set(res)
    assert set(res["per_length"]) == {str(x) for x in range(100, 900, 100)}
    assert res["max_length_m"] is None and res["num_poses"] == len(gt) and res["step_frames"] == 10
    # the files hold 10 significant digits; the library on the in-memory poses agrees closely
    drift = kitti_drift(gt, est)
    assert res["t_rel_percent"] == pytest.approx(drift.t_rel_percent, rel=1e-6)
    assert res["r_rel_deg_per_100m"] == pytest.approx(drift.r_rel_deg_per_100m, rel=1e-6)
    assert res["ate_trans_m"] == pytest.approx(ate(gt, est, align="sim3").trans_rmse_m, rel=1e-6)
    assert res["align_scale"] == pytest.approx(1 / 1.05, rel=1e-2)
    assert 4.0 < res["t_rel_percent"] < 6.0  # a 5 % scale error dominates the drift


def test_truncation_and_options(kitti_pair, capsys):
    gt_path, est_path, _, _ = kitti_pair
    assert main(["metrics", str(gt_path), str(est_path), "--json", "--max-length", "500",
                 "--segment-every", "5", "--rpe-delta", "10", "--segments"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["path_length_m"] <= 500.0 and res["num_poses"] < res["num_poses_before_truncation"]
    assert res["per_length"]["500"] is None and res["per_length"]["400"] is not None
    assert res["step_frames"] == 5 and res["rpe_delta_frames"] == 10
    assert len(res["segments"]) == res["num_segments"] > 0
    assert {s["first_frame"] % 5 for s in res["segments"]} == {0}


def test_tum_files_are_paired_by_timestamp(tmp_path, capsys):
    gt, est = drive(600), estimate_of(drive(600))
    t_s = np.arange(600) / 25.0
    write_tum_trajectory(tmp_path / "gt.tum", Trajectory.from_matrices(gt, t_s))
    # the estimate misses every third frame and carries 1 ms of clock jitter
    keep = np.arange(600) % 3 != 2
    write_tum_trajectory(tmp_path / "est.tum", Trajectory.from_matrices(est[keep], t_s[keep] + 0.001))
    assert main(["metrics", str(tmp_path / "gt.tum"), str(tmp_path / "est.tum"), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["format"] == "tum" and res["num_poses"] == int(keep.sum())
    assert res["rate_hz"] == pytest.approx(25.0)  # median step of the paired ground truth
    assert res["step_frames"] == 25
    assert REQUIRED_KEYS <= set(res)


def test_malformed_file_exits_2_with_one_line(tmp_path, capsys):
    good = tmp_path / "gt.txt"
    write_kitti_poses(good, drive(50))
    bad = tmp_path / "bad.txt"
    bad.write_text("1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 1 0 x 0 0 1 0\n")
    assert main(["metrics", str(good), str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("simvo: error:") and "bad.txt:2" in err and err.count("\n") == 1


@pytest.mark.parametrize(
    "content, message",
    [
        ("1 2 3\n", "3 columns"),
        ("", "no poses"),
    ],
    ids=["columns", "empty"],
)
def test_unknown_format_exits_2(tmp_path, capsys, content, message):
    good = tmp_path / "gt.txt"
    write_kitti_poses(good, drive(50))
    bad = tmp_path / "bad.txt"
    bad.write_text(content)
    assert main(["metrics", str(good), str(bad)]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_length_mismatch_and_missing_file_exit_2(tmp_path, capsys):
    write_kitti_poses(tmp_path / "gt.txt", drive(50))
    write_kitti_poses(tmp_path / "est.txt", drive(49))
    assert main(["metrics", str(tmp_path / "gt.txt"), str(tmp_path / "est.txt")]) == 2
    assert "50 poses but the estimate has 49" in capsys.readouterr().err
    assert main(["metrics", str(tmp_path / "gt.txt"), str(tmp_path / "nope.txt")]) == 2
    assert "not found" in capsys.readouterr().err


def test_short_trajectory_reports_no_drift(tmp_path, capsys):
    write_kitti_poses(tmp_path / "gt.txt", drive(50))  # 35 m: no 100 m segment
    write_kitti_poses(tmp_path / "est.txt", estimate_of(drive(50)))
    assert main(["metrics", str(tmp_path / "gt.txt"), str(tmp_path / "est.txt"), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["t_rel_percent"] is None and res["num_segments"] == 0
    assert res["ate_trans_m"] > 0
    assert main(["metrics", str(tmp_path / "gt.txt"), str(tmp_path / "est.txt")]) == 0
    assert "n/a" in capsys.readouterr().out
