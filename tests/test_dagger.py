"""Closed-loop fine-tuning (simvo dagger): rounds fly the suite on the current model, record, fine-tune on the
recordings plus the training data, keep the best round, and resume without flying a finished round again."""

from __future__ import annotations

import json

import pytest

from simvo.cli import main as cli_main
from simvo.data.synthetic import write_textured_plane_climate
from simvo.errors import ConfigError
from simvo.io import midair
from simvo.training import TrainConfig, load_model, read_checkpoint, train

pytestmark = [pytest.mark.usefixtures("one_torch_thread"), pytest.mark.slow]


@pytest.fixture(scope="module")
def start(tmp_path_factory, tiny_preset):
    base = tmp_path_factory.mktemp("dagger")
    data, val = base / "data", base / "val"
    write_textured_plane_climate(data / "Kite_training" / "sunny", num_trajectories=2, num_frames=20, size_px=48, seed=7)
    write_textured_plane_climate(val / "Kite_training" / "sunny", num_trajectories=1, num_frames=20, size_px=48, seed=8)
    first = train(TrainConfig(data=data, val=val, out=base / "first", preset=str(tiny_preset), epochs=1, batch_size=3,
                              workers=0, progress=False, cache_dir=base / "cache"))
    # the user measures their checkpoint's per-pair noise once (the flight stack fuses with it)
    from simvo.jobs.calibrate_nav import main as calibrate

    assert calibrate(["--checkpoint", str(first.run_dir / "best.pt"), "--data", str(val)]) == 0
    return base, data, val, first.run_dir / "best.pt"


def test_one_round_flies_records_fine_tunes_and_resumes(start, monkeypatch):
    base, data, val, ckpt = start
    out = base / "run"
    argv = ["dagger", "--checkpoint", str(ckpt), "--data", str(data), "--val", str(val), "--out", str(out),
            "--rounds", "1", "--missions", "low_straight", "--seeds", "0", "--holdout-missions", "low_hover",
            "--holdout-seeds", "7", "--resolution", "32", "--epochs", "1", "--batch-size", "3", "--quiet"]
    assert cli_main(argv) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert [r["round"] for r in summary["rounds"]] == [0, 1]
    for k in (0, 1):
        suite = json.loads((out / f"round_{k}" / "suite" / "suite.json").read_text())
        assert suite["nav_source"] == "vo" and len(suite["flights"]) == 1 and (out / f"round_{k}" / "suite" / "suite.md").is_file()
        assert suite["checkpoint"] == summary["rounds"][k]["checkpoint"]
        # the held-out suite: its own missions and seeds, flown on the same model, never recorded
        held = json.loads((out / f"round_{k}" / "holdout" / "suite.json").read_text())
        assert [f["mission"] for f in held["flights"]] == ["low_hover"] and held["seeds"] == [7]
        assert held["checkpoint"] == suite["checkpoint"] and held["flights"][0]["recorded"] is None
        assert summary["rounds"][k]["holdout_runs"] == 1
        assert summary["rounds"][k]["holdout_final_true_error_m"] == held["flights"][0]["final_true_error_m"]
    # round 0's flight is a Mid-Air recording (one frame per env step and the start), and it trains round 1
    rec = out / "recordings" / "round_0"
    climates = midair.find_climates(rec)
    assert len(climates) == 1 and not (out / "recordings" / ".round_0.partial").exists()
    flight = json.loads((out / "round_0" / "suite" / "suite.json").read_text())["flights"][0]
    with midair.open_climate(climates[0]) as climate:
        frames = climate.trajectory(flight["recorded"].rsplit("/", 1)[-1]).num_frames
    assert flight["recorded"].startswith(str(rec)) and frames == flight["steps"] + 1
    tuned = read_checkpoint(out / "round_1" / "train" / "last.pt")
    names = tuned["data"]["train_sequences"]
    assert any(n.startswith("round_0/") for n in names) and any(n.startswith("data/") for n in names)
    assert tuned["normalization"] == read_checkpoint(ckpt)["normalization"]  # fine-tuning keeps the model's stats
    assert summary["rounds"][1]["checkpoint"] == str(out / "round_1" / "train" / "best.pt")
    best = summary["best_round"]
    model, meta = load_model(out / "best.pt")
    assert meta.epoch == read_checkpoint(summary["rounds"][best]["checkpoint"])["epoch"]
    md = (out / "summary.md").read_text()
    assert "| 0" in md and "| 1" in md and "(kept)" in md and "Held-out suite" in md
    # the kept round is the one the held-out flights rank first, not the training suite
    from simvo.jobs.dagger import RoundResult, _best

    ranked = _best([RoundResult(**{k: v for k, v in r.items() if not k.endswith("success_rate")})
                    for r in summary["rounds"]])
    assert ranked.round == best

    # rerun: nothing is flown or trained again; the same summary comes out
    import simvo.jobs.fly as fly

    def no_flights(*a, **k):
        raise AssertionError("a finished round was flown again")

    monkeypatch.setattr(fly, "fly_suite", no_flights)
    before = (out / "round_1" / "train" / "last.pt").stat().st_mtime_ns
    assert cli_main(argv) == 0
    assert (out / "round_1" / "train" / "last.pt").stat().st_mtime_ns == before
    again = json.loads((out / "summary.json").read_text())
    assert again["rounds"] == summary["rounds"]


