"""``simvo evaluate`` end to end on a tiny Mid-Air-format data set with tiny checkpoints."""

import json

import numpy as np
import pytest
import torch

from simvo.cli import main
from simvo.data.normalization import Normalization
from simvo.data.synthetic import write_textured_plane_climate
from simvo.io import midair
from simvo.io.images import write_color_jpeg
from simvo.errors import FormatError
from simvo.io.poses import read_kitti_calib_K, read_kitti_matrices, read_kitti_poses, write_kitti_poses
from simvo import geometry as geo
from simvo.metrics import ate, kitti_drift, rotation_angles_rad
from simvo.metrics.pair_errors import pair_errors
from simvo.models import build_model
from simvo.models.presets import ModelPreset
from simvo.training.checkpoints import save_checkpoint

TINY = ModelPreset(name="tiny", image_width_px=64, image_height_px=64, channel_multiplier=0.0625, rnn_hidden_size=8,
                   rnn_num_layers=1, attention_layers=1, attention_heads=2, head_hidden_size=8)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    root = tmp_path_factory.mktemp("evaldata")
    data = root / "data"
    write_textured_plane_climate(data / "Synth" / "sunny", num_trajectories=1, num_frames=20, size_px=64, seed=3)
    write_textured_plane_climate(data / "Synth" / "foggy", num_trajectories=1, num_frames=12, size_px=64, seed=4,
                                 first_number=2000)
    ckpts = []
    for kind in ("selfattention", "deepvo"):
        torch.manual_seed(0)
        model = build_model(kind, TINY)
        ckpts.append(save_checkpoint(root / f"{kind}.pt", {
            "model_kind": kind, "preset": TINY.to_dict(), "model_state": model.state_dict(),
            "normalization": Normalization((0.4, 0.5, 0.6), (0.2, 0.25, 0.3)).to_dict(), "epoch": 3}))
    return data, ckpts


def run_cli(*args):
    return main(["evaluate", *map(str, args)])


@pytest.mark.slow
def test_evaluate_writes_every_promised_file(tmp_path, tiny):
    data, ckpts = tiny
    out = tmp_path / "out"
    rc = run_cli("--checkpoint", ckpts[0], "--checkpoint", ckpts[1], "--data", data, "--out", out,
                 "--window", 8, "--overlap", 3, "--lengths", "0.2,0.4", "--segment-every", 2, "--rerun-per-trajectory",
                 "--corrupt", "train")
    assert rc == 0
    doc = json.loads((out / "metrics.json").read_text())
    names = list(doc["estimators"])
    assert names == ["SelfAttentionVO", "SelfAttentionVO [brightness=0.2,contrast=0.3,saturation=0.3,holes=0.3]",
                     "DeepVO", "DeepVO [brightness=0.2,contrast=0.3,saturation=0.3,holes=0.3]",
                     "zero motion", "classical VO (oracle scale)"]
    trajs = [t["name"] for t in doc["trajectories"]]
    assert trajs == ["Synth/foggy/trajectory_2000", "Synth/sunny/trajectory_0000"]
    assert doc["settings"]["lengths_m"] == [0.2, 0.4] and not doc["settings"]["lengths_are_kitti_default"]
    for t in doc["trajectories"]:
        slug = t["slug"]
        for key in ("kitti", "tum"):
            assert (out / t["groundtruth_files"][key]).is_file()
        for suffix in ("top", "side", "drift", "error"):
            assert (out / "plots" / f"{slug}_{suffix}.png").read_bytes()[:4] == b"\x89PNG"
        assert (out / "rerun" / f"{slug}.rrd").read_bytes()[:4] == b"RRF2"
        for name, est in doc["estimators"].items():
            m = est["trajectories"][t["name"]]
            for key in ("t_rel_percent", "r_rel_deg_per_100m", "ate_trans_m", "ate_rot_deg", "rpe"):
                assert key in m
            assert (out / m["pose_files"]["kitti"]).is_file() and (out / m["pose_files"]["tum"]).is_file()
            assert m["ate_trans_m"] is not None
    for est in doc["estimators"].values():
        assert est["mean"]["num_trajectories"] == 2
    assert (out / "plots" / "drift_per_length.png").is_file()
    report = (out / "report.md").read_text()
    for needle in ("SelfAttentionVO", "DeepVO", "classical VO (oracle scale)", "oracle scale", "custom lengths",
                   "0.2, 0.4 m", "Table 1 style", "Table 2 style", "Robustness"):
        assert needle in report, needle
    # checkpoint metadata reaches the report
    assert "preset tiny" in report and "epoch 3" in report and "input 64x64" in report


