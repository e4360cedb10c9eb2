"""``simvo stream`` end to end: folders, Mid-Air trajectories, video files, a real UDP stream, sinks, failures."""

import json
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from simvo.cli import main
from simvo.data.normalization import Normalization
from simvo.data.synthetic import write_textured_plane_climate
from simvo.data.transforms import resize_rgb
from simvo.inference import TensorFrames, compose_pose6, predict_pose6
from simvo.io import midair
from simvo.io.images import read_color
from simvo.models import build_model
from simvo.models.presets import ModelPreset
from simvo.training.checkpoints import load_model, save_checkpoint

ROOT = Path(__file__).resolve().parents[1]
TINY = ModelPreset(name="tiny", image_width_px=64, image_height_px=64, channel_multiplier=0.0625, rnn_hidden_size=8,
                   rnn_num_layers=2, attention_layers=1, attention_heads=2, head_hidden_size=8)
NORM = Normalization((0.4, 0.5, 0.6), (0.2, 0.25, 0.3))
WINDOW, OVERLAP = 10, 4
N_FRAMES = 40
COMMON = ["--window", str(WINDOW), "--overlap", str(OVERLAP), "--threads", "1", "--stats-interval", "0",
          "--precision", "fp32"]  # exact: these tests compare with simvo evaluate's poses
FFMPEG = shutil.which("ffmpeg")
needs_ffmpeg = pytest.mark.skipif(FFMPEG is None, reason="ffmpeg is not installed (scripts/setup.sh installs it; "
                                                         "CI has it): the network-stream tests need a real sender")


#: tiny models: one torch thread (conftest's one_torch_thread) for every test here
pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """A one-trajectory Mid-Air climate of 40 frames at 64 px and a tiny SelfAttentionVO checkpoint."""
    root = tmp_path_factory.mktemp("streamcli")
    climate = write_textured_plane_climate(root / "Synth" / "sunny", num_trajectories=1, num_frames=N_FRAMES,
                                           size_px=64, seed=5)
    torch.manual_seed(0)
    model = build_model("selfattention", TINY)
    with torch.no_grad():  # drone-like motion magnitudes (see tests/test_stream_engine.py)
        model.fc[-1].weight.mul_(0.1)
        model.fc[-1].bias.mul_(0.1)
    ckpt = save_checkpoint(root / "tiny.pt", {"model_kind": "selfattention", "preset": TINY.to_dict(),
                                              "model_state": model.state_dict(), "normalization": NORM.to_dict(),
                                              "epoch": 0})
    return climate, ckpt


def images_of(climate: Path) -> list[Path]:
    return midair.open_climate(climate).trajectory("trajectory_0000").image_paths()


def offline(ckpt, rgb_frames) -> tuple[np.ndarray, np.ndarray]:
    """(N, 4, 4) poses and (N-1, 6) motions of ``simvo evaluate``'s inference on these RGB frames."""
    model, meta = load_model(ckpt)
    w, h = meta.preset.input_size_wh
    x = torch.stack([meta.normalization.apply_uint8(resize_rgb(f, w, h)) for f in rgb_frames])
    pose6 = predict_pose6(model, TensorFrames(x), window=WINDOW, overlap=OVERLAP)
    return compose_pose6(pose6, np.arange(len(rgb_frames)) / 25.0).as_matrices(), pose6


def read_lines(path: Path) -> list[dict]:
    return [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]


def poses_of(lines: list[dict]) -> np.ndarray:
    """(N, 4, 4) from the JSON lines' position_xyz / quat_wxyz."""
    from simvo import geometry as geo

    quats = np.array([r["quat_wxyz"] for r in lines])
    return geo.se3_from_quat_pos(quats, np.array([r["position_xyz"] for r in lines]))


def assert_matches_offline(lines, T_off, pose6_off, n=None):
    n = len(T_off) if n is None else n
    finals = [r for r in lines if r["final"]]
    assert [r["index"] for r in finals] == list(range(n))
    assert np.abs(poses_of(finals) - T_off[:n]).max() < 1e-5
    assert finals[0]["pose6"] is None
    assert np.abs(np.array([r["pose6"] for r in finals[1:]]) - pose6_off[: n - 1]).max() < 1e-5


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def udp_port_bound(port: int) -> bool:
    """Whether some process listens on UDP ``port`` (Linux /proc/net/udp)."""
    try:
        rows = Path("/proc/net/udp").read_text().splitlines()[1:]
    except OSError:
        return False
    return any(int(r.split()[1].split(":")[1], 16) == port for r in rows)


