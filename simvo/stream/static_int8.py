"""Static int8 FlowNetS convolutions: PT2E post-training quantisation with the x86 inductor quantiser.

The streaming engine's ``int8-static`` precision (:mod:`simvo.stream.precision`) runs the encoder as:

1. the BatchNorm-folded encoder (:func:`~simvo.stream.kernels.folded_flownet`: nine Conv2d + LeakyReLU),
   exported with ``torch.export`` (batch dimension dynamic);
2. ``prepare_pt2e`` with ``X86InductorQuantizer``: int8 weights **per output channel**
   (symmetric), uint8 activations per tensor (affine, ``HistogramObserver``), i.e. the x86
   quantiser's default static config except for the observers' smallest scale (below);
3. calibration: the observers see the calibration pairs (consecutive frames of rendered flights:
   :func:`calibration_pairs`); ``convert_pt2e`` then writes quantize / dequantize ops around every
   convolution and stores its weight as int8 (:attr:`StaticInt8Encoder.quantized`, the graph the
   tests inspect);
4. lowering: ``torch.compile`` (inductor) with weight freezing, which replaces each
   ``dequantize -> conv`` by oneDNN's ``qconv_pointwise`` (u8 x s8, VNNI / AMX-INT8) with
   prepacked weights. Compiled for one pair and for batches (batch 1 is specialised, batches of
   2-15 share one dynamic-batch graph, a larger batch compiles once more), 10-30 s per engine.
   On CPUs with native bfloat16 compiled and run under bf16 autocast (the x86 quantiser's
   "int8-mixed-bf16" recipe: each convolution's output, the LeakyReLU and the requantisation in
   bfloat16, half the memory traffic of float32 between the int8 convolutions), elsewhere in
   float32. The LeakyReLU is not a post-op of the int8 convolution (the x86 quantiser and
   inductor fuse ReLU, hardtanh, hardswish and SiLU only): inductor generates one C++ kernel
   for LeakyReLU + quantize after each convolution.

Measured while writing this (2-core Xeon with AMX, one torch thread, shared with two training
jobs, so only ratios within a run count; ms per pair at batch 1 / batch 8, paper preset at
608x184, untrained seed 0, 29 calibration pairs):

=============================================================  =============  =============
encoder                                                        batch 1        batch 8
=============================================================  =============  =============
converted graph through ``lower_pt2e_quantized_to_x86``         27.7           82
  (torchao's lowering without inductor code generation)
inductor + freezing, float32 between the int8 convolutions     17.7-20.4      19.8-25.6
inductor + freezing under bf16 autocast (int8-mixed-bf16)       14.6-15.7      15.8-16.1
prepacked bf16 kernels (``--precision bf16``)                  18.5-19.3      15.2-17.5
=============================================================  =============  =============

Small preset (128x128), same run kind: float32-between 1.6 / 0.62-0.72, mixed 1.5-2.2 /
0.43-0.55, bf16 1.0-1.1 / 0.42-0.47. With oneDNN capped at AVX512-VNNI
(``ONEDNN_MAX_CPU_ISA=AVX512_CORE_VNNI``: no AMX, no bf16 kernels, as on a VNNI-only Xeon)
against the prepacked fp32 kernels that ``int8`` (dynamic) keeps for the encoder: paper 34.8
vs 101 ms (batch 1) and 48 vs 111 (batch 8), small 1.54 vs 2.13 and 0.78 vs 1.21.
``simvo bench stream`` has the engine rows on an idle machine (BENCHMARKS.md).

The observers' smallest scale: the x86 config clamps every scale to at least ``2**-12``. The
untrained (PyTorch-initialised, BatchNorm at its initial statistics) paper encoder's activations
shrink ~2.5x per layer, to a std of 6e-5 after conv6_1, below that floor: calibrated with it the
features were 31 % off fp32 (relative L2 norm; 0.6 % after conv1, doubling per layer from
conv4_1 on; the 31 % of the one-off trial recorded before this module). With the float32 machine
epsilon as the floor: 2.5 % (bf16: 0.7 %). Trained encoders have larger activations (BatchNorm's
statistics): the CI checkpoint's 64 px encoder is 1.4-4.8 % off on the four CI validation
flights (each calibrated on its first 30 frames, tested on frames 40-80), the same with either
floor (bf16: 0.4 %). Keeping the first and last convolutions in float32 reduced that only to
1.2-3.7 %, so all nine are quantised.

In torch 2.13 PT2E lives in torchao (``pip install 'simvo[int8]'``); without it
:func:`require_torchao` raises one :class:`~simvo.errors.ConfigError`.
"""

