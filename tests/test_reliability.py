"""The reliability battery (issue 16): bad or careless inputs as a new user tries them, every command.

Each case asserts the behaviour the battery found broken stays fixed: nothing a user owns is
replaced, nothing outside the dataset is read, nothing outside ``--out`` is written, runs are
bounded, ``simvo stream`` says when its source ended in error, every bad input gives one clear
line (no traceback), and killed runs leave nothing behind. A regression fails the case: an
exit code, a changed byte, a traceback or a leftover file.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import cv2
import h5py
import numpy as np
import pytest
import torch
import yaml

from simvo.cli import main
from simvo.data.normalization import Normalization
from simvo.data.synthetic import write_textured_plane_climate
from simvo.errors import ConfigError, FormatError
from simvo.io import midair
from simvo.io.images import read_color, write_color_jpeg
from simvo.models import build_model
from simvo.models.presets import ModelPreset
from simvo.training.checkpoints import export_checkpoint, save_checkpoint

ROOT = Path(__file__).resolve().parents[1]
TINY = ModelPreset(name="tiny", image_width_px=64, image_height_px=64, channel_multiplier=0.0625, rnn_hidden_size=8,
                   rnn_num_layers=1, attention_layers=1, attention_heads=2, head_hidden_size=8)
NORM = Normalization((0.4, 0.5, 0.6), (0.2, 0.25, 0.3))
N_FRAMES = 16
STREAM = ["--window", "6", "--overlap", "2", "--threads", "1", "--stats-interval", "0"]
EVAL = ["--baselines", "zero", "--no-plots", "--lengths", "0.2"]

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """(dataset root, its climate folder, a tiny checkpoint) - 16 frames of 64 px, no rendering."""
    base = tmp_path_factory.mktemp("reliability")
    data = base / "data"
    climate = write_textured_plane_climate(data / "Synth" / "sunny", num_trajectories=1, num_frames=N_FRAMES,
                                           size_px=64, seed=11)
    torch.manual_seed(0)
    model = build_model("selfattention", TINY)
    ckpt = save_checkpoint(base / "tiny.pt", {"model_kind": "selfattention", "preset": TINY.to_dict(),
                                              "model_state": model.state_dict(), "normalization": NORM.to_dict(),
                                              "epoch": 1})
    return data, climate, ckpt


class Result(tuple):
    """(exit code, stderr) of one run, with its stdout as ``.out``."""

    out: str = ""


def cli(capsys, *argv) -> Result:
    """Run ``simvo ARGV`` in-process: (exit code, stderr). argparse errors exit via SystemExit."""
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:
        code = exc.code
    captured = capsys.readouterr()
    res = Result((code, captured.err))
    res.out = captured.out
    return res


def assert_one_line_error(code, err: str, *needles: str) -> None:
    """Exit 2 with exactly one ``simvo... error:`` line (argparse adds its usage line), no traceback."""
    assert "Traceback" not in err, err
    assert code == 2, (code, err)
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith(("usage:", " ", "simvo stream: "))]
    assert len(lines) == 1 and "error:" in lines[0], err
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])


def snapshot(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` (links followed) -> its bytes."""
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(Path(folder).rglob("*")) if p.is_file()}


def copy_climate(climate: Path, dst: Path) -> Path:
    shutil.copytree(climate, dst)
    return dst


# ----------------------------------------------------------------------------- data loss


def test_evaluate_never_deletes_a_folder_it_did_not_write(tmp_path, tiny, capsys):
    data, climate, ckpt = tiny
    thesis = tmp_path / "thesis"
    thesis.mkdir()
    (thesis / "metrics.json").write_text("{}")
    (thesis / "thesis.tex").write_text("\\chapter{Results}")
    before = snapshot(thesis)
    code, err = cli(capsys, "evaluate", "--data", data, "--out", thesis, *EVAL)
    assert_one_line_error(code, err, "refusing to replace")
    assert snapshot(thesis) == before
    # the output may not hold the data, be inside it, or be a checkpoint
    data_before = snapshot(data)
    for out in (data, climate / "eval", data.parent):
        code, err = cli(capsys, "evaluate", "--data", data, "--out", out, *EVAL)
        assert_one_line_error(code, err, "input")
    assert snapshot(data) == data_before
    code, err = cli(capsys, "evaluate", "--checkpoint", ckpt, "--data", data, "--out", ckpt, *EVAL)
    assert_one_line_error(code, err, "input")
    # --overwrite replaces a folder the user names (never the data)
    res = cli(capsys, "evaluate", "--data", data, "--out", thesis, *EVAL, "--overwrite")
    assert res[0] == 0 and "replacing" in res.out and "--overwrite" in res.out
    assert not (thesis / "thesis.tex").exists() and json.loads((thesis / "metrics.json").read_text())["format"]


def test_evaluate_out_dot_is_one_line(tmp_path, tiny, capsys, monkeypatch):
    data, _, _ = tiny
    work = tmp_path / "work"
    work.mkdir()
    (work / "notes.txt").write_text("mine")
    monkeypatch.chdir(work)
    code, err = cli(capsys, "evaluate", "--data", data, "--out", ".", *EVAL)
    assert_one_line_error(code, err)
    assert (work / "notes.txt").read_text() == "mine"
    empty = tmp_path / "empty"
    empty.mkdir()
    monkeypatch.chdir(empty)
    code, err = cli(capsys, "evaluate", "--data", data, "--out", ".", *EVAL)
    assert_one_line_error(code, err, "working folder")


def test_view_never_replaces_the_dataset_or_a_user_file(tmp_path, tiny, capsys):
    data, climate, _ = tiny
    hdf5 = climate / midair.SENSOR_RECORDS
    before = snapshot(data)
    code, err = cli(capsys, "view", data, "--out", hdf5)
    assert_one_line_error(code, err, "input")
    code, err = cli(capsys, "view", climate, "--out", climate / "color_left" / "trajectory_0000" / "000000.JPEG")
    assert_one_line_error(code, err, "input")
    assert snapshot(data) == before
    mine = tmp_path / "mine.rrd"
    mine.write_bytes(b"my own recording")
    code, err = cli(capsys, "view", data, "--out", mine)
    assert_one_line_error(code, err, "--overwrite")
    assert mine.read_bytes() == b"my own recording"
    code, err = cli(capsys, "view", data, "--out", tmp_path, "--max-frames", "2")
    assert_one_line_error(code, err, "is a folder")
    # simvo's own recording is replaced, and the command says so
    out = tmp_path / "v.rrd"
    assert cli(capsys, "view", data, "--out", out, "--max-frames", "2")[0] == 0
    res = cli(capsys, "view", data, "--out", out, "--max-frames", "3")
    assert res[0] == 0 and "replacing the earlier simvo view-recording" in res.out
    assert cli(capsys, "view", data, "--out", mine, "--max-frames", "2", "--overwrite")[0] == 0
    assert mine.read_bytes()[:3] == b"RRF"


def test_stream_never_overwrites_inputs_or_user_files(tmp_path, tiny, capsys):
    data, climate, ckpt = tiny
    frames = climate / "color_left" / "trajectory_0000"
    before = snapshot(data)
    for source, out in ((climate / "trajectory_0000", climate / midair.SENSOR_RECORDS),
                        (frames, frames / "000003.JPEG"),
                        (frames, ckpt)):
        code, err = cli(capsys, "stream", source, "--checkpoint", ckpt, "--out", out, *STREAM)
        assert_one_line_error(code, err, "input")
        code, err = cli(capsys, "stream", source, "--checkpoint", ckpt, "--out", tmp_path / "p.jsonl",
                        "--rerun", out, *STREAM)
        assert_one_line_error(code, err, "input")
    assert snapshot(data) == before and not (tmp_path / "p.jsonl").exists()
    mine = tmp_path / "poses.txt"
    mine.write_text("keep")
    code, err = cli(capsys, "stream", frames, "--checkpoint", ckpt, "--out", mine, *STREAM)
    assert_one_line_error(code, err, "--overwrite")
    assert mine.read_text() == "keep"
    code, err = cli(capsys, "stream", frames, "--checkpoint", ckpt, "--out", tmp_path / "a.jsonl",
                    "--rerun", tmp_path / "a.jsonl", *STREAM)
    assert_one_line_error(code, err)
    # an earlier stream output is replaced; --overwrite replaces the user's file
    out = tmp_path / "s.jsonl"
    assert cli(capsys, "stream", frames, "--checkpoint", ckpt, "--out", out, *STREAM)[0] == 0
    assert cli(capsys, "stream", frames, "--checkpoint", ckpt, "--out", out, "--max-frames", "5", *STREAM)[0] == 0
    assert len(out.read_text().splitlines()) == 5
    assert cli(capsys, "stream", frames, "--checkpoint", ckpt, "--out", mine, "--overwrite", *STREAM)[0] == 0
    assert len(mine.read_text().splitlines()) == N_FRAMES


