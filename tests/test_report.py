"""Report writer: metrics summaries, tables, figures, pose files, rerun recording, report.md."""

import json

import numpy as np
import pytest

from simvo import geometry as geo
from simvo.jobs.evaluate import summarize_estimator, trajectory_metrics
from simvo.io.images import write_color_jpeg
from simvo.io.poses import read_kitti_poses, read_tum_trajectory
from simvo.metrics import kitti_drift
from simvo.report.outputs import write_overall_outputs, write_trajectory_outputs
from simvo.report.rerun_log import write_rerun_recording
from simvo.report.tables import per_length_table, per_trajectory_table, summary_table
from simvo.trajectory import Trajectory

LENGTHS = (5.0, 10.0, 20.0)


def flight(rng, n, noise=0.0):
    rel6 = np.concatenate([rng.normal(0, 0.01, (n - 1, 3)), rng.normal([0, 0, 0.5], 0.05, (n - 1, 3))], axis=1)
    rel6 += rng.normal(0, noise, rel6.shape)
    return Trajectory.from_relative(geo.pose6_yxz_to_se3(rel6), np.arange(n) / 25.0)


def make_doc(rng, n_traj=2, n=60):
    gts = {f"Env/sunny/trajectory_{i:04d}": flight(rng, n) for i in range(n_traj)}
    ests = {"SelfAttentionVO": {}, "SelfAttentionVO [holes=0.5]": {}, "zero motion": {}}
    for name, gt in gts.items():
        T = gt.as_matrices()
        noisy = Trajectory.from_relative(gt.relative_motions() @ geo.pose6_yxz_to_se3(rng.normal(0, 0.003, (n - 1, 6))),
                                         gt.timestamps_s)
        ests["SelfAttentionVO"][name] = noisy
        ests["SelfAttentionVO [holes=0.5]"][name] = flight(rng, n)
        ests["zero motion"][name] = Trajectory.from_matrices(np.broadcast_to(np.eye(4), T.shape), gt.timestamps_s)
    kinds = {"SelfAttentionVO": ("model", None), "SelfAttentionVO [holes=0.5]": ("model-corrupted", "holes=0.5"),
             "zero motion": ("baseline-zero", None)}
    doc = {"format": "simvo-evaluation", "version": 1,
           "settings": {"data": "synthetic", "window_frames": 30, "overlap_frames": 15, "max_length_m": 1000.0,
                        "lengths_m": list(LENGTHS), "step_frames": None, "align": "se3", "rpe_delta_frames": 1,
                        "corruptions": [{"spec": "holes=0.5", "description": "holes in 50 % of frames"}], "seed": 0},
           "notes": [], "trajectories": [], "estimators": {}}
    for name, (kind, corr) in kinds.items():
        doc["estimators"][name] = {"kind": kind, "slug": name.replace(" ", "_").replace("[", "").replace("]", ""),
                                   "base_name": "SelfAttentionVO" if kind.startswith("model") else None,
                                   "corruption": corr, "description": "test", "trajectories": {}}
    for k, (name, gt) in enumerate(gts.items()):
        doc["trajectories"].append({"name": name, "slug": f"traj{k}", "num_frames": n, "num_frames_total": n,
                                    "rate_hz": 25.0, "path_length_m": float(gt.path_lengths_m()[-1]), "step_frames": 25})
        for est_name in ests:
            doc["estimators"][est_name]["trajectories"][name] = trajectory_metrics(
                gt.as_matrices(), ests[est_name][name].as_matrices(), rate_hz=25.0, lengths_m=LENGTHS)
    for est in doc["estimators"].values():
        est["mean"], est["per_length"], est["pooled"] = summarize_estimator(est["trajectories"], LENGTHS)
    return doc, gts, ests