def test_metrics_agree_with_the_written_pose_files_and_the_dataset(tmp_path, tiny):
    data, ckpts = tiny
    out = tmp_path / "out"
    assert run_cli("--checkpoint", ckpts[1], "--data", data, "--out", out, "--window", 6, "--overlap", 2,
                   "--lengths", "0.2", "--segment-every", 1, "--baselines", "zero", "--no-plots") == 0
    doc = json.loads((out / "metrics.json").read_text())
    with midair.open_climate(data / "Synth" / "sunny") as climate:
        truth = climate.trajectory("trajectory_0000").kitti_poses()
    t = next(t for t in doc["trajectories"] if t["name"] == "Synth/sunny/trajectory_0000")
    gt = read_kitti_poses(out / t["groundtruth_files"]["kitti"], rate_hz=25.0)
    np.testing.assert_allclose(gt.as_matrices(), truth.as_matrices(), atol=1e-8)
    m = doc["estimators"]["DeepVO"]["trajectories"][t["name"]]
    est = read_kitti_matrices(out / m["pose_files"]["kitti"])
    np.testing.assert_allclose(est[0], np.eye(4), atol=1e-12)
    d = kitti_drift(gt.as_matrices(), est, lengths_m=(0.2,), step_frames=1, rate_hz=25.0)
    assert m["t_rel_percent"] == pytest.approx(d.t_rel_percent, rel=1e-6)
    assert m["ate_trans_m"] == pytest.approx(ate(gt.as_matrices(), est, align="se3").trans_rmse_m, rel=1e-6)
    assert doc["estimators"]["zero motion"]["trajectories"][t["name"]]["ate_align"] == "se3"  # one rule for all
    # ... and the report says how each ATE was aligned (the zero-motion centroid one, which evo cannot redo)
    assert doc["estimators"]["zero motion"]["trajectories"][t["name"]]["ate_alignment"] == "centroid"
    assert m["ate_alignment"] == "se3"
    report = (out / "report.md").read_text()
    assert "ATE of DeepVO: SE(3) Umeyama on positions (evo_ape --align) (2 trajectories)" in report
    assert "ATE of zero motion: centroids matched" in report and "evo cannot reproduce it" in report
    assert not (out / "plots").exists()
    # per-pair errors for models and baselines alike, from the same poses as the files
    pe = pair_errors(gt.as_matrices(), est).summary()
    for key in ("dir_err_median_deg", "dir_err_mean_deg", "rot_err_median_deg", "rot_err_mean_deg"):
        assert m["pairs"][key] == pytest.approx(pe[key], abs=1e-4), key
    assert m["pairs"]["num_pairs"] == len(gt) - 1
    zero = doc["estimators"]["zero motion"]
    zm = zero["trajectories"][t["name"]]["pairs"]
    assert zm["dir_err_median_deg"] is None and zm["num_pairs_without_direction"] == zm["num_pairs"] - (
        np.linalg.norm(np.diff(gt.positions_xyz, axis=0), axis=1) <= zm["min_step_m"]).sum()
    assert zm["rot_err_median_deg"] == pytest.approx(
        float(np.median(np.degrees(rotation_angles_rad(geo.relative_motions(gt.as_matrices())[:, :3, :3])))), abs=1e-6)
    pooled = doc["estimators"]["DeepVO"]["pairs"]
    assert pooled["num_pairs"] == sum(tr["num_frames"] - 1 for tr in doc["trajectories"])
    report = (out / "report.md").read_text()
    assert "pair dir err med / mean [deg]" in report and "DeepVO dir err med [deg]" in report
    row = next(line for line in report.splitlines() if line.startswith("| DeepVO | clean |"))
    assert f"{pooled['dir_err_median_deg']:.2f} / {pooled['dir_err_mean_deg']:.2f}" in row


def test_truncation_at_max_length(tmp_path, tiny):
    data, _ = tiny
    out = tmp_path / "out"
    assert run_cli("--data", data, "--out", out, "--max-length", 0.3, "--lengths", "0.1", "--baselines", "zero",
                   "--no-plots") == 0
    doc = json.loads((out / "metrics.json").read_text())
    for t in doc["trajectories"]:
        assert t["num_frames"] < t["num_frames_total"] and t["path_length_m"] <= 0.3
        assert len(read_kitti_matrices(out / t["groundtruth_files"]["kitti"])) == t["num_frames"]


