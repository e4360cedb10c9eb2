"""What SelfAttentionVO and DeepVO share: frame pairing, the FlowNetS encoder, the split API.

``forward(frames) == head(encode_pairs(frames))``: the streaming engine caches the encoder's
per-pair features of overlapping windows and runs only :meth:`VOModel.head` again.
"""

from __future__ import annotations

import torch
from torch import nn

from simvo.models.flownet import FlowNetEncoder
from simvo.models.presets import ModelPreset

#: Output layout of every model: [theta_y, theta_x, theta_z, t_x, t_y, t_z] (radians, metres),
#: the y-x'-z'' angles and translation of T_{i-1,i} in the earlier camera frame (KITTI axes).
POSE6_NAMES: tuple[str, ...] = ("theta_y", "theta_x", "theta_z", "t_x", "t_y", "t_z")


class VOModel(nn.Module):
    """Base of the VO networks. Subclasses set ``kind`` and implement :meth:`head`.

    Input frames are (B, N, 3, H, W) float tensors, normalised by the dataset's per-channel
    mean and std (:mod:`simvo.data.normalization`), at the preset's size (H, W).
    """

    kind: str = ""

    def __init__(self, preset: ModelPreset):
        super().__init__()
        self.preset = preset
        self.encoder = FlowNetEncoder(preset.channel_multiplier, preset.conv_dropout, preset.conv_last_dropout)
        self.feature_size = self.encoder.feature_size(preset.image_height_px, preset.image_width_px)

    def encode_pairs(self, frames: torch.Tensor) -> torch.Tensor:
        """Encode consecutive frame pairs: (B, N, 3, H, W) -> features (B, N-1, D).

        Pair i stacks frame i and frame i+1 on channels (frame i first), as the paper does.
        """
        if frames.ndim != 5 or frames.shape[2] != 3:
            raise ValueError(f"frames must be (B, N, 3, H, W), got {tuple(frames.shape)}")
        b, n, _, h, w = frames.shape
        if n < 2:
            raise ValueError(f"need at least 2 frames to form a pair, got {n}")
        if (h, w) != (self.preset.image_height_px, self.preset.image_width_px):
            raise ValueError(f"frames are {w}x{h} px but preset {self.preset.name!r} expects "
                             f"{self.preset.image_width_px}x{self.preset.image_height_px} (W x H)")
        pairs = torch.cat((frames[:, :-1], frames[:, 1:]), dim=2)
        feats = self.encoder(pairs.reshape(b * (n - 1), 6, h, w))
        return feats.reshape(b, n - 1, -1)

    def head(self, features: torch.Tensor) -> torch.Tensor:
        """Recurrent/attention part: features (B, T, D) -> relative poses (B, T, 6)."""
        raise NotImplementedError

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        """(B, N, 3, H, W) normalised frames -> (B, N-1, 6) relative motions (see :data:`POSE6_NAMES`)."""
        return self.head(self.encode_pairs(frames))

    def num_parameters(self, trainable_only: bool = False) -> int:
        return sum(p.numel() for p in self.parameters() if p.requires_grad or not trainable_only)

    def freeze_encoder(self, frozen: bool = True) -> None:
        """Stop (or restart) training the encoder: no gradients, and BatchNorm/Dropout held in eval
        mode while frozen so the encoder is a fixed function of its input."""
        for p in self.encoder.parameters():
            p.requires_grad_(not frozen)
        self._encoder_frozen = frozen
        if frozen:
            self.encoder.eval()

    def train(self, mode: bool = True) -> "VOModel":
        super().train(mode)
        if getattr(self, "_encoder_frozen", False):
            self.encoder.eval()
        return self
