"""The streaming engine: the offline sliding window, frame by frame, with every pair encoded once.

Semantics are those of :mod:`simvo.inference.sliding_window` (normative): windows of ``W``
frames overlapping by ``O`` (stride ``S = W - O``), each an independent forward pass from a zero
recurrent state; window 0 contributes all its motions, every later window only the motions no
earlier window predicted; absolute poses by eq. 2 in float64. The poses equal the offline
result on the same frames (up to float32 round-off, < 1e-5).

Emission and latency
--------------------
A motion is final when the window that owns it completes. Frame 0's identity pose is emitted
at once; window 0 completes at frame ``W - 1`` and emits frames ``1 .. W-1``; window ``k >= 1``
completes at frame ``k S + W - 1`` and emits its last ``S`` frames. With W = 30 / O = 15 the
final poses come in batches of 15: a frame waits up to 14 frames (0.56 s at 25 fps; 29 frames,
1.16 s, in the first window), 7 on average, plus compute time. A live stream that ends runs
its last, shorter window in :meth:`WindowedStream.finish`, exactly as the offline plan does.

``emit="provisional"`` also emits, for every frame that does not complete a window, a
provisional pose (``final=False``) from the partial window ``[k S, t]`` composed onto the last
final pose; the final pose of that frame follows when its window completes. This costs one
head pass per frame.

What is cached (``StreamingEngine``)
------------------------------------
In ``eval()`` mode the encoder is a fixed function of its frame pair, so each pair is encoded
once when its second frame arrives. The first LSTM layer's input term ``W_ih x + b_ih + b_hh``
(for both directions of SelfAttentionVO's bidirectional LSTM) depends only on the pair too and
is computed once per pair, in one batch per window (the paper's 30,720 x 8,000 matrix is read
once per window, not once per pair; see :func:`simvo.stream.precision.prepare_projection`).
Only the recurrences, LSTM layers 2.., attention and the regression head run again per window,
through the model's own :meth:`~simvo.models.VOModel.head` with its ``rnn`` swapped for
:class:`~simvo.stream.lstm.ProjectedLSTM`. ``RecomputeEngine`` is the paper's method (the whole
model on every window), kept as the benchmark baseline and as a second reference.

Where the time went, and what changed (paper preset, 2-core Xeon with AMX, ``simvo bench
stream``): the encoder ran under ``torch.autocast``, which converts every fp32 weight to bf16
and oneDNN reorders it on every call, and BatchNorm ran as its own pass; the encoder now runs
as prepacked, BatchNorm-folded, NHWC oneDNN kernels (:mod:`simvo.stream.kernels`). The same
per-call conversion of the 983 MB layer-1 projection made the bf16 head slower than fp32; its
weights are now converted once. ``nn.LSTM``'s second layer took ~530 ms per window in fp32; every
layer now runs as one projection over the window plus a float32 recurrence. The recurrences are
~460 small operations per window, each a fork-join of OpenMP workers: they run on one thread
(``head_threads``), and ``simvo stream`` lets idle workers spin briefly instead of sleeping
(``OMP_WAIT_POLICY=PASSIVE`` made two-thread inference ~2.8x slower). From a live source (one
pair per frame) the small preset's encoder was bound by per-call cost, not arithmetic: single
pairs now run through oneDNN Graph (:class:`~simvo.stream.kernels.PackedFlowNet`), frames are
converted to the encoder's dtype once and copied into a reused pair buffer (small, bf16, 2-core
Xeon, ``simvo bench stream``: 1.51 -> 0.78 ms per pair at two threads, 1.66 -> 1.06 at one).
"""

from __future__ import annotations

import copy
import time
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import torch
from torch import nn

from simvo import geometry as geo
from simvo.errors import ConfigError, TrajectoryError
from simvo.inference.sliding_window import DEFAULT_OVERLAP_FRAMES, DEFAULT_WINDOW_FRAMES, check_window
from simvo.stream.lstm import ProjectedLSTM
from simvo.stream.precision import PrecisionConfig, prepare_encoder, prepare_projection, quantize_int8
from simvo.stream.static_int8 import StaticInt8Encoder, require_torchao

