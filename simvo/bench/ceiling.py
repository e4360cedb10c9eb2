"""The machine's ceiling for ``simvo bench stream``: the bare network's encoder and head, timed beside the engines.

A probe takes frames like an engine (``push(frame, timestamp_s, more_queued=...)``, returning no
poses) so that :func:`simvo.bench.stream._lockstep` can push every frame to engines and probes in
turn, under the same load. :class:`BareEncoder` runs ``model.encoder`` itself on each frame pair
(or on ``batch`` pairs at a time); :class:`BareHead` runs ``model.head`` on one window of cached
features whenever a window completes. Neither keeps poses: they measure time only.
"""

from __future__ import annotations

import contextlib
import copy
import time

import torch


def _autocast(bf16: bool):
    return torch.autocast("cpu", dtype=torch.bfloat16) if bf16 else contextlib.nullcontext()


class BareEncoder:
    """``model.encoder`` under ``torch.inference_mode()`` on consecutive pairs, ``batch`` at a time.

    Args:
        encoder: the model's encoder (a channels-last copy is made for ``channels_last``).
        bf16: run under ``torch.autocast("cpu", torch.bfloat16)``.
        channels_last: NHWC weights and inputs.
        batch: pairs per call.
    """

    def __init__(self, encoder, *, bf16: bool, channels_last: bool, batch: int):
        self.encoder = copy.deepcopy(encoder).to(memory_format=torch.channels_last) if channels_last else encoder
        self.bf16, self.channels_last, self.batch = bf16, channels_last, int(batch)
        self.label = ("bf16 autocast" if bf16 else "fp32") + (" channels-last" if channels_last else " NCHW")
        self._prev: torch.Tensor | None = None
        self._pairs: list[torch.Tensor] = []
        self.pairs_encoded = 0
        self.encode_s = 0.0

    def push(self, frame: torch.Tensor, timestamp_s: float = 0.0, more_queued: bool = False) -> list:
        if self._prev is not None:
            self._pairs.append(torch.cat((self._prev, frame)))
            if len(self._pairs) >= self.batch:
                self._run()
        self._prev = frame
        return []

    def finish(self) -> list:
        if self._pairs:
            self._run()
        return []

    def _run(self) -> None:
        t0 = time.perf_counter()
        x = torch.stack(self._pairs)
        if self.channels_last:
            x = x.contiguous(memory_format=torch.channels_last)
        with torch.inference_mode(), _autocast(self.bf16):
            self.encoder(x)
        self.encode_s += time.perf_counter() - t0
        self.pairs_encoded += len(self._pairs)
        self._pairs = []

    @property
    def ms_per_pair(self) -> float:
        return 1000.0 * self.encode_s / max(self.pairs_encoded, 1)


class BareHead:
    """``model.head`` on ``features`` (1, W-1, D) once per completed window (window 0 at frame W-1,
    then every ``stride`` frames), as the recompute method's head would run.

    Args:
        model: the VO model.
        features: (1, W-1, D) float32 features of one window.
        bf16: run under bf16 autocast.
        threads: torch threads while it runs (None: the process's).
    """

    def __init__(self, model, features: torch.Tensor, *, window: int, stride: int, bf16: bool,
                 threads: int | None):
        self.model, self.features = model, features
        self.window, self.stride, self.bf16, self.threads = window, stride, bf16, threads
        self.label = ("bf16 autocast" if bf16 else "fp32") + (f", {threads} thread" if threads else "")
        self._t = 0
        self.windows_run = 0
        self.head_s = 0.0

    def push(self, frame: torch.Tensor, timestamp_s: float = 0.0, more_queued: bool = False) -> list:
        t = self._t
        self._t += 1
        if t >= self.window - 1 and (t - self.window + 1) % self.stride == 0:
            before = torch.get_num_threads()
            if self.threads:
                torch.set_num_threads(self.threads)
            t0 = time.perf_counter()
            try:
                with torch.inference_mode(), _autocast(self.bf16):
                    self.model.head(self.features)
            finally:
                self.head_s += time.perf_counter() - t0
                torch.set_num_threads(before)
            self.windows_run += 1
        return []

    def finish(self) -> list:
        return []

    @property
    def ms_per_window(self) -> float:
        return 1000.0 * self.head_s / max(self.windows_run, 1)


def ceiling_fps(encoder_ms_per_pair: float, head_ms_per_window: float, stride: int) -> float:
    """Frames per second of a network that needs one pair encoding per frame and one head pass per
    ``stride`` new frames: ``1000 / (encoder ms + head ms / stride)``."""
    return 1000.0 / (encoder_ms_per_pair + head_ms_per_window / stride)