# ----------------------------------------------------------------------------- reads outside the dataset


def _secret(tmp_path: Path) -> tuple[Path, np.ndarray]:
    rgb = np.zeros((64, 64, 3), np.uint8)
    rgb[:, :, 0] = 255
    path = tmp_path / "outside" / "secret.JPEG"
    path.parent.mkdir()
    write_color_jpeg(path, rgb)
    path.write_bytes(path.read_bytes() + b"SECRET-BYTES-OUTSIDE")
    return path, rgb


def test_symlinks_out_of_the_dataset_are_not_followed(tmp_path, tiny, capsys):
    _, climate, ckpt = tiny
    secret, _ = _secret(tmp_path)
    data = tmp_path / "data"
    c = copy_climate(climate, data / "Synth" / "sunny")
    frame = c / "color_left" / "trajectory_0000" / "000004.JPEG"
    frame.unlink()
    frame.symlink_to(secret)
    for argv in (("evaluate", "--data", data, "--out", tmp_path / "e", *EVAL),
                 ("stats", "--data", data),
                 ("view", data, "--out", tmp_path / "v.rrd"),
                 ("stream", c / "trajectory_0000", "--checkpoint", ckpt, "--out", tmp_path / "s.jsonl", *STREAM)):
        code, err = cli(capsys, *argv)
        assert_one_line_error(code, err, "outside the dataset")
    assert not (tmp_path / "e").exists() and not (tmp_path / "v.rrd").exists()
    assert not (data / "simvo_stats.json").exists()
    # a linked trajectory folder is refused the same way
    frame.unlink()
    shutil.copy(secret, frame)
    linked = c / "color_left" / "trajectory_0000"
    shutil.move(linked, tmp_path / "outside" / "traj")
    linked.symlink_to(tmp_path / "outside" / "traj")
    code, err = cli(capsys, "evaluate", "--data", data, "--out", tmp_path / "e", *EVAL)
    assert_one_line_error(code, err, "outside the dataset")


def test_view_logs_decoded_pixels_not_file_bytes(tmp_path, tiny, capsys):
    _, climate, _ = tiny
    c = copy_climate(climate, tmp_path / "data" / "Synth" / "sunny")
    frame = c / "color_left" / "trajectory_0000" / "000000.JPEG"
    frame.write_bytes(frame.read_bytes() + b"SECRET-BYTES-APPENDED")  # still decodes as the same image
    out = tmp_path / "v.rrd"
    assert cli(capsys, "view", c, "--out", out, "--max-frames", "1")[0] == 0
    assert b"SECRET-BYTES-APPENDED" not in out.read_bytes()


# ----------------------------------------------------------------------------- writes outside --out


RECIPE = """\
name: r
scene: ci_small
resolution_px: 32
views: [color_left]
splits:
  {split}: {{flights: {flights}, seeds: {seeds}, climates: [sunny]}}
"""


@pytest.mark.parametrize("split, flights, seeds, needle", [
    ("../../x", "[ci_small_short]", "[0]", "not a safe folder name"),
    ("a/b", "[ci_small_short]", "[0]", "not a safe folder name"),
    (".hidden", "[ci_small_short]", "[0]", "not a safe folder name"),
    ("train", "[]", "[0]", "non-empty list"),
    ("train", "ci_small_short", "[0]", "non-empty list"),
    ("train", "[ci_small_short]", "'x'", "non-empty list"),
    ("train", "[ci_small_short]", "[-1]", ">= 0"),
])
def test_recipe_names_and_lists_are_checked_before_anything_is_written(tmp_path, capsys, split, flights, seeds,
                                                                        needle):
    recipe = tmp_path / "recipe.yaml"
    recipe.write_text(RECIPE.format(split=json.dumps(split), flights=flights, seeds=seeds))
    root = tmp_path / "a" / "b" / "out"
    code, err = cli(capsys, "generate", "--recipe", recipe, "--out", root, "--quiet")
    assert_one_line_error(code, err, needle)
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["recipe.yaml"]


# ----------------------------------------------------------------------------- bounds


SLOW_FLIGHT = textwrap.dedent("""
    name: slow
    type: waypoints
    scene: ci_small
    max_accel_mps2: {accel}
    waypoints:
      - {{position_m: [-14.0, -8.0, 2.0]}}
      - {{position_m: [-9.0, -9.0, 2.5], speed_mps: {speed}}}
""")


