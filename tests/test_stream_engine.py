"""The streaming engine: offline sliding-window poses frame by frame, each pair encoded once."""

import numpy as np
import pytest
import torch
from torch import nn

from simvo import geometry as geo
from simvo.errors import ConfigError, TrajectoryError
from simvo.inference import TensorFrames, compose_pose6, plan_windows, predict_pose6
from simvo.models import build_model
from simvo.models.presets import ModelPreset
from simvo.stream.engine import ProjectedLSTM, RecomputeEngine, StreamingEngine, emission_note
from simvo.stream import kernels
from simvo.stream.precision import CONCRETE_PRECISIONS, PrecisionConfig, auto_precision, cpu_flags, precision_warnings
from simvo.stream.runner import FrameQueue

TINY = ModelPreset(name="tiny", image_width_px=64, image_height_px=64, channel_multiplier=0.0625, rnn_hidden_size=8,
                   rnn_num_layers=2, attention_layers=2, attention_heads=2, head_hidden_size=8)


#: tiny models: one torch thread (conftest's one_torch_thread) for every test here
pytestmark = pytest.mark.usefixtures("one_torch_thread")


def tiny_model(kind: str, seed: int = 0, motion_scale: float = 0.1):
    """A tiny model whose output layer is scaled so that motions have a drone's magnitudes per frame
    (rotations up to ~0.1 rad, translations ~0.1 m); untrained Kaiming-initialised heads output
    ~1 rad per frame, which turns float32 round-off of the network into metres of drift."""
    torch.manual_seed(seed)
    model = build_model(kind, TINY).eval()
    last = model.linear if kind == "deepvo" else model.fc[-1]
    with torch.no_grad():
        last.weight.mul_(motion_scale)
        last.bias.mul_(motion_scale)
    return model


def frames(n: int, seed: int = 1) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.randn(n, 3, 64, 64, generator=g)


def counted_encoder(engine, calls: list):
    """Record the batch size of every encoder call the engine makes (its prepared encoder, which
    is not ``model.encoder`` itself: prepacked kernels or a converted copy)."""
    encode = engine._encode

    def counting(pairs):
        calls.append(pairs.shape[0])
        return encode(pairs)

    engine._encode = counting
    return engine


def stream_all(engine, fr):
    out = []
    for i in range(fr.shape[0]):
        out += engine.push(fr[i], i / 25.0, tag=i)
    return out + engine.finish()


# ----------------------------------------------------------------------------- LSTM layer 1 from projections


@pytest.mark.parametrize("bidirectional", [False, True])
@pytest.mark.parametrize("num_layers", [1, 2, 3])
def test_projected_lstm_matches_nn_lstm(bidirectional, num_layers):
    torch.manual_seed(3)
    lstm = nn.LSTM(24, 9, num_layers=num_layers, batch_first=True, bidirectional=bidirectional).eval()
    with torch.no_grad():  # non-zero biases so folding b_ih + b_hh into the projection is exercised
        for name, p in lstm.named_parameters():
            if name.startswith("bias"):
                p.normal_(0, 0.5)
    proj = ProjectedLSTM(lstm)
    x = torch.randn(3, 13, 24)
    with torch.no_grad():
        ref = lstm(x)[0]
        p = proj.project(x)
        assert p.shape == (3, 13, (2 if bidirectional else 1) * 4 * 9)
        got, _ = proj(p)
        # projecting step by step (as the engine does, one pair at a time) gives the same
        p_steps = torch.stack([proj.project(x[:, t]) for t in range(13)], dim=1)
        got_steps, _ = proj(p_steps)
    assert got.shape == ref.shape
    assert torch.allclose(got, ref, atol=1e-6, rtol=0)
    assert torch.allclose(got_steps, ref, atol=1e-6, rtol=0)


def test_projected_lstm_shares_weights_and_leaves_the_model_alone():
    model = tiny_model("selfattention")
    before = {k: v.clone() for k, v in model.state_dict().items()}
    engine = StreamingEngine(model, window=6, overlap=2)
    assert isinstance(model.rnn, nn.LSTM) and model.encoder is not None
    assert engine.head_model.rnn.input_projection[0].weight is model.rnn.weight_ih_l0
    assert engine.head_model.rnn.upper_projection[0][1].weight is model.rnn.weight_ih_l1_reverse
    StreamingEngine(model, window=6, overlap=2, precision="int8")
    StreamingEngine(model, window=6, overlap=2, precision="bf16")
    for k, v in model.state_dict().items():
        assert torch.equal(v, before[k]), k
    assert type(model.rnn) is nn.LSTM and type(model.fc[0]) is nn.Linear and model.fc[0].weight.dtype == torch.float32


