"""`simvo study`: runs per model and seed, resumable; epochs to best and test metrics tabled."""

from __future__ import annotations

import json

import pytest

from simvo.cli import main as cli_main
from simvo.data.synthetic import write_textured_plane_climate
from simvo.errors import ConfigError
from simvo.jobs.study import StudyConfig, read_log, run_state

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def dirs(tmp_path_factory, tiny_preset):
    base = tmp_path_factory.mktemp("study")
    for split, seed, n in (("train", 1, 2), ("val", 2, 1), ("test", 3, 1)):
        write_textured_plane_climate(base / split / "Kite_training" / "sunny", num_trajectories=n, num_frames=20,
                                     size_px=48, seed=seed)
    (base / "tiny.yaml").write_text(tiny_preset.read_text())
    return base


def _args(base, out, *extra):
    return ["study", "--data", str(base / "train"), "--val", str(base / "val"), "--test", str(base / "test"),
            "--out", str(base / out), "--preset", str(base / "tiny.yaml"), "--seeds", "0,1", "--epochs", "2",
            "--patience", "15", "--lengths", "0.2,0.4", *extra]


@pytest.mark.slow
def test_study_trains_every_run_then_tables_them(dirs):
    assert cli_main(_args(dirs, "s")) == 0
    doc = json.loads((dirs / "s" / "study.json").read_text())
    assert [(r["model"], r["seed"]) for r in doc["runs"]] == [("selfattention", 0), ("selfattention", 1),
                                                               ("deepvo", 0), ("deepvo", 1)]
    for r in doc["runs"]:
        rows = read_log(dirs / "s" / r["run"] / "log.csv")
        assert r["state"] == "epoch cap" and r["censored"] and r["epochs_run"] == 2
        assert r["best_epoch"] == min(rows, key=lambda x: (x["val_loss"], x["epoch"]))["epoch"]
        assert r["t_rel_percent"] > 0 and r["ate_trans_m"] >= 0
    sa = doc["models"]["SelfAttentionVO"]
    bests = [r["best_epoch"] for r in doc["runs"] if r["model"] == "selfattention"]
    assert sa["runs"] == 2 and sa["censored_runs"] == 2 and sa["best_epoch"][0] == pytest.approx(sum(bests) / 2)
    assert doc["zero_motion"]["t_rel_percent"] > 0
    md = (dirs / "s" / "study.md").read_text()
    assert "at the 2-epoch cap" in md and "zero motion" in md and (dirs / "s" / "study_loss.png").stat().st_size > 0
    # finished runs are skipped: a second call trains nothing and gives the same table
    before = {r["run"]: (dirs / "s" / r["run"] / "last.pt").stat().st_mtime_ns for r in doc["runs"]}
    assert cli_main(_args(dirs, "s")) == 0
    assert {r: (dirs / "s" / r / "last.pt").stat().st_mtime_ns for r in before} == before


def test_run_states_and_bad_config(dirs, tmp_path):
    row = {"epoch": 3, "epochs_without_improvement": 0}
    assert run_state([], 10, 5) == "missing"
    assert run_state([row], 10, 5) == "unfinished" and run_state([row], 3, 5) == "epoch cap"
    assert run_state([{**row, "epochs_without_improvement": 5}], 10, 5) == "early-stopped"
    with pytest.raises(ConfigError, match="--models"):
        StudyConfig(data=dirs / "train", val=dirs / "val", test=None, out=tmp_path, models=("resnet",))
    with pytest.raises(ConfigError, match="does not exist"):
        StudyConfig(data=tmp_path / "nope", val=dirs / "val", test=None, out=tmp_path)
    assert cli_main(["study", "--data", str(dirs / "train"), "--val", str(dirs / "val"), "--out",
                     str(tmp_path / "empty"), "--summary-only"]) == 2  # no runs there: one clear error
