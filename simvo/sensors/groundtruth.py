"""Ground truth in Mid-Air's frames and conventions from a simulated flight (numpy only).

Input is the physics state sampled at the ground-truth rate in MuJoCo's z-up world with an FLU
body. Output follows FACTS section 1 exactly, as checked on the real Mid-Air file:

* world = NED, origin at the first sample, rotated by the first sample's yaw so that the
  trajectory starts with yaw zero (roll and pitch are *not* levelled);
* ``velocity`` = central difference of position, ``acceleration`` = second central difference
  of position (both world axes); the first and last rows use second-order one-sided stencils;
* ``angular_velocity`` = ``log(R_{k+1} R_{k-1}^T) / (2 dt)``, i.e. **world axes** (the file's
  attribute says 'body'; we reproduce the values, not the label); ends one-sided.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from simvo import geometry as geo


@dataclass
class MidAirGroundTruth:
    """Ground truth arrays at one rate, Mid-Air conventions (see module docstring).

    Attributes:
        position_ned: (G, 3) metres. attitude_wxyz: (G, 4) body(FRD)->world(NED).
        velocity_ned, acceleration_ned: (G, 3) m/s and m/s^2, world axes.
        angular_velocity_world: (G, 3) rad/s in world axes.
        T_start_zup: (4, 4) pose of the Mid-Air world frame in the MuJoCo z-up world (maps Mid-Air
            NED coordinates into MuJoCo world coordinates), so images and poses can be related.
    """

    position_ned: np.ndarray
    attitude_wxyz: np.ndarray
    velocity_ned: np.ndarray
    acceleration_ned: np.ndarray
    angular_velocity_world: np.ndarray
    T_start_zup: np.ndarray

    @property
    def rotmats(self) -> np.ndarray:
        return geo.quat_to_rotmat(self.attitude_wxyz)


def central_velocity(position: np.ndarray, dt_s: float) -> np.ndarray:
    """(G, 3) central differences of (G, 3) positions; second-order one-sided at the ends."""
    return np.gradient(position, dt_s, axis=0, edge_order=2)


def second_difference(position: np.ndarray, dt_s: float) -> np.ndarray:
    """(G, 3) ``(p[k+1] - 2 p[k] + p[k-1]) / dt^2``; the ends repeat a one-sided second-order stencil."""
    p = position
    acc = np.empty_like(p)
    acc[1:-1] = (p[2:] - 2.0 * p[1:-1] + p[:-2]) / dt_s**2
    if len(p) >= 4:
        acc[0] = (2 * p[0] - 5 * p[1] + 4 * p[2] - p[3]) / dt_s**2
        acc[-1] = (2 * p[-1] - 5 * p[-2] + 4 * p[-3] - p[-4]) / dt_s**2
    else:
        acc[0], acc[-1] = acc[1], acc[-2]
    return acc


def world_angular_velocity(R_world_body: np.ndarray, dt_s: float) -> np.ndarray:
    """(G, 3) world-axes angular velocity of (G, 3, 3) rotations by central differences on SO(3)."""
    R = R_world_body
    w = np.empty((len(R), 3))
    Rt = np.swapaxes(R, 1, 2)
    w[1:-1] = geo.so3_log(R[2:] @ Rt[:-2]) / (2.0 * dt_s)
    w[0] = geo.so3_log(R[1] @ Rt[0]) / dt_s
    w[-1] = geo.so3_log(R[-1] @ Rt[-2]) / dt_s
    return w


def midair_groundtruth(positions_zup: np.ndarray, quats_zup_flu_wxyz: np.ndarray, rate_hz: float) -> MidAirGroundTruth:
    """Convert a flight sampled at ``rate_hz`` from MuJoCo frames into Mid-Air ground truth.

    Args:
        positions_zup: (G, 3) body origin (the IMU) in the z-up world, metres.
        quats_zup_flu_wxyz: (G, 4) body(FLU)->world(z-up) quaternions.
        rate_hz: sampling rate (100 Hz for Mid-Air).
    """
    p = np.asarray(positions_zup, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 3:
        raise ValueError(f"need (G>=3, 3) positions, got {p.shape}")
    R_ned, p_ned = geo.zup_flu_to_ned_frd(geo.quat_to_rotmat(quats_zup_flu_wxyz), p)
    R_start = geo.rot_z(geo.yaw_of(R_ned[0]))
    # Mid-Air world W: NED rotated by the start yaw, at the start position.
    R_W = R_start.T @ R_ned
    p_W = (p_ned - p_ned[0]) @ R_start  # row-wise R_start^T (p - p0)
    dt = 1.0 / rate_hz
    T_ned_W = geo.se3_from_rt(R_start, p_ned[0])
    T_zup_ned = geo.se3_from_rt(geo.R_NED_ZUP.T, np.zeros(3))
    return MidAirGroundTruth(
        position_ned=p_W,
        attitude_wxyz=geo.rotmat_to_quat(R_W),
        velocity_ned=central_velocity(p_W, dt),
        acceleration_ned=second_difference(p_W, dt),
        angular_velocity_world=world_angular_velocity(R_W, dt),
        T_start_zup=T_zup_ned @ T_ned_W,
    )