def test_kitti_sequence_folder_with_calib(tmp_path, rng):
    seq = tmp_path / "kitti" / "07"
    n, w, h = 15, 96, 64
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, 2, 3] = np.arange(n) * 0.8
    T[:, 0, 3] = 0.05 * np.arange(n) ** 1.5
    tex = rng.integers(0, 255, (h, w * 3, 3), dtype=np.uint8)
    for i in range(n):
        write_color_jpeg(seq / "image_2" / f"{i:06d}.png", tex[:, 2 * i: 2 * i + w])
    write_kitti_poses(seq / "poses.txt", T)
    (seq / "times.txt").write_text("".join(f"{0.1 * i + 0.003 * (i % 2):.6e}\n" for i in range(n)))
    (seq / "calib.txt").write_text("P0: " + " ".join(["0"] * 12) + "\nP2: 70 0 48 0 0 70 32 0 0 0 1 0\n")
    out = tmp_path / "out"
    assert run_cli("--data", seq, "--out", out, "--lengths", "2,4", "--no-plots") == 0
    doc = json.loads((out / "metrics.json").read_text())
    (t,) = doc["trajectories"]
    assert t["rate_hz"] == 10.0 and t["intrinsics"] == "KITTI calib.txt (P2, OpenCV pixel centres)"
    tum = (out / doc["estimators"]["zero motion"]["trajectories"][t["name"]]["pose_files"]["tum"]).read_text()
    assert tum.splitlines()[1].startswith("0.103000000")  # times.txt timestamps
    assert doc["estimators"]["classical VO (oracle scale)"]["trajectories"][t["name"]]["extra"]["steps"]
    np.testing.assert_array_equal(read_kitti_calib_K(seq), [[70, 0, 48], [0, 70, 32], [0, 0, 1]])
    (seq / "calib.txt").write_text("P2: 1 2 3\n")
    with pytest.raises(FormatError):
        read_kitti_calib_K(seq)
    assert read_kitti_calib_K(tmp_path) is None


def test_kitti_without_calib_skips_classical_with_a_note(tmp_path, rng):
    seq = tmp_path / "seq"
    n = 6
    for i in range(n):
        write_color_jpeg(seq / "image_2" / f"{i:06d}.png", rng.integers(0, 255, (32, 48, 3), dtype=np.uint8))
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, 2, 3] = np.arange(n)
    write_kitti_poses(seq / "poses.txt", T)
    out = tmp_path / "out"
    assert run_cli("--data", seq, "--out", out, "--lengths", "2", "--no-plots") == 0
    doc = json.loads((out / "metrics.json").read_text())
    assert any("classical VO skipped" in note for note in doc["notes"])
    assert doc["estimators"]["classical VO (oracle scale)"]["trajectories"] == {}
    assert "classical VO skipped" in (out / "report.md").read_text()


def test_bad_inputs_fail_with_one_line(tmp_path, tiny, capsys):
    data, ckpts = tiny
    assert run_cli("--data", data, "--out", tmp_path / "o", "--baselines", "none") == 2
    assert "nothing to evaluate" in capsys.readouterr().err
    assert run_cli("--checkpoint", ckpts[0], "--data", data, "--out", tmp_path / "o", "--window", 5, "--overlap", 5) == 2
    assert "overlap" in capsys.readouterr().err
    assert run_cli("--checkpoint", ckpts[0], "--data", data, "--out", tmp_path / "o", "--corrupt", "fog=1") == 2
    assert "unknown name" in capsys.readouterr().err
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "precious.txt").write_text("keep me")
    assert run_cli("--data", data, "--out", busy, "--baselines", "zero") == 2
    assert "refusing" in capsys.readouterr().err and (busy / "precious.txt").read_text() == "keep me"
    assert run_cli("--data", tmp_path / "missing", "--out", tmp_path / "o2", "--baselines", "zero") == 2
    assert not (tmp_path / "o2").exists()
    with pytest.raises(SystemExit):
        run_cli("--data", data, "--out", tmp_path / "o3", "--baselines", "magic")