@pytest.mark.parametrize("text, needle", [
    (SLOW_FLIGHT.format(speed=0.0001, accel=4.0), "limit is 1200 s"),
    (SLOW_FLIGHT.format(speed=4.0, accel="1.0e-7"), "limit is 1200 s"),
    (SLOW_FLIGHT.format(speed=4.0, accel=4.0).replace("max_accel_mps2: 4.0",
                                                      "max_accel_mps2: 4.0\nrates: {physics_hz: 1000000, control_hz: "
                                                      "250, groundtruth_hz: 100, camera_hz: 25}"), "physics steps"),
    ("name: r\ntype: random\nscene: ci_small\nduration_s: 1.0e+7\nspeed_mps: [3, 5]\naltitude_agl_m: [10, 12]\n"
     "turn_rate_deg_s: [-30, 30]\n", "limit is 1200 s"),
])
def test_flights_are_bounded(tmp_path, text, needle):
    """Run as a subprocess with a timeout: an unbounded plan would grow memory until killed."""
    spec = tmp_path / "slow.yaml"
    spec.write_text(text)
    proc = subprocess.run([sys.executable, "-m", "simvo", "generate", "--flight", str(spec), "--out",
                           str(tmp_path / "out"), "--quiet", "--resolution", "32", "--views", "color_left"],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert_one_line_error(proc.returncode, proc.stderr, needle)
    assert not list((tmp_path / "out").rglob("*.JPEG"))


def test_checkpoint_presets_are_bounded(tmp_path, tiny, capsys):
    data, climate, ckpt = tiny
    good = torch.load(ckpt, weights_only=True)
    for change, needle in (({"rnn_hidden_size": 4_000_000}, "above the limit"),
                           ({"image_width_px": 2048, "image_height_px": 2048, "channel_multiplier": 4.0,
                             "rnn_hidden_size": 4096}, "above the limit")):
        bad = dict(good, preset={**good["preset"], **change})
        path = tmp_path / "huge.pt"
        torch.save(bad, path)
        code, err = cli(capsys, "stream", climate / "trajectory_0000", "--checkpoint", path, "--out",
                        tmp_path / "s.jsonl", *STREAM)
        assert_one_line_error(code, err, needle)
        code, err = cli(capsys, "evaluate", "--checkpoint", path, "--data", data, "--out", tmp_path / "e", *EVAL)
        assert_one_line_error(code, err, needle)
    preset = tmp_path / "big.yaml"
    preset.write_text(TINY_YAML.replace("rnn_hidden_size: 8", "rnn_hidden_size: 4000000"))
    code, err = cli(capsys, "train", "--data", data, "--preset", preset, "--out", tmp_path / "run", "--epochs", "1",
                    "--loader-workers", "0", "--quiet")
    assert_one_line_error(code, err, "above the limit")


TINY_YAML = """\
name: tiny
image_width_px: 64
image_height_px: 64
channel_multiplier: 0.0625
rnn_hidden_size: 8
rnn_num_layers: 1
attention_layers: 1
attention_heads: 2
head_hidden_size: 8
"""


# ----------------------------------------------------------------------------- stream exit codes


def _write_avi(path: Path, frames: list[np.ndarray]) -> Path:
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 25.0, (64, 64))
    for rgb in frames:
        vw.write(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    vw.release()
    return path


def _break(kind: str, climate: Path, tmp_path: Path) -> Path:
    """A source that ends in error after 8 good frames (or, for 'nothing', before any)."""
    c = copy_climate(climate, tmp_path / "c")
    frames = c / "color_left" / "trajectory_0000"
    if kind == "missing":
        (frames / "000008.JPEG").unlink()
        return c / "trajectory_0000"
    if kind == "unreadable":
        (frames / "000008.JPEG").write_bytes(b"not an image")
        return frames
    if kind == "truncated":
        data = (frames / "000008.JPEG").read_bytes()
        (frames / "000008.JPEG").write_bytes(data[: len(data) // 2])
        return c / "trajectory_0000"
    if kind == "nothing":
        for p in frames.iterdir():
            p.write_bytes(b"x")
        return frames
    video = _write_avi(tmp_path / "v.avi", [read_color(p) for p in sorted(frames.iterdir())])
    data = video.read_bytes()
    video.write_bytes(data[: len(data) // 2])  # truncated: ends about half way
    return video


@pytest.mark.parametrize("kind", ["missing", "unreadable", "truncated", "video", "nothing"])
def test_stream_exits_non_zero_when_the_source_ends_in_error_and_keeps_the_poses(tmp_path, tiny, capsys, kind):
    _, climate, ckpt = tiny
    source = _break(kind, climate, tmp_path)
    out = tmp_path / "poses.jsonl"
    code, err = cli(capsys, "stream", source, "--checkpoint", ckpt, "--out", out, *STREAM)
    assert_one_line_error(code, err, "ended in error")
    lines = [json.loads(ln) for ln in out.read_text().splitlines()]
    if kind == "nothing":
        assert lines == []
    elif kind == "video":
        assert 0 < len(lines) < N_FRAMES and [r["index"] for r in lines] == list(range(len(lines)))
    else:
        assert [r["index"] for r in lines] == list(range(8))  # every pose before the break


# ----------------------------------------------------------------------------- one line, not a traceback


def _non_utf8_paths_climate(climate: Path, tmp_path: Path) -> Path:
    c = copy_climate(climate, tmp_path / "data" / "Synth" / "sunny")
    with h5py.File(c / midair.SENSOR_RECORDS, "a") as f:
        ds = f["trajectory_0000/camera_data/color_left"]
        paths = list(ds[()])
        paths[2] = b"color_left/trajectory_0000/\xff\xfe.JPEG"
        del f["trajectory_0000/camera_data/color_left"]
        f["trajectory_0000/camera_data"].create_dataset("color_left", data=np.array(paths, dtype=object),
                                                        dtype=h5py.string_dtype("utf-8"))
    return c


def test_non_utf8_dataset_paths_are_one_line(tmp_path, tiny, capsys):
    _, climate, ckpt = tiny
    c = _non_utf8_paths_climate(climate, tmp_path)
    data = c.parent.parent
    for argv in (("evaluate", "--data", data, "--out", tmp_path / "e", *EVAL), ("stats", "--data", data),
                 ("view", data, "--out", tmp_path / "v.rrd"),
                 ("stream", c / "trajectory_0000", "--checkpoint", ckpt, "--out", tmp_path / "s.jsonl", *STREAM)):
        code, err = cli(capsys, *argv)
        assert_one_line_error(code, err, "not UTF-8")


@pytest.mark.parametrize("content", [b"name: \xff\xfe\xfd\n", bytes(np.random.default_rng(3).integers(0, 256, 400,
                                                                                               dtype=np.uint8)),
                                     b"{[: : :\n\t- ]"])
def test_broken_yaml_files_are_one_line(tmp_path, tiny, capsys, content):
    data, _, _ = tiny
    path = tmp_path / "bad.yaml"
    path.write_bytes(content)
    for argv in (("generate", "--flight", path, "--out", tmp_path / "out", "--quiet"),
                 ("generate", "--recipe", path, "--out", tmp_path / "out", "--quiet"),
                 ("train", "--data", data, "--preset", path, "--out", tmp_path / "run", "--epochs", "1",
                  "--loader-workers", "0", "--quiet")):
        code, err = cli(capsys, *argv)
        assert_one_line_error(code, err, "bad.yaml")
    assert not list((tmp_path / "out").rglob("*.JPEG")) if (tmp_path / "out").exists() else True


def test_generate_output_paths_are_one_line(tmp_path, capsys):
    a_file = tmp_path / "file"
    a_file.write_text("mine")
    for out, needle in ((a_file, "not a folder"), (a_file / "sub", "is a file"), ("/proc/simvo-out", "cannot write")):
        code, err = cli(capsys, "generate", "--out", out, "--quiet", "--resolution", "32")
        assert_one_line_error(code, err, needle)
    assert a_file.read_text() == "mine"
    for argv in (("generate", "--out", tmp_path / "o", "--quiet"), ("train", "--out", tmp_path / "r"),
                 ("evaluate", "--data", tmp_path, "--out", tmp_path / "e")):
        code, err = cli(capsys, *argv, "--seed", "-1")
        assert_one_line_error(code, err, "--seed")
    assert not (tmp_path / "o").exists() and not (tmp_path / "r").exists()


@pytest.mark.slow
def test_generate_on_a_full_disk_is_one_line_and_leaves_nothing(tmp_path):
    """A full disk, simulated with a 600-byte file-size limit (writes fail with EFBIG, as they would with ENOSPC)."""
    import resource
    import signal

    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (600, 600))

    flight = tmp_path / "short.yaml"
    flight.write_text(SHORT_FLIGHT)
    out = tmp_path / "out"
    proc = subprocess.run(_generate_cmd(flight, out, 32), cwd=ROOT, capture_output=True, text=True, timeout=300,
                          preexec_fn=limit)
    assert_one_line_error(proc.returncode, proc.stderr, "cannot write --out")
    assert [p for p in out.rglob("*") if p.is_file()] == []


def test_stream_output_paths_are_one_line(tmp_path, tiny, capsys):
    _, climate, ckpt = tiny
    a_file = tmp_path / "file"
    a_file.write_text("mine")
    source = climate / "trajectory_0000"
    folder = tmp_path / "folder"
    folder.mkdir()
    for option, out, needle in (("--out", folder, "is a folder"), ("--out", a_file / "p.jsonl", "is a file"),
                                ("--out", "/proc/simvo/p.jsonl", "cannot write"),
                                ("--rerun", folder, "is a folder"), ("--rerun", a_file / "r.rrd", "is a file"),
                                ("--rerun", "/proc/simvo/r.rrd", "cannot write")):
        extra = ["--out", tmp_path / "ok.jsonl"] if option == "--rerun" else []
        code, err = cli(capsys, "stream", source, "--checkpoint", ckpt, option, out, *extra, *STREAM)
        assert_one_line_error(code, err, needle)
    assert a_file.read_text() == "mine"


def test_a_file_where_a_folder_belongs_is_one_line(tmp_path, tiny, capsys):
    data, _, _ = tiny
    a_file = tmp_path / "file"
    a_file.write_text("mine")
    for argv, needle in ((("train", "--data", data, "--out", a_file, "--epochs", "1", "--loader-workers", "0"), "is a file"),
                         (("train", "--data", data, "--out", "/proc/simvo-run", "--epochs", "1", "--loader-workers", "0"),
                          "cannot write"),
                         (("stats", "--data", a_file), "is a file"),
                         (("evaluate", "--data", a_file, "--out", tmp_path / "e", *EVAL), "is a file")):
        code, err = cli(capsys, *argv)
        assert_one_line_error(code, err, needle)
    assert a_file.read_text() == "mine"


def test_metrics_json_with_a_diverged_estimate_writes_null(tmp_path, capsys):
    from simvo.io.poses import write_kitti_poses

    n = 40
    T_gt = np.tile(np.eye(4), (n, 1, 1))
    T_gt[:, 2, 3] = np.arange(n) * 0.5
    T_est = T_gt.copy()
    T_est[20:, :3, 3] = 1e200  # diverged: squared errors overflow to inf
    write_kitti_poses(tmp_path / "gt.txt", T_gt)
    write_kitti_poses(tmp_path / "est.txt", T_est)
    code = main(["metrics", str(tmp_path / "gt.txt"), str(tmp_path / "est.txt"), "--json", "--align", "none"])
    out, err = capsys.readouterr()
    assert code == 0 and "Traceback" not in err and "not finite" in err
    assert json.loads(out)["ate_trans_m"] is None


def test_train_resume_from_an_exported_checkpoint_is_one_line(tmp_path, tiny, capsys):
    data, _, ckpt = tiny
    run = tmp_path / "run"
    run.mkdir()
    export_checkpoint(ckpt, run / "last.pt")
    code, err = cli(capsys, "train", "--data", data, "--out", run, "--resume", "--epochs", "1", "--loader-workers", "0",
                    "--quiet")
    assert_one_line_error(code, err, "--init")


# ----------------------------------------------------------------------------- leftovers of killed runs


def test_stale_temporaries_of_dead_processes_are_removed_at_the_next_run(tmp_path, tiny, capsys):
    """What a killed run left is recognised by simvo's temp marker (the dead writer's pid in it), not by
    its name: a user's look-alike (``.holiday.tmp-<dead pid>``) is never touched (issue 25)."""
    from simvo.io.atomic import make_temp_dir, write_temp_marker

    data, _, _ = tiny
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()  # its pid is no longer running
    stale_dir = make_temp_dir(tmp_path, "e")
    (stale_dir / "metrics.json").write_text("{}")
    write_temp_marker(stale_dir, "e", pid=dead.pid)
    stale_file = make_temp_dir(tmp_path, "v.rrd")
    (stale_file / "v.rrd").write_bytes(b"half")
    write_temp_marker(stale_file, "v.rrd", pid=dead.pid)
    live = make_temp_dir(tmp_path, "e")  # a running writer's temporary (this process) is left alone
    mine = {tmp_path / f".e.tmp-{dead.pid}-abc123": "dir", tmp_path / f".v.rrd.tmp-{dead.pid}": b"holiday",
            tmp_path / ".holiday.tmp-999999": b"photos"}
    for path, content in mine.items():
        if content == "dir":
            path.mkdir()
            (path / "metrics.json").write_text("my own")
        else:
            path.write_bytes(content)
    assert cli(capsys, "evaluate", "--data", data, "--out", tmp_path / "e", *EVAL)[0] == 0
    assert cli(capsys, "view", data, "--out", tmp_path / "v.rrd", "--max-frames", "1")[0] == 0
    assert not stale_dir.exists() and not stale_file.exists() and live.is_dir()
    for path, content in mine.items():
        assert (path / "metrics.json").read_text() == "my own" if content == "dir" else path.read_bytes() == content


# ----------------------------------------------------------------------------- concurrent writers


#: One 3 m leg in ci_small (about 80 frames at 25 Hz): the cheapest real flight to render.
SHORT_FLIGHT = yaml.safe_dump({
    "name": "test_short", "type": "waypoints", "scene": "ci_small", "yaw": {"mode": "velocity"},
    "max_accel_mps2": 4.0,
    "waypoints": [{"position_m": [-14.0, -8.0, 2.0]}, {"position_m": [-11.0, -8.5, 2.2], "speed_mps": 4.0}],
})


def _generate_cmd(flight: Path, out: Path, resolution: int) -> list[str]:
    return [sys.executable, "-m", "simvo", "generate", "--flight", str(flight), "--out", str(out), "--quiet",
            "--resolution", str(resolution), "--views", "color_left,depth", "--quality", "fast"]


def _assert_consistent_dataset(out: Path) -> int:
    """Every listed image exists at the resolution the sidecar states; no temporaries or journals (the
    per-trajectory HDF5 store, ``.sensor_records/``, is the writer's own)."""
    climate = out / "ci_small" / "sunny"
    side = json.loads((climate / "simvo_scene.json").read_text())
    with midair.open_climate(climate) as c:
        t = c.trajectory("trajectory_0000")
        for view in ("color_left", "depth"):
            paths = t.image_paths(view)
            assert len(paths) == t.num_frames and all(p.is_file() for p in paths)
            assert sorted(p.name for p in paths[0].parent.iterdir()) == sorted(p.name for p in paths)
        assert read_color(t.image_paths()[0]).shape[:2] == (side["resolution_px"],) * 2
    hidden = [p for p in out.rglob(".*") if not p.name.endswith(".lock") and p.name != midair.TRAJECTORY_STORE]
    assert hidden == [], hidden
    return side["resolution_px"]


@pytest.mark.slow
def test_two_generate_runs_into_one_folder_never_mix(tmp_path):
    flight = tmp_path / "short.yaml"
    flight.write_text(SHORT_FLIGHT)
    out = tmp_path / "data"
    procs = [subprocess.Popen(_generate_cmd(flight, out, r), cwd=ROOT, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for r in (32, 48)]
    results = [p.communicate(timeout=300) for p in procs]
    # one writes; the other, with other settings (another resolution), finds the trajectory there when it
    # takes the lock and is refused with one line (it used to report "skipped" for a flight it never wrote)
    assert sorted(p.returncode for p in procs) == [0, 2], results
    said = " ".join(o for o, _ in results)
    errors = [e for _, e in results if e.strip()]
    assert said.count("wrote ") == 1 and len(errors) == 1, results
    assert errors[0].count("\n") == 1 and "other settings" in errors[0] and "resolution_px" in errors[0], errors
    _assert_consistent_dataset(out)


@pytest.mark.slow
def test_generate_never_replaces_folders_or_hdf5_files_it_did_not_write(tmp_path, capsys):
    from simvo.jobs.generate import generate, plan_jobs

    flight = tmp_path / "short.yaml"
    flight.write_text(SHORT_FLIGHT)
    out = tmp_path / "data"
    climate = out / "ci_small" / "sunny"

    def jobs():
        return plan_jobs(scene="ci_small", flights=[str(flight)], climates=["sunny"], count=1, seed=0,
                         resolution_px=32, views="color_left", out_root=out, quality="fast")

    mine = climate / "color_left" / "trajectory_0000"
    mine.mkdir(parents=True)
    (mine / "000000.JPEG").write_bytes(b"my photo")
    res = generate(jobs(), show_progress=False)[0]
    assert res.status == "failed" and "simvo did not leave it" in res.message, res.message
    assert (mine / "000000.JPEG").read_bytes() == b"my photo" and not (climate / midair.SENSOR_RECORDS).exists()
    shutil.rmtree(climate)
    climate.mkdir(parents=True)
    with h5py.File(climate / midair.SENSOR_RECORDS, "w") as f:
        f["my_results"] = np.arange(3)
    before = (climate / midair.SENSOR_RECORDS).read_bytes()
    with pytest.raises(FormatError, match="not a Mid-Air sensor_records file"):  # refused before rendering
        generate(jobs(), show_progress=False)
    assert (climate / midair.SENSOR_RECORDS).read_bytes() == before
    assert not (climate / "color_left" / "trajectory_0000").exists()
    # the writer refuses it too (a caller that skips generate's check)
    from test_midair_writer import random_record

    with pytest.raises(FormatError, match="not a Mid-Air sensor_records file"):
        midair.write_trajectory(climate, "trajectory_0000", random_record(np.random.default_rng(0)))
    assert (climate / midair.SENSOR_RECORDS).read_bytes() == before


# ----------------------------------------------------------------------------- kill and rerun


def _files(folder: Path) -> dict[str, bytes]:
    return {k: v for k, v in snapshot(folder).items() if not k.endswith(".lock")}


def _kill_at(cmd: list[str], delay_s: float, sig: int) -> None:
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(delay_s)
    proc.send_signal(sig)
    proc.wait(timeout=60)


@pytest.mark.slow
def test_generate_killed_at_random_points_then_rerun_gives_the_unbroken_bytes(tmp_path):
    import signal

    flight = tmp_path / "short.yaml"
    flight.write_text(SHORT_FLIGHT)
    cmd = _generate_cmd(flight, tmp_path / "unbroken", 32)
    t0 = time.monotonic()
    subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True)
    full_s = time.monotonic() - t0
    reference = _files(tmp_path / "unbroken")
    rng = np.random.default_rng(16)
    for k, sig in enumerate((signal.SIGKILL, signal.SIGTERM, signal.SIGKILL)):
        out = tmp_path / f"broken{k}"
        cmd = _generate_cmd(flight, out, 32)
        _kill_at(cmd, float(rng.uniform(0.3, 0.95)) * full_s, sig)
        subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True)
        assert _files(out) == reference, k
        _assert_consistent_dataset(out)


@pytest.mark.slow
def test_train_killed_at_random_points_then_resumed_gives_the_unbroken_weights(tmp_path, tiny_preset):
    import signal

    from simvo.training import read_checkpoint

    data = tmp_path / "data"
    write_textured_plane_climate(data / "Kite_training" / "sunny", num_trajectories=3, num_frames=20, size_px=48,
                                 seed=7)
    env = {**os.environ, "OMP_NUM_THREADS": "1"}

    def cmd(out, *extra):
        return [sys.executable, "-m", "simvo", "train", "--data", str(data), "--preset", str(tiny_preset),
                "--epochs", "3", "--batch-size", "3", "--loader-workers", "0", "--seed", "5", "--quiet",
                "--cache-dir", str(tmp_path / "cache"), "--out", str(out), *extra]

    t0 = time.monotonic()
    subprocess.run(cmd(tmp_path / "unbroken"), cwd=ROOT, check=True, capture_output=True, env=env)
    full_s = time.monotonic() - t0
    ref = read_checkpoint(tmp_path / "unbroken" / "last.pt")
    rng = np.random.default_rng(61)
    for k in range(2):
        out = tmp_path / f"broken{k}"
        proc = subprocess.Popen(cmd(out), cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
        time.sleep(float(rng.uniform(0.4, 0.9)) * full_s)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
        subprocess.run(cmd(out, "--resume"), cwd=ROOT, check=True, capture_output=True, env=env)
        got = read_checkpoint(out / "last.pt")
        assert got["epoch"] == ref["epoch"] == 3
        assert got["model_state"].keys() == ref["model_state"].keys()
        for name in ref["model_state"]:
            assert torch.equal(got["model_state"][name], ref["model_state"][name]), (k, name)
        assert [r["val_loss"] for r in got["history"]] == [r["val_loss"] for r in ref["history"]]
        assert not [p for p in out.iterdir() if ".tmp-" in p.name]


def test_output_policy_rules_directly(tmp_path):
    """The policy module on its own: markers, additions, inputs, the working folder."""
    from simvo.io.output_policy import check_output, write_file_marker, write_folder_marker

    out = tmp_path / "o"
    assert not check_output(out, kind="k", folder=True).replaces
    out.mkdir()
    (out / "a.txt").write_text("a")
    with pytest.raises(ConfigError, match="marker"):
        check_output(out, kind="k", folder=True)
    write_folder_marker(out, "k")
    assert check_output(out, kind="k", folder=True).replaces
    with pytest.raises(ConfigError, match="marker"):
        check_output(out, kind="other", folder=True)  # another command's output is not ours to replace
    (out / "sub").mkdir()
    (out / "sub" / "b.txt").write_text("b")
    with pytest.raises(ConfigError, match="sub/b.txt"):
        check_output(out, kind="k", folder=True)
    f = tmp_path / "f.bin"
    f.write_bytes(b"12345")
    write_file_marker(f, "k")
    assert check_output(f, kind="k", folder=False).replaces
    f.write_bytes(b"12346")  # changed since simvo wrote it
    with pytest.raises(ConfigError, match="changed"):
        check_output(f, kind="k", folder=False)
    link = tmp_path / "link"
    link.symlink_to(out, target_is_directory=True)
    with pytest.raises(ConfigError, match="input"):
        check_output(link / "x", kind="k", folder=False, inputs=[out])


# ============================================================================= issue 25: the second pass
# Every case below failed on the code before it (a replaced or deleted user file, a traceback, a hang or
# accepted nonsense); each user file is checksummed (its bytes compared) before and after.


def _user_folder(path: Path, files: dict[str, bytes]) -> dict[str, bytes]:
    path.mkdir(parents=True, exist_ok=True)
    for name, data in files.items():
        (path / name).parent.mkdir(parents=True, exist_ok=True)
        (path / name).write_bytes(data)
    return snapshot(path)


def _user_file(path: Path, data: bytes = b"my own notes") -> bytes:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    return data


def _parsers():
    """(command name, its argparse parser) for every subcommand of ``simvo``."""
    import argparse

    from simvo.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return sorted(sub.choices.items())


#: Option names and metavars that say "this is written": every such option must be tagged for the policy.
_OUTPUT_WORDS = ("out", "json", "record", "rerun", "cache", "save", "write", "export", "log", "report", "output")


def test_every_output_option_of_every_command_is_tagged_for_the_output_policy():
    """A new command (or option) that writes cannot forget the policy: every option whose name or metavar
    says it names a file or folder written must be declared with ``output_policy.output_option``."""
    from simvo.io.output_policy import OUTPUT_ATTR

    untagged, tagged = [], []
    for name, parser in _parsers():
        for action in parser._actions:
            if action.nargs == 0 or action.help == "==SUPPRESS==" or not action.option_strings:
                continue  # flags (--rerun-per-trajectory in evaluate, --json in metrics), hidden deprecated aliases, positionals
            words = " ".join(action.option_strings + [str(action.metavar or ""), action.dest]).lower()
            if getattr(action, OUTPUT_ATTR, None) is not None:
                tagged.append((name, action.option_strings[0]))
            elif any(w in words.replace("-", " ").replace("_", " ").split() or f"--{w}" in words for w in _OUTPUT_WORDS):
                untagged.append(f"simvo {name} {action.option_strings[0]}")
    assert not untagged, f"output options that bypass the policy: {untagged}"
    assert set(tagged) == set(OUTPUT_CASES), f"tagged but not tried below: {set(tagged) ^ set(OUTPUT_CASES)}"


def _fly_spec(tmp_path: Path) -> Path:
    spec = tmp_path / "inputs" / "mission.yaml"
    spec.parent.mkdir(parents=True, exist_ok=True)
    spec.write_text((ROOT / "flights" / "missions" / "ci_small_hop.yaml").read_text())
    return spec


#: (command, output option) -> argv that runs the command with OUT as that option (the rest minimal).
#: The command must refuse a user's own file / folder there before any work, and change nothing.
OUTPUT_CASES = {
    ("generate", "--out"): lambda t, d, c: ["generate", "--flight", _fly_spec(t).parent / "x.yaml", "--out", "OUT"],
    ("view", "--out"): lambda t, d, c: ["view", d, "--out", "OUT"],
    ("stats", "--json"): lambda t, d, c: ["stats", "--data", d, "--flow-only", "--json", "OUT"],
    ("train", "--out"): lambda t, d, c: ["train", "--data", d, "--out", "OUT", "--epochs", "1", "--loader-workers", "0"],
    ("train", "--cache-dir"): lambda t, d, c: ["train", "--data", d, "--out", t / "run", "--cache-dir", "OUT",
                                               "--epochs", "1", "--loader-workers", "0"],
    ("study", "--out"): lambda t, d, c: ["study", "--data", d, "--val", d, "--out", "OUT", "--summary-only"],
    ("evaluate", "--out"): lambda t, d, c: ["evaluate", "--data", d, "--out", "OUT", *EVAL],
    ("stream", "--out"): lambda t, d, c: ["stream", d / "Synth" / "sunny" / "trajectory_0000", "--checkpoint", c,
                                          "--out", "OUT", *STREAM],
    ("stream", "--rerun"): lambda t, d, c: ["stream", d / "Synth" / "sunny" / "trajectory_0000", "--checkpoint", c,
                                            "--out", t / "p.jsonl", "--rerun", "OUT", *STREAM],
    ("fly", "--out"): lambda t, d, c: ["fly", "--checkpoint", c, "--out", "OUT", "--quiet"],
    ("fly", "--rerun"): lambda t, d, c: ["fly", "--checkpoint", c, "--out", t / "fly", "--rerun", "OUT", "--quiet"],
    ("fly", "--record"): lambda t, d, c: ["fly", "--checkpoint", c, "--out", t / "fly", "--record", "OUT", "--quiet"],
    ("dagger", "--out"): lambda t, d, c: ["dagger", "--checkpoint", c, "--data", d, "--val", t / "val", "--out", "OUT"],
    ("bench", "--out"): lambda t, d, c: ["bench", "env", "--quick", "--out", "OUT"],
    ("regression", "--out"): lambda t, d, c: ["regression", "--out", "OUT"],
    ("motion-breakdown", "--json"): lambda t, d, c: ["motion-breakdown", t / "eval", d, "--json", "OUT"],
}


@pytest.mark.parametrize("command, option", sorted(OUTPUT_CASES))
def test_every_output_option_refuses_what_the_user_owns(tmp_path, tiny, capsys, command, option):
    """Each tagged output option, pointed at the user's own file or folder (and, for a folder, at one that
    holds the user's files), is refused with one line and the bytes stay; a dataset root (``generate
    --out``, ``fly --record``) is refused when it is a file."""
    from simvo.io.output_policy import OUTPUT_ATTR

    data, _, ckpt = tiny
    (tmp_path / "val").mkdir()
    (tmp_path / "eval").mkdir()
    spec = dict((a.option_strings[0], getattr(a, OUTPUT_ATTR)) for a in dict(_parsers())[command]._actions
                if getattr(a, OUTPUT_ATTR, None))[option]
    argv = OUTPUT_CASES[(command, option)](tmp_path, data, ckpt)
    if command == "generate":
        _fly_spec(tmp_path)
        argv[2] = _fly_spec(tmp_path)
    targets = []
    mine_file = tmp_path / "mine" / "notes.bin"
    targets.append((mine_file, _user_file(mine_file, bytes(range(256)) * 4)))
    if spec["folder"] and spec["policy"] != "dataset":
        folder = tmp_path / "mine_dir"
        targets.append((folder, _user_folder(folder, {"report.json": b"{}", "log.csv": b"1,2", "sub/x.txt": b"x"})))
    data_before = snapshot(data)
    for target, before in targets:
        code, err = cli(capsys, *[target if a == "OUT" else a for a in argv])
        assert_one_line_error(code, err)
        now = target.read_bytes() if target.is_file() else snapshot(target)
        assert now == before, (command, option, target)
    assert snapshot(data) == data_before


def test_stats_never_replaces_the_dataset_its_stats_or_user_files(tmp_path, tiny, capsys):
    _, climate, _ = tiny
    data = tmp_path / "D"
    c = copy_climate(climate, data / "ci_small" / "sunny")
    before = snapshot(data)
    # the battery's worst case: --json at the dataset's own HDF5 file (it exited 0 and destroyed the dataset)
    code, err = cli(capsys, "stats", "--data", data, "--flow-only", "--json", c / midair.SENSOR_RECORDS)
    assert_one_line_error(code, err, "input")
    assert snapshot(data) == before
    mine = tmp_path / "figures.json"
    _user_file(mine, b'{"mine": 1}')
    code, err = cli(capsys, "stats", "--data", data, "--flow", "--json", mine)
    assert_one_line_error(code, err, "--overwrite")
    assert mine.read_bytes() == b'{"mine": 1}'
    (tmp_path / "a_folder").mkdir()
    code, err = cli(capsys, "stats", "--data", data, "--flow-only", "--json", tmp_path / "a_folder")
    assert_one_line_error(code, err, "is a folder")
    # the user's own simvo_stats.json in the dataset is not simvo's: refused, kept
    (data / "simvo_stats.json").write_text('{"my": "notes"}')
    code, err = cli(capsys, "stats", "--data", data)
    assert_one_line_error(code, err, "not a simvo stats file")
    assert (data / "simvo_stats.json").read_text() == '{"my": "notes"}'
    assert cli(capsys, "stats", "--data", data, "--overwrite")[0] == 0
    doc = json.loads((data / "simvo_stats.json").read_text())
    assert doc["format"] and doc["num_frames"] == N_FRAMES
    assert cli(capsys, "stats", "--data", data, "--every", "2")[0] == 0  # simvo's own: replaced
    assert json.loads((data / "simvo_stats.json").read_text())["num_frames"] == N_FRAMES // 2
    # --flow-only on a colour-only dataset measured nothing: that is an error, not exit 0
    code, err = cli(capsys, "stats", "--data", data, "--flow-only")
    assert_one_line_error(code, err, "no depth")


def test_train_never_replaces_a_users_run_folder_or_writes_into_its_data(tmp_path, tiny, capsys, tiny_preset):
    data, _, _ = tiny
    run = tmp_path / "run"
    before = _user_folder(run, {"log.csv": b"epoch,loss\n1,0.5\n", "loss_curve.png": b"\x89PNG my plot"})
    base = ["train", "--data", data, "--preset", tiny_preset, "--epochs", "1", "--loader-workers", "0", "--quiet"]
    code, err = cli(capsys, *base, "--out", run)
    assert_one_line_error(code, err, "--overwrite")
    assert snapshot(run) == before
    data_before = snapshot(data)
    for out in (data, data / "Synth"):
        code, err = cli(capsys, *base, "--out", out)
        assert_one_line_error(code, err, "input")
    code, err = cli(capsys, *base, "--out", tmp_path / "r2", "--val", data)
    assert_one_line_error(code, err, "--val")
    code, err = cli(capsys, *base, "--out", tmp_path / "r3", "--cache-dir", data / "cache")
    assert_one_line_error(code, err, "input")
    a_file = tmp_path / "a_file"
    _user_file(a_file)
    code, err = cli(capsys, *base, "--out", tmp_path / "r4", "--cache-dir", a_file)
    assert_one_line_error(code, err, "not a folder")
    assert a_file.read_bytes() == b"my own notes" and snapshot(data) == data_before
    assert not (tmp_path / "r2").exists() and not (tmp_path / "r3").exists()


@pytest.mark.parametrize("lr, needle", [("1e30", "limit of 1"), ("2", "limit of 1")])
def test_train_learning_rate_is_bounded(tmp_path, tiny, capsys, tiny_preset, lr, needle):
    data, _, _ = tiny
    code, err = cli(capsys, "train", "--data", data, "--preset", tiny_preset, "--out", tmp_path / "run", "--lr", lr,
                    "--epochs", "1", "--loader-workers", "0", "--quiet")
    assert_one_line_error(code, err, needle)
    assert not (tmp_path / "run").exists()


def test_train_refuses_non_finite_init_weights(tmp_path, tiny, capsys, tiny_preset):
    data, _, ckpt = tiny
    doc = torch.load(ckpt, weights_only=True)
    doc["model_state"] = {k: torch.full_like(v, float("nan")) if v.is_floating_point() else v
                          for k, v in doc["model_state"].items()}
    bad = tmp_path / "nan.pt"
    torch.save(doc, bad)
    code, err = cli(capsys, "train", "--data", data, "--preset", tiny_preset, "--out", tmp_path / "run", "--init", bad,
                    "--epochs", "1", "--loader-workers", "0", "--quiet")
    assert_one_line_error(code, err, "non-finite")
    assert not (tmp_path / "run" / "last.pt").exists()


def test_training_stops_at_a_non_finite_loss_naming_the_epoch_and_keeps_the_last_good_checkpoint(
        tmp_path, tiny, capsys, tiny_preset, monkeypatch):
    from simvo.training import read_checkpoint, trainer

    data, _, _ = tiny
    calls = {"n": 0}
    real = trainer._run_epoch

    def epoch(model, loader, optimizer, ctx, cfg, ep, train):
        loss, n = real(model, loader, optimizer, ctx, cfg, ep, train)
        return (float("nan") if ep == 1 and train else loss), n  # the second epoch's loss diverges

    monkeypatch.setattr(trainer, "_run_epoch", epoch)
    run = tmp_path / "run"
    code, err = cli(capsys, "train", "--data", data, "--preset", tiny_preset, "--out", run, "--epochs", "3",
                    "--loader-workers", "0", "--quiet", "--batch-size", "2")
    assert_one_line_error(code, err, "epoch 2", "not finite", "last.pt (epoch 1)")
    assert read_checkpoint(run / "last.pt")["epoch"] == 1
    del calls


def test_fly_never_replaces_user_files_or_the_checkpoint(tmp_path, tiny, capsys):
    _, _, ckpt = tiny
    out = tmp_path / "flights"
    before = _user_folder(out, {"report.json": b'{"mine": true}', "path.png": b"my picture", "suite.md": b"# mine"})
    ck_before = ckpt.read_bytes()
    for extra in ((), ("--suite", "--missions", "ci_small_hop", "--seeds", "0")):
        code, err = cli(capsys, "fly", "--checkpoint", ckpt, "--out", out, "--quiet", *extra)
        assert_one_line_error(code, err, "--overwrite")
    assert snapshot(out) == before
    mine = tmp_path / "mine.rrd"
    _user_file(mine, b"my recording")
    for target, needle in ((mine, "--overwrite"), (ckpt, "input")):
        code, err = cli(capsys, "fly", "--checkpoint", ckpt, "--out", tmp_path / "new", "--rerun", target, "--quiet")
        assert_one_line_error(code, err, needle)
    assert mine.read_bytes() == b"my recording" and ckpt.read_bytes() == ck_before
    assert not (tmp_path / "new").exists()  # refused before the flight


@pytest.mark.parametrize("option", ["--out", "--record", "--rerun"])
def test_fly_output_at_a_file_or_under_one_is_one_line(tmp_path, tiny, capsys, option):
    _, _, ckpt = tiny
    a_file = tmp_path / "file"
    _user_file(a_file)
    extra = [] if option == "--out" else ["--out", tmp_path / "o"]
    for target in ((a_file,) if option != "--rerun" else ()) + (a_file / "x",):
        code, err = cli(capsys, "fly", "--checkpoint", ckpt, option, target, *extra, "--quiet")
        assert_one_line_error(code, err)
    assert a_file.read_bytes() == b"my own notes"


def test_dagger_never_deletes_a_users_partial_folder(tmp_path, tiny, capsys):
    """The battery's case: the user's own ``recordings/.round_0.partial/precious.txt`` was deleted."""
    from simvo.io.output_policy import claim_folder

    data, _, ckpt = tiny
    val = tmp_path / "val"
    copy_climate(tiny[1], val / "Synth" / "sunny")
    out = tmp_path / "dagger"
    precious = out / "recordings" / ".round_0.partial" / "precious.txt"
    _user_file(precious, b"precious")
    argv = ["dagger", "--checkpoint", ckpt, "--data", data, "--val", val, "--out", out, "--quiet", "--rounds", "1"]
    code, err = cli(capsys, *argv)
    assert_one_line_error(code, err, "--overwrite")  # a folder simvo did not write
    assert precious.read_bytes() == b"precious"
    claim_folder(out, "dagger-run", trees=("recordings",))  # even inside simvo's own run folder
    code, err = cli(capsys, *argv)
    assert_one_line_error(code, err, "simvo did not make it")
    assert precious.read_bytes() == b"precious"
    for bad, needle in ((["--out", data], "input"), (["--val", data], "--val")):
        code, err = cli(capsys, *argv[:-6], *[a for a in argv[-6:] if a not in ()], *bad)
        assert_one_line_error(code, err, needle)


def test_study_summary_never_replaces_a_users_tables(tmp_path, tiny, capsys):
    data, _, _ = tiny
    out = tmp_path / "study"
    before = _user_folder(out, {"study.md": b"# my study", "study.json": b"{}"})
    code, err = cli(capsys, "study", "--data", data, "--val", data, "--out", out, "--summary-only")
    assert_one_line_error(code, err, "--overwrite")
    assert snapshot(out) == before
    a_file = tmp_path / "f"
    _user_file(a_file)
    code, err = cli(capsys, "study", "--data", data, "--val", data, "--out", a_file, "--summary-only")
    assert_one_line_error(code, err, "not a folder")
    code, err = cli(capsys, "study", "--data", data, "--val", data, "--out", tmp_path / "s2", "--seeds", "-1")
    assert_one_line_error(code, err, "--seeds")


@pytest.mark.parametrize("kind", ["user", "folder", "binary", "under-a-file", "proc"])
def test_bench_out_is_checked_before_the_benchmark_runs(tmp_path, capsys, monkeypatch, kind):
    import simvo.bench.env as bench_env

    monkeypatch.setattr(bench_env, "bench_env", lambda **kw: pytest.fail("the benchmark ran"))
    a_file = tmp_path / "mine.md"
    _user_file(a_file, b"# My notes\n\nimportant")
    binary = tmp_path / "blob.md"
    _user_file(binary, bytes(range(256)))
    out = {"user": a_file, "folder": tmp_path, "binary": binary, "under-a-file": a_file / "B.md",
           "proc": Path("/proc/simvo-bench/B.md")}[kind]
    code, err = cli(capsys, "bench", "env", "--quick", "--out", out)
    assert_one_line_error(code, err)
    assert a_file.read_bytes() == b"# My notes\n\nimportant" and binary.read_bytes() == bytes(range(256))


def test_bench_updates_only_a_file_it_began(tmp_path, capsys, monkeypatch):
    import simvo.bench.env as bench_env

    monkeypatch.setattr(bench_env, "bench_env", lambda **kw: [{"steps_per_s": 12.5}])
    out = tmp_path / "B.md"
    assert cli(capsys, "bench", "env", "--quick", "--out", out)[0] == 0
    text = out.read_text()
    assert text.startswith("# Benchmarks") and "<!-- bench:env -->" in text and "12.5" in text
    out.write_text(text + "\nmy remark kept\n")
    assert cli(capsys, "bench", "env", "--quick", "--out", out)[0] == 0
    assert "my remark kept" in out.read_text() and out.read_text().count("<!-- bench:env -->") == 1
    theirs = tmp_path / "README.md"  # a Markdown file simvo did not begin: it used to gain a section
    theirs.write_text("# My project\n")
    code, err = cli(capsys, "bench", "env", "--quick", "--out", theirs)
    assert_one_line_error(code, err, "simvo did not begin it")
    assert theirs.read_text() == "# My project\n"
    assert cli(capsys, "bench", "env", "--quick", "--out", theirs, "--overwrite")[0] == 0
    assert theirs.read_text().startswith("# Benchmarks")


def test_generate_keeps_a_users_file_that_looks_like_a_temporary(tmp_path):
    """A user's ``.holiday.tmp-999999`` beside simvo's image folders (it used to be deleted as a stale
    temporary by its name); simvo's own marked leftovers of a dead writer are still removed."""
    from simvo.io.atomic import make_temp_dir, write_temp_marker
    from simvo.io.staging import ImageFolders

    views = tmp_path / "ci_small" / "sunny" / "color_left"
    holiday = views / ".holiday.tmp-999999"
    _user_file(holiday, b"holiday photos")
    folder = views / ".trajectory_0001.tmp-999998"
    folder.mkdir()
    (folder / "a.JPEG").write_bytes(b"mine")
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = make_temp_dir(views, "trajectory_0000")
    write_temp_marker(stale, "trajectory_0000", pid=dead.pid)
    with ImageFolders(views.parent, "trajectory_0000", ["color_left"]) as tmp:
        assert tmp["color_left"].is_dir()
    assert holiday.read_bytes() == b"holiday photos" and (folder / "a.JPEG").read_bytes() == b"mine"
    assert not stale.exists()


# ----------------------------------------------------------------------------- one line, not a traceback


def test_an_unexpected_error_is_one_line_and_debug_shows_the_traceback(capsys, monkeypatch):
    import simvo.commands.info as info

    def boom(args):
        raise RuntimeError("kaboom\nsecond line")

    monkeypatch.setattr(info, "run", boom)
    code, err = cli(capsys, "info")
    assert code == 1 and "Traceback" not in err and err.count("\n") == 1 and "RuntimeError: kaboom" in err
    assert "--debug" in err
    code, err = cli(capsys, "info", "--debug")
    assert code == 1 and "Traceback" in err
    monkeypatch.setenv("SIMVO_DEBUG", "1")
    code, err = cli(capsys, "info")
    assert code == 1 and "Traceback" in err


def test_a_huge_error_message_is_cut(capsys, monkeypatch):
    import simvo.commands.info as info
    from simvo.errors import ConfigError

    def huge(args):
        raise ConfigError("x" * 10_000_000)

    monkeypatch.setattr(info, "run", huge)
    code, err = cli(capsys, "info")
    assert code == 2 and len(err) < 2100 and "characters cut" in err


def _write_poses(tmp_path: Path, gt_scale: float, est_scale: float) -> tuple[Path, Path]:
    from simvo.io.poses import write_kitti_poses

    n = 40
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, 0, 3] = np.arange(n) * 0.5
    T[:, 1, 3] = np.sin(np.arange(n) / 5.0)
    gt, est = T.copy(), T.copy()
    gt[20:, :3, 3] *= gt_scale
    est[20:, :3, 3] *= est_scale
    write_kitti_poses(tmp_path / "gt.txt", gt)
    write_kitti_poses(tmp_path / "est.txt", est)
    return tmp_path / "gt.txt", tmp_path / "est.txt"


@pytest.mark.parametrize("gt_scale, est_scale, extra, needle", [
    (1e30, 1.0, (), "beyond the limit"),
    (1e306, 1.0, (), "beyond the limit"),  # translations of ~1e307 m: the SVD did not converge (LinAlgError)
    (1.0, 1e306, (), "too large to align"),
    (1.0, 1.0, ("--rate", "1e30"), "limit"),
])
def test_metrics_with_absurd_poses_or_rates_is_one_line(tmp_path, capsys, gt_scale, est_scale, extra, needle):
    gt, est = _write_poses(tmp_path, gt_scale, est_scale)
    code, err = cli(capsys, "metrics", gt, est, *extra)
    assert_one_line_error(code, err, needle)


def test_view_spawn_without_a_display_is_one_line(tiny, capsys, monkeypatch):
    data, _, _ = tiny
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    code, err = cli(capsys, "view", data, "--spawn")
    assert_one_line_error(code, err, "display")


@pytest.fixture
def regression_env(tmp_path, monkeypatch):
    """simvo.jobs.regression pointed at copies of its inputs (each test breaks one); rendering fails the test."""
    from simvo.jobs import regression

    recipe = tmp_path / "recipe.yaml"
    recipe.write_text(regression.RECIPE.read_text())
    goldens = tmp_path / "goldens.json"
    goldens.write_text(regression.GOLDENS.read_text())
    monkeypatch.setattr(regression, "RECIPE", recipe)
    monkeypatch.setattr(regression, "GOLDENS", goldens)
    monkeypatch.setattr(regression, "render_test_flights", lambda *a, **k: pytest.fail("rendered before the checks"))
    return regression, recipe, goldens


@pytest.mark.parametrize("broken, needle", [
    ("recipe-garbage", "recipe.yaml"),
    ("recipe-no-test", "no test split"),
    ("checkpoint", "checkpoints missing"),
    ("goldens-garbage", "goldens"),
    ("goldens-missing", "goldens"),
])
def test_regression_entry_point_errors_are_one_line_before_any_rendering(regression_env, tmp_path, capsys, monkeypatch,
                                                                         broken, needle):
    regression, recipe, goldens = regression_env
    if broken == "recipe-garbage":
        recipe.write_bytes(b"{[: : :\n\t- ]")
    elif broken == "recipe-no-test":
        doc = yaml.safe_load(recipe.read_text())
        doc["splits"].pop("test")
        recipe.write_text(yaml.safe_dump(doc))
    elif broken == "checkpoint":
        monkeypatch.setattr(regression, "CHECKPOINTS", {"SelfAttentionVO": tmp_path / "none.pt",
                                                        "DeepVO": tmp_path / "none2.pt"})
    elif broken == "goldens-garbage":
        goldens.write_text('{"metrics": "garbage"}')
    else:
        goldens.unlink()
    code = regression.main([])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err and err.count("\n") == 1 and needle in err, err


def test_regression_removes_its_rendered_data_when_stopped(regression_env, tmp_path, capsys, monkeypatch):
    """SIGTERM (what ``timeout`` sends) while rendering: the temporary data goes (it stayed, 15 MB each time)."""
    import signal
    import tempfile

    regression, _, _ = regression_env
    scratch = tmp_path / "systemp"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    seen = []

    def render(out_root, climates=None):
        seen.append(Path(out_root).parent)
        Path(out_root).mkdir(parents=True)
        (Path(out_root) / "frame.JPEG").write_bytes(b"x" * 1000)
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)
        pytest.fail("SIGTERM did not stop the run")

    monkeypatch.setattr(regression, "render_test_flights", render)
    code = regression.main([])
    err = capsys.readouterr().err
    assert code == 128 + signal.SIGTERM and "interrupted" in err and "Traceback" not in err
    assert seen and seen[0].parent == scratch and list(scratch.iterdir()) == []


def test_regression_and_motion_breakdown_are_subcommands(capsys):
    from simvo.cli import build_parser

    for name in ("regression", "motion-breakdown"):
        with pytest.raises(SystemExit) as exc:
            build_parser().parse_args([name, "--help"])
        assert exc.value.code == 0
    assert "--update" in capsys.readouterr().out


def test_python_m_regression_prints_one_line(tmp_path):
    """The ``python -m`` entry point itself, as a user runs it (a missing goldens file here)."""
    code = ("import sys, pathlib; import simvo.jobs.regression as r; "
            f"r.GOLDENS = pathlib.Path({str(tmp_path / 'none.json')!r}); sys.exit(r.main(sys.argv[1:]))")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr
    assert "goldens" in proc.stderr


# ----------------------------------------------------------------------------- bounds, hangs, accepted nonsense


MISSION = """\
type: mission
name: m
scene: ci_small
start: {{position_m: [-14.0, -8.0, 1.5]}}
waypoints: [[-9.0, -8.0, 2.5]]
goal_radius_m: {radius}
time_limit_s: {limit}
cruise_speed_mps: {speed}
"""


@pytest.mark.parametrize("radius, limit, speed, needle", [
    (1e-6, 1e9, 2.5, "time_limit_s"),       # ran without end
    (1e-6, 20.0, 2.5, "goal_radius_m"),     # a micrometre: never reached
    (1e9, 20.0, 2.5, "goal_radius_m"),      # success at the start
    (1.5, 20.0, 1e6, "cruise_speed_mps"),
])
def test_missions_are_bounded_before_the_flight(tmp_path, tiny, capsys, radius, limit, speed, needle):
    _, _, ckpt = tiny
    spec = tmp_path / "m.yaml"
    spec.write_text(MISSION.format(radius=f"{radius:.7f}", limit=f"{limit:.1f}", speed=f"{speed:.1f}"))
    t0 = time.monotonic()
    code, err = cli(capsys, "fly", spec, "--checkpoint", ckpt, "--out", tmp_path / "o", "--quiet")
    assert_one_line_error(code, err, needle, "limit" if needle != "goal_radius_m" or radius < 1 else "start")
    assert time.monotonic() - t0 < 30 and not (tmp_path / "o" / "report.json").exists()


@pytest.mark.parametrize("argv, needle", [
    (["fly", "--resolution", "100000"], "4096"),
    (["fly", "--resolution", "1"], "16"),
    (["dagger", "--resolution", "100000", "--data", "d", "--val", "v"], "4096"),
    (["stream", "x", "--checkpoint", "c", "--rate", "1e30"], "limit"),
    (["stream", "x", "--checkpoint", "c", "--threads", "100000"], "limit"),
    (["stats", "--threads", "100000"], "limit"),
    (["train", "--loader-workers", "100000"], "limit"),
    (["generate", "--jobs", "100000", "--quiet"], "limit"),
    (["study", "--data", ".", "--val", ".", "--jobs", "100000"], "limit"),
])
def test_numbers_that_size_work_are_bounded_with_the_limit_named(tmp_path, capsys, monkeypatch, argv, needle):
    monkeypatch.chdir(tmp_path)
    t0 = time.monotonic()
    code, err = cli(capsys, *argv)
    assert_one_line_error(code, err.replace(f"simvo {argv[0]}: error:", "error:"), needle)
    assert time.monotonic() - t0 < 20  # checked before any work (threads: it died of signal 11 after 99 s)
    assert sorted(p.name for p in tmp_path.iterdir()) == []


@pytest.mark.parametrize("speed", ["1.0e+9", "31"])
def test_waypoint_speeds_are_bounded_by_the_drone(tmp_path, capsys, speed):
    spec = tmp_path / "fast.yaml"
    spec.write_text(SLOW_FLIGHT.format(speed=speed, accel=4.0))
    code, err = cli(capsys, "generate", "--flight", spec, "--out", tmp_path / "out", "--quiet", "--resolution", "32")
    assert_one_line_error(code, err, "speed_mps", "limit of 30 m/s")
    assert not list((tmp_path / "out").rglob("*.JPEG")) if (tmp_path / "out").exists() else True


def test_a_yaml_alias_bomb_is_one_short_line(tmp_path, capsys):
    lines = ['a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    for prev, name in zip("abcdefgh", "bcdefghi"):
        lines.append(f"{name}: &{name} [" + ",".join([f"*{prev}"] * 9) + "]")
    bomb = tmp_path / "bomb.yaml"
    bomb.write_text("\n".join(lines) + "\ntype: waypoints\nname: bomb\n")
    t0 = time.monotonic()
    for argv in (("generate", "--flight", bomb, "--out", tmp_path / "o", "--quiet"),
                 ("fly", bomb, "--out", tmp_path / "f", "--quiet", "--nav", "groundtruth")):
        code, err = cli(capsys, *argv)
        assert_one_line_error(code, err, "aliases expanded")
        assert len(err) < 500
    assert time.monotonic() - t0 < 20
    big = tmp_path / "big.yaml"
    big.write_bytes(b"# padding\n" * 200_000)
    code, err = cli(capsys, "generate", "--flight", big, "--out", tmp_path / "o", "--quiet")
    assert_one_line_error(code, err, "limit")


def test_generate_refuses_nonsense_outputs_and_an_empty_climate_list(tmp_path, capsys, monkeypatch):
    spec_dir = tmp_path / "out"
    spec_dir.mkdir()
    spec = spec_dir / "short.yaml"
    spec.write_text(SHORT_FLIGHT)
    code, err = cli(capsys, "generate", "--flight", spec, "--out", spec_dir, "--quiet", "--resolution", "32")
    assert_one_line_error(code, err, "holds the input")  # the spec inside --out
    code, err = cli(capsys, "generate", "--out", "/", "--quiet", "--resolution", "32")
    assert_one_line_error(code, err, "root")
    monkeypatch.chdir(spec_dir)
    code, err = cli(capsys, "generate", "--out", "..", "--quiet", "--resolution", "32")
    assert_one_line_error(code, err, "above the working folder")
    code, err = cli(capsys, "generate", "--out", tmp_path / "o2", "--quiet", "--climates", ",")
    assert_one_line_error(code, err, "--climates")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"] and [p.name for p in spec_dir.iterdir()] == ["short.yaml"]


# ----------------------------------------------------------------------------- reads inside the root, frame sizes


def test_stream_image_folder_does_not_follow_a_symlink_outside_it(tmp_path, tiny, capsys):
    _, climate, ckpt = tiny
    secret, _ = _secret(tmp_path)
    folder = tmp_path / "frames"
    shutil.copytree(climate / "color_left" / "trajectory_0000", folder)
    (folder / "000005.JPEG").unlink()
    (folder / "000005.JPEG").symlink_to(secret)
    out = tmp_path / "p.jsonl"
    code, err = cli(capsys, "stream", folder, "--checkpoint", ckpt, "--out", out, *STREAM)
    assert_one_line_error(code, err, "outside the image folder", "000005.JPEG")
    assert not out.exists()


def test_a_frame_of_another_size_is_an_error_naming_it(tmp_path, tiny, capsys):
    """A 200x300 PNG named .JPEG among 64x64 JPEGs was accepted by view, evaluate, stats and stream (exit 0)."""
    _, climate, ckpt = tiny
    data = tmp_path / "data"
    c = copy_climate(climate, data / "Synth" / "sunny")
    odd = c / "color_left" / "trajectory_0000" / "000007.JPEG"
    ok, png = cv2.imencode(".png", np.full((200, 300, 3), 128, np.uint8))
    odd.write_bytes(png.tobytes())
    for argv in (("view", data, "--out", tmp_path / "v.rrd"),
                 ("evaluate", "--checkpoint", ckpt, "--data", data, "--out", tmp_path / "e", *EVAL),
                 ("stats", "--data", data)):
        code, err = cli(capsys, *argv)
        err = "\n".join(ln for ln in err.splitlines() if "%|" not in ln)  # progress bars
        assert_one_line_error(code, err, "000007.JPEG", "300x200 px", "64x64")
    assert not (tmp_path / "v.rrd").exists() and not (tmp_path / "e").exists()
    assert not (data / "simvo_stats.json").exists()
    out = tmp_path / "p.jsonl"
    code, err = cli(capsys, "stream", c / "color_left" / "trajectory_0000", "--checkpoint", ckpt, "--out", out, *STREAM)
    assert_one_line_error(code, err, "000007.JPEG", "300x200 px")
    assert [json.loads(ln)["index"] for ln in out.read_text().splitlines()] == list(range(7))  # the poses before it
