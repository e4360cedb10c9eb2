"""The zero-motion baseline: the camera is predicted never to move (every pose is the first one).

Its drift equals the ground truth's own displacement over each segment (t_rel ~ 100 % on a
straight flight), which makes it the floor any useful estimator must beat. Its positions are
constant, so an alignment that fits a rotation (SE(3)/Sim(3) Umeyama) is undefined; the
evaluation scores it without alignment (both trajectories start at the identity).
"""

from __future__ import annotations

import numpy as np

from simvo.trajectory import Trajectory

NAME = "zero motion"


def zero_motion_trajectory(timestamps_s) -> Trajectory:
    """N identity poses (KITTI convention: every camera pose equals the first) at ``timestamps_s`` (N,)."""
    t = np.asarray(timestamps_s, dtype=np.float64).reshape(-1)
    n = t.shape[0]
    quats = np.zeros((n, 4))
    quats[:, 0] = 1.0
    return Trajectory(t, np.zeros((n, 3)), quats)