needs_onednn = pytest.mark.skipif(not kernels.onednn_kernels(), reason="this torch build has no oneDNN CPU kernels")


@needs_onednn
@pytest.mark.parametrize("kind", ["selfattention", "deepvo"])
def test_packed_encoder_and_projection_match_the_modules(kind):
    model = tiny_model(kind)
    with torch.no_grad():  # non-trivial BatchNorm statistics, so that folding them is exercised
        for m in model.encoder.modules():
            if isinstance(m, nn.BatchNorm2d):
                m.running_mean.normal_(0, 0.3)
                m.running_var.uniform_(0.5, 2.0)
                m.weight.normal_(1, 0.2)
                m.bias.normal_(0, 0.2)
    fr = frames(6)
    pairs = torch.cat((fr[:-1], fr[1:]), dim=1)  # (5, 6, 64, 64)
    x = torch.randn(7, model.rnn.input_size)
    with torch.inference_mode():
        ref = model.encoder(pairs).reshape(5, -1)
        scale = ref.abs().max()
        for batch in (1, 5):  # weights packed once serve any batch
            got = kernels.PackedFlowNet(model.encoder)(pairs[:batch])
            assert got.shape == (batch, model.feature_size) and got.dtype == torch.float32
            assert (got - ref[:batch]).abs().max() < 1e-5 * scale
            assert (kernels.folded_flownet(model.encoder)(pairs[:batch]).reshape(batch, -1)
                    - ref[:batch]).abs().max() < 1e-5 * scale
        graph = kernels.PackedFlowNet(model.encoder, single_pair_hw=(64, 64))  # one pair per call: oneDNN Graph
        assert (graph.graph is not None) == kernels.onednn_graph_available()
        for i in range(3):
            got = graph(pairs[i:i + 1])
            assert got.shape == (1, model.feature_size) and (got - ref[i:i + 1]).abs().max() < 1e-5 * scale
        assert (graph(pairs) - ref).abs().max() < 1e-5 * scale  # batches: the packed kernels
        lin = list(ProjectedLSTM(model.rnn).input_projection)
        want = torch.cat([m(x) for m in lin], dim=-1)
        assert (kernels.PackedLinear(lin)(x) - want).abs().max() < 1e-5 * want.abs().max()
        if kernels.onednn_kernels(torch.bfloat16):
            bf = kernels.PackedFlowNet(model.encoder, torch.bfloat16)(pairs)
            assert bf.dtype == torch.float32 and 0 < (bf - ref).abs().max() < 0.05 * scale
            bf1 = kernels.PackedFlowNet(model.encoder, torch.bfloat16, single_pair_hw=(64, 64))(pairs[:1])
            assert 0 < (bf1 - ref[:1]).abs().max() < 0.05 * scale
            pb = kernels.PackedLinear(lin, torch.bfloat16)(x)
            assert 0 < (pb - want).abs().max() < 0.05 * want.abs().max()
    model.encoder.train()
    with pytest.raises(ConfigError, match="eval mode"):
        kernels.PackedFlowNet(model.encoder)


# ----------------------------------------------------------------------------- equivalence with offline


@pytest.mark.parametrize("kind", ["selfattention", "deepvo"])
@pytest.mark.parametrize("n,window,overlap", [(47, 10, 4), (10, 10, 4), (16, 10, 4), (7, 10, 4), (2, 10, 4),
                                              (61, 30, 15), (23, 6, 5), (9, 2, 1)])
def test_engine_equals_offline_sliding_window(kind, n, window, overlap):
    model = tiny_model(kind)
    fr = frames(n)
    ts = np.arange(n) / 25.0
    offline = predict_pose6(model, TensorFrames(fr), window=window, overlap=overlap)
    T_off = compose_pose6(offline, ts).as_matrices()
    for engine in (StreamingEngine(model, window=window, overlap=overlap),
                   RecomputeEngine(model, window=window, overlap=overlap)):
        out = stream_all(engine, fr)
        assert [p.index for p in out] == list(range(n))
        assert all(p.final for p in out) and [p.tag for p in out] == list(range(n))
        assert np.allclose([p.timestamp_s for p in out], ts)
        assert out[0].pose6 is None and np.array_equal(out[0].T_world_cam, np.eye(4))
        T = np.stack([p.T_world_cam for p in out])
        assert np.abs(T - T_off).max() < 1e-5
        if n > 1:
            assert np.abs(np.stack([p.pose6 for p in out[1:]]) - offline).max() < 1e-5
        assert engine.windows_run == len(plan_windows(n, window, overlap))


