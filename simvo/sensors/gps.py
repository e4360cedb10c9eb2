"""A 1 Hz GPS receiver model in Mid-Air's layout (numpy; returns the Mid-Air GpsRecord).

The real file's GPS rows sit at t = 0, 1, 2, ... s (ground-truth rows 0, 100, 200, ...). Its
position is the local NED position plus a bias of metres (largest vertically) and slowly
varying error; its velocity is accurate to about a millimetre per second; rows with fewer than
four visible satellites are NaN (no fix) in position, velocity and DOPs, as on the real file.

Our model (parameters stated, not fitted to any file):

* constant bias per file ~ N(0, diag(1.5, 1.5, 5.0)^2) m;
* first-order Gauss-Markov error, time constant 30 s, stationary std (0.7, 0.7, 2.0) m,
  scaled by HDOP/2 and VDOP/2;
* velocity white noise std (5e-4, 5e-4, 1e-3) m/s;
* satellites: an integer walk in [3, 12] (+-1 with probability 0.15 each per second);
* DOPs: per-file geometry factors times sqrt(8 / satellites), PDOP = hypot(HDOP, VDOP),
  GDOP = hypot(PDOP, TDOP) with TDOP = 0.6 PDOP.
"""

from __future__ import annotations

import numpy as np

from simvo.io.midair import GpsRecord

GPS_RATE_HZ = 1.0
MIN_SATELLITES_FOR_FIX = 4


def gps_rows(num_gt_rows: int, gt_rate_hz: float) -> np.ndarray:
    """Ground-truth row indices of the GPS samples (one per second, from row 0)."""
    step = int(round(gt_rate_hz / GPS_RATE_HZ))
    return np.arange(0, num_gt_rows, step)


def simulate_gps(position_ned: np.ndarray, velocity_ned: np.ndarray, gt_rate_hz: float,
                 rng: np.random.Generator) -> GpsRecord:
    """GPS readings at 1 Hz for ground truth (G, 3) sampled at ``gt_rate_hz``, as the Mid-Air record."""
    rows = gps_rows(len(position_ned), gt_rate_hz)
    n = len(rows)
    sats = np.empty(n, dtype=np.int32)
    sats[0] = rng.integers(6, 11)
    for k in range(1, n):
        step = rng.choice([-1, 0, 1], p=[0.15, 0.7, 0.15])
        sats[k] = np.clip(sats[k - 1] + step, 3, 12)
    h0, v0 = rng.uniform(1.2, 2.6), rng.uniform(1.0, 2.5)
    hdop = h0 * np.sqrt(8.0 / sats)
    vdop = v0 * np.sqrt(8.0 / sats)
    pdop = np.hypot(hdop, vdop)
    gdop = np.hypot(pdop, 0.6 * pdop)

    bias = rng.normal(0.0, [1.5, 1.5, 5.0])
    sigma = np.array([0.7, 0.7, 2.0])
    tau_s = 30.0
    a = np.exp(-1.0 / (GPS_RATE_HZ * tau_s))
    err = np.empty((n, 3))
    err[0] = rng.normal(0.0, sigma)
    for k in range(1, n):
        err[k] = a * err[k - 1] + np.sqrt(1 - a * a) * rng.normal(0.0, sigma)
    scale = np.column_stack([hdop / 2, hdop / 2, vdop / 2])
    pos = position_ned[rows] + bias + err * scale
    vel = velocity_ned[rows] + rng.normal(0.0, [5e-4, 5e-4, 1e-3], size=(n, 3))

    no_fix = sats < MIN_SATELLITES_FOR_FIX
    col = lambda x: np.where(no_fix, np.nan, x).reshape(-1, 1)  # noqa: E731
    pos[no_fix] = np.nan
    vel[no_fix] = np.nan
    return GpsRecord(pos, vel, col(gdop), col(hdop), col(pdop), col(vdop), sats.reshape(-1, 1))