def test_trajectory_metrics_match_the_metric_functions(rng):
    gt = flight(rng, 80)
    est = flight(rng, 80, noise=0.002)
    m = trajectory_metrics(gt.as_matrices(), est.as_matrices(), rate_hz=25.0, lengths_m=LENGTHS)
    d = kitti_drift(gt.as_matrices(), est.as_matrices(), lengths_m=LENGTHS, rate_hz=25.0)
    assert m["t_rel_percent"] == pytest.approx(d.t_rel_percent, rel=1e-12)
    assert m["num_segments"] == len(d.segments) and m["step_frames"] == 25
    assert m["per_length"]["10"]["num_segments"] == d.per_length[10.0].num_segments
    assert m["ate_align"] == "se3" and m["rpe"]["num_pairs"] == 79
    # zero motion: SE(3)-aligned like every estimate (constant positions: matched centroids), so its ATE
    # is the truth's spread about its centroid
    zero = trajectory_metrics(gt.as_matrices(), np.broadcast_to(np.eye(4), (80, 4, 4)), rate_hz=25.0, lengths_m=LENGTHS)
    assert zero["ate_align"] == "se3"
    # ... and the report says how each was aligned: the zero-motion one by its centroid, which evo cannot redo
    assert m["ate_alignment"] == "se3" and zero["ate_alignment"] == "centroid"
    from simvo.report.report_md import _ate_alignment_lines

    doc = {"estimators": {"model": {"trajectories": {"t0": m}}, "zero motion": {"trajectories": {"t0": zero}}}}
    lines = _ate_alignment_lines(doc)
    assert lines[0] == "  - ATE of model: SE(3) Umeyama on positions (evo_ape --align) (1 trajectories)"
    assert "ATE of zero motion: centroids matched" in lines[1] and "evo cannot reproduce it" in lines[1]
    p = gt.positions_xyz
    np.testing.assert_allclose(zero["ate_trans_m"], np.sqrt(np.mean(np.sum((p - p.mean(0)) ** 2, 1))), rtol=1e-12)
    # shorter than every length: no drift figure, but ATE/RPE still there
    short = trajectory_metrics(gt.as_matrices()[:5], est.as_matrices()[:5], rate_hz=25.0, lengths_m=(100.0,))
    assert short["t_rel_percent"] is None and short["per_length"]["100"] is None and short["ate_trans_m"] is not None


def test_summary_means_and_pooling(rng):
    per_traj = {
        "a": {"t_rel_percent": 10.0, "r_rel_deg_per_100m": 1.0, "ate_trans_m": 2.0, "ate_rot_deg": 3.0,
              "rpe": {"trans_rmse_m": 0.1, "rot_rmse_deg": 0.2},
              "per_length": {"5": {"num_segments": 3, "t_rel_percent": 10.0, "r_rel_deg_per_100m": 1.0}, "10": None}},
        "b": {"t_rel_percent": 30.0, "r_rel_deg_per_100m": 5.0, "ate_trans_m": 4.0, "ate_rot_deg": 5.0,
              "rpe": {"trans_rmse_m": 0.3, "rot_rmse_deg": 0.4},
              "per_length": {"5": {"num_segments": 1, "t_rel_percent": 30.0, "r_rel_deg_per_100m": 5.0},
                             "10": {"num_segments": 2, "t_rel_percent": 40.0, "r_rel_deg_per_100m": 2.0}}},
        "c": {"t_rel_percent": None, "r_rel_deg_per_100m": None, "ate_trans_m": 6.0, "ate_rot_deg": 1.0,
              "rpe": {"trans_rmse_m": None, "rot_rmse_deg": None}, "per_length": {"5": None, "10": None}},
    }
    mean, per_length, pooled = summarize_estimator(per_traj, (5.0, 10.0, 20.0))
    assert mean["t_rel_percent"] == 20.0 and mean["ate_trans_m"] == 4.0 and mean["rpe_trans_m"] == pytest.approx(0.2)
    assert mean["num_trajectories"] == 3 and mean["num_trajectories_with_drift"] == 2
    assert per_length["5"] == {"num_segments": 4, "t_rel_percent": 15.0, "r_rel_deg_per_100m": 2.0}
    assert per_length["10"]["t_rel_percent"] == 40.0 and per_length["20"] is None
    assert pooled["num_segments"] == 6
    assert pooled["t_rel_percent"] == pytest.approx((3 * 10 + 30 + 2 * 40) / 6)


