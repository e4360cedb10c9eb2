"""The streaming VO engine as a per-frame tracker (what the closed loop's learned VO source runs)."""

from __future__ import annotations

import numpy as np

from simvo.rates import MIDAIR_CAMERA_RATE_HZ


class EngineTracker:
    """The streaming engine fed with RGB frames; ``push`` returns the newest frame's pose.

    Runs :class:`simvo.stream.engine.StreamingEngine` with ``emit="provisional"``, so every frame
    has an estimate at once (the partial window's, composed onto the last final pose) instead of
    waiting for its window to complete (up to 14 frames at window 30 / overlap 15): a controller
    cannot wait half a second for its position. Frames are preprocessed exactly as ``simvo
    evaluate`` does (resize + the checkpoint's normalisation).

    Args:
        checkpoint: a VO checkpoint.
        window, overlap, precision: the engine's settings.
        camera_rate_hz: the rate frames arrive at (their timestamps).
    """

    def __init__(self, checkpoint, *, window: int = 30, overlap: int = 15, precision: str = "fp32",
                 camera_rate_hz: float = MIDAIR_CAMERA_RATE_HZ):
        from simvo.stream.engine import StreamingEngine
        from simvo.stream.precision import PrecisionConfig
        from simvo.training.checkpoints import load_models

        (loaded,) = load_models([checkpoint], "cpu")
        self._preprocess = loaded.preprocess
        self.engine = StreamingEngine(loaded.model, window=window, overlap=overlap, emit="provisional",
                                      precision=PrecisionConfig(precision))
        self.camera_rate_hz = float(camera_rate_hz)
        self._t = 0

    def push(self, frame_rgb: np.ndarray) -> np.ndarray:
        poses = self.engine.push(self._preprocess(frame_rgb), self._t / self.camera_rate_hz)
        self._t += 1
        newest = max(poses, key=lambda p: p.index)
        return np.asarray(newest.T_world_cam, dtype=np.float64)
