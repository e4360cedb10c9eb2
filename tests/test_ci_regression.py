"""CI regression: the committed small checkpoints on freshly rendered CI test flights.

Renders the test split of model/ci/recipe.yaml from its fixed seeds, evaluates
model/ci/{selfattention,deepvo}_small.pt and compares with model/ci/goldens.json
(update on purpose with ``python -m simvo.regression --update``).
"""

from __future__ import annotations

import json

import pytest

from simvo import regression


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    return regression.render_test_flights(tmp_path_factory.mktemp("ci_data"))


@pytest.fixture(scope="module")
def measured(rendered, tmp_path_factory):
    return regression.measure(rendered, tmp_path_factory.mktemp("ci_eval") / "eval")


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
    after SE(3) alignment DeepVO, which has learned little beyond the mean motion (model card),
    scores 2.28 m to SelfAttentionVO's 2.38 m."""
    sa, dv, zero = measured["SelfAttentionVO"], measured["DeepVO"], measured["zero motion"]
    for m in ("t_rel_percent", "r_rel_deg_per_100m"):
        assert sa[m] < dv[m], (m, sa[m], dv[m])
    for m in ("t_rel_percent", "r_rel_deg_per_100m", "ate_trans_m"):
        assert sa[m] < zero[m], (m, sa[m], zero[m])


def test_compare_flags_a_regression(goldens):
    worse = json.loads(json.dumps(goldens["metrics"]))
    worse["DeepVO"]["t_rel_percent"] = goldens["metrics"]["DeepVO"]["t_rel_percent"] * 1.5 + 1.0
    problems = regression.compare(worse, goldens)
    assert len(problems) == 1 and "DeepVO t_rel_percent" in problems[0]
