"""Real-time inference on video streams: sources, the cached streaming engine, pose sinks.

``simvo stream SOURCE --checkpoint CKPT`` reads frames from a video file, an image folder, a
Mid-Air trajectory, a camera or a network stream (:mod:`.sources`), runs the streaming engine
(:mod:`.engine`, the offline sliding window frame by frame with every pair encoded once, with the
speed options of :mod:`.precision`) and writes one JSON line per frame (:mod:`.sinks`); the
loop between them, with its reader thread and drop policy, is :mod:`.runner`.

The names below are imported on first use, so that ``import simvo.stream.sources`` (and building
the CLI parser) does not import torch.

Layer 3 of the package (README "Layout"): imports only its own layer and layers 0-2;
`tests/test_layers.py` checks it.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "FramePose": "engine", "ProjectedLSTM": "engine", "RecomputeEngine": "engine", "StreamingEngine": "engine",
    "emission_note": "engine", "PRECISIONS": "precision", "PrecisionConfig": "precision",
    "StaticInt8Encoder": "static_int8",
    "open_source": "sources", "open_pose_sink": "sinks", "run_stream": "runner",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(f"simvo.stream.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module 'simvo.stream' has no attribute {name!r}")
