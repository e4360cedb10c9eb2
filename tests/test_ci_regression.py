"""CI regression: the committed small checkpoints on freshly rendered CI test flights.

Renders the test split of model/ci/recipe.yaml from its fixed seeds, evaluates
model/ci/{selfattention,deepvo}_small.pt and compares with model/ci/goldens.json
(update on purpose with ``simvo regression --update``).
"""

from __future__ import annotations

import json
import math

import pytest

from simvo.jobs import regression

#: renders the CI test flights and evaluates both checkpoints (about 20 s): the full suite only
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    return regression.render_test_flights(tmp_path_factory.mktemp("ci_data"))


@pytest.fixture(scope="module")
def evaluation(rendered, tmp_path_factory):
    return regression.evaluate_checkpoints(rendered, tmp_path_factory.mktemp("ci_eval") / "eval")


@pytest.fixture(scope="module")
def measured(rendered, evaluation):
    return regression.measure(rendered, None, evaluation)


@pytest.fixture(scope="module")
def goldens():
    return json.loads(regression.GOLDENS.read_text())


def test_test_flights_are_the_recorded_ones(rendered, goldens):
    """The physics of the test flights is deterministic: the ground truth matches the goldens' checksum."""
    assert regression.groundtruth_checksums(rendered) == goldens["groundtruth_checksums"]


def test_metrics_within_goldens(measured, goldens):
    assert regression.compare(measured, goldens) == []


def test_selfattention_beats_deepvo_and_zero_motion(measured):
    """SelfAttentionVO: lower KITTI drift (t_rel, r_rel: the paper's headline figures) than DeepVO,
    and lower everything than zero motion. ATE is not compared with DeepVO: on these 38 m flights
    after SE(3) alignment the mean-motion predictor that DeepVO is (model card) can score close to a
    model that reads motion (2.28 m to the flow-pretrained SelfAttentionVO's 1.91 m; the checkpoint
    before it scored 2.38 m, above DeepVO)."""
    sa, dv, zero = measured["SelfAttentionVO"], measured["DeepVO"], measured["zero motion"]
    for m in ("t_rel_percent", "r_rel_deg_per_100m"):
        assert sa[m] < dv[m], (m, sa[m], dv[m])
    for m in ("t_rel_percent", "r_rel_deg_per_100m", "ate_trans_m"):
        assert sa[m] < zero[m], (m, sa[m], zero[m])


def test_compare_flags_a_regression(goldens):
    worse = json.loads(json.dumps(goldens["metrics"]))
    worse["DeepVO"]["t_rel_percent"] = goldens["metrics"]["DeepVO"]["t_rel_percent"] * 1.5 + 1.0
    problems = regression.compare(worse, goldens)
    assert len(problems) == 1 and "DeepVO t_rel_percent" in problems[0] and "regressed" in problems[0]


def test_compare_is_two_sided_and_exact_for_ground_truth_rows(goldens):
    """A figure that falls past the tolerance is reported too; zero motion (ground truth only) must match
    to round-off, while a model row passes a change inside its tolerance."""
    g = goldens["metrics"]
    better = json.loads(json.dumps(g))
    better["SelfAttentionVO"]["ate_trans_m"] = g["SelfAttentionVO"]["ate_trans_m"] * 0.5 - 0.2
    problems = regression.compare(better, goldens)
    assert len(problems) == 1 and "improved past" in problems[0] and "--update" in problems[0]
    nudged = json.loads(json.dumps(g))
    nudged["DeepVO"]["t_rel_percent"] = g["DeepVO"]["t_rel_percent"] * 1.01
    nudged["zero motion"]["ate_trans_m"] = g["zero motion"]["ate_trans_m"] * (1 + 1e-4)
    problems = regression.compare(nudged, goldens)
    assert len(problems) == 1 and problems[0].startswith("zero motion ate_trans_m") and "differs" in problems[0]
    nan = json.loads(json.dumps(g))
    nan["DeepVO"]["t_rel_percent"] = float("nan")
    nan["zero motion"]["r_rel_deg_per_100m"] = float("nan")
    assert len(regression.compare(nan, goldens)) == 2  # NaN passes no comparison, so it is reported


