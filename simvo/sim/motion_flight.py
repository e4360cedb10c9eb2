"""Plan a :class:`~simvo.sim.flight_spec.MotionFlight`: low, collision-free chains of motion primitives.

Closed-loop missions start from rest, hover, climb, descend, turn in place and fly legs at any speed
up to their limits; the CI training flights only cruise forward high above the scene. This flight
kind produces the missions' motions, low among the obstacles, for training data:

1. **Start**: a point drawn uniformly inside the bounds shrunk by ``boundary_margin_m``, at a height
   above ground drawn from ``altitude_agl_m``, with ``clearance_m`` from every scene geom (redrawn
   until it has), and a heading drawn uniformly; at rest.
2. **Primitives**, drawn with ``primitive_weights`` until the flight's time is used up, each from
   rest to rest (so every one is a stop and go):

   * ``hover``: hold the pose for a time drawn from ``hover_s``;
   * ``yaw``: turn in place by an angle drawn from ``yaw_angle_deg`` (either sense) at a peak rate
     drawn from ``yaw_rate_deg_s``;
   * ``climb`` / ``descend``: straight up / down to a height drawn from the rest of the altitude
     range (at least 1 m away) at a peak rate drawn from ``climb_rate_mps``;
   * ``forward`` / ``backward`` / ``sideways`` (left or right): a horizontal leg along / against /
     across the heading, of a length drawn from ``leg_m``, at a peak speed drawn from ``speed_mps``,
     the heading held;
   * ``turn``: a forward leg along which the heading turns by an angle drawn from ``turn_angle_deg``
     (either sense): rotation and translation at once.

   Each motion follows a trapezoidal speed profile (``max_accel_mps2``, ``max_yaw_accel_deg_s2``);
   a leg too short for its peak speed becomes a triangle. A candidate whose straight path (sampled
   every 0.25 m) leaves the shrunk bounds or the altitude range, or comes within ``clearance_m`` of
   a scene geom, is halved once and otherwise redrawn (up to 30 draws, then a hover); one that does
   not fit in the remaining time is redrawn, and the rest of the time is hovered.
3. The dense samples (every 0.05 s) are jerk-limited and splined like the other flights
   (:func:`simvo.sim.planner.smoothed_spline`, Gaussian 0.2 s, knots every 0.2 s) and the heading
   is smoothed the same way, so peaks stay at or under the drawn limits.

The reference records what it flies in ``reference.primitives``: a list of ``(name, start_s,
end_s)`` on the reference's clock. Frames: MuJoCo z-up world (x north, y west, z up); heading
about z-up, 0 = north, counter-clockwise; sideways left = +90 deg. numpy/scipy only; the
clearance query is passed in (:class:`simvo.sim.clearance.SceneClearance`).
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np
from scipy.ndimage import gaussian_filter1d

from simvo.errors import ConfigError
from simvo.sim.flight_spec import MOTION_PRIMITIVES, MotionFlight

DT_S = 0.05
KNOT_DT_S = 0.2
#: Path sampling of the clearance check (m).
CHECK_STEP_M = 0.25
MAX_DRAWS = 30
MAX_START_DRAWS = 500


def trapezoid_profile(distance: float, peak_rate: float, accel: float, dt_s: float = DT_S) -> np.ndarray:
    """Progress (K,) from 0 to ``distance`` of a rest-to-rest trapezoidal profile sampled every ``dt_s``.

    Rate ramps at ``accel`` to ``peak_rate`` (or, for a short move, to ``sqrt(accel distance)``),
    cruises, and ramps down; the first sample is 0, the last ``distance``, none repeats the start.
    """
    d = abs(float(distance))
    if d == 0.0:
        return np.zeros(1)
    v = min(float(peak_rate), math.sqrt(accel * d))
    t_acc = v / accel
    t_cruise = (d - v * t_acc) / v
    total = 2 * t_acc + t_cruise
    n = max(2, int(math.ceil(total / dt_s)) + 1)
    t = np.linspace(0.0, total, n)
    s = np.where(t < t_acc, 0.5 * accel * t ** 2,
                 np.where(t < t_acc + t_cruise, 0.5 * accel * t_acc ** 2 + v * (t - t_acc),
                          d - 0.5 * accel * np.clip(total - t, 0.0, None) ** 2))
    s[-1] = d
    return math.copysign(1.0, distance) * s


class _Planner:
    def __init__(self, spec: MotionFlight, scene, clearance: Callable, rng: np.random.Generator):
        self.spec, self.scene, self.clearance, self.rng = spec, scene, clearance, rng
        m = spec.boundary_margin_m
        self.bmin = np.asarray(scene.bounds.min_xyz, float)[:2] + m
        self.bmax = np.asarray(scene.bounds.max_xyz, float)[:2] - m
        if np.any(self.bmin >= self.bmax):
            raise ConfigError(f"flight {spec.name!r}: boundary_margin_m {m:g} leaves no room in the scene")
        names = [p for p, w in spec.primitive_weights if w > 0]
        w = np.array([w for _, w in spec.primitive_weights if w > 0], float)
        self.names, self.probs = names, w / w.sum()

    def agl(self, p: np.ndarray) -> np.ndarray:
        return p[..., 2] - self.scene.ground_height_m(p[..., 0], p[..., 1])

    def path_ok(self, points: np.ndarray) -> bool:
        lo, hi = self.spec.altitude_agl_range_m
        agl = self.agl(points)
        xy = points[:, :2]
        if np.any(xy < self.bmin) or np.any(xy > self.bmax) or np.any(agl < lo - 1e-9) or np.any(agl > hi + 1e-9):
            return False
        return bool(np.all(self.clearance(points) >= self.spec.clearance_m))

    def start(self) -> tuple[np.ndarray, float]:
        lo, hi = self.spec.altitude_agl_range_m
        for _ in range(MAX_START_DRAWS):
            xy = self.rng.uniform(self.bmin, self.bmax)
            z = float(self.scene.ground_height_m(xy[0], xy[1])) + self.rng.uniform(lo, hi)
            p = np.array([xy[0], xy[1], z])
            if self.path_ok(p[None]):
                return p, float(self.rng.uniform(-math.pi, math.pi))
        raise ConfigError(f"flight {self.spec.name!r}: found no start with {self.spec.clearance_m:g} m of clearance "
                          f"in {MAX_START_DRAWS} draws")

    def line(self, p: np.ndarray, delta: np.ndarray) -> np.ndarray:
        n = max(2, int(math.ceil(np.linalg.norm(delta) / CHECK_STEP_M)) + 1)
        return p + np.linspace(0.0, 1.0, n)[:, None] * delta

    def candidate(self, name: str, p: np.ndarray, yaw: float):
        """(positions (K, 3), yaws (K,)) of one primitive from rest at (p, yaw), or None if it does not fit."""
        s, rng = self.spec, self.rng
        if name == "hover":
            k = max(2, int(round(rng.uniform(*s.hover_range_s) / DT_S)) + 1)
            return np.repeat(p[None], k, axis=0), np.full(k, yaw)
        if name == "yaw":
            angle = rng.uniform(*s.yaw_angle_range_rad) * rng.choice([-1.0, 1.0])
            prog = trapezoid_profile(angle, rng.uniform(*s.yaw_rate_range_rad_s), s.max_yaw_accel_rad_s2)
            return np.repeat(p[None], len(prog), axis=0), yaw + prog
        if name in ("climb", "descend"):
            lo, hi = s.altitude_agl_range_m
            agl = float(self.agl(p))
            lo_t, hi_t = (agl + 1.0, hi) if name == "climb" else (lo, agl - 1.0)
            if lo_t > hi_t:
                return None
            dz = rng.uniform(lo_t, hi_t) - agl
            rate = rng.uniform(*s.climb_rate_range_mps)
            return self.leg(p, yaw, np.array([0.0, 0.0, dz]), rate, 0.0)
        length = rng.uniform(*s.leg_length_range_m)
        speed = rng.uniform(*s.speed_range_mps)
        offset = {"forward": 0.0, "turn": 0.0, "backward": math.pi,
                  "sideways": math.pi / 2 * rng.choice([-1.0, 1.0])}[name]
        turn = rng.uniform(*s.turn_angle_range_rad) * rng.choice([-1.0, 1.0]) if name == "turn" else 0.0
        heading = yaw + offset
        delta = length * np.array([math.cos(heading), math.sin(heading), 0.0])
        return self.leg(p, yaw, delta, speed, turn)

    def leg(self, p, yaw, delta, speed, turn):
        for frac in (1.0, 0.5):  # the leg, else half of it
            d = frac * delta
            if not self.path_ok(self.line(p, d)):
                continue
            dist = float(np.linalg.norm(d))
            if turn:  # the heading turns with progress: keep its rate within the yaw limit
                speed = min(speed, self.spec.yaw_rate_range_rad_s[1] * dist / abs(frac * turn))
            prog = trapezoid_profile(dist, speed, self.spec.max_accel_mps2) / dist
            return p + prog[:, None] * d, yaw + frac * turn * prog
        return None

    def plan(self, duration_s: float):
        p, yaw = self.start()
        pos, yaws, prims = [p[None]], [np.array([yaw])], []
        t = 0.0
        while duration_s - t > DT_S:
            left = duration_s - t
            got = None
            for _ in range(MAX_DRAWS):
                name = str(self.rng.choice(self.names, p=self.probs))
                cand = self.candidate(name, p, yaw)
                if cand is not None and (len(cand[0]) - 1) * DT_S <= left:
                    got = name, cand
                    break
            if got is None:  # nothing fits: hover out the time left (or until the next try)
                k = max(1, int(round(min(left, 1.0) / DT_S)))
                got = "hover", (np.repeat(p[None], k + 1, axis=0), np.full(k + 1, yaw))
            name, (ps, ys) = got
            dt = (len(ps) - 1) * DT_S
            prims.append((name, t, t + dt))
            pos.append(ps[1:])
            yaws.append(ys[1:])
            p, yaw, t = ps[-1].copy(), float(ys[-1]), t + dt
        return np.concatenate(pos), np.concatenate(yaws), prims


def plan_motion_flight(spec: MotionFlight, scene, clearance: Callable, seed: int, duration_s: float | None = None):
    """Plan a motion flight (module docstring).

    Args:
        spec: the flight.
        scene: spawn, bounds and ground height (``simvo.sim.planner.Terrain``).
        clearance: ``points (N, 3) -> (N,)`` metres from the drone to the nearest scene geom.
        seed: seeds the one ``numpy.random.Generator`` of every draw.
        duration_s: motion time to fill (default ``spec.duration_s``; the smoothing adds rest at both ends).

    Returns:
        The :class:`simvo.sim.planner.Reference`, with ``primitives`` [(name, start_s, end_s)].
    """
    from simvo.sim.planner import SMOOTHING_S, Reference, _padding_steps, smoothed_spline

    unknown = [p for p, _ in spec.primitive_weights if p not in MOTION_PRIMITIVES]
    if unknown:
        raise ConfigError(f"flight {spec.name!r}: unknown primitive(s) {', '.join(unknown)}")
    planner = _Planner(spec, scene, clearance, np.random.default_rng(seed))
    positions, yaws, prims = planner.plan(spec.duration_s if duration_s is None else duration_s)
    times = np.arange(len(positions)) * DT_S
    curve, knot_t, knots, shift = smoothed_spline(times, positions, KNOT_DT_S)
    pad = _padding_steps(SMOOTHING_S, DT_S)
    yaw_pad = gaussian_filter1d(np.pad(yaws, (pad, pad), mode="edge"), SMOOTHING_S / DT_S, mode="nearest")
    yaw_t = np.arange(len(yaw_pad)) * DT_S
    yaw_t[-1] = knot_t[-1]
    ref = Reference(curve, knot_t, knots, yaw_t, yaw_pad, name=spec.name)
    ref.primitives = [(n, a + shift, b + shift) for n, a, b in prims]
    return ref