def test_the_kept_round_is_chosen_on_the_held_out_flights():
    """Held-out success first; a round that fits its training flights better but flies the held-out ones
    worse is not kept; with every flight failed, the lower held-out final true error wins."""
    from simvo.jobs.dagger import RoundResult, _best

    def rnd(k, train_ok, held_ok, held_final_m):
        return RoundResult(round=k, checkpoint=f"m{k}", successes=train_ok, runs=6, nav_drift_frac=0.1,
                           final_true_error_m=5.0, recordings="r", holdout_successes=held_ok, holdout_runs=3,
                           holdout_final_true_error_m=held_final_m, holdout_nav_drift_frac=0.1)

    assert _best([rnd(0, 1, 1, 9.0), rnd(1, 6, 0, 2.0), rnd(2, 2, 2, 8.0)]).round == 2
    assert _best([rnd(0, 0, 0, 12.0), rnd(1, 3, 0, 7.5), rnd(2, 0, 0, 9.0)]).round == 1


def test_cli_held_out_defaults_are_the_jobs():
    import argparse

    from simvo.commands import dagger as cmd
    from simvo.jobs import dagger as job

    p = argparse.ArgumentParser()
    cmd.add_arguments(p)
    args = p.parse_args(["--data", "d", "--val", "v"])
    assert tuple(args.holdout_missions) == job.DEFAULT_HOLDOUT_MISSIONS
    assert tuple(args.holdout_seeds) == job.DEFAULT_HOLDOUT_SEEDS


def test_bad_options_are_one_clear_error(start, tmp_path):
    base, data, val, ckpt = start
    from simvo.jobs.dagger import DaggerConfig

    with pytest.raises(ConfigError, match="no such file"):
        DaggerConfig(checkpoint=tmp_path / "missing.pt", data=(data,), val=val, out=tmp_path / "o")
    with pytest.raises(ConfigError, match="--val .*no such folder"):
        DaggerConfig(checkpoint=ckpt, data=(data,), val=tmp_path / "nowhere", out=tmp_path / "o")
    with pytest.raises(ConfigError, match="rounds"):
        DaggerConfig(checkpoint=ckpt, data=(data,), val=val, out=tmp_path / "o", rounds=0)
    # the held-out suite must be held out: no mission or seed of the training suite
    with pytest.raises(ConfigError, match="--holdout-missions low_straight also in --missions"):
        DaggerConfig(checkpoint=ckpt, data=(data,), val=val, missions=("low_straight",),
                     holdout_missions=("low_straight",))
    with pytest.raises(ConfigError, match="--holdout-seeds 1 also in --seeds"):
        DaggerConfig(checkpoint=ckpt, data=(data,), val=val, seeds=(0, 1), holdout_seeds=(1, 5))
    with pytest.raises(ConfigError, match="'low_nowhere' is not in flights/missions"):
        DaggerConfig(checkpoint=ckpt, data=(data,), val=val, holdout_missions=("low_nowhere",))
    # by default the training suite is every mission but the held-out ones
    cfg = DaggerConfig(checkpoint=ckpt, data=(data,), val=val)
    assert "low_right_turn" not in cfg.missions and "low_left_turn" in cfg.missions and len(cfg.missions) == 7
    # recordings without the suite that made them are not replaced (nor flown over)
    from simvo.jobs.dagger import run_dagger

    theirs = tmp_path / "o" / "recordings" / "round_0"
    theirs.mkdir(parents=True)
    (theirs / "keep.txt").write_text("not simvo's")
    with pytest.raises(ConfigError, match="does not carry simvo.s dagger-run marker"):
        run_dagger(DaggerConfig(checkpoint=ckpt, data=(data,), val=val, out=tmp_path / "o", progress=False))
    assert (theirs / "keep.txt").read_text() == "not simvo's"