def test_tables_show_the_numbers(rng):
    doc, gts, _ = make_doc(rng)
    t1 = per_length_table(doc)
    assert "SelfAttentionVO t_rel [%]" in t1 and "[holes=0.5]" not in t1  # corrupted rows live in the summary
    first = doc["estimators"]["SelfAttentionVO"]["per_length"]["5"]
    assert f"| 5 | {first['t_rel_percent']:.2f} | {first['r_rel_deg_per_100m']:.2f} |" in t1
    t2 = per_trajectory_table(doc)
    assert t2.count("\n") == 2 + len(gts) + 1 and "**mean**" in t2
    m = doc["estimators"]["zero motion"]["trajectories"]["Env/sunny/trajectory_0001"]
    # zero motion has no translation: no direction error ("-")
    assert f"{m['t_rel_percent']:.2f} | - | {m['r_rel_deg_per_100m']:.2f} | {m['ate_trans_m']:.3f}" in t2
    sa = doc["estimators"]["SelfAttentionVO"]["trajectories"]["Env/sunny/trajectory_0001"]
    assert f"{sa['t_rel_percent']:.2f} | {sa['pairs']['dir_err_median_deg']:.2f} |" in t2
    summary = summary_table(doc)
    assert "| SelfAttentionVO | holes=0.5 |" in summary and "| SelfAttentionVO | clean |" in summary


def test_report_writer_produces_every_file(tmp_path, rng):
    doc, gts, ests = make_doc(rng, n_traj=2, n=40)
    images = []
    for i in range(40):
        images.append(write_color_jpeg(tmp_path / "img" / f"{i:06d}.JPEG", rng.integers(0, 255, (48, 48, 3), dtype=np.uint8)))
    out = tmp_path / "out"
    figures = {}
    for entry in doc["trajectories"]:
        name = entry["name"]
        figs, files = write_trajectory_outputs(out, entry, gts[name], {n: ests[n][name] for n in ests}, doc["estimators"],
                                               lengths_m=LENGTHS, rerun=True, image_paths=images,
                                               K=geo.intrinsics_from_fov(48, 48, 90.0))
        figures[name] = figs
        assert set(files) == {"groundtruth", *ests}
        for est_name, rel in files.items():
            kitti, tum = read_kitti_poses(out / rel["kitti"], rate_hz=25.0), read_tum_trajectory(out / rel["tum"])
            ref = gts[name] if est_name == "groundtruth" else ests[est_name][name]
            np.testing.assert_allclose(kitti.as_matrices(), ref.as_matrices(), atol=1e-8)
            np.testing.assert_allclose(tum.timestamps_s, ref.timestamps_s, atol=1e-9)
            np.testing.assert_allclose(tum.positions_xyz, ref.positions_xyz, rtol=1e-8, atol=1e-9)
        for key in ("top", "side", "drift", "error"):
            assert (out / figs[key]).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        rrd = (out / "rerun" / f"{entry['slug']}.rrd").read_bytes()
        assert rrd[:4] == b"RRF2" and b"world/groundtruth" in rrd and b"SelfAttentionVO" in rrd
    write_overall_outputs(out, doc, figures)
    assert (out / "plots" / "drift_per_length.png").read_bytes()[:4] == b"\x89PNG"
    assert json.loads((out / "metrics.json").read_text()) == json.loads(json.dumps(doc))
    report = (out / "report.md").read_text()
    for needle in ("Table 1 style", "Table 2 style", "Summary", "Robustness", "custom lengths", "5, 10, 20 m",
                   "plots/drift_per_length.png", "zero motion"):
        assert needle in report, needle
    for entry in doc["trajectories"]:
        for key in ("top", "side", "drift", "error"):
            assert f"]({figures[entry['name']][key]})" in report
    # nothing left behind by the atomic writes
    assert not [p for p in out.rglob("*") if ".tmp" in p.name]


def test_kitti_lengths_are_named_as_such(tmp_path, rng):
    doc, gts, _ = make_doc(rng, n_traj=1, n=30)
    doc["settings"]["lengths_m"] = [100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0]
    for est in doc["estimators"].values():
        est["mean"], est["per_length"], est["pooled"] = summarize_estimator(est["trajectories"], doc["settings"]["lengths_m"])
    write_overall_outputs(tmp_path, doc, {}, plots=False)
    report = (tmp_path / "report.md").read_text()
    assert "the KITTI devkit's lengths" in report and "custom lengths" not in report


def test_rerun_recording_without_images(tmp_path, rng):
    gt = flight(rng, 10)
    path = write_rerun_recording(tmp_path / "a.rrd", gt, {"DeepVO": gt})
    data = path.read_bytes()
    assert data[:4] == b"RRF2" and b"DeepVO" in data