def test_rerunning_replaces_an_earlier_output(tmp_path, tiny):
    data, _ = tiny
    out = tmp_path / "out"
    assert run_cli("--data", data, "--out", out, "--baselines", "zero,classical", "--no-plots", "--lengths", "0.2") == 0
    assert run_cli("--data", data, "--out", out, "--baselines", "zero", "--no-plots", "--lengths", "0.2") == 0
    doc = json.loads((out / "metrics.json").read_text())
    assert list(doc["estimators"]) == ["zero motion"]
    # a file the user added is never deleted by a rerun, unless they say --overwrite
    (out / "notes.txt").write_text("mine")
    assert run_cli("--data", data, "--out", out, "--baselines", "zero", "--no-plots", "--lengths", "0.2") == 2
    assert (out / "notes.txt").read_text() == "mine"
    assert run_cli("--data", data, "--out", out, "--baselines", "zero", "--no-plots", "--lengths", "0.2",
                   "--overwrite") == 0
    assert not (out / "notes.txt").exists() and (out / "metrics.json").is_file()



def test_evaluate_reports_motion_diagnostics_per_model(tmp_path, tiny):
    """Static / reversed / stride-2 clips of 5 frames from both flights (20 and 12 frames: one clip each),
    every model beside the zero-motion and mean-motion predictors, in metrics.json and report.md."""
    data, ckpts = tiny
    out = tmp_path / "out"
    assert run_cli("--checkpoint", ckpts[0], "--checkpoint", ckpts[1], "--data", data, "--out", out, "--window", 4,
                   "--overlap", 1, "--lengths", "0.2", "--baselines", "none", "--no-plots", "--motion-clips", 5,
                   "--motion-clips-per-trajectory", 1) == 0
    doc = json.loads((out / "metrics.json").read_text())
    diag = doc["motion_diagnostics"]
    assert diag["settings"]["clip_frames"] == 5 and diag["settings"]["window_frames"] == 4
    # 20 frames: edge min(25, (20 - 9) // 2) = 5, start 5 + (6 - 5) // 2 = 5; 12 frames: edge 1, start 1
    assert diag["clips"] == [{"trajectory": "Synth/foggy/trajectory_2000", "start_frame": 1},
                             {"trajectory": "Synth/sunny/trajectory_0000", "start_frame": 5}]
    assert list(diag["estimators"]) == ["SelfAttentionVO", "DeepVO", "zero motion", "mean motion"]
    for fig in diag["estimators"].values():
        assert fig["num_clips"] == 2 and fig["num_pairs"] == 8
    assert diag["estimators"]["zero motion"]["stride2_ratio"] == 0.0
    assert diag["estimators"]["mean motion"]["static_fraction"] == pytest.approx(1.0)
    report = (out / "report.md").read_text()
    assert "## Motion diagnostics" in report and "### SelfAttentionVO" in report and "### DeepVO" in report
    assert report.count("| mean motion |") == 2
    assert run_cli("--data", data, "--out", tmp_path / "none", "--baselines", "zero", "--no-plots", "--lengths", "0.2",
                   "--motion-clips", "none") == 0
    assert "motion_diagnostics" not in json.loads((tmp_path / "none" / "metrics.json").read_text())


def test_simvo_metrics_rescores_evaluates_own_files_to_the_same_figures(tmp_path, tiny, capsys):
    """KITTI pose files carry no time: evaluate writes KITTI's times.txt beside them, so `simvo metrics`
    scores its KITTI files at their 25 Hz (default drift step one second of frames) as evaluate did,
    and the TUM files alike (it once defaulted KITTI files to 10 Hz: another step, another t_rel)."""
    from simvo.cli import main

    data, ckpts = tiny
    out = tmp_path / "out"
    assert run_cli("--checkpoint", ckpts[1], "--data", data, "--out", out, "--window", 6, "--overlap", 2,
                   "--lengths", "0.2,0.4", "--baselines", "none", "--no-plots") == 0
    doc = json.loads((out / "metrics.json").read_text())
    t = next(t for t in doc["trajectories"] if t["name"] == "Synth/sunny/trajectory_0000")
    m = doc["estimators"]["DeepVO"]["trajectories"][t["name"]]
    assert (out / t["groundtruth_files"]["kitti"]).with_name("times.txt").is_file()
    capsys.readouterr()
    for fmt in ("kitti", "tum"):
        assert main(["metrics", str(out / t["groundtruth_files"][fmt]), str(out / m["pose_files"][fmt]),
                     "--lengths", "0.2,0.4", "--json"]) == 0
        res = json.loads(capsys.readouterr().out)
        assert res["rate_hz"] == pytest.approx(25.0)
        assert res["t_rel_percent"] == pytest.approx(m["t_rel_percent"], rel=1e-6), fmt