# ----------------------------------------------------------------------------- files, folders, Mid-Air


def test_midair_trajectory_streams_the_offline_poses(tmp_path, tiny):
    climate, ckpt = tiny
    T_off, p_off = offline(ckpt, [read_color(p) for p in images_of(climate)])
    runs = {"climate": [str(climate), "--trajectory", "trajectory_0000"],
            "path": [str(climate / "trajectory_0000")],
            "folder": [str(climate / "color_left" / "trajectory_0000")]}
    for name, src in runs.items():
        out = tmp_path / f"{name}.jsonl"
        assert main(["stream", *src, "--checkpoint", str(ckpt), "--out", str(out), *COMMON]) == 0
        lines = read_lines(out)
        assert_matches_offline(lines, T_off, p_off)
        assert np.allclose([r["timestamp_s"] for r in lines], np.arange(N_FRAMES) / 25.0)
        assert [r["source_index"] for r in lines] == list(range(N_FRAMES))
        assert all(r["latency_s"] >= 0 for r in lines)


def test_tum_and_kitti_outputs_read_back_as_the_offline_poses(tmp_path, tiny, capsys):
    """--format tum|kitti: simvo.io.poses (and evo's file_interface when installed) read the files back
    as simvo evaluate's poses; provisional poses are not written; UDP takes JSON lines only."""
    from simvo.io.poses import read_kitti_matrices, read_tum_trajectory

    climate, ckpt = tiny
    T_off, _ = offline(ckpt, [read_color(p) for p in images_of(climate)])
    src = [str(climate), "--trajectory", "trajectory_0000", "--checkpoint", str(ckpt), *COMMON, "--emit", "provisional"]
    assert main(["stream", *src, "--format", "tum", "--out", str(tmp_path / "p.tum")]) == 0
    assert main(["stream", *src, "--format", "kitti", "--out", str(tmp_path / "p.kitti")]) == 0
    tum = read_tum_trajectory(tmp_path / "p.tum")
    np.testing.assert_allclose(tum.timestamps_s, np.arange(N_FRAMES) / 25.0, atol=1e-9)
    assert np.abs(tum.as_matrices() - T_off).max() < 1e-5
    kitti = read_kitti_matrices(tmp_path / "p.kitti")
    assert kitti.shape == (N_FRAMES, 4, 4) and np.abs(kitti - T_off).max() < 1e-5
    try:
        from evo.tools import file_interface
    except ImportError:
        pass
    else:
        e_tum = file_interface.read_tum_trajectory_file(str(tmp_path / "p.tum"))
        e_kitti = file_interface.read_kitti_poses_file(str(tmp_path / "p.kitti"))
        assert np.abs(np.array(e_tum.poses_se3) - T_off).max() < 1e-5
        assert np.abs(np.array(e_kitti.poses_se3) - T_off).max() < 1e-5
    capsys.readouterr()
    assert main(["stream", *src, "--format", "tum", "--out", "udp://127.0.0.1:9"]) == 2
    assert "UDP sends JSON lines" in capsys.readouterr().err


def test_default_precision_is_auto_and_says_what_it_picked(tmp_path, tiny, capsys):
    from simvo.stream.precision import auto_precision

    climate, ckpt = tiny
    T_off, p_off = offline(ckpt, [read_color(p) for p in images_of(climate)])
    out = tmp_path / "auto.jsonl"
    common = COMMON[:-2]  # no --precision
    assert main(["stream", str(climate / "trajectory_0000"), "--checkpoint", str(ckpt), "--out", str(out), *common]) == 0
    pick = auto_precision("cpu")[0]
    assert f"precision auto -> {pick}" in capsys.readouterr().err
    finals = [r for r in read_lines(out) if r["final"]]
    assert [r["index"] for r in finals] == list(range(N_FRAMES))
    err = np.abs(np.array([r["pose6"] for r in finals[1:]]) - p_off).max()
    if pick == "fp32":
        assert err < 1e-5
    else:  # bf16 products: close to the fp32 motions, not equal
        assert 0 < err < 0.05 * np.abs(p_off).max()