@pytest.mark.parametrize("kind", ["selfattention", "deepvo"])
def test_engine_matches_offline_with_untrained_magnitudes(kind):
    """Unscaled heads (~1 rad per frame): motions still agree to 1e-5, and the poses differ by no more
    than those motion differences can move them: to first order each motion's error eps moves every
    later pose by at most eps (translation) + eps * lever arm (rotation), so over N motions
    |dT| <= N * eps * (1 + path scale)."""
    model = tiny_model(kind, motion_scale=1.0)
    fr = frames(61)
    offline = predict_pose6(model, TensorFrames(fr), window=30, overlap=15)
    T_off = compose_pose6(offline, np.arange(61) / 25.0).as_matrices()
    out = stream_all(StreamingEngine(model, window=30, overlap=15), fr)
    eps = np.abs(np.stack([p.pose6 for p in out[1:]]) - offline).max()
    assert eps < 1e-5
    scale = max(1.0, np.abs(T_off[:, :3, 3]).max())
    assert np.abs(np.stack([p.T_world_cam for p in out]) - T_off).max() <= 60 * max(eps, 1e-7) * (1 + scale)


def test_each_pair_is_encoded_once_and_the_baseline_encodes_about_twice():
    model = tiny_model("selfattention")
    pairs_seen = []
    n = 76  # windows [0,30) [15,45) [30,60) [45,75) and the short [60,76)
    engine = StreamingEngine(model, window=30, overlap=15)
    counted_encoder(engine, pairs_seen)
    stream_all(engine, frames(n))
    cached = sum(pairs_seen)
    pairs_seen.clear()
    hook = model.encoder.register_forward_hook(lambda m, inp, out: pairs_seen.append(inp[0].shape[0]))
    stream_all(RecomputeEngine(model, window=30, overlap=15), frames(n))
    recompute = sum(pairs_seen)
    hook.remove()
    assert cached == n - 1
    assert recompute == sum(w.num_frames - 1 for w in plan_windows(n, 30, 15)) == 4 * 29 + 15


def test_final_poses_come_when_their_window_completes():
    window, overlap, n = 10, 4, 30
    engine = StreamingEngine(tiny_model("deepvo"), window=window, overlap=overlap)
    fr = frames(n)
    counts = [len(engine.push(fr[i], i / 25.0)) for i in range(n)]
    tail = engine.finish()
    expected = [0] * n
    expected[0] = 1
    expected[window - 1] = window - 1            # window 0: frames 1 .. 9
    for stop in range(window + 6, n + 1, 6):     # windows k >= 1 end at 6k + 10 - 1 and bring 6 frames
        expected[stop - 1] = 6
    assert counts == expected
    assert [p.index for p in tail] == list(range(28, 30))  # the last, shorter window [24, 30)
    assert "batches of 6 frames" in emission_note(window, overlap)
    assert "0.56 s at 25 fps" in emission_note(30, 15)


