"""Training: outputs, checkpoints, exact resume, fine-tuning from public weights, early stopping, DDP."""

from __future__ import annotations

import csv
import os
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from simvo.cli import main as cli_main
from simvo.data.synthetic import write_textured_plane_climate
from simvo.errors import ConfigError
from simvo.training import TrainConfig, load_model, read_checkpoint, train

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def setup(tmp_path_factory, tiny_preset):
    base = tmp_path_factory.mktemp("train")
    data = base / "data"
    write_textured_plane_climate(data / "Kite_training" / "sunny", num_trajectories=3, num_frames=20, size_px=48, seed=7)
    return data, tiny_preset, base


def _cfg(setup, out, **kw):
    data, preset, base = setup
    args = dict(data=data, out=base / out, preset=str(preset), epochs=2, batch_size=3, workers=0, seed=5,
                progress=False, cache_dir=base / "cache")
    args.update(kw)
    return TrainConfig(**args)


def _assert_same_state(a: dict, b: dict):
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k


def test_train_writes_checkpoints_log_and_plot(setup):
    data, preset, base = setup
    rc = cli_main(["train", "--data", str(data), "--preset", str(preset), "--epochs", "2", "--out", str(base / "cli"),
                   "--loader-workers", "0", "--batch-size", "3", "--quiet", "--cache-dir", str(base / "cache")])
    assert rc == 0
    run = base / "cli"
    for name in ("last.pt", "best.pt", "log.csv", "loss_curve.png"):
        assert (run / name).is_file(), name
    assert (run / "loss_curve.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = list(csv.DictReader((run / "log.csv").open()))
    assert [r["epoch"] for r in rows] == ["1", "2"]
    ckpt = read_checkpoint(run / "last.pt")
    assert ckpt["epoch"] == 2 and ckpt["model_kind"] == "selfattention" and ckpt["preset"]["name"] == "tiny"
    assert ckpt["best_val_loss"] == pytest.approx(min(float(r["val_loss"]) for r in rows), rel=1e-9)
    assert "optimizer_state" in ckpt and "torch" in ckpt["rng_states"]
    assert ckpt["data"]["val_sequences"] and not set(ckpt["data"]["val_sequences"]) & set(ckpt["data"]["train_sequences"])
    assert (data / "simvo_stats.json").is_file()  # stats computed and stored with the data

    model, meta = load_model(run / "best.pt")
    assert not model.training and meta.preset.input_size_wh == (64, 64) and meta.epoch == ckpt["best_epoch"]
    assert meta.normalization.to_dict() == ckpt["normalization"]
    with torch.no_grad():
        assert model(torch.zeros(1, 4, 3, 64, 64)).shape == (1, 3, 6)
    with pytest.raises(ConfigError, match="already holds a run"):
        train(_cfg(setup, "cli"))


@pytest.mark.slow
def test_resume_after_a_kill_gives_the_unbroken_result(setup):
    unbroken = train(_cfg(setup, "unbroken", epochs=2))
    first = train(_cfg(setup, "broken", epochs=1))
    assert first.epochs_completed == 1
    resumed = train(_cfg(setup, "broken", epochs=2, resume=True, workers=2))  # worker count does not matter
    assert resumed.epochs_completed == 2
    a = read_checkpoint(unbroken.run_dir / "last.pt")
    b = read_checkpoint(resumed.run_dir / "last.pt")
    _assert_same_state(a["model_state"], b["model_state"])
    assert [r["train_loss"] for r in a["history"]] == [r["train_loss"] for r in b["history"]]
    assert [r["val_loss"] for r in a["history"]] == [r["val_loss"] for r in b["history"]]
    sa, sb = a["optimizer_state"]["state"], b["optimizer_state"]["state"]
    assert sa.keys() == sb.keys() and all(torch.equal(sa[k]["sum"], sb[k]["sum"]) for k in sa)
    with pytest.raises(ConfigError, match="other settings"):
        train(_cfg(setup, "broken", epochs=3, resume=True, model="deepvo"))
    with pytest.raises(ConfigError, match="optimizer"):
        train(_cfg(setup, "broken", epochs=3, resume=True, optimizer="adam"))


def test_exported_checkpoint_loads_the_same_model_without_optimizer_state(setup, tmp_path):
    from simvo.training.checkpoints import export_checkpoint

    result = train(_cfg(setup, "export", epochs=1))
    out = export_checkpoint(result.run_dir / "best.pt", tmp_path / "shipped.pt")
    full, small = read_checkpoint(result.run_dir / "best.pt"), read_checkpoint(out)
    assert "optimizer_state" not in small and "rng_states" not in small and small["history"] == full["history"]
    a, _ = load_model(result.run_dir / "best.pt")
    b, meta = load_model(out)
    _assert_same_state(a.state_dict(), b.state_dict())
    assert meta.epoch == 1 and out.stat().st_size < (result.run_dir / "best.pt").stat().st_size


def test_adam_is_an_option_beside_the_papers_adagrad(setup):
    result = train(_cfg(setup, "adam", epochs=1, optimizer="adam", lr=1e-3))
    state = read_checkpoint(result.run_dir / "last.pt")
    assert state["train_config"]["optimizer"] == "adam" and "exp_avg" in next(iter(state["optimizer_state"]["state"].values()))
    with pytest.raises(ConfigError, match="--optimizer"):
        _cfg(setup, "bad", optimizer="sgd")


def _public_deepvo_file(path: Path, model) -> Path:
    """Our DeepVO's weights under the DeepVO-pytorch module names (conv1.., rnn, linear)."""
    state = {k.removeprefix("encoder."): v.clone() for k, v in model.state_dict().items()}
    torch.save(state, path)
    return path


def test_init_from_public_weights_with_frozen_encoder(setup):
    from simvo.models import build_model, load_preset

    _, preset, base = setup
    torch.manual_seed(123)
    donor = build_model("deepvo", load_preset(preset))
    with torch.no_grad():
        donor.encoder.conv1[1].running_mean.uniform_(-0.1, 0.1)  # recognisable BatchNorm statistics
    init = _public_deepvo_file(base / "deepvo_pytorch.pth", donor)
    result = train(_cfg(setup, "finetune", model="deepvo", epochs=1, init=init, freeze_encoder=True))
    state = read_checkpoint(result.run_dir / "last.pt")["model_state"]
    for k, v in donor.state_dict().items():
        if k.startswith("encoder."):
            assert torch.equal(state[k], v), k  # frozen: weights and BatchNorm statistics unchanged
    assert not torch.equal(state["linear.weight"], donor.linear.weight)  # the head trained


def test_early_stopping_after_patience_epochs(setup):
    # a frozen encoder and a vanishing learning rate leave the validation loss where it is
    result = train(_cfg(setup, "stop", epochs=10, patience=2, lr=1e-30, freeze_encoder=True))
    assert result.stopped_early and result.epochs_completed == 3 and result.best_epoch == 1
    assert [r["epochs_without_improvement"] for r in result.history] == [0, 1, 2]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_ddp_two_cpu_processes(setup):
    data, preset, base = setup
    out = base / "ddp"
    env = dict(os.environ, OMP_NUM_THREADS="1", GLOO_SOCKET_IFNAME=os.environ.get("GLOO_SOCKET_IFNAME", "lo"))
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node=2", "--master_addr=127.0.0.1",
           f"--master_port={_free_port()}", "-m", "simvo", "train", "--data", str(data), "--preset", str(preset),
           "--epochs", "2", "--out", str(out), "--loader-workers", "0", "--batch-size", "4", "--device", "cpu",
           "--quiet", "--seed", "5", "--cache-dir", str(base / "cache_ddp")]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    ckpt = read_checkpoint(out / "last.pt")
    assert ckpt["epoch"] == 2 and ckpt["world_size"] == 2
    assert proc.stdout.count("epoch 2/2:") == 1  # only rank 0 reports (and writes)
    rows = list(csv.DictReader((out / "log.csv").open()))
    assert len(rows) == 2
    model, _ = load_model(out / "last.pt")
    assert model.num_parameters() > 0
    shutil.rmtree(out)


