"""Baselines every evaluation report carries: zero motion and a classical OpenCV monocular VO
(its incremental front end, :class:`ClassicalFrontEnd`, is what an onboard filter calls per frame).

Layer 2 of the package (README "Layout"): imports only its own layer and layers 0-1;
`tests/test_layers.py` checks it.
"""

from simvo.baselines.classical_vo import (
    SCALE_POLICIES,
    ClassicalFrontEnd,
    ClassicalVOConfig,
    FrontEndStep,
    ClassicalVOResult,
    ScalePolicy,
    classical_vo_trajectory,
    run_classical_vo,
    scale_motions,
)
from simvo.baselines.zero_motion import zero_motion_trajectory

__all__ = [
    "SCALE_POLICIES",
    "ClassicalFrontEnd",
    "ClassicalVOConfig",
    "FrontEndStep",
    "ClassicalVOResult",
    "ScalePolicy",
    "classical_vo_trajectory",
    "run_classical_vo",
    "scale_motions",
    "zero_motion_trajectory",
]