def test_stdout_provisional_rerun_and_max_frames(tmp_path, tiny, capsys):
    climate, ckpt = tiny
    T_off, p_off = offline(ckpt, [read_color(p) for p in images_of(climate)[:23]])
    rrd = tmp_path / "run.rrd"
    assert main(["stream", str(climate / "trajectory_0000"), "--checkpoint", str(ckpt), "--out", "-", "--emit",
                 "provisional", "--max-frames", "23", "--rerun", str(rrd), *COMMON]) == 0
    captured = capsys.readouterr()
    lines = [json.loads(s) for s in captured.out.splitlines()]
    assert_matches_offline(lines, T_off, p_off)                     # the first 23 frames, as offline on 23 frames
    prov = [r for r in lines if not r["final"]]
    assert prov and all("latency_s" not in r for r in prov)
    assert {r["index"] for r in prov} == set(range(1, 23)) - {9, 15, 21}  # frames that complete a window: none
    assert "batches of 6 frames" in captured.err and "--max-frames 23 reached" in captured.err
    assert rrd.is_file() and rrd.stat().st_size > 1000


def test_udp_output(tmp_path, tiny):
    climate, ckpt = tiny
    port = free_udp_port()
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", port))
    rx.settimeout(2.0)
    try:
        assert main(["stream", str(climate / "trajectory_0000"), "--checkpoint", str(ckpt),
                     "--out", f"udp://127.0.0.1:{port}", "--max-frames", "16", *COMMON]) == 0
        got = [json.loads(rx.recv(65536).decode()) for _ in range(16)]
    finally:
        rx.close()
    ref = tmp_path / "ref.jsonl"
    main(["stream", str(climate / "trajectory_0000"), "--checkpoint", str(ckpt), "--out", str(ref), "--max-frames",
          "16", *COMMON])
    want = read_lines(ref)
    assert [r["index"] for r in got] == list(range(16))
    assert np.allclose([r["position_xyz"] for r in got], [r["position_xyz"] for r in want], atol=1e-12)


