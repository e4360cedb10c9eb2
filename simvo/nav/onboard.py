"""The flight stack's navigation state: attitude estimator + position filter, fed by sensors only.

:class:`OnboardNavigator` is everything the drone knows about itself. It is fed:

* every control period, one IMU reading (:meth:`~OnboardNavigator.on_imu`): the Mahony
  estimator propagates attitude and the Kalman filter predicts position and velocity with the
  accelerometer rotated into the world by the estimated attitude;
* every camera frame, one pose measurement from the navigation source
  (:meth:`~OnboardNavigator.on_pose`): its position corrects the filter, its heading aids the
  attitude estimator's yaw (roll and pitch come from the accelerometer alone).

It starts at the mission's *nominal* take-off pose (it cannot know a displaced start).
:meth:`~OnboardNavigator.estimate` is what the controller's loops close on.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from simvo import geometry as geo
from simvo.nav.attitude import MahonyAhrs, MahonyGains
from simvo.nav.position_filter import PositionFilterNoise, PositionVelocityFilter

E_Z = np.array([0.0, 0.0, 1.0])


@dataclass
class NavEstimate:
    """The onboard estimate at one instant (z-up world, FLU body).

    Attributes:
        position_xyz: (3,) m. velocity_xyz: (3,) m/s world axes. quat_wxyz: (4,) body->world.
        rate_body_rad_s: (3,) bias-corrected gyroscope, FLU.
    """

    position_xyz: np.ndarray
    velocity_xyz: np.ndarray
    quat_wxyz: np.ndarray
    rate_body_rad_s: np.ndarray

    @property
    def yaw_rad(self) -> float:
        return geo.yaw_of(geo.quat_to_rotmat(self.quat_wxyz))


class OnboardNavigator:
    """Attitude estimator and position filter wired as in the module docstring.

    Args:
        ahrs_gains: :class:`~simvo.nav.attitude.MahonyGains`.
        filter_noise: :class:`~simvo.nav.position_filter.PositionFilterNoise`.
        gravity_mps2: gravity magnitude (the accelerometer's reading at rest).
        use_pose_heading: aid yaw with the pose measurement's heading (default); without it, yaw
            is the gyroscope's integral alone.
    """

    def __init__(self, ahrs_gains: MahonyGains | None = None, filter_noise: PositionFilterNoise | None = None,
                 gravity_mps2: float = 9.81, use_pose_heading: bool = True):
        self.gravity_mps2 = float(gravity_mps2)
        self.ahrs = MahonyAhrs(ahrs_gains, gravity_mps2)
        self.filter = PositionVelocityFilter(filter_noise)
        self.use_pose_heading = bool(use_pose_heading)
        self.last_specific_force_body = np.array([0.0, 0.0, self.gravity_mps2])
        self.last_gyro_body = np.zeros(3)

    def reset(self, position_xyz: np.ndarray, yaw_rad: float, specific_force_body: np.ndarray | None = None) -> None:
        """Take-off: the nominal position and heading, tilt from the accelerometer at rest."""
        self.ahrs.reset(yaw_rad, specific_force_body)
        self.filter.reset(position_xyz)
        if specific_force_body is not None:
            self.last_specific_force_body = np.asarray(specific_force_body, float).copy()

    def on_imu(self, specific_force_body_mps2: np.ndarray, gyro_body_rad_s: np.ndarray, dt_s: float) -> None:
        """One IMU reading (FLU body): attitude update, then the filter's prediction over ``dt_s``."""
        f = np.asarray(specific_force_body_mps2, float)
        self.last_specific_force_body, self.last_gyro_body = f.copy(), np.asarray(gyro_body_rad_s, float).copy()
        self.ahrs.update(gyro_body_rad_s, f, dt_s)
        acc_world = self.ahrs.R_world_body @ f - self.gravity_mps2 * E_Z
        self.filter.predict(acc_world, dt_s)

    def on_pose(self, T_world_body_measured: np.ndarray, dt_s: float) -> None:
        """One pose measurement (4, 4) body(FLU)->world, ``dt_s`` after the previous one: position to
        the filter, heading to the attitude estimator."""
        T = np.asarray(T_world_body_measured, float)
        self.filter.update_position(T[:3, 3])
        if self.use_pose_heading:
            self.ahrs.correct_heading(geo.yaw_of(T[:3, :3]), dt_s)

    def estimate(self) -> NavEstimate:
        """The current estimate (copies)."""
        return NavEstimate(self.filter.position_xyz, self.filter.velocity_xyz, self.ahrs.quat_wxyz,
                           self.ahrs.rate_body_rad_s.copy())
