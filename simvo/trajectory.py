"""The trajectory type used everywhere instead of loose arrays (numpy only)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from simvo import geometry as geo
from simvo.errors import TrajectoryError


@dataclass(frozen=True)
class Trajectory:
    """A sequence of 6-DoF poses ``T_world_body`` with timestamps.

    Attributes:
        timestamps_s: (N,) float64 seconds, strictly increasing.
        positions_xyz: (N, 3) float64 body origin in the world frame, metres.
        quats_wxyz: (N, 4) float64 unit quaternions body->world, w >= 0.

    The frames are whatever the producer states (NED/FRD for Mid-Air ground truth, the first
    camera frame for KITTI files); the type only guarantees shapes and finiteness.
    """

    timestamps_s: np.ndarray
    positions_xyz: np.ndarray
    quats_wxyz: np.ndarray

    def __post_init__(self) -> None:
        t = np.ascontiguousarray(self.timestamps_s, dtype=np.float64).reshape(-1)
        p = np.ascontiguousarray(self.positions_xyz, dtype=np.float64)
        q = np.ascontiguousarray(self.quats_wxyz, dtype=np.float64)
        n = t.shape[0]
        if p.shape != (n, 3) or q.shape != (n, 4):
            raise TrajectoryError(
                f"trajectory shapes disagree: timestamps ({n},), positions {p.shape}, "
                f"quaternions {q.shape}; expected ({n}, 3) and ({n}, 4)"
            )
        for name, a in (("timestamps", t), ("positions", p), ("quaternions", q)):
            if not np.all(np.isfinite(a)):
                raise TrajectoryError(f"trajectory {name} contain NaN or infinity")
        norms = np.linalg.norm(q, axis=1)
        if n and np.any(norms < 1e-6):
            raise TrajectoryError("trajectory has a zero quaternion")
        if n > 1 and np.any(np.diff(t) <= 0):
            raise TrajectoryError("trajectory timestamps are not strictly increasing")
        object.__setattr__(self, "timestamps_s", t)
        object.__setattr__(self, "positions_xyz", p)
        object.__setattr__(self, "quats_wxyz", geo.quat_normalize(q) if n else q)

    # --------------------------------------------------------------- construction
    @classmethod
    def from_matrices(cls, T_w_b, timestamps_s=None, rate_hz: float | None = None) -> "Trajectory":
        """Build from (N, 4, 4) poses; timestamps default to ``i / rate_hz`` (rate 1 Hz if unset)."""
        T = np.asarray(T_w_b, dtype=np.float64)
        if T.ndim != 3 or T.shape[1:] != (4, 4):
            raise TrajectoryError(f"expected an (N, 4, 4) pose stack, got {T.shape}")
        if timestamps_s is None:
            timestamps_s = np.arange(T.shape[0]) / (1.0 if rate_hz is None else float(rate_hz))
        return cls(timestamps_s, T[:, :3, 3], geo.rotmat_to_quat(T[:, :3, :3]))

    @classmethod
    def from_relative(cls, T_rel, timestamps_s=None, rate_hz: float | None = None, T_w_0=None) -> "Trajectory":
        """Compose (N-1, 4, 4) consecutive motions with eq. 2 into an N-pose trajectory."""
        return cls.from_matrices(geo.compose_relative_motions(T_rel, T_w_0), timestamps_s, rate_hz)

    # --------------------------------------------------------------- views
    def __len__(self) -> int:
        return int(self.timestamps_s.shape[0])

    def __getitem__(self, index) -> "Trajectory":
        if isinstance(index, (int, np.integer)):
            index = slice(int(index), int(index) + 1 if int(index) != -1 else None)
        return Trajectory(self.timestamps_s[index], self.positions_xyz[index], self.quats_wxyz[index])

    @property
    def rotmats(self) -> np.ndarray:
        """(N, 3, 3) body->world rotations."""
        return geo.quat_to_rotmat(self.quats_wxyz)

    def as_matrices(self) -> np.ndarray:
        """(N, 4, 4) poses ``T_world_body``."""
        return geo.se3_from_rt(self.rotmats, self.positions_xyz)

    def relative_motions(self) -> np.ndarray:
        """(N-1, 4, 4) consecutive motions ``T_{i-1,i}`` in the earlier body frame."""
        return geo.relative_motions(self.as_matrices())

    def path_lengths_m(self) -> np.ndarray:
        """(N,) cumulative distance travelled along the positions, metres; starts at 0."""
        steps = np.linalg.norm(np.diff(self.positions_xyz, axis=0), axis=1)
        return np.concatenate([[0.0], np.cumsum(steps)])

    def rebased(self) -> "Trajectory":
        """The same motion expressed relative to the first pose (first pose = identity)."""
        T = self.as_matrices()
        return Trajectory.from_matrices(geo.se3_inverse(T[0]) @ T, self.timestamps_s)

    def transformed(self, T_new_old) -> "Trajectory":
        """Left-multiply every pose by a (4, 4) transform (change of world frame)."""
        return Trajectory.from_matrices(np.asarray(T_new_old, dtype=np.float64) @ self.as_matrices(), self.timestamps_s)

    def truncated_at_length(self, max_length_m: float) -> "Trajectory":
        """The prefix whose path length is at most ``max_length_m`` (the paper truncates at 1,000 m)."""
        n = int(np.searchsorted(self.path_lengths_m(), max_length_m, side="right"))
        return self[: max(n, 1)]

    def __eq__(self, other) -> bool:  # exact comparison, used by round-trip tests
        if not isinstance(other, Trajectory):
            return NotImplemented
        return (
            np.array_equal(self.timestamps_s, other.timestamps_s)
            and np.array_equal(self.positions_xyz, other.positions_xyz)
            and np.array_equal(self.quats_wxyz, other.quats_wxyz)
        )

    __hash__ = None  # type: ignore[assignment]
