"""int8-static: the FlowNetS encoder's convolutions statically quantised through PT2E (torchao's x86 quantiser)."""

import sys

import numpy as np
import pytest
import torch

from simvo.errors import ConfigError
from simvo.inference import TensorFrames, predict_pose6
from simvo.stream.engine import StreamingEngine
from simvo.stream.kernels import flownet_layers, folded_flownet, onednn_kernels
from simvo.stream.precision import PrecisionConfig, auto_precision, int8_dot_kernels, native_bf16
from simvo.stream.static_int8 import StaticInt8Encoder, calibration_pairs, int8_static_config, quantize_encoder, \
    quantized_ops, torchao_problem

from test_stream_engine import frames, stream_all, tiny_model

PROBLEM = torchao_problem()
needs_torchao = pytest.mark.skipif(PROBLEM is not None, reason=f"int8-static unavailable: {PROBLEM}")

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.mark.parametrize("bad, what", [
    (torch.empty(0, 3, 64, 64), r"got \(0, 3, 64, 64\)"),       # no frames
    (torch.zeros(1, 3, 64, 64), r"N >= 2"),                     # one frame: no pair
    (torch.zeros(8, 64, 64, 3), r"got \(8, 64, 64, 3\)"),       # HWC, not CHW
    (torch.zeros(8, 3, 32, 32), r"\(N >= 2, 3, 64, 64\)"),      # not the model's input size
    (torch.zeros(3, 64, 64), r"got \(3, 64, 64\)"),             # one frame without the N axis
    ([torch.zeros(3, 64, 64)] * 4, "float tensor, got list"),
    (torch.full((4, 3, 64, 64), float("nan")), "finite"),
    (torch.zeros(4, 3, 64, 64, dtype=torch.uint8), "floating-point"),
])
def test_bad_calibration_frames_are_one_clear_error(bad, what):
    with pytest.raises(ConfigError, match=what) as err:
        calibration_pairs(bad, (64, 64))
    assert "\n" not in str(err.value) and "calibration frames" in str(err.value)


def test_calibration_pairs_are_consecutive_frames():
    fr = frames(5)
    pairs = calibration_pairs(fr, (64, 64))
    assert pairs.shape == (4, 6, 64, 64)
    assert torch.equal(pairs[2, :3], fr[2]) and torch.equal(pairs[2, 3:], fr[3])


@needs_torchao
def test_engine_rejects_bad_calibration_frames():
    model = tiny_model("selfattention")
    for bad in (torch.empty(0, 3, 64, 64), torch.zeros(6, 3, 48, 64)):
        with pytest.raises(ConfigError, match="calibration frames"):
            StreamingEngine(model, window=10, overlap=4, precision="int8-static", calibration_frames=bad)
    with pytest.raises(ConfigError, match="int8-static, not bf16"):
        StreamingEngine(model, window=10, overlap=4, precision="bf16", calibration_frames=frames(4))


def test_missing_torchao_is_one_clear_error(monkeypatch):
    """Asked for explicitly without torchao: one ConfigError naming the extra to install."""
    monkeypatch.setitem(sys.modules, "torchao", None)  # `import torchao` raises ImportError
    with pytest.raises(ConfigError, match=r"int8-static: torchao is not installed.*simvo\[int8\]") as err:
        StreamingEngine(tiny_model("deepvo"), window=5, overlap=2, precision="int8-static")
    assert "\n" not in str(err.value)
    assert auto_precision("cpu")[0] != "int8-static"


@needs_torchao
def test_converted_graph_holds_quantised_convolutions():
    """After calibration every one of the nine convolutions reads a dequantised uint8 activation and an int8
    weight with one scale per output channel."""
    model = tiny_model("selfattention")
    graph = quantize_encoder(model.encoder, calibration_pairs(frames(12)))
    ops = quantized_ops(graph)
    assert ops["conv2d"] == 9 and ops["dequantize_per_channel"] == 9 and ops["int8_constants"] == 9, ops
    assert ops["quantize_per_tensor"] >= 9 and ops["dequantize_per_tensor"] >= 9, ops
    convs = [w for w, *_ in flownet_layers(model.encoder)]
    seen = []
    for node in graph.graph.nodes:
        if node.op == "call_function" and getattr(node.target, "_opname", "") == "dequantize_per_channel":
            weight, scales = (getattr(graph, a.target) for a in node.args[:2])
            assert weight.dtype == torch.int8 and scales.ndim == 1 and scales.shape[0] == weight.shape[0]
            seen.append(tuple(weight.shape))
        if node.op == "call_function" and getattr(node.target, "_opname", "") == "dequantize_per_tensor":
            assert node.args[-1] == torch.uint8  # activations: uint8 (VNNI's u8 x s8)
    assert sorted(seen) == sorted(tuple(w.shape) for w in convs)


