"""CPU speed options of the streaming engine: bf16, int8, channels-last and torch.compile.

The engine (:mod:`simvo.stream.engine`) has three parts, and each option touches some of them:

==============  ==========================================  ==================================
option          what changes                                exact?
==============  ==========================================  ==================================
``fp32``        nothing (the trained network)               yes (offline result to 1e-5)
``bf16``        ``torch.autocast("cpu", torch.bfloat16)``   no: convs and matmuls in bfloat16
                around the encoder, the layer-1 input       (8-bit mantissa); recurrences'
                projection and the head                     element-wise math stays fp32
``int8``        dynamic quantisation                        no: qint8 weights (per tensor),
                (``torch.ao.quantization.quantize_dynamic``) activations quantised per call
                of the layer-1 input projection and the
                head's ``nn.LSTM`` / ``nn.Linear`` layers;
                the convolutions stay fp32
``channels_last`` encoder weights and input in NHWC            yes up to round-off
``compile``     ``torch.compile`` of the encoder (inductor, yes up to round-off
                first call compiles for tens of seconds)
==============  ==========================================  ==================================

Notes measured on the development machine (AMD EPYC, AVX2 only: no ``avx512_bf16``, AMX or
VNNI, see :func:`cpu_flags`): bf16 convolutions are emulated there and run tens of times
slower than fp32, and static int8 convolutions (FX graph mode, fbgemm/oneDNN) ran no faster
than fp32 with about 7 % feature error on an untrained encoder, which is why ``int8`` keeps the
convolutions in fp32 and quantises only the Linear/LSTM layers, where int8 halves memory traffic
(the paper's layer-1 input projection alone is a 30,720 x 8,000 matrix, 983 MB in fp32).
Nothing in the attention's packed in-projection (``nn.MultiheadAttention.in_proj_weight``) or in
the layer-1 recurrent matrix is quantised: they are not ``nn.Linear`` modules.
"""

from __future__ import annotations

import contextlib
import copy
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Callable, Literal, Sequence, get_args

from simvo.errors import ConfigError

Precision = Literal["fp32", "bf16", "int8"]
PRECISIONS: tuple[str, ...] = get_args(Precision)


@dataclass(frozen=True)
class PrecisionConfig:
    """How the engine runs its parts (see the module docstring).

    Attributes:
        precision: "fp32", "bf16" or "int8".
        channels_last: NHWC encoder weights and inputs.
        compile: ``torch.compile`` the encoder.
    """

    precision: Precision = "fp32"
    channels_last: bool = False
    compile: bool = False

    def __post_init__(self) -> None:
        if self.precision not in PRECISIONS:
            raise ConfigError(f"unknown precision {self.precision!r}; choose one of {', '.join(PRECISIONS)}")

    @property
    def exact(self) -> bool:
        """True when the engine reproduces the fp32 network up to float round-off."""
        return self.precision == "fp32"

    def describe(self) -> str:
        """Short label, e.g. ``int8+channels-last+compile``."""
        parts = [self.precision] + ["channels-last"] * self.channels_last + ["compile"] * self.compile
        return "+".join(parts)

    def autocast(self):
        """Context manager for the engine's forward passes (bf16 autocast, else a no-op)."""
        if self.precision == "bf16":
            import torch

            return torch.autocast("cpu", dtype=torch.bfloat16)
        return contextlib.nullcontext()


