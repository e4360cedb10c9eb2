"""SelfAttentionVO and DeepVO: shapes, parameter counts against the architecture, loss, overfitting."""

from __future__ import annotations

import pytest
import torch

from simvo.errors import ConfigError
from simvo.models import build_model, load_preset
from simvo.models.flownet import CONV_SPECS, FlowNetEncoder, conv_output_hw
from simvo.models.loss import pose_loss, segment_losses
from simvo.models.presets import available_presets

pytestmark = pytest.mark.usefixtures("one_torch_thread")


KINDS = ("selfattention", "deepvo")


def test_presets_ship_and_parse():
    assert {"paper", "small"} <= set(available_presets())
    paper = load_preset("paper")
    assert paper.input_size_wh == (608, 184)
    assert (paper.rnn_hidden_size, paper.attention_heads, paper.attention_layers) == (1000, 8, 3)
    assert paper.attention_dropout == 0.65 and paper.channel_multiplier == 1.0
    small = load_preset("small")
    assert small.image_width_px * small.image_height_px < paper.image_width_px * paper.image_height_px


def test_preset_errors(tmp_path):
    with pytest.raises(ConfigError, match="unknown model preset"):
        load_preset("nope")
    bad = tmp_path / "bad.yaml"
    bad.write_text("image_width_px: 128\nimage_height_px: 128\nhidden: 3\n")
    with pytest.raises(ConfigError, match="unknown keys"):
        load_preset(bad)
    with pytest.raises(ConfigError, match="heads"):
        load_preset("small").replace(attention_heads=3)


def test_paper_feature_size():
    assert conv_output_hw(184, 608) == (3, 10)
    with torch.device("meta"):
        model = build_model("selfattention", "paper")
    assert model.feature_size == 1024 * 3 * 10 == 30720


@pytest.mark.parametrize("kind", KINDS)
def test_output_shapes_small(kind):
    torch.manual_seed(0)
    model = build_model(kind, "small").eval()
    p = model.preset
    frames = torch.randn(2, 7, 3, p.image_height_px, p.image_width_px)
    with torch.no_grad():
        feats = model.encode_pairs(frames)
        out = model(frames)
    assert feats.shape == (2, 6, model.feature_size)
    assert out.shape == (2, 6, 6)
    # the encoder's real output matches the analytic size
    h, w = conv_output_hw(p.image_height_px, p.image_width_px)
    assert model.feature_size == model.encoder.out_channels * h * w


@pytest.mark.parametrize("kind", KINDS)
def test_output_shapes_paper_on_meta_device(kind):
    with torch.device("meta"):
        model = build_model(kind, "paper").eval()
        out = model(torch.empty(2, 5, 3, 184, 608))
    assert out.shape == (2, 4, 6)


@pytest.mark.parametrize("kind", KINDS)
def test_forward_is_head_of_encode_pairs(kind):
    torch.manual_seed(1)
    model = build_model(kind, "small").eval()
    p = model.preset
    frames = torch.randn(1, 5, 3, p.image_height_px, p.image_width_px)
    with torch.no_grad():
        feats = model.encode_pairs(frames)
        torch.testing.assert_close(model.head(feats), model(frames), rtol=0, atol=0)
        # pair i is frame i then frame i+1 on channels
        pair2 = torch.cat((frames[:, 2], frames[:, 3]), dim=1)
        torch.testing.assert_close(feats[:, 2], model.encoder(pair2).reshape(1, -1))


def test_input_size_is_checked():
    model = build_model("deepvo", "small")
    with pytest.raises(ValueError, match="expects"):
        model(torch.zeros(1, 3, 3, 64, 64))


def _expected_parameters(kind: str) -> int:
    """Hand count from the architecture of FACTS section 3 (paper preset)."""
    conv, c_in = 0, 6
    for _, c_out, k, _ in CONV_SPECS:
        conv += k * k * c_in * c_out + 2 * c_out  # conv weight (no bias) + BatchNorm weight and bias
        c_in = c_out
    d, h = 1024 * 3 * 10, 1000

    def lstm_layer(n_in):  # one direction: W_ih, W_hh, b_ih, b_hh
        return 4 * h * n_in + 4 * h * h + 2 * 4 * h

    if kind == "deepvo":
        return conv + lstm_layer(d) + lstm_layer(h) + (h * 6 + 6)
    e = 2 * h
    lstm = 2 * lstm_layer(d) + 2 * lstm_layer(e)
    attention = 3 * (3 * e * e + 3 * e + e * e + e)  # in_proj (q, k, v) + out_proj
    fc = (e * 256 + 256) + (256 * 6 + 6)
    return conv + lstm + attention + fc