from __future__ import annotations

import contextlib
import logging
import warnings
from typing import Callable

import torch
from torch import nn

from simvo.errors import ConfigError

#: The torchao versions this module was written and measured against (pyproject's ``int8`` extra).
TORCHAO_REQUIREMENT = "torchao>=0.18,<0.19"
#: The fewest calibration frames accepted (one pair).
MIN_CALIBRATION_FRAMES = 2


@contextlib.contextmanager
def _quiet():
    """torchao's import logs a warning per CUDA extension it cannot load and torch announces a
    deprecation; neither concerns a CPU run."""
    names = ("torchao", "torch.utils._pytree", "torch._export", "torch.export")
    levels = [logging.getLogger(n).level for n in names]
    for n in names:
        logging.getLogger(n).setLevel(logging.ERROR)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yield
    finally:
        for n, lv in zip(names, levels):
            logging.getLogger(n).setLevel(lv)


def torchao_problem() -> str | None:
    """Why PT2E static quantisation is not usable here, or None when it is."""
    try:
        with _quiet():
            import torchao  # noqa: F401
            from torchao.quantization.pt2e.quantize_pt2e import convert_pt2e, prepare_pt2e  # noqa: F401
            from torchao.quantization.pt2e.quantizer.x86_inductor_quantizer import X86InductorQuantizer  # noqa: F401
    except ImportError as exc:
        return f"torchao is not installed or too old ({exc}); install it with pip install 'simvo[int8]' " \
               f"({TORCHAO_REQUIREMENT})"
    if not torch.backends.mkldnn.is_available() or not hasattr(torch.ops, "onednn") \
            or not hasattr(torch.ops.onednn, "qconv_pointwise"):
        return "this torch build has no oneDNN quantised convolutions (torch.ops.onednn.qconv_pointwise)"
    return None


def require_torchao() -> None:
    """Raise one ConfigError when :func:`torchao_problem` finds one."""
    problem = torchao_problem()
    if problem:
        raise ConfigError(f"--precision int8-static: {problem}")


def int8_static_config(reduce_range: bool | None = None):
    """The quantisation config (module docstring): x86 default static config, observers' scale floor float32 eps.

    Args:
        reduce_range: 7-bit activations (uint8 0..127) instead of 8-bit; default: where oneDNN's int8
            kernels have no int8 dot products (:func:`~simvo.stream.precision.int8_dot_kernels` false:
            AVX2-only CPUs, or an ISA cap below VNNI). Without VNNI, x86 multiplies u8 x s8 pairs with
            ``vpmaddubsw``, whose 16-bit sum of two products saturates for 8-bit activations (255 x 127 x 2
            > 32767); 7-bit activations cannot saturate it (fbgemm's ``reduce_range`` for the same reason).
            Measured on a 2-core AMD EPYC (AVX2 only), trained CI encoder, 89 rendered pairs: the lowered
            int8 kernels 11.0 % off fp32 with 8-bit activations against the reference graph's 4.1 %; with
            7-bit activations 4.17 %, equal to their reference graph (4.17 %).
    """
    if reduce_range is None:
        from simvo.stream.precision import int8_dot_kernels

        reduce_range = not int8_dot_kernels()
    with _quiet():
        from torchao.quantization.pt2e.observer import HistogramObserver, PerChannelMinMaxObserver
        from torchao.quantization.pt2e.quantizer import QuantizationConfig, QuantizationSpec

    eps = float(torch.finfo(torch.float32).eps)
    act = QuantizationSpec(dtype=torch.uint8, quant_min=0, quant_max=127 if reduce_range else 255, qscheme=torch.per_tensor_affine,
                           is_dynamic=False, observer_or_fake_quant_ctr=HistogramObserver.with_args(eps=eps))
    weight = QuantizationSpec(dtype=torch.int8, quant_min=-128, quant_max=127, qscheme=torch.per_channel_symmetric,
                              ch_axis=0, is_dynamic=False,
                              observer_or_fake_quant_ctr=PerChannelMinMaxObserver.with_args(eps=eps))
    return QuantizationConfig(act, act, weight, None, False)


