"""Geometric paths through waypoints, and when a drone flies along them (numpy only).

:class:`CornerPath` joins waypoints by straight legs and rounds every turn with the circle arc
tangent to both legs (the way a pilot, or PX4's mission mode with an acceptance radius, cuts a
corner instead of stopping on it). The tangent points lie ``r = min(0.45 L_in, 0.45 L_out,
max(1 m, v^2 / a))`` from the waypoint, so the arc has radius ``r / tan(turn / 2)`` and passes
``r (1 / sin(turn / 2) - 1 / tan(turn / 2))`` from the waypoint (0.41 r for 90 deg). Waypoints
where the path turns by less than ~6 deg are passed exactly; reversals (more than 170 deg) are
flown as stop-and-turn.

:func:`time_along` gives the time law: speed limited by each leg's speed, by ``sqrt(k_lat a R)``
on arcs of radius R (lateral acceleration), by ``k_tan a`` forward and backward (tangential
acceleration), zero at the ends and at reversals. Frames: whatever the points are in (the
planner uses the z-up world); metres, seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Turns below this angle (rad, ~6 deg) are not rounded.
MIN_TURN_RAD = 0.1
#: Turns above this angle (rad, ~170 deg) stop at the waypoint.
MAX_TURN_RAD = math.radians(170.0)


@dataclass(frozen=True)
class _Piece:
    """A straight line (``radius == 0``) or a circle arc, ``length`` metres long."""

    start: np.ndarray
    direction: np.ndarray  # unit tangent at the start
    length: float
    speed_mps: float  # speed limit from the legs (arcs: the slower leg)
    leg: int  # leg index (arcs: the leg they start on)
    centre: np.ndarray | None = None
    radius: float = 0.0
    u0: np.ndarray | None = None  # unit vector centre -> start (arcs)

    def at(self, s: np.ndarray) -> np.ndarray:
        """Points (N, 3) at arc lengths s (N,) from the piece's start."""
        s = np.asarray(s, float)[:, None]
        if self.radius == 0.0:
            return self.start + s * self.direction
        a = s / self.radius
        return self.centre + self.radius * (np.cos(a) * self.u0 + np.sin(a) * self.direction)


