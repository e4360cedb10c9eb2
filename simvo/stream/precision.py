"""Speed options of the streaming engine: precision (auto, fp32, bf16, int8, int8-static), channels-last, torch.compile.

The engine (:mod:`simvo.stream.engine`) has four parts: the encoder (once per pair), the layer-1
LSTM input projection (once per pair, batched per window), the recurrences and the attention /
regression head (once per window). Each option touches some of them:

==============  ==========================================  ==================================
option          what changes                                exact?
==============  ==========================================  ==================================
``fp32``        nothing (the trained network); on the CPU   yes (offline result to 1e-5)
                through prepacked oneDNN kernels with
                BatchNorm folded (:mod:`.kernels`)
``bf16``        encoder convolutions, every LSTM layer's    no: 8-bit mantissa in the
                input projection, attention and head in     products; the recurrences
                bfloat16 (weights converted and packed      (``h W_hh`` and the gates) stay
                once, not per call under autocast)          float32
``int8``        dynamic quantisation (``quantize_dynamic``) no: qint8 weights (per tensor),
                of every LSTM input projection and the      activations quantised per call
                head's ``nn.Linear`` layers; convolutions
                and recurrences stay fp32
``int8-static`` encoder convolutions statically quantised  no: int8 weights per output
                (PT2E, ``X86InductorQuantizer``, calibrated channel, uint8 activations per
                on frames: :mod:`.static_int8`), compiled   tensor; features 1-5 % off fp32
                by inductor; where the CPU has native       (trained CI encoder), 2.5 %
                bfloat16 bf16 between the convolutions and  (untrained paper encoder)
                the head as ``bf16``, else fp32 between
                them and the head as ``int8``
                (:meth:`PrecisionConfig.head_precision`)
``auto``        one of the above, chosen for the device     as the one chosen
                (:func:`auto_precision`)
``channels_last`` module encoder (CUDA, compile) in NHWC;    yes up to round-off
                the oneDNN CPU encoder is always NHWC
``compile``     ``torch.compile`` of the (BatchNorm-folded)  yes up to round-off
                encoder module (inductor, freezing; the
                first call compiles for tens of seconds)
==============  ==========================================  ==================================

``auto`` is decided from the device's capabilities, once per engine (no file cache: the rule is
a function of the CPU flags and the torch build, which cannot change while a process runs, and
timing at start-up on a shared machine would make the pick depend on the neighbours' load):

* CUDA: ``bf16`` where ``torch.cuda.is_bf16_supported()``, else ``fp32`` (not measured here: no
  GPU was lent when this was written).
* CPU with native bfloat16 (``avx512_bf16`` or ``amx_bf16``) and oneDNN's bf16 kernels:
  ``bf16``. Measured (``simvo bench stream``, 2-core Xeon with AMX, one run): paper preset 42.7
  frames/s at pair batch 1 against 12.8 for fp32 and 14.1 for int8 (batch 8), small preset 1,171
  against 735 (fp32) and 800 (int8) at batch 8; t_rel changed by 0.008 % (paper) and 0.10 %
  (small), inside the bench's 2 % rule.
  ``int8-static`` is not picked there: in ``simvo bench stream`` on the idle machine (BENCHMARKS.md,
  2 threads, load 1.0-1.1) it ran at 0.92x bf16's frames/s at pair batch 1 (a live source) and
  1.03x at batch 8 (paper; small 0.51x and 0.88x), with t_rel changes as small (paper 0.008 %,
  small 0.085 %) but features 2.6-2.8 % off fp32 against bf16's 0.7 %, and a stream calibrated
  on its first window waits for the quantisation once.
* CPU with int8 dot products (``avx512_vnni``, ``avx_vnni`` or ``amx_int8``) but no native
  bf16: ``int8-static`` where torchao is installed, else ``int8``. ``int8`` keeps the fp32
  encoder and was faster than fp32 on the same Xeon (1.2x paper, 1.1x small at batch 8) with
  t_rel changes of 0.014 % and 0.007 %. With oneDNN capped at AVX512-VNNI on that Xeon (no AMX,
  no bf16: a VNNI-only CPU's kernels) the static int8 encoder took 34.8 ms per pair against the
  fp32 encoder's 101 (paper, batch 1; 48 vs 111 at batch 8; small 1.54 vs 2.13 and 0.78 vs
  1.21; one thread, loaded machine: :mod:`.static_int8`). In the bench run on the AMX Xeon
  ``int8-static/int8-head`` (what runs there) reached 2.1x ``int8``'s frames/s for the paper
  preset at pair batch 8 (23.1 vs 11.1) but only 0.61x for the small preset (49.9 vs 81.9, two
  threads on a loaded machine), t_rel within 0.02 % of fp32. Not measured on a real VNNI-only
  CPU. Its cost: a stream calibrated on its first window waits 10-30 s for the quantisation once.
* any other CPU (AVX2 only): ``fp32``. bf16 is emulated there, tens of times slower than fp32;
  int8 gained only 8 % on an AVX2-only AMD EPYC before the fp32 path got its prepacked kernels,
  not measured since, too little to give up an exact result by default.

``int8-static`` needs ``torchao`` (``pip install 'simvo[int8]'``) and calibration frames: given
to the engine (``StreamingEngine(calibration_frames=...)``, e.g. frames of a rendered flight), or
else the stream's own first window (the first ``window`` frames: their poses wait for the
quantisation and compilation, 10-30 s, and ``--emit provisional`` starts after them).
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Callable, Literal, Sequence, get_args

from simvo.errors import ConfigError

Precision = Literal["auto", "fp32", "bf16", "int8", "int8-static"]
#: Every accepted precision name; ``auto`` resolves to one of :data:`CONCRETE_PRECISIONS`.
PRECISIONS: tuple[str, ...] = get_args(Precision)
CONCRETE_PRECISIONS: tuple[str, ...] = ("fp32", "bf16", "int8", "int8-static")


@dataclass(frozen=True)
class PrecisionConfig:
    """How the engine runs its parts (see the module docstring).

    Attributes:
        precision: "auto", "fp32", "bf16", "int8" or "int8-static".
        channels_last: NHWC encoder weights and inputs (module encoder only; see the module docstring).
        compile: ``torch.compile`` the encoder.
        head: int8-static only: the head's precision ("bf16" or "int8"); None picks it
            (:meth:`head_precision`). The bench measures both.
    """

    precision: Precision = "fp32"
    channels_last: bool = False
    compile: bool = False
    head: Literal["bf16", "int8"] | None = None

    def __post_init__(self) -> None:
        if self.precision not in PRECISIONS:
            raise ConfigError(f"unknown precision {self.precision!r}; choose one of {', '.join(PRECISIONS)}")
        if self.head is not None and (self.precision != "int8-static" or self.head not in ("bf16", "int8")):
            raise ConfigError(f"a head precision ({self.head!r}) is for int8-static only, as bf16 or int8")

    @property
    def exact(self) -> bool:
        """True when the engine reproduces the fp32 network up to float round-off."""
        return self.precision == "fp32"

    def describe(self) -> str:
        """Short label, e.g. ``int8+channels-last+compile``."""
        parts = [self.precision + (f"/{self.head}-head" if self.head else "")]
        parts += ["channels-last"] * self.channels_last + ["compile"] * self.compile
        return "+".join(parts)

    def resolve(self, device="cpu") -> "PrecisionConfig":
        """This config with ``auto`` replaced by :func:`auto_precision`'s pick for ``device``."""
        if self.precision != "auto":
            return self
        return PrecisionConfig(auto_precision(device)[0], channels_last=self.channels_last, compile=self.compile)

    def compute_dtype(self):
        """The torch dtype of the encoder's input and (but for int8-static) the projections: bfloat16 for
        bf16, else float32 (int8-static quantises float32 input itself; its head: :meth:`head_config`)."""
        import torch

        if self.precision == "auto":
            raise ConfigError("resolve() an auto precision before asking for its dtype")
        return torch.bfloat16 if self.precision == "bf16" else torch.float32

    def head_precision(self, device="cpu") -> str:
        """The precision of the layer-1 projections, recurrences' inputs and head: the config's own, but
        for ``int8-static`` ``bf16`` on a CPU with native bfloat16 (there the bf16 head measured as fast
        as the dynamic int8 one, 196 vs 197 ms per paper window, and closer to fp32) and ``int8``
        (dynamic) elsewhere, where bf16 is emulated."""
        import torch

        if self.precision != "int8-static":
            return self.precision
        if self.head is not None:
            return self.head
        from simvo.stream.kernels import onednn_kernels

        return "bf16" if torch.device(device).type == "cpu" and native_bf16() and onednn_kernels(torch.bfloat16) \
            else "int8"

    def head_config(self, device="cpu") -> "PrecisionConfig":
        """This config with :meth:`head_precision` as its precision."""
        return PrecisionConfig(self.head_precision(device), channels_last=self.channels_last)

    def autocast(self, device_type: str = "cpu"):
        """Context manager: bf16 autocast for ``bf16``, else a no-op. The engine converts weights once
        instead (:mod:`simvo.stream.kernels`); this is for code that runs a model as it is."""
        if self.precision == "bf16":
            import torch

            return torch.autocast(device_type, dtype=torch.bfloat16)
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


