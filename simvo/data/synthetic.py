"""Tiny Mid-Air-format flights over a textured wall, for tests and benchmarks (no simulator needed).

The colour camera (Mid-Air ``color_left``, axes aligned with the body) flies smoothly in front
of a fronto-parallel textured plane; each frame is the exact perspective image of the plane
(a homography warp of the texture), so frames and ground truth agree and a network can learn
the motion. Everything is drawn from the seed; the files are written with :mod:`simvo.io`.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from simvo import geometry as geo
from simvo.io import midair
from simvo.io.images import write_color_jpeg

GRAVITY_NED = np.array([0.0, 0.0, 9.81])


def _texture(rng: np.random.Generator, size_px: int = 512) -> np.ndarray:
    """Multi-scale coloured noise: (size, size, 3) uint8 with detail at every scale."""
    tex = np.zeros((size_px, size_px, 3), dtype=np.float32)
    for cells in (4, 16, 64, 256):
        noise = rng.uniform(0, 1, size=(cells, cells, 3)).astype(np.float32)
        tex += cv2.resize(noise, (size_px, size_px), interpolation=cv2.INTER_CUBIC) / (1 + np.log2(cells) / 2)
    tex -= tex.min()
    return (255 * tex / tex.max()).astype(np.uint8)


def _body_poses(rng: np.random.Generator, n_rows: int, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Smooth NED positions (G, 3) and FRD body->world quaternions (G, 4): a slow drift with sway."""
    t = np.arange(n_rows) * dt_s
    v = rng.uniform(-1.0, 1.0, size=3) * np.array([1.0, 0.6, 0.3])  # m/s, mostly forward/backward
    amp = rng.uniform(0.05, 0.3, size=3)
    freq = rng.uniform(0.2, 0.8, size=3)
    pos = t[:, None] * v + amp * np.sin(2 * np.pi * freq * t[:, None])
    rpy_amp = rng.uniform(0.02, 0.12, size=3)  # rad
    rpy_freq = rng.uniform(0.2, 0.7, size=3)
    rpy = rpy_amp * np.sin(2 * np.pi * rpy_freq * t[:, None] + rng.uniform(0, 2 * np.pi, 3))
    R = geo.rot_z(rpy[:, 2]) @ geo.rot_y(rpy[:, 1]) @ geo.rot_x(rpy[:, 0])  # yaw-pitch-roll, NED/FRD
    return pos, geo.rotmat_to_quat(R)


def _render(texture: np.ndarray, T_w_cam: np.ndarray, K: np.ndarray, size_px: int, wall_m: float,
            metres_per_texel: float) -> np.ndarray:
    """Image of the plane z = wall_m (first-camera frame), texture centred on the optical axis."""
    R, t = T_w_cam[:3, :3], T_w_cam[:3, 3]
    # texel (a, b, 1) -> plane point (u, v, wall) -> camera: R^T (P - t)
    half = texture.shape[0] / 2.0
    S = np.array([[metres_per_texel, 0.0, -half * metres_per_texel],
                  [0.0, metres_per_texel, -half * metres_per_texel],
                  [0.0, 0.0, 1.0]])
    M = np.column_stack([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], np.array([0.0, 0.0, wall_m]) - t])
    H = K @ R.T @ M @ S
    return cv2.warpPerspective(texture, H / H[2, 2], (size_px, size_px), flags=cv2.INTER_LINEAR,
                               borderMode=cv2.BORDER_REFLECT)


def write_textured_plane_climate(climate_dir, num_trajectories: int = 2, num_frames: int = 24, size_px: int = 64,
                                 seed: int = 0, first_number: int = 0) -> Path:
    """Write ``num_trajectories`` short flights as a Mid-Air climate folder; returns the folder.

    Trajectories are numbered ``first_number ..``; frames are ``size_px`` square JPEGs with a
    90 degree field of view (Mid-Air's camera). Ground truth is 100 Hz with
    ``G = 4 (F - 1) + 1`` rows, derivatives by finite differences, IMU noise-free.
    """
    climate_dir = Path(climate_dir)
    rng = np.random.default_rng(seed)
    texture = _texture(rng)
    K = geo.intrinsics_from_fov(size_px, size_px, 90.0)
    dt = 1.0 / midair.GT_RATE_HZ
    for k in range(num_trajectories):
        name = midair.trajectory_name(first_number + k)
        g = midair.GT_ROWS_PER_FRAME * (num_frames - 1) + 1
        pos, quat = _body_poses(rng, g, dt)
        T_ned_body = geo.se3_from_quat_pos(quat, pos)
        T_body_cam = geo.se3_from_rt(geo.R_BODY_CAM, np.zeros(3))
        T_kitti = geo.midair_to_kitti_poses(T_ned_body[:: midair.GT_ROWS_PER_FRAME], T_body_cam)
        paths = []
        for j in range(num_frames):
            rel = midair.image_relpath("color_left", name, j)
            img = _render(texture, T_kitti[j], K, size_px, wall_m=4.0, metres_per_texel=12.0 / texture.shape[0])
            write_color_jpeg(climate_dir / rel, img)
            paths.append(rel)
        vel = np.gradient(pos, dt, axis=0)
        acc = np.gradient(vel, dt, axis=0)
        R = geo.quat_to_rotmat(quat)
        dR = np.concatenate([R[1:] @ np.swapaxes(R[:-1], 1, 2), (R[-1] @ R[-2].T)[None]])
        omega_world = geo.so3_log(dR) / dt
        acc_body = np.einsum("nji,nj->ni", R, acc - GRAVITY_NED)
        n_gps = int(np.floor((g - 1) * dt)) + 1
        gps_rows = np.arange(n_gps) * int(midair.GT_RATE_HZ)
        rec = midair.TrajectoryRecord(
            position=pos, velocity=vel, acceleration=acc, attitude_wxyz=quat, angular_velocity_world=omega_world,
            imu=midair.ImuRecord(acc_body, omega_world, np.zeros((1, 3)), np.zeros((1, 3))),
            gps=midair.GpsRecord(pos[gps_rows], vel[gps_rows], *(np.ones((n_gps, 1)) for _ in range(4)),
                                 np.full((n_gps, 1), 10, dtype=np.int32)),
            camera_paths={"color_left": paths},
        )
        midair.write_trajectory(climate_dir, name, rec, overwrite=True)
    return climate_dir