def test_train_with_motion_augmentation_records_it_and_changes_the_training(setup):
    """--motion-augment trains (one epoch, tiny model) and stores its probabilities in the checkpoint; the
    segments it serves differ from the plain run's, so the weights do too."""
    data, preset, base = setup
    rc = cli_main(["train", "--data", str(data), "--preset", str(preset), "--epochs", "1", "--out",
                   str(base / "motion"), "--loader-workers", "0", "--batch-size", "3", "--quiet", "--seed", "5",
                   "--cache-dir", str(base / "cache"), "--motion-augment", "--max-stride", "2"])
    assert rc == 0
    ckpt = read_checkpoint(base / "motion" / "last.pt")
    assert ckpt["train_config"]["reverse_probability"] == 0.25 and ckpt["train_config"]["max_stride"] == 2
    assert ckpt["data"]["motion_augment"] == {"reverse_probability": 0.25, "static_probability": 0.1, "max_stride": 2}
    plain = train(_cfg(setup, "motion_plain", epochs=1))
    other = read_checkpoint(plain.run_dir / "last.pt")
    assert any(not torch.equal(ckpt["model_state"][k], other["model_state"][k]) for k in ckpt["model_state"])
    with pytest.raises(ConfigError, match="max_stride"):
        train(_cfg(setup, "motion_bad", max_stride=0))