def calibration_pairs(frames, frame_hw: tuple[int, int] | None = None) -> torch.Tensor:
    """Consecutive frame pairs for calibration: (N, 3, H, W) normalised frames -> (N-1, 6, H, W) float32.

    The frames are what the engine is pushed (the checkpoint's preprocessing applied), in stream
    order, at least :data:`MIN_CALIBRATION_FRAMES`.

    Raises:
        ConfigError: not a (N >= 2, 3, H, W) finite float tensor, or (H, W) is not ``frame_hw``.
    """
    if not isinstance(frames, torch.Tensor):
        raise ConfigError(f"calibration frames must be a (N, 3, H, W) float tensor, got {type(frames).__name__}")
    want = f"(N >= {MIN_CALIBRATION_FRAMES}, 3, " + (f"{frame_hw[0]}, {frame_hw[1]})" if frame_hw else "H, W)")
    if frames.ndim != 4 or frames.shape[1] != 3 or frames.shape[0] < MIN_CALIBRATION_FRAMES \
            or (frame_hw is not None and tuple(frames.shape[2:]) != tuple(frame_hw)):
        raise ConfigError(f"calibration frames must be {want} normalised frames, got {tuple(frames.shape)}")
    if not frames.is_floating_point() or not bool(torch.isfinite(frames).all()):
        raise ConfigError("calibration frames must be finite floating-point values (the checkpoint's preprocessing)")
    x = frames.detach().to("cpu", torch.float32)
    return torch.cat([x[:-1], x[1:]], dim=1).contiguous()


def quantize_encoder(encoder: nn.Module, pairs: torch.Tensor, chunk: int = 8) -> torch.fx.GraphModule:
    """The PT2E-converted (reference, not lowered) static int8 graph of a FlowNetS encoder (steps 1-3 of
    the module docstring), calibrated on ``pairs`` ((N, 6, H, W) float32, :func:`calibration_pairs`)."""
    require_torchao()
    from simvo.stream.kernels import folded_flownet

    with _quiet():
        from torchao.quantization.pt2e.quantize_pt2e import convert_pt2e, prepare_pt2e
        from torchao.quantization.pt2e.quantizer.x86_inductor_quantizer import X86InductorQuantizer

    if encoder.training:
        raise ConfigError("static quantisation needs the encoder in eval mode")
    folded = folded_flownet(encoder).cpu()
    example = pairs[:2] if pairs.shape[0] >= 2 else pairs.expand(2, *pairs.shape[1:])
    with _quiet():
        batch = torch.export.Dim("batch", min=1)
        graph = torch.export.export(folded, (example,), dynamic_shapes=({0: batch},)).module()
        quantizer = X86InductorQuantizer()
        quantizer.set_global(int8_static_config())
        prepared = prepare_pt2e(graph, quantizer)
        with torch.no_grad():
            for i in range(0, pairs.shape[0], chunk):
                prepared(pairs[i:i + chunk])
        return convert_pt2e(prepared)