#: The flags that matter for the engine's kernels, as BENCHMARKS.md lists them.
SPEED_FLAGS: tuple[str, ...] = ("avx2", "avx512f", "avx512_vnni", "avx_vnni", "avx512_bf16", "amx_tile", "amx_bf16",
                                "amx_int8")


def native_bf16(flags: frozenset[str] | None = None) -> bool:
    """True when the CPU computes bfloat16 natively (AVX512-BF16 or AMX-BF16)."""
    return bool({"avx512_bf16", "amx_bf16"} & (cpu_flags() if flags is None else flags))


def native_int8_dot(flags: frozenset[str] | None = None) -> bool:
    """True when the CPU has int8 dot-product instructions (AVX512-VNNI, AVX-VNNI or AMX-INT8)."""
    return bool({"avx512_vnni", "avx_vnni", "amx_int8"} & (cpu_flags() if flags is None else flags))


#: ``ONEDNN_MAX_CPU_ISA`` values (oneDNN's ISA cap) whose kernels have no int8 dot products.
_ISA_CAPS_WITHOUT_INT8_DOT = frozenset({"SSE41", "AVX", "AVX2", "AVX512_CORE", "AVX512_MIC", "AVX512_MIC_4OPS"})


def int8_dot_kernels(flags: frozenset[str] | None = None, isa_cap: str | None = None) -> bool:
    """True when oneDNN's int8 kernels use int8 dot products here: the CPU has them
    (:func:`native_int8_dot`) and ``ONEDNN_MAX_CPU_ISA`` (``isa_cap``; default: the environment's)
    does not cap oneDNN below them (``AVX2`` caps a VNNI CPU to AVX2 kernels)."""
    import os

    cap = (os.environ.get("ONEDNN_MAX_CPU_ISA") or os.environ.get("DNNL_MAX_CPU_ISA") or "") if isa_cap is None \
        else isa_cap
    return native_int8_dot(flags) and cap.strip().upper() not in _ISA_CAPS_WITHOUT_INT8_DOT