def write_avi(path: Path, frames_rgb) -> Path:
    h, w = frames_rgb[0].shape[:2]
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 25.0, (w, h))
    assert vw.isOpened()
    for f in frames_rgb:
        vw.write(cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
    vw.release()
    return path


def decode_video(path) -> list[np.ndarray]:
    cap = cv2.VideoCapture(str(path), cv2.CAP_FFMPEG)
    out = []
    while True:
        ok, bgr = cap.read()
        if not ok:
            break
        out.append(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
    cap.release()
    return out


def test_video_file_matches_offline_on_the_decoded_frames(tmp_path, tiny, capsys):
    climate, ckpt = tiny
    video = write_avi(tmp_path / "flight.avi", [read_color(p) for p in images_of(climate)])
    decoded = decode_video(video)  # lossy codec: the reference is the decoded frames, not the JPEGs
    assert len(decoded) == N_FRAMES
    T_off, p_off = offline(ckpt, decoded)
    out = tmp_path / "video.jsonl"
    assert main(["stream", str(video), "--checkpoint", str(ckpt), "--out", str(out), *COMMON]) == 0
    lines = read_lines(out)
    assert_matches_offline(lines, T_off, p_off)
    assert np.allclose([r["timestamp_s"] for r in lines], np.arange(N_FRAMES) / 25.0, atol=1e-3)
    assert "end of file (40 frames)" in capsys.readouterr().err


def test_source_that_breaks_mid_way_keeps_every_pose_so_far_and_exits_non_zero(tmp_path, tiny, capsys):
    climate, ckpt = tiny
    folder = tmp_path / "frames"
    shutil.copytree(climate / "color_left" / "trajectory_0000", folder)
    (folder / "000025.JPEG").write_bytes(b"not a jpeg")  # the stream breaks at frame 25
    T_off, p_off = offline(ckpt, [read_color(p) for p in sorted(folder.glob("*.JPEG"))[:25]])
    out = tmp_path / "broken.jsonl"
    assert main(["stream", str(folder), "--checkpoint", str(ckpt), "--out", str(out), *COMMON]) == 2
    assert_matches_offline(read_lines(out), T_off, p_off)  # 25 poses: the short last window ran at the end
    err = capsys.readouterr().err
    assert "unreadable image at frame 25" in err and "25 final poses written" in err
    assert "simvo: error:" in err and "ended in error" in err and "Traceback" not in err


def test_dropping_frames_keeps_indices_dense_and_counts_drops(tmp_path, tiny, capsys):
    climate, ckpt = tiny
    out = tmp_path / "drop.jsonl"
    assert main(["stream", str(climate / "trajectory_0000"), "--checkpoint", str(ckpt), "--out", str(out),
                 "--drop-policy", "oldest", "--queue", "1", *COMMON]) == 0
    lines = read_lines(out)
    err = capsys.readouterr().err
    dropped = int(err.split(" dropped,")[0].rsplit(", ", 1)[1])
    assert len(lines) + dropped == N_FRAMES
    assert [r["index"] for r in lines] == list(range(len(lines)))
    src = [r["source_index"] for r in lines]
    assert src == sorted(set(src)) and src[-1] <= N_FRAMES - 1


def test_bad_sources_are_one_line_errors(tmp_path, tiny, capsys):
    climate, ckpt = tiny
    assert main(["stream", str(tmp_path / "nothing_here"), "--checkpoint", str(ckpt), *COMMON]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "source not found" in err
    assert main(["stream", str(climate), "--trajectory", "trajectory_0042", "--checkpoint", str(ckpt), *COMMON]) == 2
    assert "no 'trajectory_0042'" in capsys.readouterr().err
    port = free_udp_port()
    assert main(["stream", f"udp://127.0.0.1:{port}", "--checkpoint", str(ckpt), "--timeout", "1", *COMMON]) == 2
    err = capsys.readouterr().err
    assert "no stream at" in err and "Traceback" not in err


# ----------------------------------------------------------------------------- a real network stream


def ffmpeg_cmd(pattern: Path, *, realtime: bool, out: str, muxer: tuple = ("-f", "mpegts")) -> list[str]:
    """The brief's sender: JPEG frames at 25 fps, MPEG-2 video (single-threaded, bit-exact), MPEG-TS by default."""
    cmd = [FFMPEG, "-hide_banner", "-loglevel", "error", "-nostdin"]
    cmd += ["-re"] if realtime else []
    cmd += ["-f", "image2", "-framerate", "25", "-i", str(pattern)]
    return cmd + ["-c:v", "mpeg2video", "-q:v", "2", "-threads", "1", "-flags", "+bitexact", *muxer, "-y", out]


def start_receiver(ckpt, port: int, out: Path, *extra) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "simvo", "stream", f"udp://127.0.0.1:{port}", "--checkpoint", str(ckpt),
           "--out", str(out), "--drop-policy", "none", *COMMON, *extra]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    t0 = time.monotonic()
    while not udp_port_bound(port):  # the receiver must listen before the first packet is sent
        if proc.poll() is not None or time.monotonic() - t0 > 90:
            proc.kill()
            pytest.fail(f"simvo stream did not start listening on udp port {port}: {proc.stderr.read()}")
        time.sleep(0.1)
    return proc


@pytest.mark.slow
@needs_ffmpeg
def test_udp_mpegts_stream_matches_offline_on_the_same_decoded_frames(tmp_path, tiny):
    climate, ckpt = tiny
    pattern = climate / "color_left" / "trajectory_0000" / "%06d.JPEG"
    ts_file = tmp_path / "flight.ts"
    subprocess.run(ffmpeg_cmd(pattern, realtime=False, out=str(ts_file)), check=True, timeout=60)
    decoded = decode_video(ts_file)  # offline: the same bitstream decoded by OpenCV
    assert len(decoded) == N_FRAMES
    T_off, p_off = offline(ckpt, decoded)

    port = free_udp_port()
    out = tmp_path / "udp.jsonl"
    proc = start_receiver(ckpt, port, out, "--timeout", "2", "--retries", "0")
    subprocess.run(ffmpeg_cmd(pattern, realtime=True, out=f"udp://127.0.0.1:{port}?pkt_size=1316"), check=True,
                   timeout=60)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    lines = read_lines(out)
    assert len(lines) == N_FRAMES, f"received {len(lines)} of {N_FRAMES} frames: {err}"
    assert_matches_offline(lines, T_off, p_off)
    assert np.allclose([r["timestamp_s"] for r in lines], np.arange(N_FRAMES) / 25.0, atol=1e-3)
    assert "stream lost after frame 40" in err and "Traceback" not in err


@pytest.mark.slow
@needs_ffmpeg
def test_udp_stream_killed_mid_way_ends_with_a_message_and_all_poses(tmp_path, tiny):
    climate, ckpt = tiny
    src = climate / "color_left" / "trajectory_0000"
    long_dir = tmp_path / "long"  # 120 frames (the flight three times over): 4.8 s of stream
    long_dir.mkdir()
    for i in range(120):
        shutil.copy(src / f"{i % N_FRAMES:06d}.JPEG", long_dir / f"{i:06d}.JPEG")
    pattern = long_dir / "%06d.JPEG"
    ts_file = tmp_path / "long.ts"
    subprocess.run(ffmpeg_cmd(pattern, realtime=False, out=str(ts_file)), check=True, timeout=60)
    decoded = decode_video(ts_file)

    port = free_udp_port()
    out = tmp_path / "killed.jsonl"
    proc = start_receiver(ckpt, port, out, "--timeout", "1", "--retries", "1")
    sender = subprocess.Popen(ffmpeg_cmd(pattern, realtime=True, out=f"udp://127.0.0.1:{port}?pkt_size=1316"))
    t0 = time.monotonic()
    while (not out.exists() or len(out.read_text().splitlines()) < 22) and time.monotonic() - t0 < 30:
        time.sleep(0.05)
    sender.kill()  # the sender dies mid-stream
    sender.wait()
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    lines = read_lines(out)
    n = len(lines)
    assert 22 <= n < 120
    assert [r["index"] for r in lines] == list(range(n)) and all(r["final"] for r in lines)
    assert np.all(np.isfinite(poses_of(lines)))
    assert f"stream lost after frame {n}" in err and "reconnect attempt 1/1 failed" in err
    assert f"{n} final poses written" in err and "Traceback" not in err
    # the windows completed before the cut are those of the offline run on the same decoded frames
    # (full windows end at frames 9, 15, 21, ...; the last received frame may be cut short, so stop before it)
    done = WINDOW - 1 + (WINDOW - OVERLAP) * ((n - 2 - (WINDOW - 1)) // (WINDOW - OVERLAP))
    T_off, p_off = offline(ckpt, decoded[:n])
    assert_matches_offline(lines[:done + 1], T_off, p_off, n=done + 1)


@needs_ffmpeg
def test_hls_over_http(tmp_path, tiny, capsys):
    """An HLS playlist served over HTTP (on-demand: it announces its length and ends when read)."""
    import functools
    import threading
    from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer

    climate, ckpt = tiny
    hls = tmp_path / "hls"
    hls.mkdir()
    pattern = climate / "color_left" / "trajectory_0000" / "%06d.JPEG"
    vod = ("-f", "hls", "-hls_time", "1", "-hls_list_size", "0", "-hls_playlist_type", "vod")
    subprocess.run(ffmpeg_cmd(pattern, realtime=False, out=str(hls / "index.m3u8"), muxer=vod), check=True, timeout=60)

    class Quiet(SimpleHTTPRequestHandler):
        def log_message(self, *args):
            pass

    server = ThreadingHTTPServer(("127.0.0.1", 0), functools.partial(Quiet, directory=str(hls)))
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        url = f"http://127.0.0.1:{server.server_address[1]}/index.m3u8"
        decoded = decode_video(url)
        assert len(decoded) == N_FRAMES
        T_off, p_off = offline(ckpt, decoded)
        out = tmp_path / "hls.jsonl"
        assert main(["stream", url, "--checkpoint", str(ckpt), "--out", str(out), "--timeout", "3", *COMMON]) == 0
    finally:
        server.shutdown()
        server.server_close()
    assert_matches_offline(read_lines(out), T_off, p_off)
    assert "end of stream (40 frames, as announced)" in capsys.readouterr().err
