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
            "--rounds", "1", "--missions", "low_straight", "--seeds", "0", "--resolution", "32", "--epochs", "1",
            "--batch-size", "3", "--quiet"]
    assert cli_main(argv) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert [r["round"] for r in summary["rounds"]] == [0, 1]
    for k in (0, 1):
        suite = json.loads((out / f"round_{k}" / "suite" / "suite.json").read_text())
        assert suite["nav_source"] == "vo" and len(suite["flights"]) == 1 and (out / f"round_{k}" / "suite" / "suite.md").is_file()
        assert suite["checkpoint"] == summary["rounds"][k]["checkpoint"]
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
    assert "| 0" in md and "| 1" in md and "(kept)" in md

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


def test_bad_options_are_one_clear_error(start, tmp_path):
    base, data, val, ckpt = start
    from simvo.jobs.dagger import DaggerConfig

    with pytest.raises(ConfigError, match="no such file"):
        DaggerConfig(checkpoint=tmp_path / "missing.pt", data=(data,), val=val, out=tmp_path / "o")
    with pytest.raises(ConfigError, match="--val .*no such folder"):
        DaggerConfig(checkpoint=ckpt, data=(data,), val=tmp_path / "nowhere", out=tmp_path / "o")
    with pytest.raises(ConfigError, match="rounds"):
        DaggerConfig(checkpoint=ckpt, data=(data,), val=val, out=tmp_path / "o", rounds=0)
    # recordings without the suite that made them are not replaced (nor flown over)
    from simvo.jobs.dagger import run_dagger

    theirs = tmp_path / "o" / "recordings" / "round_0"
    theirs.mkdir(parents=True)
    (theirs / "keep.txt").write_text("not simvo's")
    with pytest.raises(ConfigError, match="does not carry simvo.s dagger-run marker"):
        run_dagger(DaggerConfig(checkpoint=ckpt, data=(data,), val=val, out=tmp_path / "o", progress=False))
    assert (theirs / "keep.txt").read_text() == "not simvo's"
