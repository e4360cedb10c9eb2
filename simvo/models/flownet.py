"""The FlowNetS convolutional encoder shared by SelfAttentionVO and DeepVO (FACTS section 3).

Nine blocks, each ``Conv2d(no bias) -> BatchNorm2d -> LeakyReLU(0.1) -> Dropout``, with
"same" padding ``(k - 1) // 2``; the block names and the index of each layer inside a block
(``conv1.0`` conv, ``conv1.1`` BatchNorm) follow the public FlowNetPytorch / DeepVO-pytorch
layout so that their checkpoints map onto ours by name (see :mod:`simvo.models.weights`).
"""

from __future__ import annotations

import torch
from torch import nn

#: (block name, FlowNetS output channels, kernel size, stride), in order.
CONV_SPECS: tuple[tuple[str, int, int, int], ...] = (
    ("conv1", 64, 7, 2),
    ("conv2", 128, 5, 2),
    ("conv3", 256, 5, 2),
    ("conv3_1", 256, 3, 1),
    ("conv4", 512, 3, 2),
    ("conv4_1", 512, 3, 1),
    ("conv5", 512, 3, 2),
    ("conv5_1", 512, 3, 1),
    ("conv6", 1024, 3, 2),
)
CONV_NAMES: tuple[str, ...] = tuple(s[0] for s in CONV_SPECS)
#: Two RGB frames stacked on channels.
PAIR_CHANNELS = 6


def scaled_widths(channel_multiplier: float) -> tuple[int, ...]:
    """Output channels of the nine blocks: FlowNetS's widths times the multiplier, at least 1."""
    return tuple(max(1, int(round(c * float(channel_multiplier)))) for _, c, _, _ in CONV_SPECS)


def conv_output_hw(height_px: int, width_px: int) -> tuple[int, int]:
    """Spatial size of conv6's output for an input of ``height_px x width_px``.

    Each conv maps ``n -> floor((n + 2p - k) / s) + 1`` with ``p = (k - 1) // 2``;
    184 x 608 gives 3 x 10.
    """
    h, w = int(height_px), int(width_px)
    for _, _, k, s in CONV_SPECS:
        p = (k - 1) // 2
        h = (h + 2 * p - k) // s + 1
        w = (w + 2 * p - k) // s + 1
    return h, w