EmitMode = Literal["final", "provisional"]


@dataclass(frozen=True)
class FramePose:
    """One emitted pose.

    Attributes:
        index: frame index in the stream (0-based, counting frames pushed to the engine).
        timestamp_s: the frame's timestamp as pushed (seconds).
        T_world_cam: (4, 4) float64 camera-to-world pose, world = the first camera's frame
            (KITTI axes: x right, y down, z forward).
        pose6: (6,) float64 motion ``T_{index-1,index}`` as ``[theta_y, theta_x, theta_z, t_x, t_y,
            t_z]`` (y-x'-z'' radians, metres, in the earlier camera's frame); None for frame 0.
        final: False for a provisional pose (``emit="provisional"``), which a final one follows.
        tag: whatever the caller passed to :meth:`WindowedStream.push` with this frame.
    """

    index: int
    timestamp_s: float
    T_world_cam: np.ndarray
    pose6: np.ndarray | None
    final: bool = True
    tag: Any = None


def emission_note(window: int, overlap: int, rate_hz: float | None = 25.0) -> str:
    """One sentence stating the latency of final poses for a window and overlap."""
    stride = window - overlap
    at = (lambda n: f" ({n / rate_hz:.2f} s at {rate_hz:g} fps)") if rate_hz else (lambda n: "")
    return (f"final poses come in batches of {stride} frames (window {window}, overlap {overlap}): a frame waits up "
            f"to {stride - 1} frames{at(stride - 1)} for its window, {window - 1}{at(window - 1)} in the first "
            "window, plus compute; --emit provisional adds a per-frame estimate")


# ----------------------------------------------------------------------------- the head from projections


def head_from_projections(model: nn.Module, rnn: ProjectedLSTM) -> nn.Module:
    """A view of ``model`` whose :meth:`head` takes layer-1 projections instead of pair features.

    A shallow copy of the model with its own module table, ``rnn`` replaced and no encoder; every
    other submodule and parameter is the model's own, so the head code that runs is the model's.
    """
    if not isinstance(getattr(model, "rnn", None), nn.LSTM) or not hasattr(model, "head"):
        raise ConfigError(f"{type(model).__name__}: the streaming engine needs a VO model whose head starts with "
                          "an nn.LSTM named 'rnn' (SelfAttentionVO, DeepVO)")
    view = copy.copy(model)
    view._modules = OrderedDict((k, v) for k, v in model._modules.items() if k != "encoder")
    view._modules["rnn"] = rnn
    return view


def _device_of(model: nn.Module) -> torch.device:
    for p in model.parameters():
        return p.device
    return torch.device("cpu")


# ----------------------------------------------------------------------------- window bookkeeping