@needs_torchao
@pytest.mark.slow
def test_engine_int8_static_stays_close_and_calibrates_on_the_first_window():
    """Calibrated on the stream's first window or on the same frames up front: the same poses, close to
    offline fp32; provisional poses start once the first window has calibrated the encoder (about 10 s)."""
    model = tiny_model("selfattention")
    fr = frames(40)
    offline = predict_pose6(model, TensorFrames(fr), window=10, overlap=4)
    on_stream = StreamingEngine(model, window=10, overlap=4, precision="int8-static")
    got = np.stack([p.pose6 for p in stream_all(on_stream, fr)[1:]])
    assert "calibrate" in on_stream.timings_s and on_stream.pairs_encoded == 39
    ahead = StreamingEngine(model, window=10, overlap=4, precision="int8-static", calibration_frames=fr[:10])
    assert np.abs(np.stack([p.pose6 for p in stream_all(ahead, fr)[1:]]) - got).max() < 1e-5
    scale = np.abs(offline).max()
    assert 0 < np.abs(got - offline).max() < 0.05 * scale  # the same bound as bf16 / dynamic int8
    prov = StreamingEngine(model, window=10, overlap=4, precision="int8-static", emit="provisional")
    out = [(i, [p.final for p in prov.push(fr[i], i / 25.0)]) for i in range(14)]
    assert all(flags in ([], [True]) for i, flags in out[:9])  # nothing provisional before frame 9 calibrates
    assert out[12][1] == [False]


# ----------------------------------------------------------------------------- rendered frames, trained encoder


@pytest.fixture(scope="module")
def rendered_ci_frames(tmp_path_factory):
    """The CI checkpoint and 120 frames of a freshly rendered flight (ci_small's default flight at 128 px, as
    ``simvo bench stream`` renders it), preprocessed by the checkpoint: (model, (N, 3, 64, 64) frames)."""
    import os

    os.environ.setdefault("MUJOCO_GL", "egl")
    from simvo.bench.stream import _flight
    from simvo.data.transforms import resize_rgb
    from simvo.io.images import read_color
    from simvo.resources import data_dir
    from simvo.training.checkpoints import load_model

    paths, _ = _flight(tmp_path_factory.mktemp("int8_flight"))
    model, meta = load_model(data_dir("model") / "ci" / "selfattention_small.pt")
    w, h = meta.preset.input_size_wh
    return model, torch.stack([meta.normalization.apply_uint8(resize_rgb(read_color(p), w, h)) for p in paths[:120]])


def test_int8_dot_kernels_follow_the_cpu_flags_and_onednn_isa_cap():
    vnni, avx2 = frozenset({"avx2", "avx512_vnni"}), frozenset({"avx2", "fma"})
    assert int8_dot_kernels(vnni, isa_cap="") and int8_dot_kernels(frozenset({"amx_int8"}), isa_cap="AVX512_CORE_AMX")
    assert int8_dot_kernels(vnni, isa_cap="avx512_core_vnni")
    assert not int8_dot_kernels(avx2, isa_cap="")
    assert not int8_dot_kernels(vnni, isa_cap="AVX2") and not int8_dot_kernels(vnni, isa_cap="avx512_core")


@needs_torchao
def test_int8_static_activations_are_7_bit_without_int8_dot_products():
    """u8 x s8 without VNNI (vpmaddubsw) saturates a 16-bit pair sum for 8-bit activations: 7-bit there."""
    assert int8_static_config(reduce_range=True).input_activation.quant_max == 127
    assert int8_static_config(reduce_range=False).input_activation.quant_max == 255
    assert int8_static_config().input_activation.quant_max == (255 if int8_dot_kernels() else 127)


@needs_torchao
@pytest.mark.slow
@pytest.mark.parametrize("bf16_activations", [False, True] if native_bf16() else [False])
def test_static_int8_features_close_to_fp32_on_rendered_frames(rendered_ci_frames, bf16_activations):
    """The trained CI encoder, calibrated on the flight's first 30 frames, on the 89 pairs after them:
    features within 6 % of fp32 (relative L2; measured 3.6 % on an AMX Xeon, float32 or bf16 between
    the convolutions alike, and 1.4-4.8 % on the four CI validation flights, each calibrated on its own
    first frames; bf16: 0.4 %; 4.2 % on an AVX2-only AMD EPYC with its 7-bit activations, where 8-bit
    ones saturate and were 11 % off), and the inductor-lowered int8 kernels compute the converted graph
    (measured 0.16 % apart, 0.76 % with bf16 activations; 0.01 % on the EPYC)."""
    _check_static_int8_features(*rendered_ci_frames, bf16_activations)


@needs_torchao
@pytest.mark.slow
@pytest.mark.skipif(not int8_dot_kernels(), reason="oneDNN's int8 kernels here have no int8 dot products (an AVX2 "
                    "CPU or an ISA cap): the test above runs the AVX2 int8 path itself")