def test_motion_diagnostics_within_goldens(evaluation, goldens):
    """The models' static fraction, reversed correlation and stride-2 ratio stay where the goldens hold them
    (either way: a model that starts reading motion shows up as a change to take on purpose)."""
    assert regression.compare_motion(regression.motion_figures(evaluation), goldens) == []


def test_motion_diagnostics_are_reported_beside_the_reference_predictors(evaluation):
    """Issue 14's figures for both checkpoints, zero motion and mean motion (the committed checkpoints
    replay their prior and miss every target, model/ci/README.md). The reference predictors' figures are
    exact: the mean-motion predictor predicts the same motion on static clips as on moving ones."""
    motion = regression.motion_figures(evaluation)
    assert list(motion) == ["SelfAttentionVO", "DeepVO", "zero motion", "mean motion"]
    assert evaluation["motion_diagnostics"]["estimators"]["zero motion"]["num_clips"] == 12
    for name, fig in motion.items():
        assert set(fig) == set(regression.MOTION_FIGURES), name
    for name in ("SelfAttentionVO", "DeepVO"):
        assert all(v is not None and math.isfinite(v) for v in motion[name].values()), (name, motion[name])
    assert motion["zero motion"]["static_fraction"] is None and motion["zero motion"]["stride2_ratio"] == 0.0
    assert motion["mean motion"]["static_fraction"] == pytest.approx(1.0, abs=1e-12)
    # the test flights fly forward, so reversed clips fly backward and the mean motion points the wrong way
    assert motion["mean motion"]["reversed_true_forward_m"] < 0 < motion["mean motion"]["reversed_pred_forward_m"]
    assert motion["mean motion"]["reversed_corr_translation"] < 0
    # the mean-motion predictor predicts its one motion on every clip: its stride-2 figure is that motion's length
    mm = motion["mean motion"]
    assert mm["stride2_pred_trans_m"] == pytest.approx(mm["moving_pred_trans_m"], rel=1e-12)
    assert mm["stride2_ratio"] == pytest.approx(mm["moving_pred_trans_m"] / mm["moving_true_trans_m"], rel=1e-12)
    assert "| mean motion |" in regression.motion_report(motion)


def test_compare_motion_gates_each_model_either_way(goldens):
    """The models' static fraction, reversed correlation and stride-2 ratio must stay within their tolerance
    of the goldens, either way; a missing golden is reported."""
    gold = goldens["motion_diagnostics"]["figures"]
    assert regression.compare_motion(gold, goldens) == []
    moved = json.loads(json.dumps(gold))
    g = gold["SelfAttentionVO"]["static_fraction"]
    moved["SelfAttentionVO"]["static_fraction"] = g + abs(g) * regression.MOTION_TOLERANCE_REL + \
        regression.MOTION_TOLERANCE_ABS + 0.01
    moved["DeepVO"]["stride2_ratio"] = gold["DeepVO"]["stride2_ratio"] - 0.5
    problems = regression.compare_motion(moved, goldens)
    assert len(problems) == 2 and problems[0].startswith("SelfAttentionVO static_fraction")
    assert problems[1].startswith("DeepVO stride2_ratio")
    nudged = json.loads(json.dumps(gold))
    nudged["DeepVO"]["reversed_corr_translation"] += 0.02
    assert regression.compare_motion(nudged, goldens) == []
    assert "no motion-diagnostic goldens" in regression.compare_motion(gold, {"metrics": {}})[0]


def test_motion_targets_name_each_miss():
    ok = {"static_fraction": 0.05, "reversed_corr_translation": 0.9, "stride2_ratio": 1.9}
    assert regression.motion_target_misses(ok) == []
    prior = {"static_fraction": 1.0, "reversed_corr_translation": -0.97, "stride2_ratio": 0.92}
    misses = regression.motion_target_misses(prior)
    assert [m.split(" ")[0] for m in misses] == ["static_fraction", "reversed_corr_translation", "stride2_ratio"]
    assert "target in 1.6-2.4" in misses[2]
    assert len(regression.motion_target_misses({**ok, "stride2_ratio": None})) == 1