class WindowedStream:
    """Frame-by-frame sliding-window bookkeeping shared by the engines (module docstring).

    Subclasses implement ``_add_frame(t, frame)``, ``_predict(start, stop) -> (stop-start-1, 6)``
    and ``_evict(first_needed)``.
    """

    def __init__(self, model: nn.Module, *, window: int = DEFAULT_WINDOW_FRAMES,
                 overlap: int = DEFAULT_OVERLAP_FRAMES, emit: EmitMode = "final"):
        check_window(window, overlap)
        if emit not in ("final", "provisional"):
            raise ConfigError(f"emit must be 'final' or 'provisional', got {emit!r}")
        self.model = model.eval()
        self.window, self.overlap, self.stride = int(window), int(overlap), int(window - overlap)
        self.emit = emit
        self.device = _device_of(model)
        preset = getattr(model, "preset", None)
        self.frame_hw = (preset.image_height_px, preset.image_width_px) if preset is not None else None
        self.frames_pushed = 0
        self.windows_run = 0
        self.timings_s = {"encode": 0.0, "project": 0.0, "head": 0.0}
        self._k = 0                 # index of the open window
        self._prev_stop: int | None = None  # stop of the last completed window
        self._T_last = np.eye(4)    # pose of the last final frame
        self._last_final = -1
        self._meta: dict[int, tuple[float, Any]] = {}
        self._more_queued = False
        self._finished = False

    # -- API
    def push(self, frame: torch.Tensor, timestamp_s: float, tag: Any = None, *,
             more_queued: bool = False) -> list[FramePose]:
        """Add the next frame, a (3, H, W) float32 normalised tensor; returns the poses that became ready.

        ``more_queued=True`` tells the engine that further frames are already waiting, so it may
        defer encoding this pair to encode several in one batch (never past a window's end).
        """
        if self._finished:
            raise TrajectoryError("push() after finish(): start a new engine for a new stream")
        if frame.ndim != 3 or frame.shape[0] != 3 or (self.frame_hw and tuple(frame.shape[1:]) != self.frame_hw):
            want = f"(3, {self.frame_hw[0]}, {self.frame_hw[1]})" if self.frame_hw else "(3, H, W)"
            raise ValueError(f"frames must be {want} normalised tensors, got {tuple(frame.shape)}")
        t = self.frames_pushed
        self.frames_pushed += 1
        self._meta[t] = (float(timestamp_s), tag)
        self._more_queued = bool(more_queued)
        with torch.inference_mode():
            self._add_frame(t, frame.to(device=self.device, dtype=torch.float32))
            out: list[FramePose] = []
            if t == 0:
                out.append(self._pose(0, self._T_last, None, True))
                self._last_final = 0
            start = self._k * self.stride
            if t == start + self.window - 1:
                out += self._complete(start, t + 1)
            elif self.emit == "provisional" and t >= 1 and self._provisional_ready():
                out.append(self._provisional(start, t + 1))
        return out

    def finish(self) -> list[FramePose]:
        """End of stream: run the last, shorter window if its frames are not final yet."""
        out: list[FramePose] = []
        if not self._finished and self.frames_pushed >= 2 and (self._prev_stop or 0) < self.frames_pushed:
            with torch.inference_mode():
                out = self._complete(self._k * self.stride, self.frames_pushed)
        self._finished = True
        return out

    @property
    def frames_final(self) -> int:
        """How many frames have a final pose."""
        return self._last_final + 1

    # -- internals
    def _pose(self, index: int, T: np.ndarray, pose6, final: bool) -> FramePose:
        ts, tag = self._meta[index]
        if final:
            del self._meta[index]
        return FramePose(index, ts, T.copy(), None if pose6 is None else np.array(pose6, dtype=np.float64), final, tag)

    def _keep_from(self, start: int) -> int:
        return start if self._prev_stop is None else self._prev_stop - 1

    def _complete(self, start: int, stop: int) -> list[FramePose]:
        keep_from = self._keep_from(start)
        assert keep_from == self._last_final, (keep_from, self._last_final)
        keep = self._predict(start, stop)[keep_from - start:]
        self.windows_run += 1
        T = geo.compose_relative_motions(geo.pose6_yxz_to_se3(keep), self._T_last)  # eq. 2
        out = [self._pose(keep_from + 1 + i, T[i + 1], keep[i], True) for i in range(keep.shape[0])]
        self._T_last, self._last_final, self._prev_stop = T[-1], stop - 1, stop
        self._k += 1
        self._evict(self._k * self.stride)
        return out

    def _provisional(self, start: int, stop: int) -> FramePose:
        keep = self._predict(start, stop)[self._keep_from(start) - start:]
        T = geo.compose_relative_motions(geo.pose6_yxz_to_se3(keep), self._T_last)
        return self._pose(stop - 1, T[-1], keep[-1], False)

    def _add_frame(self, t: int, frame: torch.Tensor) -> None:
        raise NotImplementedError

    def _provisional_ready(self) -> bool:
        """False while the engine cannot predict a partial window yet (int8-static before calibration)."""
        return True

    def _predict(self, start: int, stop: int) -> np.ndarray:
        raise NotImplementedError

    def _evict(self, first_needed: int) -> None:
        raise NotImplementedError

    @staticmethod
    def _checked(pred: torch.Tensor, n_motions: int) -> np.ndarray:
        if tuple(pred.shape) != (1, n_motions, 6):
            raise ValueError(f"model returned {tuple(pred.shape)}, expected (1, {n_motions}, 6)")
        out = pred[0].detach().to("cpu", torch.float64).numpy()
        if not np.all(np.isfinite(out)):
            raise TrajectoryError("the model predicted NaN or infinite motions")
        return out