def auto_precision(device="cpu", *, flags: frozenset[str] | None = None,
                   cuda_bf16: bool | None = None) -> tuple[str, str]:
    """The precision ``auto`` picks on ``device`` and why: ``(precision, reason)`` (module docstring).

    Args:
        device: a torch device or its name ("cpu", "cuda", "cuda:1").
        flags: CPU flags to decide from (default: this CPU's, :func:`cpu_flags`).
        cuda_bf16: whether the GPU does bf16 (default: ``torch.cuda.is_bf16_supported()``).
    """
    import torch

    kind = torch.device(device).type
    if kind == "cuda":
        if cuda_bf16 is None:
            cuda_bf16 = bool(torch.cuda.is_available() and torch.cuda.is_bf16_supported())
        return ("bf16", "the GPU supports bfloat16") if cuda_bf16 else ("fp32", "the GPU has no bfloat16")
    if kind != "cpu":
        return "fp32", f"device {kind}: no measured faster setting"
    from simvo.stream.kernels import onednn_kernels

    if native_bf16(flags) and (flags is not None or onednn_kernels(torch.bfloat16)):
        return "bf16", "the CPU has native bfloat16 (avx512_bf16/amx_bf16): fastest within the 2 % t_rel rule"
    if native_int8_dot(flags) and (flags is not None or torch.backends.quantized.supported_engines != ["none"]):
        from simvo.stream.static_int8 import torchao_problem

        if torchao_problem() is None:
            return "int8-static", ("the CPU has int8 dot products (VNNI/AMX) but no native bfloat16: static int8 "
                                   "convolutions + dynamic int8 head, fastest within the 2 % t_rel rule")
        return "int8", ("the CPU has int8 dot products (VNNI/AMX) but no native bfloat16: int8 is faster than fp32 "
                        "(int8-static, faster still, needs torchao: pip install 'simvo[int8]')")
    return "fp32", "no native bfloat16 or int8 dot products on this CPU: fp32 (exact)"


def precision_warnings(cfg: PrecisionConfig) -> list[str]:
    """Human-readable caveats of ``cfg`` on this CPU (empty when there are none)."""
    notes = []
    if cfg.precision == "bf16" and not native_bf16():
        notes.append("this CPU has no native bfloat16 (no avx512_bf16 / amx_bf16 flag): bf16 is emulated and "
                     "much slower than fp32 here")
    if cfg.precision == "int8-static":
        notes.append(f"int8-static: encoder convolutions quantised (PT2E), head {cfg.head_precision()}; without "
                     "calibration frames the stream's first window calibrates it, and its poses wait for the "
                     "quantisation and compilation (10-30 s)")
    if cfg.precision.startswith("int8") and not native_int8_dot():
        notes.append("this CPU has no VNNI/AMX int8 instructions: int8 layers run on AVX2 (still about half the "
                     "memory traffic of fp32)")
    return notes


