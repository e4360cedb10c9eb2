"""Inference over whole trajectories: the paper's overlapping sliding window (:mod:`.sliding_window`).

Layer 2 of the package (README "Layout"): imports only its own layer and layers 0-1;
`tests/test_layers.py` checks it.
"""

from simvo.inference.sliding_window import (
    DEFAULT_OVERLAP_FRAMES,
    DEFAULT_WINDOW_FRAMES,
    FrameSource,
    ImageFrames,
    TensorFrames,
    Window,
    check_window,
    compose_pose6,
    infer_trajectory,
    plan_windows,
    predict_pose6,
)

__all__ = [
    "DEFAULT_OVERLAP_FRAMES",
    "DEFAULT_WINDOW_FRAMES",
    "FrameSource",
    "ImageFrames",
    "TensorFrames",
    "Window",
    "check_window",
    "compose_pose6",
    "infer_trajectory",
    "plan_windows",
    "predict_pose6",
]