@lru_cache(maxsize=1)
def cpu_flags() -> frozenset[str]:
    """The CPU feature flags of ``/proc/cpuinfo`` (empty where it cannot be read)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                return frozenset(line.split(":", 1)[1].split())
    except OSError:
        pass
    return frozenset()


def native_bf16() -> bool:
    """True when the CPU computes bfloat16 natively (AVX512-BF16 or AMX-BF16)."""
    return bool({"avx512_bf16", "amx_bf16"} & cpu_flags())


def native_int8_dot() -> bool:
    """True when the CPU has int8 dot-product instructions (AVX512-VNNI, AVX-VNNI or AMX-INT8)."""
    return bool({"avx512_vnni", "avx_vnni", "amx_int8"} & cpu_flags())


def precision_warnings(cfg: PrecisionConfig) -> list[str]:
    """Human-readable caveats of ``cfg`` on this CPU (empty when there are none)."""
    notes = []
    if cfg.precision == "bf16" and not native_bf16():
        notes.append("this CPU has no native bfloat16 (no avx512_bf16 / amx_bf16 flag): bf16 is emulated and "
                     "much slower than fp32 here")
    if cfg.precision == "int8" and not native_int8_dot():
        notes.append("this CPU has no VNNI/AMX int8 instructions: int8 layers run on AVX2 (still about half the "
                     "memory traffic of fp32)")
    return notes


def prepare_encoder(encoder, cfg: PrecisionConfig, example_pairs=None) -> Callable:
    """A function ``pairs (B, 6, H, W) float32 -> (B, D) float32 features`` for ``cfg``.

    The encoder module is not modified: channels-last works on a copy. With ``cfg.compile`` the
    encoder is compiled by inductor with weight freezing (constant-folded BatchNorm, prepacked
    oneDNN weights) on ``example_pairs`` (a (1, 6, H, W) tensor) right away, so the first frame
    of a stream does not wait for the compiler. Call the result under ``cfg.autocast()``; it
    always returns float32.
    """
    import torch

    enc = encoder
    if cfg.channels_last:
        enc = copy.deepcopy(encoder).to(memory_format=torch.channels_last)
    enc.eval()

    def layout(x):
        return x.contiguous(memory_format=torch.channels_last) if cfg.channels_last else x

    run = enc
    if cfg.compile:
        if example_pairs is None:
            raise ConfigError("compile needs example pairs of the stream's size to compile for")
        import torch._inductor.config as inductor_config

        try:
            run = torch.compile(enc, dynamic=False)
            with inductor_config.patch(freezing=True), torch.inference_mode(), cfg.autocast():
                run(layout(example_pairs.clone()))  # an inference tensor, like the stream's
        except Exception as exc:  # the compiler raises many types (no C++ compiler, unsupported op, ...)
            raise ConfigError(f"torch.compile is not usable here ({exc.__class__.__name__}: "
                              f"{str(exc)[:160]})") from None

    def encode(pairs):
        return run(layout(pairs)).reshape(pairs.shape[0], -1).float()

    return encode


def prepare_projection(linears: Sequence, cfg: PrecisionConfig) -> Callable:
    """The layer-1 input projection ``(B, D) -> (B, sum of out_features)`` of ``linears`` (concatenated).

    fp32 on the CPU goes through oneDNN's inner product (``aten.mkldnn_linear`` on a copy of the
    weights in oneDNN's layout): for the paper's 15 x 30,720 by 30,720 x 8,000 product it
    measured 2.5-3x faster than MKL's sgemm on this AMD CPU, the same result to float32
    round-off. Other precisions (and where oneDNN is missing) call the modules as they are.
    """
    import torch

    linears = list(linears)
    on_cpu = all(isinstance(m, torch.nn.Linear) and m.weight.device.type == "cpu" and m.weight.dtype == torch.float32
                 for m in linears)
    if cfg.precision == "fp32" and on_cpu and torch.backends.mkldnn.is_available():
        try:
            with torch.no_grad():
                packed = [(m.weight.detach().to_mkldnn(), m.bias.detach().to_mkldnn()) for m in linears]
            mkldnn_linear = torch.ops.aten.mkldnn_linear

            def project_onednn(x):
                xm = x.float().contiguous().to_mkldnn()
                return torch.cat([mkldnn_linear(xm, w, b).to_dense() for w, b in packed], dim=-1)

            with torch.inference_mode():
                project_onednn(torch.zeros(1, linears[0].in_features))
            return project_onednn
        except (RuntimeError, AttributeError):
            pass

    def project(x):
        return torch.cat([m(x) for m in linears], dim=-1)

    return project


def quantize_int8(module):
    """A copy of ``module`` whose ``nn.Linear`` and ``nn.LSTM`` layers are dynamically quantised to qint8.

    Uses PyTorch's x86 kernels (fbgemm); ``nn.MultiheadAttention`` keeps its fp32 packed
    projections (its ``out_proj`` is a non-quantisable Linear subclass by design).
    """
    import torch
    from torch import nn
    from torch.ao.quantization import quantize_dynamic

    engines = torch.backends.quantized.supported_engines
    for eng in ("x86", "fbgemm", "onednn", "qnnpack"):
        if eng in engines:
            torch.backends.quantized.engine = eng
            break
    else:
        raise ConfigError(f"no quantised CPU kernels in this torch build (engines: {engines})")
    import warnings

    with warnings.catch_warnings():  # torch.ao.quantization announces its move to torchao
        warnings.simplefilter("ignore")
        return quantize_dynamic(module, {nn.Linear, nn.LSTM}, dtype=torch.qint8, inplace=False)