def test_several_data_roots_are_pooled_with_their_stats_in_the_run_folder(setup, tmp_path):
    """`--data A B`: both roots' trajectories train (names carry the root), the pooled stats go to the run
    folder (neither root's own file is written or read), and the same root twice is refused."""
    data, preset, base = setup
    other = tmp_path / "recordings"
    write_textured_plane_climate(other / "Kite_training" / "cloudy", num_trajectories=2, num_frames=20, size_px=48,
                                 seed=11)
    val = tmp_path / "val"
    write_textured_plane_climate(val / "Kite_training" / "sunny", num_trajectories=1, num_frames=20, size_px=48, seed=3)
    rc = cli_main(["train", "--data", str(data), str(other), "--val", str(val), "--preset", str(preset), "--epochs", "1",
                   "--out", str(tmp_path / "run"), "--loader-workers", "0", "--batch-size", "3", "--quiet",
                   "--cache-dir", str(tmp_path / "cache")])
    assert rc == 0
    ckpt = read_checkpoint(tmp_path / "run" / "last.pt")
    names = ckpt["data"]["train_sequences"]
    assert len(names) == 5 and sum(n.startswith("data/") for n in names) == 3
    assert sum(n.startswith("recordings/") for n in names) == 2
    assert ckpt["train_config"]["data"] == [str(data), str(other)]
    assert (tmp_path / "run" / "simvo_stats.json").is_file() and not (other / "simvo_stats.json").exists()
    from simvo.data import compute_stats, discover_sequences

    frames = [p for root in (data, other) for s in discover_sequences(root) for p in s.image_paths]
    pooled, _, _ = compute_stats(frames, workers=1)
    assert ckpt["normalization"]["mean_rgb"] == pytest.approx(list(pooled.mean_rgb), abs=1e-9)
    with pytest.raises(ConfigError, match="twice"):
        TrainConfig(data=[data, Path(str(data) + "/")], out=tmp_path / "x")


def test_fine_tuning_keeps_the_init_checkpoints_normalisation(setup, tmp_path):
    """--init from a simvo checkpoint: the weights were trained on its statistics, so the fine-tuning run
    normalises with them, not with the new data's (whose stats differ)."""
    data, preset, base = setup
    first = train(_cfg(setup, "norm_first", epochs=1))
    src = read_checkpoint(first.run_dir / "last.pt")["normalization"]
    other = tmp_path / "other"
    write_textured_plane_climate(other / "Kite_training" / "foggy", num_trajectories=3, num_frames=20, size_px=48,
                                 seed=23)
    from simvo.data import compute_stats, discover_sequences

    own, _, _ = compute_stats([p for s in discover_sequences(other) for p in s.image_paths], workers=1)
    assert max(abs(a - b) for a, b in zip(own.mean_rgb, src["mean_rgb"])) > 1e-4  # the data's own would differ
    tuned = train(TrainConfig(data=other, out=tmp_path / "tuned", preset=str(preset), epochs=1, batch_size=3, workers=0,
                              progress=False, cache_dir=tmp_path / "cache", init=first.run_dir / "best.pt"))
    assert read_checkpoint(tuned.run_dir / "last.pt")["normalization"] == src
