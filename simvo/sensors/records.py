"""Mid-Air records of a flight (numpy only): its ground truth, IMU and GPS, and the trajectory record.

What ``simvo generate`` and the env's closed-loop recordings write for one flight sampled at
100 Hz in MuJoCo frames (:mod:`simvo.sensors.groundtruth`, :mod:`~simvo.sensors.imu`,
:mod:`~simvo.sensors.gps`), assembled into a :class:`simvo.io.midair.TrajectoryRecord`.

The IMU of a generated flight is :func:`simvo.sensors.imu.simulate_imu` at 100 Hz; a closed-loop
recording holds the readings the drone flew on (:func:`imu_record_from_readings`).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from simvo.rates import MIDAIR_CAMERA_RATE_HZ as CAMERA_RATE_HZ
from simvo.rates import MIDAIR_GT_RATE_HZ as GT_RATE_HZ

#: FLU body axes -> Mid-Air's FRD body axes (y and z flip).
_FLU_TO_FRD = np.diag([1.0, -1.0, -1.0])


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


def imu_record_from_readings(times_s: np.ndarray, specific_force_flu_mps2: np.ndarray, gyro_flu_rad_s: np.ndarray,
                             init_bias_acc_flu: np.ndarray, init_bias_gyr_flu: np.ndarray, gt, num_rows: int):
    """The IMU the drone flew on, as Mid-Air's 100 Hz IMU rows (a :class:`simvo.io.midair.ImuRecord`).

    Row r (t = r / 100 s) holds the **latest reading at or before t**: the reading the flight
    software held at that instant (sample-and-hold, no filtering: each row is one reading the
    estimators used; at a control rate above 100 Hz the rows skip the readings in between, so
    their white noise is that of one control-rate reading, ``sqrt(control_rate / 100)`` times
    the 100 Hz model's std, see :class:`simvo.sensors.imu.Imu`).
    Axes as on the real file: accelerometer in the FRD body (FLU with y, z flipped); gyroscope
    rotated into Mid-Air's world axes with the row's true attitude (``R_world_body @ reading``).
    ``init_bias_est``: the IMU's initial biases in the same axes (the gyroscope's at row 0).

    Args:
        times_s: (N,) reading times, s from the episode start, non-decreasing (a repeated time:
            the last reading counts).
        specific_force_flu_mps2, gyro_flu_rad_s: (N, 3) the readings, FLU body.
        init_bias_acc_flu, init_bias_gyr_flu: (3,) the IMU's biases at its first reading.
        gt: the :class:`~simvo.sensors.groundtruth.MidAirGroundTruth` of the same flight (>= num_rows rows).
        num_rows: G, the rows to write.

    Raises:
        FormatError: no reading at or before row 0, or readings out of time order.
    """
    from simvo.errors import FormatError
    from simvo.io import midair

    t = np.asarray(times_s, float)
    if t.ndim != 1 or not len(t) or np.any(np.diff(t) < 0):
        raise FormatError("IMU log: need readings in time order")
    rows_t = np.arange(num_rows) / GT_RATE_HZ
    idx = np.searchsorted(t, rows_t + 1e-9, side="right") - 1
    if idx[0] < 0:
        raise FormatError(f"IMU log: the first reading is at t = {t[0]:.4f} s, after the first ground-truth row")
    acc = np.asarray(specific_force_flu_mps2, float)[idx] @ _FLU_TO_FRD
    R = gt.rotmats[:num_rows]
    gyr = np.einsum("nij,nj->ni", R, np.asarray(gyro_flu_rad_s, float)[idx] @ _FLU_TO_FRD)
    return midair.ImuRecord(acc, gyr, (_FLU_TO_FRD @ np.asarray(init_bias_acc_flu, float)).reshape(1, 3),
                            (R[0] @ _FLU_TO_FRD @ np.asarray(init_bias_gyr_flu, float)).reshape(1, 3))


def recording_sensors(positions_zup: np.ndarray, quats_zup_flu_wxyz: np.ndarray, imu, seed: int):
    """Ground truth, the IMU record of the readings ``imu`` logged, and GPS of a closed-loop recording.

    Args:
        positions_zup, quats_zup_flu_wxyz: (G, 3), (G, 4) the true state at 100 Hz from t = 0.
        imu: the :class:`simvo.sensors.imu.OnboardImu` the drone flew on (its ``log``).
        seed: the GPS noise seed.
    """
    from simvo.sensors import groundtruth, gps

    gt = groundtruth.midair_groundtruth(positions_zup, quats_zup_flu_wxyz, GT_RATE_HZ)
    if not imu.log:
        from simvo.errors import FormatError

        raise FormatError("the IMU logged no readings (OnboardImu.sample with time_s)")
    t = np.array([r[0] for r in imu.log])
    f = np.array([r[1] for r in imu.log])
    w = np.array([r[2] for r in imu.log])
    imu_r = imu_record_from_readings(t, f, w, imu.acc_init_bias, imu.gyr_init_bias, gt, len(gt.position_ned))
    gps_r = gps.simulate_gps(gt.position_ned, gt.velocity_ned, GT_RATE_HZ, np.random.default_rng([seed, 7]))
    return gt, imu_r, gps_r


def _imu_record(imu_r):
    from simvo.io import midair

    if isinstance(imu_r, midair.ImuRecord):
        return imu_r
    return midair.ImuRecord(imu_r.accelerometer, imu_r.gyroscope, imu_r.acc_init_bias_est, imu_r.gyr_init_bias_est)


def build_trajectory_record(gt, imu_r, gps_r, *, name: str, views: Sequence[str] = (), n_frames: int,
                            local_positions: dict[str, np.ndarray], camera_rate_hz: float = CAMERA_RATE_HZ):
    """The :class:`~simvo.io.midair.TrajectoryRecord` of ``n_frames`` camera frames at ``camera_rate_hz``
    (G = k (F - 1) + 1 ground-truth rows, k = 100 Hz / camera rate: 4 at Mid-Air's 25 Hz).

    ``camera_data`` lists all 8 Mid-Air views, as the real file does whichever images are present
    (a public loader indexes e.g. ``camera_data/color_right``); which were rendered is the dataset's
    settings record (``views``). ``views`` is accepted for the callers' symmetry and checked only.
    ``imu_r``: :class:`simvo.sensors.imu.ImuReadings` or a :class:`simvo.io.midair.ImuRecord`.
    """
    from simvo.io import midair

    bad = [v for v in views if v not in midair.VIEW_EXTENSIONS]
    if bad:
        raise ValueError(f"unknown view(s) {bad}")
    g_rows = midair.gt_rows_per_frame(camera_rate_hz) * (n_frames - 1) + 1
    imu = _imu_record(imu_r)
    return midair.TrajectoryRecord(
        position=gt.position_ned[:g_rows], velocity=gt.velocity_ned[:g_rows],
        acceleration=gt.acceleration_ned[:g_rows], attitude_wxyz=gt.attitude_wxyz[:g_rows],
        angular_velocity_world=gt.angular_velocity_world[:g_rows],
        imu=midair.ImuRecord(imu.accelerometer[:g_rows], imu.gyroscope[:g_rows],
                             imu.accelerometer_init_bias_est, imu.gyroscope_init_bias_est),
        gps=gps_r,
        camera_paths={v: [midair.image_relpath(v, name, i) for i in range(n_frames)] for v in midair.VIEW_EXTENSIONS},
        camera_local_positions={v: local_positions.get(v if v.startswith("color") else "color_left", np.zeros(3))
                                for v in midair.VIEW_EXTENSIONS},
        camera_rate_hz=float(camera_rate_hz),
    )