class CornerPath:
    """Straight legs between waypoints, turns rounded by tangent arcs (see module docstring).

    Args:
        points: (K, 3) waypoints, K >= 2, consecutive ones distinct.
        speeds_mps: (K-1,) speed of each leg (leg k goes from waypoint k to k+1).
        max_accel_mps2: the acceleration the corner radii are sized for.

    Attributes:
        length_m: total length; waypoint_s_m: (K,) arc length where the path passes closest to
        each waypoint; pieces: the lines and arcs in order.
    """

    def __init__(self, points, speeds_mps, max_accel_mps2: float):
        p = np.asarray(points, float)
        speeds = np.asarray(speeds_mps, float)
        legs = np.diff(p, axis=0)
        lengths = np.linalg.norm(legs, axis=1)
        units = legs / lengths[:, None]
        n = len(p)
        trim = np.zeros(n)  # tangent-point distance at each waypoint
        turn = np.zeros(n)
        self.stops = np.zeros(n, dtype=bool)  # waypoints the drone stops at
        self.stops[0] = self.stops[-1] = True
        for k in range(1, n - 1):
            turn[k] = math.acos(float(np.clip(units[k - 1] @ units[k], -1.0, 1.0)))
            if turn[k] > MAX_TURN_RAD:
                self.stops[k] = True
            elif turn[k] > MIN_TURN_RAD:
                v = min(speeds[k - 1], speeds[k])
                trim[k] = min(0.45 * lengths[k - 1], 0.45 * lengths[k], max(1.0, v * v / max_accel_mps2))
        self.pieces: list[_Piece] = []
        waypoint_s = [0.0]
        s = 0.0
        for k in range(n - 1):
            start = p[k] + units[k] * trim[k]
            line = lengths[k] - trim[k] - trim[k + 1]
            self.pieces.append(_Piece(start, units[k], line, speeds[k], k))
            s += line
            if trim[k + 1] > 0.0:  # round the corner at waypoint k + 1
                d_in, d_out = units[k], units[k + 1]
                radius = trim[k + 1] / math.tan(turn[k + 1] / 2)
                inward = (d_out - d_in) / np.linalg.norm(d_out - d_in)
                centre = p[k + 1] + inward * trim[k + 1] / math.sin(turn[k + 1] / 2)
                g1 = p[k + 1] - d_in * trim[k + 1]
                arc = radius * turn[k + 1]
                self.pieces.append(_Piece(g1, d_in, arc, min(speeds[k], speeds[k + 1]), k, centre, radius,
                                          (g1 - centre) / radius))
                waypoint_s.append(s + arc / 2)
                s += arc
            else:
                waypoint_s.append(s)
        self.length_m = s
        self.waypoint_s_m = np.array(waypoint_s)

    def at(self, s_m) -> np.ndarray:
        """Points (N, 3) at arc lengths (N,) along the path (clamped to [0, length])."""
        s = np.clip(np.asarray(s_m, float), 0.0, self.length_m)
        out = np.empty((s.size, 3))
        starts = np.cumsum([0.0] + [pc.length for pc in self.pieces])
        idx = np.clip(np.searchsorted(starts, s, side="right") - 1, 0, len(self.pieces) - 1)
        for i, pc in enumerate(self.pieces):
            sel = idx == i
            if np.any(sel):
                out[sel] = pc.at(s[sel] - starts[i])
        return out

    def speed_limits(self, s_m: np.ndarray, lateral_mps2: float) -> np.ndarray:
        """Speed limit (N,) at arc lengths: leg speeds, arcs at ``sqrt(lateral * R)``, 0 at stops."""
        s = np.asarray(s_m, float)
        starts = np.cumsum([0.0] + [pc.length for pc in self.pieces])
        idx = np.clip(np.searchsorted(starts, s, side="right") - 1, 0, len(self.pieces) - 1)
        limit = np.empty(s.size)
        for i, pc in enumerate(self.pieces):
            v = pc.speed_mps if pc.radius == 0.0 else min(pc.speed_mps, math.sqrt(lateral_mps2 * pc.radius))
            limit[idx == i] = v
        for s_stop in self.waypoint_s_m[self.stops]:
            limit[np.argmin(np.abs(s - s_stop))] = 0.0
        return limit


def time_along(path: CornerPath, lateral_mps2: float, tangential_mps2: float,
               ds_m: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Time law of a path: (arc lengths (N,), times (N,)) at ``ds_m`` spacing.

    The speed is the largest that respects :meth:`CornerPath.speed_limits` and reaches and
    leaves every limit with at most ``tangential_mps2`` (``v^2 <= v_lim^2 + 2 a ds`` in a forward
    and a backward pass), starting and ending at rest.
    """
    n = max(3, int(math.ceil(path.length_m / ds_m)) + 1)
    s = np.linspace(0.0, path.length_m, n)
    step = s[1] - s[0]
    v = path.speed_limits(s, lateral_mps2)
    v[0] = v[-1] = 0.0
    for i in range(1, n):
        v[i] = min(v[i], math.sqrt(v[i - 1] ** 2 + 2 * tangential_mps2 * step))
    for i in range(n - 2, -1, -1):
        v[i] = min(v[i], math.sqrt(v[i + 1] ** 2 + 2 * tangential_mps2 * step))
    # trapezoidal rule on 1/v; a zero-speed sample sits next to a non-zero one (the passes above
    # put at least sqrt(2 a ds) beside it), which gives it the time of a uniform acceleration
    dt = step / (0.5 * (v[1:] + v[:-1]))
    return s, np.concatenate([[0.0], np.cumsum(dt)])
