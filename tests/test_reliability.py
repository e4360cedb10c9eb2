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