@pytest.mark.parametrize("kind", ["selfattention", "deepvo"])
def test_provisional_poses_come_from_the_partial_window_and_finals_are_unchanged(kind):
    model = tiny_model(kind)
    window, overlap, n = 8, 3, 26
    fr = frames(n)
    finals = stream_all(StreamingEngine(model, window=window, overlap=overlap), fr)
    both = stream_all(StreamingEngine(model, window=window, overlap=overlap, emit="provisional"), fr)
    got_final = [p for p in both if p.final]
    assert [p.index for p in got_final] == list(range(n))
    # the same up to float32 round-off (provisional mode projects pairs one at a time, not per window)
    assert np.abs(np.stack([p.T_world_cam for p in got_final]) - np.stack([p.T_world_cam for p in finals])).max() < 1e-6
    prov = {p.index: p for p in both if not p.final}
    full_ends = {w.stop - 1 for w in plan_windows(n, window, overlap) if w.num_frames == window}
    assert set(prov) == set(range(1, n)) - full_ends  # every frame that does not complete a full window
    # every provisional pose is its partial window's prediction composed onto the last final pose
    T_final = {p.index: p.T_world_cam for p in finals}
    stride = window - overlap
    with torch.no_grad():
        for t, p in prov.items():
            k = max(0, (t - window) // stride + 1)       # the open window at frame t
            start = k * stride
            keep_from = 0 if k == 0 else start + overlap - 1
            pred = model(fr[start:t + 1].unsqueeze(0))[0].double().numpy()[keep_from - start:]
            T = geo.compose_relative_motions(geo.pose6_yxz_to_se3(pred), T_final[keep_from])[-1]
            assert np.abs(T - p.T_world_cam).max() < 1e-5
            assert np.abs(p.pose6 - pred[-1]).max() < 1e-5
    # the provisional line of a frame precedes its final line
    order = [(p.index, p.final) for p in both]
    for t in prov:
        assert order.index((t, False)) < order.index((t, True))


@pytest.mark.parametrize("precision", ["int8", "bf16"])
def test_lower_precisions_stay_close(precision):
    model = tiny_model("selfattention")
    fr = frames(40)
    offline = predict_pose6(model, TensorFrames(fr), window=10, overlap=4)
    out = stream_all(StreamingEngine(model, window=10, overlap=4, precision=precision), fr)
    got = np.stack([p.pose6 for p in out[1:]])
    scale = np.abs(offline).max()
    assert 0 < np.abs(got - offline).max() < 0.05 * scale  # not exact, but close


def test_channels_last_is_exact():
    model = tiny_model("deepvo")
    fr = frames(21)
    offline = predict_pose6(model, TensorFrames(fr), window=10, overlap=4)
    out = stream_all(StreamingEngine(model, window=10, overlap=4, precision=PrecisionConfig(channels_last=True)), fr)
    assert np.abs(np.stack([p.pose6 for p in out[1:]]) - offline).max() < 1e-5


def test_pair_batching_gives_the_same_poses_at_the_same_frames():
    model = tiny_model("selfattention")
    fr = frames(33)
    calls = []
    one = counted_encoder(StreamingEngine(model, window=10, overlap=4), calls)
    a = [one.push(fr[i], i / 25.0) for i in range(33)] + [one.finish()]
    assert calls == [1] * 32  # nothing queued: each pair as its frame arrives
    calls.clear()
    batched = counted_encoder(StreamingEngine(model, window=10, overlap=4, pair_batch=4), calls)
    b = [batched.push(fr[i], i / 25.0, more_queued=True) for i in range(33)] + [batched.finish()]
    assert max(calls) == 4 and sum(calls) == 32 and len(calls) < 32
    assert [len(x) for x in a] == [len(x) for x in b]  # poses become ready at the same frames
    Ta = np.stack([p.T_world_cam for x in a for p in x])
    Tb = np.stack([p.T_world_cam for x in b for p in x])
    assert np.abs(Ta - Tb).max() < 1e-5


def test_engine_errors():
    model = tiny_model("deepvo")
    engine = StreamingEngine(model, window=5, overlap=2)
    with pytest.raises(ValueError, match=r"\(3, 64, 64\)"):
        engine.push(torch.zeros(3, 32, 32), 0.0)
    engine.push(torch.zeros(3, 64, 64), 0.0)
    assert [p.index for p in engine.finish()] == []  # one frame: only the identity pose, already out
    with pytest.raises(TrajectoryError):
        engine.push(torch.zeros(3, 64, 64), 0.04)
    with pytest.raises(ConfigError):
        StreamingEngine(model, window=5, overlap=5)
    with pytest.raises(ConfigError):
        StreamingEngine(model, emit="sometimes")
    with pytest.raises(ConfigError):
        PrecisionConfig("fp8")


def test_module_path_as_on_a_gpu(monkeypatch):
    """Without oneDNN kernels (as on CUDA) the engine runs a BatchNorm-folded module copy in the
    precision's dtype, and Linear layers through converted weight copies: same poses as offline in
    fp32, close in bf16."""
    monkeypatch.setattr(kernels, "onednn_kernels", lambda dtype=torch.float32: False)
    model = tiny_model("selfattention")
    fr = frames(21)
    offline = predict_pose6(model, TensorFrames(fr), window=10, overlap=4)
    for cfg in (PrecisionConfig("fp32"), PrecisionConfig("fp32", channels_last=True), PrecisionConfig("bf16")):
        engine = StreamingEngine(model, window=10, overlap=4, precision=cfg)
        assert not isinstance(engine._encode, kernels.PackedFlowNet)
        got = np.stack([p.pose6 for p in stream_all(engine, fr)[1:]])
        err = np.abs(got - offline).max()
        assert err < 1e-5 if cfg.exact else 0 < err < 0.05 * np.abs(offline).max()


def test_auto_precision_follows_the_device():
    assert auto_precision("cpu", flags=frozenset({"avx2", "amx_bf16"}))[0] == "bf16"
    assert auto_precision("cpu", flags=frozenset({"avx2", "avx512_bf16"}))[0] == "bf16"
    from simvo.stream.static_int8 import torchao_problem

    vnni = "int8-static" if torchao_problem() is None else "int8"  # the static one needs torchao
    assert auto_precision("cpu", flags=frozenset({"avx2", "avx512_vnni"}))[0] == vnni
    assert auto_precision("cpu", flags=frozenset({"avx2", "avx512_vnni", "avx512_bf16"}))[0] == "bf16"
    assert auto_precision("cpu", flags=frozenset({"avx2", "fma"}))[0] == "fp32"
    assert auto_precision("cuda", cuda_bf16=True)[0] == "bf16"
    assert auto_precision("cuda:1", cuda_bf16=False)[0] == "fp32"
    resolved = PrecisionConfig("auto", channels_last=True).resolve("cpu")
    assert resolved.precision in CONCRETE_PRECISIONS and resolved.channels_last
    engine = StreamingEngine(tiny_model("deepvo"), window=5, overlap=2, precision="auto")
    assert engine.precision == PrecisionConfig(auto_precision("cpu")[0])
    assert engine.requested_precision.precision == "auto"
    with pytest.raises(ConfigError, match="resolve"):
        PrecisionConfig("auto").compute_dtype()


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the error where CUDA is absent")
def test_cuda_without_a_gpu_is_a_config_error():
    from simvo.jobs.evaluate import resolve_device

    with pytest.raises(ConfigError, match="CUDA is not available"):
        resolve_device("cuda")
    assert resolve_device("auto").type == "cpu"


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no GPU here")
@pytest.mark.parametrize("precision", ["fp32", "bf16"])
def test_engine_on_cuda_matches_offline(precision):
    model = tiny_model("selfattention").cuda()
    fr = frames(21)
    offline = predict_pose6(model, TensorFrames(fr), window=10, overlap=4)
    got = np.stack([p.pose6 for p in stream_all(StreamingEngine(model, window=10, overlap=4, precision=precision),
                                                fr.cuda())[1:]])
    assert np.abs(got - offline).max() < (1e-4 if precision == "fp32" else 0.05 * np.abs(offline).max())
    with pytest.raises(ConfigError, match="CPU only"):
        StreamingEngine(model, precision="int8")


def test_head_threads_are_restored():
    torch.set_num_threads(2)
    try:
        engine = StreamingEngine(tiny_model("deepvo"), window=5, overlap=2, head_threads=1)
        seen = []
        head = engine.head_model.head
        engine.head_model.head = lambda x: (seen.append(torch.get_num_threads()), head(x))[1]
        stream_all(engine, frames(12))
        assert seen and set(seen) == {1} and torch.get_num_threads() == 2
        with pytest.raises(ConfigError):
            StreamingEngine(tiny_model("deepvo"), head_threads=0)
    finally:
        torch.set_num_threads(1)


def test_precision_notes_follow_the_cpu_flags():
    notes = precision_warnings(PrecisionConfig("bf16"))
    assert bool(notes) == (not ({"avx512_bf16", "amx_bf16"} & cpu_flags()))
    assert precision_warnings(PrecisionConfig("fp32")) == []
    assert PrecisionConfig("int8", channels_last=True, compile=True).describe() == "int8+channels-last+compile"


# ----------------------------------------------------------------------------- drop policies


def test_frame_queue_drop_policies():
    q = FrameQueue(3, "oldest")
    for i in range(5):
        q.put(i)
    assert q.dropped == 2 and [q.get() for _ in range(3)] == [2, 3, 4]
    q = FrameQueue(3, "newest")
    for i in range(5):
        q.put(i)
    assert q.dropped == 2 and [q.get() for _ in range(3)] == [0, 1, 2]
    q = FrameQueue(2, "none")
    q.put(0)
    q.put(1)
    q.put(2, cancelled=lambda: True)  # a full queue waits; a cancelled reader gives up instead of blocking
    assert q.dropped == 0 and len(q) == 2
    with pytest.raises(ConfigError):
        FrameQueue(0, "none")


@pytest.mark.slow  # inductor compiles for ~10 s
def test_compiled_encoder_gives_the_offline_poses():
    model = tiny_model("deepvo")
    fr = frames(21)
    offline = predict_pose6(model, TensorFrames(fr), window=10, overlap=4)
    try:
        engine = StreamingEngine(model, window=10, overlap=4, precision=PrecisionConfig(compile=True), pair_batch=8)
    except ConfigError as exc:  # no C++ compiler on this machine: the option says so in one line
        pytest.skip(f"torch.compile unavailable: {exc}")
    assert engine.pair_batch == 1  # a compiled encoder keeps one batch size
    out = stream_all(engine, fr)
    assert np.abs(np.stack([p.pose6 for p in out[1:]]) - offline).max() < 1e-5