class FlowNetEncoder(nn.Module):
    """FlowNetS's contracting part: (B, 6, H, W) stacked frame pairs -> (B, C6, h, w) features.

    Args:
        channel_multiplier: scales FlowNetS's widths (1.0 = the public FlowNetS, C6 = 1024).
        conv_dropout: Dropout probability after conv1 ... conv5_1.
        last_dropout: Dropout probability after conv6.
    """

    def __init__(self, channel_multiplier: float = 1.0, conv_dropout: float = 0.2, last_dropout: float = 0.5):
        super().__init__()
        self.widths = scaled_widths(channel_multiplier)
        in_ch = PAIR_CHANNELS
        for i, ((name, _, k, s), out_ch) in enumerate(zip(CONV_SPECS, self.widths)):
            p_drop = last_dropout if i == len(CONV_SPECS) - 1 else conv_dropout
            block = nn.Sequential(
                nn.Conv2d(in_ch, out_ch, kernel_size=k, stride=s, padding=(k - 1) // 2, bias=False),
                nn.BatchNorm2d(out_ch),
                nn.LeakyReLU(0.1, inplace=True),
                nn.Dropout(p_drop),
            )
            self.add_module(name, block)
            in_ch = out_ch

    @property
    def out_channels(self) -> int:
        return self.widths[-1]

    def feature_size(self, height_px: int, width_px: int) -> int:
        """Length of the flattened conv6 output for one pair: ``C6 * h * w`` (30,720 for the paper)."""
        h, w = conv_output_hw(height_px, width_px)
        return self.out_channels * h * w

    def forward(self, pairs: torch.Tensor) -> torch.Tensor:
        x = pairs
        for name in CONV_NAMES:
            x = getattr(self, name)(x)
        return x


# --------------------------------------------------------------------------------------------------
# FlowNetS: the encoder above plus the FlowNet paper's refinement decoder (issue 23)
# --------------------------------------------------------------------------------------------------

#: FlowNetPytorch's default multi-scale loss weights for flow2 (1/4 resolution) ... flow6 (1/64).
MULTISCALE_WEIGHTS: tuple[float, ...] = (0.005, 0.01, 0.02, 0.08, 0.32)
#: FlowNetS's deconvolution widths deconv5 ... deconv2 (times the channel multiplier).
DECONV_WIDTHS: tuple[int, ...] = (512, 256, 128, 64)


def _deconv(in_ch: int, out_ch: int) -> nn.Sequential:
    """FlowNetPytorch's ``deconv``: ConvTranspose2d(4, stride 2, pad 1, no bias) -> LeakyReLU(0.1)."""
    return nn.Sequential(nn.ConvTranspose2d(in_ch, out_ch, kernel_size=4, stride=2, padding=1, bias=False),
                         nn.LeakyReLU(0.1, inplace=True))


def _predict_flow(in_ch: int) -> nn.Conv2d:
    return nn.Conv2d(in_ch, 2, kernel_size=3, stride=1, padding=1, bias=False)


def _crop_like(x: torch.Tensor, ref: torch.Tensor) -> torch.Tensor:
    return x[:, :, :ref.shape[2], :ref.shape[3]]


class FlowNetS(nn.Module):
    """FlowNetS (Dosovitskiy et al. 2015) in FlowNetPytorch's ``flownets_bn`` layout.

    The contracting part is :class:`FlowNetEncoder`'s nine blocks (the same module names,
    ``conv1`` ... ``conv6``, so its ``state_dict`` keys are FlowNetPytorch's), followed by
    ``conv6_1`` and the refinement decoder: at each scale 6 -> 2 a ``predict_flow`` conv, its
    flow upsampled by a learned 2x ``ConvTranspose2d`` (``upsampled_flow{k}_to_{k-1}``), and a
    ``deconv`` of the features, concatenated with the encoder's skip features of that scale.

    Input (B, 6, H, W): two normalised RGB frames stacked (earlier frame first). Output in
    ``train()`` mode: the tuple ``(flow2, flow3, flow4, flow5, flow6)``, each (B, 2, H/2^k, W/2^k)
    (rounded up); in ``eval()`` mode ``flow2`` alone. Flow channels are ``(du, dv)`` in pixels of
    the **input** image divided by ``div_flow`` at every scale (FlowNetPytorch's convention;
    :meth:`full_resolution_flow` gives pixels at the input size).

    Args:
        channel_multiplier: scales every width (1.0: FlowNetPytorch's FlowNetS; 0.25: simvo's
            ``small`` presets).
        div_flow: the flow scale of the outputs (FlowNetPytorch: 20; simvo's sub-pixel flows: 1).
        conv_dropout, last_dropout: the encoder's dropout (0 for flow training, as FlowNet).
    """

    def __init__(self, channel_multiplier: float = 1.0, div_flow: float = 20.0, conv_dropout: float = 0.0,
                 last_dropout: float = 0.0):
        super().__init__()
        self.channel_multiplier = float(channel_multiplier)
        self.div_flow = float(div_flow)
        enc = FlowNetEncoder(channel_multiplier, conv_dropout, last_dropout)
        for name in CONV_NAMES:  # register the blocks directly: keys conv1.0.weight, as FlowNetPytorch
            self.add_module(name, getattr(enc, name))
        self.widths = enc.widths
        w = dict(zip(CONV_NAMES, self.widths))
        c6 = w["conv6"]
        self.conv6_1 = nn.Sequential(nn.Conv2d(c6, c6, 3, 1, 1, bias=False), nn.BatchNorm2d(c6),
                                     nn.LeakyReLU(0.1, inplace=True))
        d5, d4, d3, d2 = (max(1, int(round(c * self.channel_multiplier))) for c in DECONV_WIDTHS)
        in5 = w["conv5_1"] + d5 + 2
        in4 = w["conv4_1"] + d4 + 2
        in3 = w["conv3_1"] + d3 + 2
        in2 = w["conv2"] + d2 + 2
        self.deconv5 = _deconv(c6, d5)
        self.deconv4 = _deconv(in5, d4)
        self.deconv3 = _deconv(in4, d3)
        self.deconv2 = _deconv(in3, d2)
        self.predict_flow6 = _predict_flow(c6)
        self.predict_flow5 = _predict_flow(in5)
        self.predict_flow4 = _predict_flow(in4)
        self.predict_flow3 = _predict_flow(in3)
        self.predict_flow2 = _predict_flow(in2)
        for k in (6, 5, 4, 3):
            self.add_module(f"upsampled_flow{k}_to_{k - 1}", nn.ConvTranspose2d(2, 2, 4, 2, 1, bias=False))
        for m in self.modules():  # FlowNetPytorch's initialisation
            if isinstance(m, (nn.Conv2d, nn.ConvTranspose2d)):
                nn.init.kaiming_normal_(m.weight, 0.1)
            elif isinstance(m, nn.BatchNorm2d):
                nn.init.constant_(m.weight, 1)
                nn.init.constant_(m.bias, 0)

    def encoder_state_dict(self) -> dict[str, torch.Tensor]:
        """The ``conv1`` ... ``conv6`` tensors alone (what :class:`FlowNetEncoder` holds)."""
        return {k: v for k, v in self.state_dict().items() if k.split(".", 1)[0] in CONV_NAMES}

    def forward(self, pairs: torch.Tensor):
        c1 = self.conv1(pairs)
        c2 = self.conv2(c1)
        c3 = self.conv3_1(self.conv3(c2))
        c4 = self.conv4_1(self.conv4(c3))
        c5 = self.conv5_1(self.conv5(c4))
        c6 = self.conv6_1(self.conv6(c5))
        flow6 = self.predict_flow6(c6)
        concat5 = torch.cat((c5, _crop_like(self.deconv5(c6), c5), _crop_like(self.upsampled_flow6_to_5(flow6), c5)), 1)
        flow5 = self.predict_flow5(concat5)
        concat4 = torch.cat((c4, _crop_like(self.deconv4(concat5), c4), _crop_like(self.upsampled_flow5_to_4(flow5), c4)), 1)
        flow4 = self.predict_flow4(concat4)
        concat3 = torch.cat((c3, _crop_like(self.deconv3(concat4), c3), _crop_like(self.upsampled_flow4_to_3(flow4), c3)), 1)
        flow3 = self.predict_flow3(concat3)
        concat2 = torch.cat((c2, _crop_like(self.deconv2(concat3), c2), _crop_like(self.upsampled_flow3_to_2(flow3), c2)), 1)
        flow2 = self.predict_flow2(concat2)
        if self.training:
            return flow2, flow3, flow4, flow5, flow6
        return flow2

    def full_resolution_flow(self, pairs: torch.Tensor) -> torch.Tensor:
        """(B, 6, H, W) -> (B, 2, H, W) flow in input pixels: flow2 bilinearly upsampled, times ``div_flow``
        (FlowNetPytorch's evaluation). Runs in the module's current mode; call ``eval()`` first."""
        out = self(pairs)
        flow2 = out[0] if isinstance(out, tuple) else out
        up = nn.functional.interpolate(flow2, size=pairs.shape[-2:], mode="bilinear", align_corners=False)
        return up * self.div_flow


def multiscale_epe(outputs, target_px: torch.Tensor, valid: torch.Tensor, div_flow: float = 1.0,
                   weights: tuple[float, ...] = MULTISCALE_WEIGHTS) -> torch.Tensor:
    """FlowNet's multi-scale end-point-error loss with a validity mask (scalar).

    At each scale the target (in input pixels, divided by ``div_flow``) is area-averaged over the
    valid pixels of each coarse cell (``adaptive_avg_pool2d`` of ``target * valid`` over that of
    ``valid``); each coarse cell's EPE is weighted by its valid fraction, summed over the cells and
    divided by the batch size (FlowNetPytorch's ``multiscaleEPE``, dense, with the mask added).

    Args:
        outputs: a tensor (B, 2, h, w) or FlowNetS's training tuple ``(flow2, ..., flow6)``.
        target_px: (B, 2, H, W) exact flow, input pixels (NaN allowed where not valid).
        valid: (B, H, W) bool or {0, 1}: pixels whose flow is known (surface, visible in both frames).
        weights: one per output, finest first (FlowNetPytorch's 0.005, 0.01, 0.02, 0.08, 0.32).
    """
    if not isinstance(outputs, (tuple, list)):
        outputs = (outputs,)
    if len(weights) < len(outputs):
        raise ValueError(f"{len(outputs)} outputs but {len(weights)} weights")
    m = valid.to(target_px.dtype).unsqueeze(1)
    t = torch.nan_to_num(target_px) / float(div_flow) * m
    b = target_px.shape[0]
    loss = target_px.new_zeros(())
    for out, w in zip(outputs, weights):
        h, wd = out.shape[-2:]
        cover = nn.functional.adaptive_avg_pool2d(m, (h, wd))
        t_s = nn.functional.adaptive_avg_pool2d(t, (h, wd)) / cover.clamp_min(1e-6)
        epe = torch.linalg.vector_norm(out - t_s, dim=1, keepdim=True)
        loss = loss + w * (epe * cover).sum() / b
    return loss
