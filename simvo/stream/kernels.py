"""Prepacked oneDNN kernels for the streaming engine on x86 CPUs, and the folded FlowNetS encoder.

Measured on the paper preset, 2-core Xeon with ``avx512_bf16`` / ``amx_bf16`` (``simvo bench
stream`` has the figures of a run): calling ``nn.Conv2d`` / ``nn.Linear`` under
``torch.autocast`` converts every fp32 weight to bfloat16 on every call and oneDNN then reorders
it into its blocked layout, again on every call; for the layer-1 LSTM input projection (a
30,720 x 8,000 matrix) that conversion costs more than the product itself, which is why the
autocast head ran slower than fp32. Here the weights are converted and reordered once:

* :class:`PackedFlowNet`: FlowNetS's nine ``Conv2d -> BatchNorm2d -> LeakyReLU -> Dropout``
  blocks (eval mode) as nine ``mkldnn._convolution_pointwise`` calls, BatchNorm folded into the
  convolution's weight and bias (``w' = w g / sqrt(v + eps)``, ``b' = beta - m g / sqrt(v + eps)``),
  LeakyReLU fused as oneDNN's post-op, activations channels-last (NHWC) throughout, weights
  prepacked in float32 or bfloat16.
  With ``single_pair_hw`` a second path serves one pair per call (a live source): the same
  folded network traced, frozen and run through oneDNN Graph (TorchScript's LLGA fuser,
  ``torch.jit.enable_onednn_fusion``), which compiles each conv + LeakyReLU partition once for
  that shape. ``_convolution_pointwise`` builds a new oneDNN primitive descriptor on every call:
  for the small preset at 128x128, one pair, bf16, one thread, oneDNN's own execution time
  (``ONEDNN_VERBOSE``) summed to ~0.34 ms over the nine convolutions while a pass took ~1.0-1.3
  ms, ~40-60 us per call outside the kernels. Measured interleaved in one process (2-core Xeon
  with AMX, shared; medians per pair): small 1.04 ms through oneDNN Graph against 1.56 ms packed
  (bf16, one thread), 0.80 against 1.32 (two threads), fp32 1.81 against 2.18; paper bf16 21.2
  against 23.8 ms. At 8 pairs per call the packed kernels were faster (small 0.52 against 0.56
  ms per pair, paper 19.4 against 29.3), so batches keep them.
* :class:`PackedLinear`: one or more ``nn.Linear`` of the same input concatenated into one
  prepacked ``mkldnn._linear_pointwise`` product.

:func:`folded_flownet` is the same folding as an ordinary module (Conv2d with bias + LeakyReLU),
for devices without oneDNN (CUDA) and for ``torch.compile``.
"""

from __future__ import annotations

import warnings
from typing import Sequence

import torch
from torch import nn

from simvo.errors import ConfigError


def onednn_kernels(dtype: torch.dtype = torch.float32) -> bool:
    """True when this torch build has oneDNN's fused CPU kernels for ``dtype`` (bf16 needs CPU support)."""
    ops = getattr(torch.ops, "mkldnn", None)
    if not torch.backends.mkldnn.is_available() or not hasattr(ops, "_convolution_pointwise"):
        return False
    if dtype == torch.bfloat16:
        return bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())
    return dtype == torch.float32


def onednn_graph_available() -> bool:
    """True when TorchScript's oneDNN Graph (LLGA) fuser is in this torch build."""
    return bool(torch.backends.mkldnn.is_available() and hasattr(torch._C, "_jit_llga_enabled"))


def _graph_single_pair(encoder: nn.Module, dtype: torch.dtype, hw: tuple[int, int]):
    """The folded encoder as a frozen TorchScript function fused by oneDNN Graph for inputs of
    exactly (1, 6, H, W), contiguous NCHW, ``dtype`` (module docstring); None where the fuser did
    not fuse it. The global fuser flag is restored: the fused plan stays with the function."""
    folded = folded_flownet(encoder).to(dtype)
    example = torch.zeros(1, 6, *hw, dtype=dtype)
    before = torch._C._jit_llga_enabled()
    torch.jit.enable_onednn_fusion(True)
    try:
        with torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)  # TorchScript is deprecated in torch 2.13
            fn = torch.jit.freeze(torch.jit.trace(folded, example, check_trace=False).eval())
        with torch.inference_mode():
            for _ in range(3):  # the profiling executor fuses on the second or third run
                fn(example)
            fused = "oneDNNFusionGroup" in fn.graph_for(example).str()
    finally:
        torch.jit.enable_onednn_fusion(before)
    return fn if fused else None


def flownet_layers(encoder: nn.Module) -> list[tuple[torch.Tensor, torch.Tensor, list[int], list[int], float]]:
    """The encoder's blocks with BatchNorm folded: per block (weight (O, I, k, k), bias (O,), padding,
    stride, LeakyReLU negative slope), float32.

    Raises:
        ConfigError: the encoder is not an eval-mode FlowNetS encoder of
            :class:`~simvo.models.flownet.FlowNetEncoder`'s layout.
    """
    from simvo.models.flownet import CONV_NAMES

    if encoder.training:
        raise ConfigError("folding BatchNorm needs the encoder in eval mode")
    layers = []
    for name in CONV_NAMES:
        block = getattr(encoder, name, None)
        kinds = [type(m) for m in block] if isinstance(block, nn.Sequential) else []
        if kinds != [nn.Conv2d, nn.BatchNorm2d, nn.LeakyReLU, nn.Dropout]:
            raise ConfigError(f"encoder block {name!r} is not Conv2d -> BatchNorm2d -> LeakyReLU -> Dropout")
        conv, bn, act = block[0], block[1], block[2]
        if conv.groups != 1 or tuple(conv.dilation) != (1, 1) or not isinstance(conv.padding, tuple):
            raise ConfigError(f"encoder block {name!r}: only ungrouped, undilated convolutions are folded")
        with torch.no_grad():
            scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)               # (O,)
            w = conv.weight * scale.reshape(-1, 1, 1, 1)
            b = bn.bias - bn.running_mean * scale
            if conv.bias is not None:
                b = b + conv.bias * scale
        layers.append((w.detach().float(), b.detach().float(), list(conv.padding), list(conv.stride),
                       float(act.negative_slope)))
    return layers


