"""SelfAttentionVO: FlowNetS encoder -> bidirectional LSTM -> stacked multi-head self-attention.

Layout as in the authors' published code (FACTS section 3): a 2-layer bidirectional LSTM
(hidden H per direction, 2H out) with Dropout after it; ``attention_layers`` multi-head
self-attention layers of embedding 2H, each followed by Dropout + LeakyReLU(0.1), with no
residual connection, no LayerNorm and no positional encoding; then Linear(2H, 256),
LeakyReLU(0.1), Linear(256, 6). The authors keep PyTorch's default initialisation; so do we.
"""

from __future__ import annotations

import torch
from torch import nn

from simvo.models.base import VOModel
from simvo.models.presets import ModelPreset


class SelfAttentionVO(VOModel):
    """The paper's model. ``forward``: (B, N, 3, H, W) normalised frames -> (B, N-1, 6).

    Submodules (names used by checkpoints and :mod:`simvo.models.weights`):
        encoder: :class:`~simvo.models.flownet.FlowNetEncoder`.
        rnn: ``nn.LSTM(D, H, num_layers, bidirectional=True, batch_first=True)``.
        rnn_dropout: Dropout on the LSTM output.
        attention: ``nn.ModuleList`` of ``nn.MultiheadAttention(2H, heads, attention_dropout)``.
        between: Dropout(between_dropout) + LeakyReLU(0.1), applied after every attention layer.
        fc: Linear(2H, head_hidden) -> LeakyReLU(0.1) -> Linear(head_hidden, 6).
    """

    kind = "selfattention"

    def __init__(self, preset: ModelPreset):
        super().__init__(preset)
        hidden = preset.rnn_hidden_size
        embed = 2 * hidden
        self.rnn = nn.LSTM(input_size=self.feature_size, hidden_size=hidden, num_layers=preset.rnn_num_layers,
                           batch_first=True, bidirectional=True)
        self.rnn_dropout = nn.Dropout(preset.rnn_dropout)
        self.attention = nn.ModuleList(
            nn.MultiheadAttention(embed, preset.attention_heads, dropout=preset.attention_dropout, batch_first=True)
            for _ in range(preset.attention_layers)
        )
        self.between = nn.Sequential(nn.Dropout(preset.between_dropout), nn.LeakyReLU(0.1))
        self.fc = nn.Sequential(
            nn.Linear(embed, preset.head_hidden_size),
            nn.LeakyReLU(0.1),
            nn.Linear(preset.head_hidden_size, 6),
        )

    def head(self, features: torch.Tensor) -> torch.Tensor:
        """(B, T, D) pair features -> (B, T, 6). Every step attends to every other step of the window."""
        x, _ = self.rnn(features)
        x = self.rnn_dropout(x)
        for att in self.attention:
            y, _ = att(x, x, x, need_weights=False)
            y = self.between(y)
            x = x + y if self.preset.attention_residual else y
        return self.fc(x)