def quantized_ops(graph: torch.fx.GraphModule) -> dict[str, int]:
    """What a converted graph holds: counts of ``conv2d`` calls, activation ``quantize_per_tensor`` /
    ``dequantize_per_tensor`` calls, ``dequantize_per_channel`` calls (weights) and int8 constant tensors."""
    counts = {"conv2d": 0, "quantize_per_tensor": 0, "dequantize_per_tensor": 0, "dequantize_per_channel": 0,
              "int8_constants": 0}
    for node in graph.graph.nodes:
        if node.op == "call_function":
            name = getattr(node.target, "_opname", None) or str(node.target).split(".")[-1]
            if name in counts:
                counts[name] += 1
        elif node.op == "get_attr":
            t = getattr(graph, node.target, None)
            if isinstance(t, torch.Tensor) and t.dtype == torch.int8:
                counts["int8_constants"] += 1
    return counts


class StaticInt8Encoder:
    """A FlowNetS encoder with static int8 convolutions (module docstring).

    ``__call__``: (B, 6, H, W) float32 pairs -> (B, D) float32 features (the encoder's flattening).

    Args:
        encoder: an eval-mode :class:`~simvo.models.flownet.FlowNetEncoder` on the CPU (not modified).
        frames: calibration frames, (N >= 2, 3, H, W) normalised, consecutive (:func:`calibration_pairs`).
        frame_hw: (H, W) the frames must have (the model's input size), or None.
        lower: compile with inductor + freezing (the fast int8 kernels); False runs the reference
            quantize / dequantize graph as it is (for inspection; slow).
        bf16_activations: compile and run under bfloat16 autocast ("int8-mixed-bf16": the
            convolutions' outputs, the LeakyReLU and the requantisation in bfloat16 instead of
            float32; module docstring). Only fast on CPUs with native bf16.

    Attributes:
        quantized: the converted reference graph (quantize / dequantize ops, int8 weights).
        calibration_pairs: how many pairs calibrated it.
    """

    def __init__(self, encoder: nn.Module, frames: torch.Tensor, *, frame_hw: tuple[int, int] | None = None,
                 lower: bool = True, bf16_activations: bool = False):
        pairs = calibration_pairs(frames, frame_hw)
        self.bf16_activations = bool(bf16_activations)
        self.calibration_pairs = int(pairs.shape[0])
        self.quantized = quantize_encoder(encoder, pairs)
        self._run: Callable = self.quantized
        if lower:
            self._run = self._compile(pairs)

    def _compile(self, pairs: torch.Tensor) -> Callable:
        import torch._inductor.config as inductor_config

        try:
            with _quiet():
                run = torch.compile(self.quantized)
                with inductor_config.patch(freezing=True), torch.inference_mode(), self._autocast():
                    run(pairs[:1].clone())  # batch 1 (specialised), then one graph for every larger batch
                    run(pairs[:2].clone() if pairs.shape[0] >= 2 else pairs.expand(2, *pairs.shape[1:]).clone())
        except Exception as exc:  # the compiler raises many types (no C++ compiler, unsupported op, ...)
            raise ConfigError(f"int8-static: torch.compile of the quantised encoder failed "
                              f"({exc.__class__.__name__}: {str(exc)[:160]})") from None
        return run

    def _autocast(self):
        return torch.autocast("cpu", dtype=torch.bfloat16) if self.bf16_activations else contextlib.nullcontext()

    def __call__(self, pairs: torch.Tensor) -> torch.Tensor:
        import torch._inductor.config as inductor_config

        x = pairs.to(torch.float32).contiguous()
        with inductor_config.patch(freezing=True), torch.inference_mode(), self._autocast():
            # compiled for inference tensors (the engine's): others would recompile. A recompile (a
            # batch size above 15) keeps the int8 kernels under the freezing flag
            out = self._run(x if x.is_inference() else x.clone())
        return out.reshape(pairs.shape[0], -1).float()
