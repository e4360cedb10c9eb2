"""Mid-Air records of a flight (numpy only): its ground truth, IMU and GPS, and the trajectory record.

What ``simvo generate`` and the env's closed-loop recordings write for one flight sampled at
100 Hz in MuJoCo frames (:mod:`simvo.sensors.groundtruth`, :mod:`~simvo.sensors.imu`,
:mod:`~simvo.sensors.gps`), assembled into a :class:`simvo.io.midair.TrajectoryRecord`.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from simvo.rates import MIDAIR_CAMERA_RATE_HZ as CAMERA_RATE_HZ
from simvo.rates import MIDAIR_GT_RATE_HZ as GT_RATE_HZ


def sensors_for_flight(positions_zup: np.ndarray, quats_zup_flu_wxyz: np.ndarray, seed: int):
    """Mid-Air ground truth, IMU and GPS of a flight sampled at 100 Hz in MuJoCo frames.

    The sensor noise is drawn from ``seed`` alone, so every climate of a flight (and every
    re-run) gets the same IMU and GPS records.
    """
    from simvo.sensors import groundtruth, gps, imu

    gt = groundtruth.midair_groundtruth(positions_zup, quats_zup_flu_wxyz, GT_RATE_HZ)
    rng = np.random.default_rng([seed, 7])
    imu_r = imu.simulate_imu(gt.rotmats, gt.acceleration_ned, gt.angular_velocity_world,
                             imu.ImuNoiseModel.sample(rng), rng)
    gps_r = gps.simulate_gps(gt.position_ned, gt.velocity_ned, GT_RATE_HZ, rng)
    return gt, imu_r, gps_r


def build_trajectory_record(gt, imu_r, gps_r, *, name: str, views: Sequence[str], n_frames: int,
                            local_positions: dict[str, np.ndarray], camera_rate_hz: float = CAMERA_RATE_HZ):
    """The :class:`~simvo.io.midair.TrajectoryRecord` of ``n_frames`` camera frames at ``camera_rate_hz``
    (G = k (F - 1) + 1 ground-truth rows, k = 100 Hz / camera rate: 4 at Mid-Air's 25 Hz)."""
    from simvo.io import midair

    g_rows = midair.gt_rows_per_frame(camera_rate_hz) * (n_frames - 1) + 1
    return midair.TrajectoryRecord(
        position=gt.position_ned[:g_rows], velocity=gt.velocity_ned[:g_rows],
        acceleration=gt.acceleration_ned[:g_rows], attitude_wxyz=gt.attitude_wxyz[:g_rows],
        angular_velocity_world=gt.angular_velocity_world[:g_rows],
        imu=midair.ImuRecord(imu_r.accelerometer[:g_rows], imu_r.gyroscope[:g_rows],
                             imu_r.acc_init_bias_est, imu_r.gyr_init_bias_est),
        gps=gps_r,
        camera_paths={v: [midair.image_relpath(v, name, i) for i in range(n_frames)] for v in views},
        camera_local_positions={v: local_positions.get(v if v.startswith("color") else "color_left", np.zeros(3))
                                for v in views},
        camera_rate_hz=float(camera_rate_hz),
    )