def test_static_int8_features_close_to_fp32_with_onednn_capped_at_avx2():
    """The same check on this CPU's AVX2 int8 kernels (oneDNN capped at AVX2, as an AVX2-only CPU runs)."""
    import os
    import subprocess

    env = {**os.environ, "ONEDNN_MAX_CPU_ISA": "AVX2"}
    run = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", __file__, "-k",
                          "features_close_to_fp32_on_rendered_frames and False"], env=env, capture_output=True,
                         text=True, timeout=600)
    assert run.returncode == 0 and " passed" in run.stdout, run.stdout[-2000:] + run.stderr[-2000:]


def _check_static_int8_features(model, fr, bf16_activations):
    enc = StaticInt8Encoder(model.encoder, fr[:30], frame_hw=(64, 64), bf16_activations=bf16_activations)
    assert enc.calibration_pairs == 29
    test = torch.cat([fr[30:-1], fr[31:]], dim=1)
    with torch.inference_mode():
        ref = folded_flownet(model.encoder)(test).flatten(1)
        got = torch.cat([enc(test[i:i + 8]) for i in range(0, test.shape[0], 8)])
        single = enc(test[:1])
        reference_graph = enc.quantized(test).flatten(1)
    rel = float((got - ref).norm() / ref.norm())
    assert 0.002 < rel < 0.06, rel
    assert float((got - reference_graph).norm() / ref.norm()) < (0.015 if bf16_activations else 0.005)
    assert torch.allclose(single[0], got[0], rtol=0, atol=1e-4 * float(ref.abs().max()))


def test_int8_static_head_follows_the_cpu():
    """The head of int8-static: bf16 where the CPU computes bfloat16 natively, else dynamic int8; a head
    precision is accepted for int8-static only."""
    cfg = PrecisionConfig("int8-static")
    assert cfg.head_precision() == ("bf16" if native_bf16() and onednn_kernels(torch.bfloat16) else "int8")
    assert PrecisionConfig("int8-static", head="int8").head_precision() == "int8"
    assert PrecisionConfig("int8-static", head="int8").describe() == "int8-static/int8-head"
    assert PrecisionConfig("bf16").head_precision() == "bf16"
    for bad in (dict(precision="bf16", head="int8"), dict(precision="int8-static", head="fp16")):
        with pytest.raises(ConfigError, match="int8-static only"):
            PrecisionConfig(**bad)


# ----------------------------------------------------------------------------- simvo stream


@pytest.fixture(scope="module")
def tiny_stream(tmp_path_factory):
    """A 40-frame Mid-Air trajectory (64 px) and a tiny SelfAttentionVO checkpoint: (trajectory folder, checkpoint)."""
    from simvo.data.normalization import Normalization
    from simvo.data.synthetic import write_textured_plane_climate
    from simvo.training.checkpoints import save_checkpoint

    root = tmp_path_factory.mktemp("int8cli")
    climate = write_textured_plane_climate(root / "Synth" / "sunny", num_trajectories=1, num_frames=40, size_px=64,
                                           seed=5)
    model = tiny_model("selfattention")
    ckpt = save_checkpoint(root / "tiny.pt", {"model_kind": "selfattention", "preset": model.preset.to_dict(),
                                              "model_state": model.state_dict(),
                                              "normalization": Normalization.identity().to_dict(), "epoch": 0})
    return climate / "trajectory_0000", ckpt


CLI = ["--window", "10", "--overlap", "4", "--threads", "1", "--stats-interval", "0", "--precision", "int8-static"]


def test_cli_int8_static_without_torchao_is_one_line(tmp_path, tiny_stream, capsys, monkeypatch):
    from simvo.cli import main

    traj, ckpt = tiny_stream
    monkeypatch.setitem(sys.modules, "torchao", None)
    out = tmp_path / "poses.jsonl"
    assert main(["stream", str(traj), "--checkpoint", str(ckpt), "--out", str(out), *CLI]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "int8-static: torchao is not installed" in err, err
    assert not out.exists()


@needs_torchao
@pytest.mark.slow
def test_cli_streams_every_pose_with_int8_static(tmp_path, tiny_stream, capsys):
    """simvo stream --precision int8-static: calibrates on the first window, says so, writes every final pose."""
    import json

    from simvo.cli import main

    traj, ckpt = tiny_stream
    out = tmp_path / "poses.jsonl"
    assert main(["stream", str(traj), "--checkpoint", str(ckpt), "--out", str(out), *CLI]) == 0
    err = capsys.readouterr().err
    assert "int8-static" in err and "first window" in err
    finals = [r for r in map(json.loads, out.read_text().splitlines()) if r["final"]]
    assert [r["index"] for r in finals] == list(range(40))
