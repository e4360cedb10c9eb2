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
