"""An ``nn.LSTM`` split after its first layer's input projection, every layer run as projection + recurrence.

The streaming engine (:mod:`simvo.stream.engine`) caches the first layer's input term of every
frame pair; what runs per window is :meth:`ProjectedLSTM.forward`. Each layer there is one matrix
product over all time steps (the layer's input projection: its ``W_ih`` read once per window) and
then the recurrence, one ``(H, 4H)`` product per step. ``nn.LSTM`` on the CPU runs its upper
layers much slower than this (measured on the paper preset, 2-core Xeon with AMX: ~530 ms per
window for layer 2 in fp32 against ~110 ms here), and the split lets the input projections run in
bfloat16 or int8 while the recurrences (where round-off accumulates) stay float32.
"""

from __future__ import annotations

import torch
from torch import nn

from simvo.errors import ConfigError


def _linear_sharing(weight: torch.Tensor, bias: torch.Tensor) -> nn.Linear:
    """An ``nn.Linear`` whose weight is ``weight`` (shared, not copied) and whose bias is ``bias``."""
    lin = nn.Linear(weight.shape[1], weight.shape[0], bias=True, device="meta")  # no allocation
    lin.weight = weight
    lin.bias = nn.Parameter(bias.detach().clone(), requires_grad=False)
    return lin


class ProjectedLSTM(nn.Module):
    """An ``nn.LSTM`` (batch_first) split after its first layer's input projection.

    ``forward(project(x))[0]`` equals ``lstm(x)[0]``: :meth:`project` computes, per time step and
    independently of the others, ``W_ih^(0) x + b_ih^(0) + b_hh^(0)`` for every direction; the
    forward pass runs layer 1's recurrence from those projections (PyTorch's gate order i, f,
    g, o; ``c' = sig(f) c + sig(i) tanh(g)``, ``h' = sig(o) tanh(c')``; the reverse direction
    runs from the last step to the first), then every further layer as its input projection over
    the whole window followed by its recurrence.

    The input weights are shared with ``lstm`` (not copied; ``nn.Linear`` modules, so that
    dynamic quantisation can replace them); the recurrent matrices are stacked once per layer,
    ``(ndir, H, 4H)``.

    Attributes:
        input_projection: layer 1's ``nn.Linear`` per direction (forward first).
        upper_projection: for layers 2.., a ``ModuleList`` of one ``nn.Linear`` per direction.
        upper_project_fns: None (call ``upper_projection``'s modules) or, per upper layer, a
            function ``(B, T, ndir * H) -> (B, T, ndir * 4H)`` computing the same projection
            another way (the engine's prepacked oneDNN products, see :mod:`simvo.stream.kernels`).
        output_dtype: dtype of :meth:`forward`'s output (float32 unless the engine's head runs
            in bfloat16).

    Args:
        lstm: a batch_first ``nn.LSTM`` without ``proj_size``.
    """

    def __init__(self, lstm: nn.LSTM):
        super().__init__()
        if not isinstance(lstm, nn.LSTM) or not lstm.batch_first or getattr(lstm, "proj_size", 0):
            raise ConfigError("ProjectedLSTM needs a batch_first nn.LSTM without proj_size")
        self.hidden_size = h = lstm.hidden_size
        self.num_directions = nd = 2 if lstm.bidirectional else 1
        self.num_layers = lstm.num_layers
        self.input_size = lstm.input_size
        self.upper_project_fns: list | None = None
        self.output_dtype = torch.float32
        suffixes = ["", "_reverse"][:nd]

        def layer_linears(layer: int) -> nn.ModuleList:
            out = nn.ModuleList()
            for sfx in suffixes:
                w_ih = getattr(lstm, f"weight_ih_l{layer}{sfx}")
                with torch.no_grad():
                    b = torch.zeros(4 * h, dtype=w_ih.dtype, device=w_ih.device)
                    if lstm.bias:
                        b = getattr(lstm, f"bias_ih_l{layer}{sfx}") + getattr(lstm, f"bias_hh_l{layer}{sfx}")
                out.append(_linear_sharing(w_ih, b))
            return out

        self.input_projection = layer_linears(0)
        self.upper_projection = nn.ModuleList(layer_linears(k) for k in range(1, lstm.num_layers))
        for k in range(lstm.num_layers):
            w_hh = torch.stack([getattr(lstm, f"weight_hh_l{k}{sfx}").detach() for sfx in suffixes])  # (nd, 4H, H)
            self.register_buffer(f"weight_hh_t_l{k}", w_hh.transpose(1, 2).contiguous())  # (nd, H, 4H)

    @property
    def projection_size(self) -> int:
        """Length of one step's projection: ``ndir * 4H``."""
        return self.num_directions * 4 * self.hidden_size

    @property
    def weight_hh_t(self) -> torch.Tensor:
        """Layer 1's stacked recurrent matrices, (ndir, H, 4H)."""
        return self.weight_hh_t_l0

    def project(self, x: torch.Tensor) -> torch.Tensor:
        """Layer-1 input terms: (..., D) -> (..., ndir * 4H), directions concatenated (forward first)."""
        return torch.cat([lin(x) for lin in self.input_projection], dim=-1)

    def recurrence(self, proj: torch.Tensor, layer: int = 0) -> torch.Tensor:
        """One layer from its input terms: (B, T, ndir * 4H) -> (B, T, ndir * H), zero initial state, float32."""
        if proj.ndim != 3 or proj.shape[-1] != self.projection_size:
            raise ValueError(f"projections must be (B, T, {self.projection_size}), got {tuple(proj.shape)}")
        b, t, _ = proj.shape
        nd, h = self.num_directions, self.hidden_size
        p = proj.float().reshape(b, t, nd, 4 * h).permute(2, 0, 1, 3)  # (nd, B, T, 4H)
        if nd == 2:
            p = torch.stack([p[0], p[1].flip(1)])  # the reverse direction walks time backwards
        w = getattr(self, f"weight_hh_t_l{layer}").float()
        hs = p.new_zeros(nd, b, h)
        cs = p.new_zeros(nd, b, h)
        out = p.new_empty(nd, b, t, h)
        for s in range(t):
            gates = torch.baddbmm(p[:, :, s], hs, w)  # (nd, B, 4H)
            i, f, g, o = gates.chunk(4, dim=-1)
            cs = torch.sigmoid(f) * cs + torch.sigmoid(i) * torch.tanh(g)
            hs = torch.sigmoid(o) * torch.tanh(cs)
            out[:, :, s] = hs
        if nd == 2:
            return torch.cat([out[0], out[1].flip(1)], dim=-1)
        return out[0]

    def forward(self, proj: torch.Tensor):
        """(B, T, ndir * 4H) layer-1 projections -> (output (B, T, ndir * H), None), like ``nn.LSTM``'s first return.

        Recurrences run in float32 with autocast off; upper layers' input projections through
        :attr:`upper_project_fns` where set. Inter-layer dropout is not applied (eval only).
        """
        with torch.autocast(proj.device.type, enabled=False):
            x = self.recurrence(proj, 0)
            for k, linears in enumerate(self.upper_projection, start=1):
                fns = self.upper_project_fns
                p = fns[k - 1](x) if fns else torch.cat([lin(x) for lin in linears], dim=-1)
                x = self.recurrence(p, k)
        return x.to(self.output_dtype), None
