"""Per-motion breakdown of VO errors (issue 14: which motions fail): the numpy scoring, and the labels of a
rendered motion flight, planned again from its recorded spec and seed."""

from __future__ import annotations

import numpy as np
import pytest

from simvo import geometry as geo
from simvo.metrics.motion_breakdown import breakdown_table, motion_breakdown, pair_motions, pool


def _poses(steps):
    T = [np.eye(4)]
    for t, r in steps:
        T.append(T[-1] @ geo.se3_from_rt(geo.so3_exp(np.asarray(r, float)), np.asarray(t, float)))
    return np.array(T)


def test_pair_motions_and_per_label_figures():
    steps = [((0, 0, 0.1), (0, 0, 0))] * 4 + [((0, 0, 0), (0, 0.05, 0))] * 3
    true6 = pair_motions(_poses(steps))
    np.testing.assert_allclose(true6[:4, :3], [[0, 0, 0.1]] * 4, atol=1e-12)
    np.testing.assert_allclose(true6[4:, 3:], [[0, 0.05, 0]] * 3, atol=1e-12)
    pred6 = true6.copy()
    pred6[:4, 2] *= 0.5  # half the forward motion
    pred6[4:, 0] = 0.02  # sideways drift while yawing in place
    labels = ["forward"] * 4 + ["yaw"] * 3
    rows = motion_breakdown(true6, pred6, labels)
    assert list(rows) == ["forward", "yaw", "all"] and rows["all"]["pairs"] == 7
    f, y = rows["forward"], rows["yaw"]
    assert f["true_trans_m"] == pytest.approx(0.1) and f["pred_trans_m"] == pytest.approx(0.05)
    assert f["trans_rmse_m"][2] == pytest.approx(0.05) and f["trans_corr"][2] == pytest.approx(1.0)
    assert f["trans_corr"][0] is None  # nothing sideways in either
    assert y["true_trans_m"] == pytest.approx(0.0, abs=1e-12) and y["pred_trans_m"] == pytest.approx(0.02)
    assert y["rot_corr"][1] == pytest.approx(1.0) and y["rot_rmse_deg"][1] == pytest.approx(0.0, abs=1e-9)
    assert "| yaw | 3 | 0.000 | 0.020 |" in breakdown_table(rows)
    skipped = motion_breakdown(true6, pred6, [None] * 4 + labels[4:])
    assert list(skipped) == ["yaw", "all"] and skipped["all"]["pairs"] == 3
    a, b, ls = pool([(true6, pred6, labels), (true6, pred6, labels)])
    assert a.shape == (14, 6) and len(ls) == 14
    with pytest.raises(ValueError):
        motion_breakdown(true6, pred6[:3], labels)


@pytest.mark.slow
def test_labels_of_a_rendered_motion_flight_match_its_motion(tmp_path):
    """A ci_motion flight rendered by generate: pairs labelled hover, yaw or rest barely translate, the legs
    do, and yaw in place is where the rotation is."""
    from simvo.io import midair
    from simvo.jobs.generate import generate, plan_jobs
    from simvo.jobs.motion_breakdown import primitive_labels

    jobs = plan_jobs(scene="ci_small", flights=["ci_motion"], climates=["sunny"], count=1, seed=1300,
                     resolution_px=16, views=["color_left"], out_root=tmp_path)
    assert generate(jobs, show_progress=False)[0].status == "written"
    climate = midair.find_climates(tmp_path)[0]
    with midair.open_climate(climate) as c:
        traj = c.trajectories()[0]
        T = traj.kitti_poses("color_left").as_matrices()
        name = traj.name
    labels = primitive_labels(climate, name, len(T))
    assert len(labels) == len(T) - 1
    rows = motion_breakdown(pair_motions(T), pair_motions(T), labels)
    legs = [k for k in ("forward", "backward", "sideways", "turn") if k in rows]
    still = [k for k in ("hover", "yaw", "rest") if k in rows]
    assert legs and still
    for k in still:
        assert rows[k]["true_trans_m"] < 0.01, (k, rows[k]["true_trans_m"])
    for k in legs:
        assert rows[k]["true_trans_m"] > 0.03, (k, rows[k]["true_trans_m"])
    assert primitive_labels(climate, "trajectory_9999", len(T)) is None  # nothing recorded for it

    # the command over an evaluation folder: an estimator equal to the truth, one that reports standstill
    import json

    from simvo.io.poses import write_kitti_poses
    from simvo.jobs.motion_breakdown import main

    slug = f"{climate.relative_to(tmp_path).as_posix()}/{name}".replace("/", "_")
    poses = tmp_path / "eval" / "poses" / slug
    poses.mkdir(parents=True)
    write_kitti_poses(poses / "groundtruth.kitti.txt", T)
    write_kitti_poses(poses / "Exact.kitti.txt", T)
    write_kitti_poses(poses / "Still.kitti.txt", np.repeat(T[:1], len(T), axis=0))
    out = tmp_path / "breakdown.json"
    assert main([str(tmp_path / "eval"), str(tmp_path), "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["trajectories"] == [f"{climate.relative_to(tmp_path).as_posix()}/{name}"]
    exact, still = doc["estimators"]["Exact"]["all"], doc["estimators"]["Still"]["all"]
    assert exact["pairs"] == len(T) - 1 and max(exact["trans_rmse_m"]) < 1e-6
    assert exact["trans_corr"][2] == pytest.approx(1.0, abs=1e-6)
    assert still["pred_trans_m"] == 0.0 and still["trans_corr"] == [None, None, None]
    assert main([str(tmp_path / "eval"), str(tmp_path / "eval")]) == 2  # no motion flights there: one line