@pytest.mark.parametrize("kind,expected", [("selfattention", 340_946_118), ("deepvo", 149_518_326)])
def test_paper_parameter_count_matches_architecture(kind, expected):
    with torch.device("meta"):
        model = build_model(kind, "paper")
    assert _expected_parameters(kind) == expected
    assert model.num_parameters() == expected


def test_loss_matches_hand_computation():
    pred = torch.tensor([[[0.1, 0.0, -0.2, 1.0, 2.0, 3.0], [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]],
                         [[0.0, 0.3, 0.0, -1.0, 0.0, 0.5], [0.2, 0.2, 0.2, 1.0, 1.0, 1.0]]], dtype=torch.float64)
    target = torch.zeros_like(pred)
    target[1, 1] = torch.tensor([0.2, 0.0, 0.1, 1.0, 0.0, 3.0], dtype=torch.float64)
    # segment 0: step0 100*(0.01+0.04) + (1+4+9) = 19; step1 0          -> 19
    # segment 1: step0 100*0.09 + (1+0.25) = 10.25; step1 100*(0+0.04+0.01) + (0+1+4) = 10 -> 20.25
    torch.testing.assert_close(segment_losses(pred, target), torch.tensor([19.0, 20.25], dtype=torch.float64))
    torch.testing.assert_close(pose_loss(pred, target), torch.tensor(19.625, dtype=torch.float64))
    with pytest.raises(ValueError):
        pose_loss(pred, target[:, :1])


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["deepvo", "selfattention"])
def test_small_model_overfits_a_few_segments(kind):
    """Loss falls by 10x on 3 fixed segments of random frames (DeepVO measured: 600x to 12,000x).

    SelfAttentionVO runs with the small preset's ``attention_residual``: with the authors'
    attention stack (no residual, no LayerNorm) the attention is uniform at initialisation and
    every time step's output is the same (see the next test), and it then learns only each
    segment's mean motion (measured: loss 20.4 -> 11.0).
    """
    torch.manual_seed(0)
    preset = load_preset("small").replace(image_width_px=64, image_height_px=64, conv_dropout=0.0, conv_last_dropout=0.0,
                                          rnn_dropout=0.0, channel_multiplier=0.125, rnn_hidden_size=64,
                                          attention_dropout=0.0, between_dropout=0.0)
    assert preset.attention_residual
    model = build_model(kind, preset).train()
    gen = torch.Generator().manual_seed(1)
    frames = torch.randn(3, 6, 3, 64, 64, generator=gen)
    target = torch.cat([0.05 * torch.randn(3, 5, 3, generator=gen), torch.randn(3, 5, 3, generator=gen)], dim=-1)
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    losses = []
    for _ in range(150):
        loss = pose_loss(model(frames), target)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[-1] < losses[0] / 10, (losses[0], losses[-1])


def test_faithful_attention_stack_collapses_time_steps_and_residual_does_not():
    """Why the small preset deviates: without a residual every step gets the same output at init."""
    torch.manual_seed(3)
    base = load_preset("small").replace(image_width_px=64, image_height_px=64)
    frames = torch.randn(2, 8, 3, 64, 64)
    spread = {}
    for residual in (False, True):
        model = build_model("selfattention", base.replace(attention_residual=residual)).eval()
        with torch.no_grad():
            out = model(frames)
        spread[residual] = float((out - out.mean(dim=1, keepdim=True)).abs().max())
    assert spread[False] < 1e-4 * spread[True], spread


def test_selfattention_gradients_reach_every_parameter():
    torch.manual_seed(2)
    preset = load_preset("small").replace(image_width_px=64, image_height_px=64)
    model = build_model("selfattention", preset).train()
    frames = torch.randn(2, 6, 3, 64, 64)
    target = 0.1 * torch.randn(2, 5, 6)
    pose_loss(model(frames), target).backward()
    no_grad = [n for n, p in model.named_parameters() if p.grad is None or not torch.any(p.grad != 0)]
    assert no_grad == []


def test_freeze_encoder_stops_its_gradients_and_batchnorm():
    torch.manual_seed(5)
    model = build_model("deepvo", "small")
    model.freeze_encoder()
    model.train()
    assert not model.encoder.training and model.rnn.training
    p = model.preset
    loss = model(torch.randn(2, 3, 3, p.image_height_px, p.image_width_px)).square().sum()
    loss.backward()
    assert all(q.grad is None for q in model.encoder.parameters())
    assert model.linear.weight.grad is not None
    assert model.num_parameters(trainable_only=True) == model.num_parameters() - sum(
        q.numel() for q in model.encoder.parameters())


def test_encoder_channel_multiplier():
    enc = FlowNetEncoder(channel_multiplier=0.25)
    assert enc.widths == (16, 32, 64, 64, 128, 128, 128, 128, 256)
    assert enc.conv6[3].p == 0.5 and enc.conv1[3].p == 0.2
