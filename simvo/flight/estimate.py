"""The flight stack's estimate of its own state (one type for every loop that reads it)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from simvo import geometry as geo


@dataclass
class NavEstimate:
    """The onboard estimate at one instant, in the field order of the true state
    (:class:`simvo.sim.drone.DroneState`), so the controller closes its loops on either alike.

    Frames: z-up world (x north, y west, z up), FLU body; quaternion w, x, y, z body->world.

    Attributes:
        position_xyz: (3,) m. quat_wxyz: (4,). velocity_xyz: (3,) m/s, world axes.
        angular_velocity_body_xyz: (3,) rad/s, the gyroscope minus its estimated bias, FLU.
    """

    position_xyz: np.ndarray
    quat_wxyz: np.ndarray
    velocity_xyz: np.ndarray
    angular_velocity_body_xyz: np.ndarray

    @property
    def rotation(self) -> np.ndarray:
        """(3, 3) body(FLU) -> world rotation."""
        return geo.quat_to_rotmat(self.quat_wxyz)

    @property
    def yaw_rad(self) -> float:
        return geo.yaw_of(self.rotation)

    @classmethod
    def of(cls, state) -> "NavEstimate":
        """The estimate equal to a true state (the privileged ``groundtruth`` reference)."""
        return cls(np.array(state.position_xyz, float), np.array(state.quat_wxyz, float),
                   np.array(state.velocity_xyz, float), np.array(state.angular_velocity_body_xyz, float))
