"""The ceiling probes of ``simvo bench stream``: they see every frame pair once and run the head once per window."""

import pytest
import torch

from simvo.bench.ceiling import BareEncoder, BareHead, ceiling_fps
from simvo.models import build_model
from simvo.models.presets import ModelPreset

TINY = ModelPreset(name="tiny", image_width_px=64, image_height_px=64, channel_multiplier=0.0625, rnn_hidden_size=8,
                   rnn_num_layers=2, attention_layers=1, attention_heads=2, head_hidden_size=8)


#: tiny models: one torch thread (conftest's one_torch_thread) for every test here
pytestmark = pytest.mark.usefixtures("one_torch_thread")


def test_bare_encoder_sees_every_pair_once_in_batches():
    torch.manual_seed(0)
    model = build_model("selfattention", TINY).eval()
    calls = []
    hook = model.encoder.register_forward_hook(lambda m, inp, out: calls.append(inp[0].shape[0]))
    probe = BareEncoder(model.encoder, bf16=False, channels_last=False, batch=4)
    frames = torch.randn(11, 3, 64, 64)
    for i in range(11):
        assert probe.push(frames[i], i / 25.0) == []
    probe.finish()
    hook.remove()
    assert calls == [4, 4, 2] and probe.pairs_encoded == 10 and probe.ms_per_pair > 0
    assert BareEncoder(model.encoder, bf16=True, channels_last=True, batch=1).label == "bf16 autocast channels-last"


def test_bare_head_runs_once_per_completed_window_on_its_threads():
    torch.manual_seed(0)
    model = build_model("selfattention", TINY).eval()
    feats = torch.randn(1, 9, model.feature_size)
    seen = []
    head = model.head
    model.head = lambda x: (seen.append(torch.get_num_threads()), head(x))[1]
    torch.set_num_threads(2)
    probe = BareHead(model, feats, window=10, stride=6, bf16=False, threads=1)
    for i in range(28):  # windows end at frames 9, 15, 21, 27
        probe.push(torch.zeros(3, 64, 64))
    assert probe.windows_run == 4 and seen == [1] * 4 and torch.get_num_threads() == 2


def test_ceiling_fps_is_one_pair_per_frame_plus_a_head_per_stride():
    assert ceiling_fps(10.0, 150.0, 15) == pytest.approx(50.0)
    assert ceiling_fps(40.0, 0.0, 15) == pytest.approx(25.0)