def folded_flownet(encoder: nn.Module) -> nn.Module:
    """A new module computing ``encoder`` (eval mode) with BatchNorm folded: Conv2d(bias) + LeakyReLU per block."""
    mods = []
    for w, b, pad, stride, slope in flownet_layers(encoder):
        conv = nn.Conv2d(w.shape[1], w.shape[0], w.shape[2], stride=stride, padding=pad, bias=True,
                         device=w.device)
        with torch.no_grad():
            conv.weight.copy_(w)
            conv.bias.copy_(b)
        mods += [conv, nn.LeakyReLU(slope, inplace=True)]
    return nn.Sequential(*mods).eval().requires_grad_(False)


class PackedFlowNet:
    """The FlowNetS encoder as fused, prepacked oneDNN convolutions (module docstring).

    ``__call__``: (B, 6, H, W) float32 pairs -> (B, D) float32 features, D = C6 * h * w in
    NCHW order (the same flattening as the encoder's output).

    Args:
        encoder: an eval-mode :class:`~simvo.models.flownet.FlowNetEncoder` on the CPU (not modified).
        dtype: torch.float32 (exact up to round-off) or torch.bfloat16 (needs :func:`onednn_kernels`).
        single_pair_hw: (H, W) of the stream's frames: single pairs of that size then run through
            oneDNN Graph (module docstring; where the build has it, :attr:`graph` is not None).
    """

    def __init__(self, encoder: nn.Module, dtype: torch.dtype = torch.float32,
                 single_pair_hw: tuple[int, int] | None = None):
        if not onednn_kernels(dtype):
            raise ConfigError(f"oneDNN {dtype} convolution kernels are not available in this torch build / CPU")
        self.dtype = dtype
        self.graph = None
        self._graph_shape = None
        if single_pair_hw is not None and onednn_graph_available():
            self.graph = _graph_single_pair(encoder, dtype, tuple(single_pair_hw))
            self._graph_shape = (1, 6, *single_pair_hw)
        self._layers = []
        reorder = torch.ops.mkldnn._reorder_convolution_weight
        with torch.no_grad():
            for w, b, pad, stride, slope in flownet_layers(encoder):
                if w.device.type != "cpu":
                    raise ConfigError("prepacked oneDNN convolutions run on the CPU only")
                packed = reorder(w.to(dtype), pad, stride, [1, 1], 1, None)
                self._layers.append((packed, b.to(dtype), pad, stride, [slope]))

    def __call__(self, pairs: torch.Tensor) -> torch.Tensor:
        if self.graph is not None and tuple(pairs.shape) == self._graph_shape:
            return self.graph(pairs.to(self.dtype).contiguous()).reshape(1, -1).float()
        conv = torch.ops.mkldnn._convolution_pointwise
        x = pairs.to(self.dtype).contiguous(memory_format=torch.channels_last)
        for packed, bias, pad, stride, slope in self._layers:
            x = conv(x, packed, bias, pad, stride, [1, 1], 1, "leaky_relu", slope, "")
        return x.reshape(x.shape[0], -1).float()  # logical NCHW order, whatever the strides


class PackedLinear:
    """``torch.cat([m(x) for m in linears], -1)`` as one prepacked oneDNN product.

    ``__call__``: (..., D) -> (..., sum of out_features) in ``out_dtype``; the input is cast to
    ``dtype``. The weights are copied (concatenated, converted, reordered): the modules are
    left as they are.

    Args:
        linears: ``nn.Linear`` layers on the CPU with the same ``in_features``.
        dtype: torch.float32 or torch.bfloat16 (needs :func:`onednn_kernels`).
        out_dtype: dtype of the result (default float32).
    """

    def __init__(self, linears: Sequence[nn.Linear], dtype: torch.dtype = torch.float32,
                 out_dtype: torch.dtype = torch.float32):
        linears = list(linears)
        if not linears or any(not isinstance(m, nn.Linear) or m.weight.device.type != "cpu" for m in linears):
            raise ConfigError("PackedLinear needs nn.Linear layers on the CPU")
        if len({m.in_features for m in linears}) != 1:
            raise ConfigError("PackedLinear needs layers with the same in_features")
        if not onednn_kernels(dtype):
            raise ConfigError(f"oneDNN {dtype} linear kernels are not available in this torch build / CPU")
        self.dtype, self.out_dtype = dtype, out_dtype
        self.in_features = linears[0].in_features
        with torch.no_grad():
            w = torch.cat([m.weight.detach().to(dtype) for m in linears])
            b = torch.cat([(m.bias.detach() if m.bias is not None else m.weight.new_zeros(m.out_features)).to(dtype)
                           for m in linears])
            self._weight = torch.ops.mkldnn._reorder_linear_weight(w, None)
            del w
        self._bias = b
        self.out_features = int(b.shape[0])

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        lead = x.shape[:-1]
        x2 = x.reshape(-1, x.shape[-1]).to(self.dtype).contiguous()
        y = torch.ops.mkldnn._linear_pointwise(x2, self._weight, self._bias, "none", [], "")
        return y.to(self.out_dtype).reshape(*lead, self.out_features)