class RecomputeEngine(WindowedStream):
    """The paper's method: the whole model runs on every window (each pair is encoded about twice).

    fp32 and eager; the baseline of ``simvo bench stream`` and a second reference in the tests.
    """

    def __init__(self, model: nn.Module, **kwargs):
        super().__init__(model, **kwargs)
        self._frames: dict[int, torch.Tensor] = {}

    def _add_frame(self, t, frame):
        self._frames[t] = frame

    def _predict(self, start, stop):
        t0 = time.perf_counter()
        x = torch.stack([self._frames[i] for i in range(start, stop)]).unsqueeze(0)
        out = self._checked(self.model(x), stop - start - 1)
        self.timings_s["head"] += time.perf_counter() - t0
        return out

    def _evict(self, first_needed):
        for i in [i for i in self._frames if i < first_needed]:
            del self._frames[i]


class StreamingEngine(WindowedStream):
    """The cached engine (module docstring): same poses as offline, each pair encoded once.

    Args:
        model: a VO model (``encoder``, ``rnn`` an ``nn.LSTM``, ``head``), put in eval mode; not
            modified (the engine converts and packs copies of the weights it needs).
        window, overlap: as ``simvo evaluate`` (paper 30 / 15).
        emit: "final" (default, identical to offline) or "provisional" (module docstring).
        precision: a :class:`~simvo.stream.precision.PrecisionConfig` or a precision name;
            ``auto`` is resolved for the model's device (:func:`~simvo.stream.precision.auto_precision`),
            the resolved config is :attr:`precision`.
        pair_batch: most pairs per encoder call. A pair is encoded as soon as its frame arrives
            unless :meth:`push` is told that more frames are queued (the stream is behind), in
            which case up to this many are encoded together (bf16, 2-core Xeon, batch 8 against
            1: paper encoder 11.0 vs 13.2 ms per pair, small 0.52 vs 1.24). Pending pairs are
            always encoded before a window is predicted, so the poses do not depend on it.
        calibration_frames: for ``int8-static`` only: (N >= 2, 3, H, W) normalised frames in stream
            order (as pushed; e.g. the first frames of a rendered flight) that calibrate the
            quantised encoder when the engine is built. None: the stream's first window calibrates
            it when that window completes (the first ``window`` frames, or all of a shorter
            stream); until then pairs are not encoded and ``emit="provisional"`` emits nothing.
        head_threads: torch threads for the projections, recurrences and head (restored after
            each window); None keeps the process's setting. The recurrences are chains of small
            operations (per window 2 layers x 29 steps x ~8 ops for the paper preset) where
            OpenMP's fork-join per op costs more than a second thread gains: on a 2-core Xeon
            shared with other processes (load ~3) the paper head took ~130 ms per window on one
            thread and ~760 ms on two, measured once with libgomp's default spinning.

    Attributes:
        precision: the resolved config (never ``auto``); ``requested_precision`` is what was asked.
        timings_s: seconds spent in "encode", "project" (layer-1 input terms) and "head"; int8-static
            calibrated on the stream adds "calibrate" (quantisation and compilation, once).
    """

    def __init__(self, model: nn.Module, *, window: int = DEFAULT_WINDOW_FRAMES,
                 overlap: int = DEFAULT_OVERLAP_FRAMES, emit: EmitMode = "final",
                 precision: PrecisionConfig | str = "fp32", pair_batch: int = 8, head_threads: int | None = 1,
                 calibration_frames: torch.Tensor | None = None):
        super().__init__(model, window=window, overlap=overlap, emit=emit)
        if head_threads is not None and int(head_threads) < 1:
            raise ConfigError(f"head_threads must be at least 1 (or None), got {head_threads}")
        self.head_threads = None if head_threads is None else int(head_threads)
        requested = PrecisionConfig(precision) if isinstance(precision, str) else precision
        self.requested_precision = requested
        self.precision = requested.resolve(self.device)
        static = self.precision.precision == "int8-static"
        if self.precision.precision.startswith("int8") and self.device.type != "cpu":
            raise ConfigError(f"{self.precision.precision} (quantisation) runs on the CPU only")
        if calibration_frames is not None and not static:
            raise ConfigError(f"calibration frames are for --precision int8-static, not {self.precision.precision}")
        if static:
            require_torchao()
        if int(pair_batch) < 1:
            raise ConfigError(f"pair_batch must be at least 1, got {pair_batch}")
        # a compiled encoder is specialised to one batch size: keep it at one pair per call
        self.pair_batch = 1 if self.precision.compile else int(pair_batch)
        if self.precision.compile and self.frame_hw is None:
            raise ConfigError("compile needs a model with a preset (its input size)")
        # the stream's pair size: compile compiles for it, the CPU kernels fuse single pairs of it
        example = None if self.frame_hw is None else torch.zeros(1, 6, *self.frame_hw, device=self.device)
        if not static:
            self._encode = prepare_encoder(model.encoder, self.precision, example)
        elif calibration_frames is not None:
            self._encode = StaticInt8Encoder(model.encoder, calibration_frames, frame_hw=self.frame_hw,
                                             bf16_activations=self._bf16_activations())
        else:
            self._encode = None  # calibrated on the stream's first window (_encode_pending)
        self._frame_dtype = self.precision.compute_dtype()
        self._pair_buffer: torch.Tensor | None = None  # (1, 6, H, W): the single pair, reused
        self.head_model = self._head(model)
        self._project_fn = prepare_projection(self.head_model.rnn.input_projection,
                                              self.precision.head_config(self.device))
        self._frames: dict[int, torch.Tensor] = {}   # frames still needed to form a pair
        self._pending: list[int] = []                # pairs (by first frame) not encoded yet
        self._features: dict[int, torch.Tensor] = {}  # pair -> (D,) encoder features, not projected yet
        self._proj: dict[int, torch.Tensor] = {}     # pair -> (ndir * 4H,) layer-1 input terms
        self.pairs_encoded = 0

    def _head(self, model: nn.Module) -> nn.Module:
        """The model's head over layer-1 projections, in the resolved precision (module docstring of
        :mod:`simvo.stream.precision`, :meth:`~simvo.stream.precision.PrecisionConfig.head_precision`
        for int8-static): fp32 as it is; int8 with its Linear layers quantised; bf16
        with the modules after the LSTM copied to bfloat16 and the upper LSTM layers' input
        projections packed in bfloat16 (the recurrences stay float32)."""
        rnn = ProjectedLSTM(model.rnn)
        head = head_from_projections(model, rnn)
        head_cfg = self.precision.head_config(self.device)
        prec = head_cfg.precision
        if prec == "int8":
            # new module objects, the same tensors: quantising them in place leaves `model` untouched
            shared = {id(t): t for t in [*model.parameters(), *model.buffers(), *rnn.buffers(),
                                         *(lin.bias for lin in rnn.input_projection),
                                         *(lin.bias for layer in rnn.upper_projection for lin in layer)]}
            return quantize_int8(copy.deepcopy(head, memo=shared)).eval()
        rnn.upper_project_fns = [prepare_projection(layer, head_cfg) for layer in rnn.upper_projection] or None
        if prec == "bf16":
            dtype = head_cfg.compute_dtype()
            for name, mod in list(head._modules.items()):
                if name != "rnn":
                    head._modules[name] = copy.deepcopy(mod).to(dtype)
            rnn.output_dtype = dtype
        return head.eval()

    def _add_frame(self, t, frame):
        # in the encoder's dtype once per frame (each frame is in two pairs); the encoder casts to the
        # same dtype, so the features are the same
        t0 = time.perf_counter()
        self._frames[t] = frame.to(self._frame_dtype)
        self.timings_s["encode"] += time.perf_counter() - t0
        if t >= 1:
            self._pending.append(t - 1)
            if not self._more_queued or len(self._pending) >= self.pair_batch:
                self._encode_pending()

    def encode_pairs(self, pairs: torch.Tensor) -> torch.Tensor:
        """(B, 6, H, W) float32 pairs -> (B, D) float32 features as this engine computes them (accuracy
        checks; the stream's own pairs go through :meth:`push`). int8-static must be calibrated."""
        if self._encode is None:
            raise ConfigError("int8-static is not calibrated yet: push a first window or pass calibration_frames")
        with torch.inference_mode():
            return self._encode(pairs.to(device=self.device, dtype=self._frame_dtype)).float()

    def _provisional_ready(self) -> bool:
        return self._encode is not None

    def _calibrate_on_stream(self) -> None:
        """int8-static without calibration frames: quantise on every frame so far (the first window)."""
        frames = torch.stack([self._frames[i] for i in sorted(self._frames)])
        self._encode = StaticInt8Encoder(self.model.encoder, frames, frame_hw=self.frame_hw,
                                         bf16_activations=self._bf16_activations())

    def _bf16_activations(self) -> bool:
        """int8-static: bfloat16 between the int8 convolutions exactly where the head runs in bfloat16
        (native bf16; :meth:`~simvo.stream.precision.PrecisionConfig.head_precision`)."""
        return self.precision.head_precision(self.device) == "bf16"

    def _encode_pending(self, force: bool = False) -> None:
        """Encode the pending pairs; an int8-static engine still to be calibrated waits for ``force``
        (a window to predict) and then calibrates first."""
        if not self._pending:
            return
        if self._encode is None:
            if not force:
                return
            t0 = time.perf_counter()
            self._calibrate_on_stream()
            self.timings_s["calibrate"] = time.perf_counter() - t0
            pending = self._pending
            for k in range(0, len(pending), self.pair_batch):  # batch sizes the encoder was compiled for
                self._pending = pending[k:k + self.pair_batch]
                self._encode_pending()
            return
        t0 = time.perf_counter()
        if len(self._pending) == 1:  # a live source: one pair per frame, no per-call allocations
            i = self._pending[0]
            a, b = self._frames[i], self._frames[i + 1]
            if self._pair_buffer is None or self._pair_buffer.shape[2:] != a.shape[1:]:
                self._pair_buffer = a.new_empty(1, 2 * a.shape[0], *a.shape[1:])
            pairs = self._pair_buffer
            pairs[0, :a.shape[0]].copy_(a)
            pairs[0, a.shape[0]:].copy_(b)
            self._features[i] = self._encode(pairs)[0]
            self.pairs_encoded += 1
            del self._frames[i]  # the newest frame starts the next pair
        else:
            pairs = torch.stack([torch.cat((self._frames[i], self._frames[i + 1])) for i in self._pending])
            feats = self._encode(pairs)
            for i, f in zip(self._pending, feats):
                self._features[i] = f
            self.pairs_encoded += len(self._pending)
            last = self._pending[-1] + 1
            for i in [i for i in self._frames if i < last]:  # the newest frame starts the next pair
                del self._frames[i]
        self._pending = []
        self.timings_s["encode"] += time.perf_counter() - t0

    def _project(self, pairs: list[int]) -> None:
        todo = [i for i in pairs if i not in self._proj]
        if not todo:
            return
        t0 = time.perf_counter()
        proj = self._project_fn(torch.stack([self._features.pop(i) for i in todo]))
        for i, p in zip(todo, proj):
            self._proj[i] = p
        self.timings_s["project"] += time.perf_counter() - t0

    def _predict(self, start, stop):
        self._encode_pending(force=True)
        threads = torch.get_num_threads()
        switch = self.head_threads is not None and self.head_threads != threads
        if switch:
            torch.set_num_threads(self.head_threads)
        try:
            pairs = list(range(start, stop - 1))
            self._project(pairs)
            t0 = time.perf_counter()
            pred = self.head_model.head(torch.stack([self._proj[i] for i in pairs]).unsqueeze(0)).float()
            out = self._checked(pred, len(pairs))
            self.timings_s["head"] += time.perf_counter() - t0
        finally:
            if switch:
                torch.set_num_threads(threads)
        return out

    def _evict(self, first_needed):
        for cache in (self._features, self._proj):
            for i in [i for i in cache if i < first_needed]:
                del cache[i]
