"""DeepVO, the paper's benchmark: FlowNetS encoder -> 2-layer LSTM -> Linear(H, 6).

Dropout on the LSTM output and the initialisation (Kaiming-normal conv, linear and LSTM
weights, zero biases with the forget-gate bias of the hidden-hidden term at 1) follow the
public DeepVO PyTorch port (ChiWeiHsiao/DeepVO-pytorch), whose module names we also keep.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn.init import kaiming_normal_

from simvo.models.base import VOModel
from simvo.models.presets import ModelPreset


class DeepVO(VOModel):
    """``forward``: (B, N, 3, H, W) normalised frames -> (B, N-1, 6).

    Submodules: ``encoder``, ``rnn`` (unidirectional LSTM), ``rnn_dropout``, ``linear``.
    """

    kind = "deepvo"

    def __init__(self, preset: ModelPreset):
        super().__init__(preset)
        hidden = preset.rnn_hidden_size
        self.rnn = nn.LSTM(input_size=self.feature_size, hidden_size=hidden, num_layers=preset.rnn_num_layers,
                           batch_first=True)
        self.rnn_dropout = nn.Dropout(preset.rnn_dropout)
        self.linear = nn.Linear(hidden, 6)
        self._init_weights()

    def _init_weights(self) -> None:
        for m in self.modules():
            if isinstance(m, (nn.Conv2d, nn.Linear)):
                kaiming_normal_(m.weight)
                if m.bias is not None:
                    nn.init.zeros_(m.bias)
            elif isinstance(m, nn.BatchNorm2d):
                nn.init.ones_(m.weight)
                nn.init.zeros_(m.bias)
            elif isinstance(m, nn.LSTM):
                for name, p in m.named_parameters():
                    if name.startswith("weight"):
                        kaiming_normal_(p)
                    else:
                        nn.init.zeros_(p)
                        if name.startswith("bias_hh"):
                            n = p.shape[0]
                            with torch.no_grad():
                                p[n // 4: n // 2].fill_(1.0)  # forget gate (gates are i, f, g, o)

    def head(self, features: torch.Tensor) -> torch.Tensor:
        """(B, T, D) pair features -> (B, T, 6)."""
        x, _ = self.rnn(features)
        return self.linear(self.rnn_dropout(x))
