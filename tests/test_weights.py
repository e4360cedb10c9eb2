"""Importing public checkpoints: FlowNetS, the DeepVO PyTorch port, the authors' SelfAttentionVO.

Each test writes a file in the public layout (module names as in the public code) and checks
that it loads by name and, for the full models, that our network then computes exactly what
the public network computes.
"""

from __future__ import annotations

import pytest
import torch
from torch import nn

from simvo.errors import FormatError
from simvo.models import build_model, load_preset
from simvo.models.flownet import CONV_NAMES, CONV_SPECS, FlowNetEncoder, scaled_widths
from simvo.models.weights import load_flownet_encoder, load_pretrained

# the authors' published layout: no attention residual (the small preset turns one on)
PRESET = load_preset("small").replace(image_width_px=64, image_height_px=64, attention_layers=3, attention_residual=False)


def _conv_block(c_in, c_out, k, s, p_drop):
    # FlowNetPytorch / DeepVO-pytorch conv(batchNorm=True, ...): Conv (no bias), BN, LeakyReLU, Dropout
    return nn.Sequential(nn.Conv2d(c_in, c_out, k, s, (k - 1) // 2, bias=False), nn.BatchNorm2d(c_out),
                         nn.LeakyReLU(0.1), nn.Dropout(p_drop))


def _add_public_convs(module: nn.Module, widths):
    c_in = 6
    for i, ((name, _, k, s), c_out) in enumerate(zip(CONV_SPECS, widths)):
        module.add_module(name, _conv_block(c_in, c_out, k, s, 0.5 if i == 8 else 0.2))
        c_in = c_out


def _public_encode(module, x):
    x = torch.cat((x[:, :-1], x[:, 1:]), dim=2)
    b, t = x.shape[:2]
    y = x.reshape(b * t, *x.shape[2:])
    for name in CONV_NAMES:
        y = getattr(module, name)(y)
    return y.reshape(b, t, -1)


def _randomise(module: nn.Module, seed: int):
    """Random weights *and* BatchNorm statistics, so a wrong mapping cannot go unnoticed."""
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for name, t in module.state_dict().items():
            if t.dtype.is_floating_point:
                t.copy_(torch.rand(t.shape, generator=gen) + 0.5 if "running_var" in name
                        else 0.05 * torch.randn(t.shape, generator=gen))


class PublicDeepVO(nn.Module):
    """ChiWeiHsiao/DeepVO-pytorch model.py layout: conv1..conv6, rnn, rnn_drop_out, linear."""

    def __init__(self, widths, feature_size, hidden):
        super().__init__()
        _add_public_convs(self, widths)
        self.rnn = nn.LSTM(feature_size, hidden, num_layers=2, batch_first=True)
        self.rnn_drop_out = nn.Dropout(0.5)
        self.linear = nn.Linear(hidden, 6)

    def forward(self, x):
        out, _ = self.rnn(_public_encode(self, x))
        return self.linear(self.rnn_drop_out(out))


class _OutputDropout(nn.Module):
    def __init__(self, p):
        super().__init__()
        self.dropout = nn.Dropout(p)

    def forward(self, pair):
        out, state = pair
        return self.dropout(out), state


class AuthorsSelfAttentionVO(nn.Module):
    """olibd/deepvisualodometry Models/SelfAttentionVO.py layout (sequence-first attention)."""

    def __init__(self, widths, feature_size, hidden, heads):
        super().__init__()
        _add_public_convs(self, widths)
        self.rnn = nn.Sequential(nn.LSTM(feature_size, hidden, num_layers=2, batch_first=True, bidirectional=True),
                                 _OutputDropout(0.5))
        self.attention_module = nn.MultiheadAttention(2 * hidden, heads, dropout=0.65)
        self.regulate1 = nn.Sequential(nn.Dropout(0.5), nn.LeakyReLU(0.1))
        self.attention_module2 = nn.MultiheadAttention(2 * hidden, heads, dropout=0.65)
        self.regulate2 = nn.Sequential(nn.Dropout(0.5), nn.LeakyReLU(0.1))
        self.attention_module3 = nn.MultiheadAttention(2 * hidden, heads, dropout=0.65)
        self.relativeFullyConnected = nn.Sequential(nn.Dropout(0.5), nn.LeakyReLU(0.1), nn.Linear(2 * hidden, 64),
                                                    nn.LeakyReLU(0.1), nn.Linear(64, 6))

    def forward(self, x):
        x, _ = self.rnn(_public_encode(self, x))
        x = x.permute(1, 0, 2)
        x = self.attention_module(x, x, x)[0].permute(1, 0, 2)
        x = self.regulate1(x).permute(1, 0, 2)
        x = self.attention_module2(x, x, x)[0].permute(1, 0, 2)
        x = self.regulate2(x).permute(1, 0, 2)
        x = self.attention_module3(x, x, x)[0].permute(1, 0, 2)
        return self.relativeFullyConnected(x)


def _frames(seed=0, n=5):
    return torch.randn(2, n, 3, 64, 64, generator=torch.Generator().manual_seed(seed))


def test_flownets_checkpoint_loads_into_encoder(tmp_path):
    """A checkpoint in the flownets_bn_EPE2.459.pth.tar layout: encoder keys load, decoder keys are reported."""
    public = nn.Module()
    _add_public_convs(public, scaled_widths(1.0))
    public.conv6_1 = _conv_block(1024, 1024, 3, 1, 0.0)
    public.deconv5 = nn.Sequential(nn.ConvTranspose2d(1024, 512, 4, 2, 1, bias=False), nn.LeakyReLU(0.1))
    public.predict_flow6 = nn.Conv2d(1024, 2, 3, 1, 1, bias=False)
    public.upsampled_flow6_to_5 = nn.ConvTranspose2d(2, 2, 4, 2, 1, bias=False)
    _randomise(public, 11)
    path = tmp_path / "flownets_bn_EPE2.459.pth.tar"
    torch.save({"epoch": 300, "arch": "flownets_bn", "state_dict": public.state_dict(), "best_EPE": 2.459}, path)

    encoder = FlowNetEncoder(1.0)
    report = load_flownet_encoder(encoder, path)
    assert report.source_format == "flownets"
    assert len(report.matched) == 9 * 6  # conv weight + 5 BatchNorm tensors per block
    assert report.missing == [] and report.mismatched == []
    assert "conv6_1.0.weight" in report.unexpected and "predict_flow6.weight" in report.unexpected
    for name in CONV_NAMES:
        torch.testing.assert_close(getattr(encoder, name)[0].weight, getattr(public, name)[0].weight, rtol=0, atol=0)
        torch.testing.assert_close(getattr(encoder, name)[1].running_var, getattr(public, name)[1].running_var,
                                   rtol=0, atol=0)
    assert "54 tensors loaded" in report.summary()


def test_flownets_into_a_narrower_encoder_reports_mismatches(tmp_path):
    public = nn.Module()
    _add_public_convs(public, scaled_widths(1.0))
    path = tmp_path / "flownets.pth.tar"
    torch.save({"state_dict": public.state_dict()}, path)
    model = build_model("deepvo", PRESET)  # channel multiplier 0.25
    with pytest.raises(FormatError, match="nothing could be loaded"):
        load_pretrained(model, path)


def test_deepvo_pytorch_state_dict_maps_exactly(tmp_path):
    torch.manual_seed(0)
    ours = build_model("deepvo", PRESET).eval()
    public = PublicDeepVO(ours.encoder.widths, ours.feature_size, PRESET.rnn_hidden_size).eval()
    _randomise(public, 12)
    path = tmp_path / "deepvo_model.pt"
    # the port trains under nn.DataParallel, whose state dict keys start with 'module.'
    torch.save({f"module.{k}": v for k, v in public.state_dict().items()}, path)
    report = load_pretrained(ours, path)
    assert report.source_format == "deepvo_pytorch"
    assert report.missing == [] and report.unexpected == [] and report.mismatched == []
    x = _frames(1)
    with torch.no_grad():
        torch.testing.assert_close(ours(x), public(x), rtol=0, atol=0)


def test_authors_selfattention_vo_state_dict_maps_exactly(tmp_path):
    torch.manual_seed(0)
    ours = build_model("selfattention", PRESET).eval()
    public = AuthorsSelfAttentionVO(ours.encoder.widths, ours.feature_size, PRESET.rnn_hidden_size,
                                    PRESET.attention_heads).eval()
    _randomise(public, 13)
    path = tmp_path / "SelfAttentionVO_model.checkpoint"
    torch.save(public.state_dict(), path)
    report = load_pretrained(ours, path)
    assert report.source_format == "selfattention_vo"
    assert report.missing == [] and report.unexpected == [] and report.mismatched == []
    x = _frames(2)
    with torch.no_grad():
        torch.testing.assert_close(ours(x), public(x), rtol=1e-5, atol=1e-6)


def test_other_network_checkpoint_loads_encoder_only(tmp_path):
    torch.manual_seed(0)
    sa = build_model("selfattention", PRESET)
    public = PublicDeepVO(sa.encoder.widths, sa.feature_size, PRESET.rnn_hidden_size)
    _randomise(public, 14)
    path = tmp_path / "deepvo.pt"
    torch.save(public.state_dict(), path)
    report = load_pretrained(sa, path)
    assert all(k.startswith("encoder.") for k in report.matched) and len(report.matched) == 54
    assert "rnn.weight_ih_l0" in report.unexpected


def test_lstm_for_another_image_size_is_skipped_and_reported(tmp_path):
    torch.manual_seed(0)
    ours = build_model("deepvo", PRESET)
    public = PublicDeepVO(ours.encoder.widths, 4 * ours.feature_size, PRESET.rnn_hidden_size)  # e.g. 128x128 input
    path = tmp_path / "deepvo.pt"
    torch.save(public.state_dict(), path)
    before = ours.rnn.weight_ih_l0.detach().clone()
    report = load_pretrained(ours, path)
    assert [m[0] for m in report.mismatched] == ["rnn.weight_ih_l0"]
    assert report.mismatched[0][1:] == ((4 * PRESET.rnn_hidden_size, 4 * ours.feature_size),
                                        (4 * PRESET.rnn_hidden_size, ours.feature_size))
    torch.testing.assert_close(ours.rnn.weight_ih_l0, before, rtol=0, atol=0)
    assert "rnn.weight_hh_l0" in report.matched


def test_bad_files_raise_format_error(tmp_path):
    bad = tmp_path / "junk.pth"
    bad.write_bytes(b"not a torch file")
    with pytest.raises(FormatError, match="not a loadable"):
        load_pretrained(build_model("deepvo", PRESET), bad)
    other = tmp_path / "other.pth"
    torch.save({"fc.weight": torch.zeros(2, 2)}, other)
    with pytest.raises(FormatError, match="unrecognised"):
        load_pretrained(build_model("deepvo", PRESET), other)
    with pytest.raises(FormatError, match="not found"):
        load_pretrained(build_model("deepvo", PRESET), tmp_path / "missing.pth")


def test_our_checkpoint_loads_through_the_same_entry_point(tmp_path):
    from simvo.training.checkpoints import save_checkpoint

    torch.manual_seed(0)
    src = build_model("selfattention", PRESET)
    _randomise(src, 15)
    path = save_checkpoint(tmp_path / "last.pt", {"model_kind": "selfattention", "preset": PRESET.to_dict(),
                                                 "model_state": src.state_dict(), "normalization": {}})
    dst = build_model("selfattention", PRESET)
    report = load_pretrained(dst, path)
    assert report.source_format == "simvo" and not (report.missing or report.unexpected or report.mismatched)
    for k, v in src.state_dict().items():
        assert torch.equal(dst.state_dict()[k], v), k
