"""The training loss of the paper (eq. 3)."""

from __future__ import annotations

import torch

#: Weight of the squared angle error (radians^2) against the squared translation error (m^2).
ROTATION_WEIGHT = 100.0


def segment_losses(pred: torch.Tensor, target: torch.Tensor, rotation_weight: float = ROTATION_WEIGHT) -> torch.Tensor:
    """Per-segment loss (B,): ``sum_t 100 ||phi_hat_t - phi_t||^2 + ||t_hat_t - t_t||^2``.

    Args:
        pred, target: (B, T, 6) as [theta_y, theta_x, theta_z, t_x, t_y, t_z] (radians, metres).
    """
    if pred.shape != target.shape or pred.ndim != 3 or pred.shape[-1] != 6:
        raise ValueError(f"pred and target must both be (B, T, 6), got {tuple(pred.shape)} and {tuple(target.shape)}")
    d = pred - target
    per_step = rotation_weight * d[..., :3].pow(2).sum(-1) + d[..., 3:].pow(2).sum(-1)
    return per_step.sum(-1)


def pose_loss(pred: torch.Tensor, target: torch.Tensor, rotation_weight: float = ROTATION_WEIGHT) -> torch.Tensor:
    """Eq. 3: mean over the batch of the per-segment loss (see :func:`segment_losses`); a scalar.

    The authors' code uses element-wise MSE means instead of sums; eq. 3 as written in the
    paper is what we implement (the two differ by the constant factor 3 T per term).
    """
    return segment_losses(pred, target, rotation_weight).mean()