def prepare_encoder(encoder, cfg: PrecisionConfig, example_pairs=None) -> Callable:
    """A function ``pairs (B, 6, H, W) float32 -> (B, D) float32 features`` for a resolved ``cfg``.

    The encoder module is not modified. On the CPU a FlowNetS encoder runs as prepacked oneDNN
    kernels (:class:`~simvo.stream.kernels.PackedFlowNet`) in :meth:`PrecisionConfig.compute_dtype`,
    single pairs of ``example_pairs``' size through oneDNN Graph (faster at one pair per call);
    elsewhere (CUDA, other encoders, ``compile``) as a BatchNorm-folded copy converted to that
    dtype (and to channels-last with ``cfg.channels_last``). With ``cfg.compile`` that copy is
    compiled by inductor with weight freezing on ``example_pairs`` (a (1, 6, H, W) tensor) right
    away, so the first frame of a stream does not wait for the compiler.
    """
    import torch

    from simvo.stream.kernels import PackedFlowNet, folded_flownet, onednn_kernels

    dtype = cfg.compute_dtype()
    device = next((p.device for p in encoder.parameters()), torch.device("cpu"))
    encoder.eval()
    if not cfg.compile and device.type == "cpu" and onednn_kernels(dtype):
        try:
            hw = None if example_pairs is None else tuple(example_pairs.shape[-2:])
            return PackedFlowNet(encoder, dtype, single_pair_hw=hw)
        except ConfigError:
            pass  # not a FlowNetS layout: the module path below
    try:
        enc = folded_flownet(encoder)
    except ConfigError:
        import copy

        enc = copy.deepcopy(encoder).eval()
    enc = enc.to(dtype)
    if cfg.channels_last:
        enc = enc.to(memory_format=torch.channels_last)

    def layout(x):
        x = x.to(dtype)
        return x.contiguous(memory_format=torch.channels_last) if cfg.channels_last else x

    run = enc
    if cfg.compile:
        if example_pairs is None:
            raise ConfigError("compile needs example pairs of the stream's size to compile for")
        import torch._inductor.config as inductor_config

        try:
            run = torch.compile(enc, dynamic=False)
            with inductor_config.patch(freezing=True), torch.inference_mode():
                run(layout(example_pairs.clone()))  # an inference tensor, like the stream's
        except Exception as exc:  # the compiler raises many types (no C++ compiler, unsupported op, ...)
            raise ConfigError(f"torch.compile is not usable here ({exc.__class__.__name__}: "
                              f"{str(exc)[:160]})") from None

    def encode(pairs):
        return run(layout(pairs)).reshape(pairs.shape[0], -1).float()

    return encode


def prepare_projection(linears: Sequence, cfg: PrecisionConfig) -> Callable:
    """``x (..., D) -> torch.cat([m(x) for m in linears], -1)`` (float32) for a resolved ``cfg``.

    On the CPU (fp32 and bf16) one prepacked oneDNN product of the concatenated weights
    (:class:`~simvo.stream.kernels.PackedLinear`): for the paper's 15 x 30,720 by 30,720 x 8,000
    layer-1 product fp32 through oneDNN measured 2.5-3x faster than MKL's sgemm on an AMD CPU,
    and bf16 packed once ~3x faster again on a Xeon with AMX than fp32 (autocast, which converts
    the 983 MB weight on every call, was slower than fp32). int8 (quantised modules) and CUDA
    call the modules, with bf16 weight copies for bf16.
    """
    import torch

    from simvo.stream.kernels import PackedLinear, onednn_kernels

    linears = list(linears)
    dtype = cfg.compute_dtype()
    plain = all(isinstance(m, torch.nn.Linear) and m.weight.dtype == torch.float32 for m in linears)
    if plain and cfg.precision != "int8":
        if all(m.weight.device.type == "cpu" for m in linears) and onednn_kernels(dtype):
            return PackedLinear(linears, dtype)
        if dtype != torch.float32:
            with torch.no_grad():
                weights = [(m.weight.detach().to(dtype), None if m.bias is None else m.bias.detach().to(dtype))
                           for m in linears]

            def project_cast(x):
                xd = x.to(dtype)
                return torch.cat([torch.nn.functional.linear(xd, w, b) for w, b in weights], dim=-1).float()

            return project_cast

    def project(x):
        return torch.cat([m(x) for m in linears], dim=-1).float()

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
