"""Turn a flight spec into a smooth reference the controller tracks: :func:`plan_reference`.

Waypoint flights: the waypoints are joined by straight legs whose turns are rounded by circle
arcs tangent to both legs (:class:`simvo.sim.paths.CornerPath`: a turning waypoint is passed at
a small distance, 0.41 r for 90 deg, instead of with a stop or an overshoot into the street);
the time law flies each leg at its speed, arcs at 80 % of ``max_accel_mps2`` of lateral
acceleration and speeds up and slows down at 75 % of it, from rest to rest
(:func:`simvo.sim.paths.time_along`). That law is sampled every 0.02 s, smoothed with a Gaussian
of 0.2 s (jerk limit, :func:`smoothed_spline`), and a quintic interpolating spline with zero end
velocity and acceleration goes through samples every 0.2 s: the minimum-jerk interpolant of
those knots (C4). If its peak acceleration still exceeds
``max_accel_mps2`` the two fractions are lowered and the law recomputed. ``altitude: agl`` adds
the ground height under the path, taken over 10 m and smoothed over 12 m.

Motion flights (low chains of hovers, yaws, climbs and legs among the obstacles):
:mod:`simvo.sim.motion_flight`, with the scene's clearance query (:mod:`simvo.sim.clearance`, which
imports mujoco: loaded only when such a flight is planned).

Random exploration: :func:`random_explore_path` draws the motion every 0.05 s (a kinematic
unicycle with speed, turn-rate and altitude manoeuvres); it is smoothed the same way and splined
with knots every ``waypoint_interval_s``.

Yaw: evaluated on a 100 Hz grid from each segment's yaw mode, unwrapped, smoothed with a
Gaussian (sigma 0.5 s) so that mode changes turn smoothly, and interpolated by a cubic spline
whose derivative is the yaw rate.

Frames: MuJoCo z-up world (x north, y west, z up); yaw about z-up, 0 = north, CCW. numpy/scipy only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from scipy.interpolate import CubicSpline, make_interp_spline
from scipy.ndimage import gaussian_filter1d, maximum_filter1d

from simvo.errors import ConfigError
from simvo.sim.flight_spec import FlightSpec, MotionFlight, RandomExploreFlight, WaypointFlight, YawMode
from simvo.sim.paths import CornerPath, time_along

YAW_GRID_HZ = 100.0
#: Gaussian smoothing of the yaw profile (s): a 90 deg mode change then peaks near 1.3 rad/s^2,
#: within the weak yaw authority of a quadrotor (about 7 rad/s^2 here).
YAW_SMOOTHING_S = 0.5
#: Below this horizontal speed (m/s) "velocity" yaw keeps the last heading.
YAW_MIN_SPEED_MPS = 0.5
#: Waypoint flights: the time law is sampled every DENSE_DT_S, smoothed, and splined with knots
#: every WAYPOINT_SAMPLE_S (s).
DENSE_DT_S = 0.02
WAYPOINT_SAMPLE_S = 0.2
#: Gaussian smoothing of the planned motion (s): bounds the jerk the controller is fed.
SMOOTHING_S = 0.2
#: Random flights climb for the highest ground over the next 8 s of travel (sampled each second).
LOOKAHEAD_S_GRID = np.arange(0.0, 8.01, 1.0)


class Terrain(Protocol):
    """What the planner needs of a scene (``simvo.sim.scene.SceneBundle`` satisfies it)."""

    spawn_pose: object
    bounds: object
    obstacle_ceiling_agl_m: float

    def ground_height_m(self, x_m, y_m) -> np.ndarray: ...


@dataclass(frozen=True)
class Setpoint:
    """One reference sample (what the controller is asked to do at one instant).

    Attributes:
        position_xyz, velocity_xyz, acceleration_xyz, jerk_xyz: (3,) world z-up, m, m/s, m/s^2, m/s^3.
        yaw_rad: heading about z-up; yaw_rate_rad_s its derivative.
    """

    position_xyz: np.ndarray
    velocity_xyz: np.ndarray
    acceleration_xyz: np.ndarray
    jerk_xyz: np.ndarray
    yaw_rad: float
    yaw_rate_rad_s: float

    @classmethod
    def hover(cls, position_xyz, yaw_rad: float = 0.0) -> "Setpoint":
        """Hold still at a position and heading."""
        z = np.zeros(3)
        return cls(np.asarray(position_xyz, float), z, z.copy(), z.copy(), float(yaw_rad), 0.0)


def _padding_steps(sigma_s: float, dt_s: float) -> int:
    """Samples of rest added at each end before smoothing: 3 sigma (the Gaussian's tail beyond it
    moves the ends by ~1e-5 of the motion)."""
    return int(math.ceil(3 * sigma_s / dt_s - 1e-9))


def smoothed_spline(times_s: np.ndarray, points_xyz: np.ndarray, knot_dt_s: float,
                    sigma_s: float | None = None) -> tuple[object, np.ndarray, np.ndarray, float]:
    """Jerk-limit a dense, uniformly sampled motion that starts and ends at rest, and spline it.

    The samples are padded with ``3 sigma`` of rest at both ends and smoothed with a Gaussian of
    ``sigma_s`` per axis (acceleration steps become ramps of about ``2.5 sigma``, so jerk stays near
    ``delta_a / (2.5 sigma)``), then knots every ``knot_dt_s`` go into :func:`min_jerk_spline`.

    Returns (curve, knot times (K,), knots (K, 3), time shift added by the start padding (s)).
    """
    sigma_s = SMOOTHING_S if sigma_s is None else sigma_s
    dt = float(times_s[1] - times_s[0])
    pad = _padding_steps(sigma_s, dt)
    padded = np.pad(np.asarray(points_xyz, float), ((pad, pad), (0, 0)), mode="edge")
    smooth = gaussian_filter1d(padded, sigma_s / dt, axis=0, mode="nearest")
    t_pad = np.arange(padded.shape[0]) * dt
    n = max(2, int(math.ceil(t_pad[-1] / knot_dt_s)))
    knot_t = np.linspace(0.0, t_pad[-1], n + 1)
    knots = np.stack([np.interp(knot_t, t_pad, smooth[:, i]) for i in range(3)], axis=1)
    return min_jerk_spline(knot_t, knots), knot_t, knots, pad * dt


def min_jerk_spline(knot_times_s, knots_xyz) -> object:
    """Quintic interpolating spline (N, 3) with zero velocity and acceleration at both ends."""
    zero = np.zeros(3)
    bc = ([(1, zero), (2, zero)], [(1, zero), (2, zero)])
    return make_interp_spline(np.asarray(knot_times_s, float), np.asarray(knots_xyz, float), k=5, bc_type=bc, axis=0)


class Reference:
    """A smooth reference over ``[0, duration_s]``; after the end it holds the final point.

    Args:
        position_curve: callable ``t (N,) -> (N, 3)`` positions with ``derivative(n)``.
        knot_times_s, knots_xyz: (K,), (K, 3) every knot of the curve and when it is passed.
        yaw_times_s, yaw_rad: samples of the (unwrapped) yaw profile, splined with a cubic.
        name: the flight's name.
    """

    def __init__(self, position_curve, knot_times_s, knots_xyz, yaw_times_s, yaw_rad, *, name: str = ""):
        self.name = name
        self.knot_times_s = np.asarray(knot_times_s, float)
        self.knots_xyz = np.asarray(knots_xyz, float)
        self.duration_s = float(self.knot_times_s[-1])
        #: the flight's own waypoints and when the path passes closest to them (turning
        #: waypoints are rounded, see the module docstring); the knots for other references
        self.waypoint_times_s, self.waypoints_xyz = self.knot_times_s, self.knots_xyz
        self._pos = position_curve
        self._vel = position_curve.derivative(1)
        self._acc = position_curve.derivative(2)
        self._jerk = position_curve.derivative(3)
        self._yaw = CubicSpline(np.asarray(yaw_times_s, float), np.asarray(yaw_rad, float), bc_type="clamped")
        self._yaw_rate = self._yaw.derivative(1)

    def sample(self, t_s: float) -> Setpoint:
        """The setpoint at time ``t_s`` (clamped to [0, duration]; derivatives zero after the end)."""
        t = min(max(float(t_s), 0.0), self.duration_s)
        moving = float(t_s) < self.duration_s
        z = np.zeros(3)
        return Setpoint(self._pos(t), self._vel(t) if moving else z, self._acc(t) if moving else z.copy(),
                        self._jerk(t) if moving else z.copy(), float(self._yaw(t)),
                        float(self._yaw_rate(t)) if moving else 0.0)

    def sample_many(self, times_s) -> list[Setpoint]:
        """Setpoints at many times (N,) at once (vectorised spline evaluation), same rules as :meth:`sample`."""
        t_in = np.asarray(times_s, float)
        t = np.clip(t_in, 0.0, self.duration_s)
        moving = (t_in < self.duration_s)[:, None]
        pos, vel = self._pos(t), self._vel(t) * moving
        acc, jerk = self._acc(t) * moving, self._jerk(t) * moving
        yaw, rate = self._yaw(t), self._yaw_rate(t) * moving[:, 0]
        return [Setpoint(pos[i], vel[i], acc[i], jerk[i], float(yaw[i]), float(rate[i])) for i in range(t.size)]

    def positions(self, times_s) -> np.ndarray:
        """Positions (N, 3) at times (N,) clamped to the flight."""
        return self._pos(np.clip(np.asarray(times_s, float), 0.0, self.duration_s))

    def velocities(self, times_s) -> np.ndarray:
        """Velocities (N, 3) at times (N,) inside the flight."""
        return self._vel(np.clip(np.asarray(times_s, float), 0.0, self.duration_s))

    def accelerations(self, times_s) -> np.ndarray:
        """Accelerations (N, 3) at times (N,) inside the flight."""
        return self._acc(np.clip(np.asarray(times_s, float), 0.0, self.duration_s))

    def yaws(self, times_s) -> np.ndarray:
        """Yaw angles (N,) in radians (unwrapped) at times (N,)."""
        return self._yaw(np.clip(np.asarray(times_s, float), 0.0, self.duration_s))


# ----------------------------------------------------------------------------- yaw


def _yaw_profile(times_s: np.ndarray, velocity_xyz: np.ndarray, position_xyz: np.ndarray,
                 modes: list[YawMode], segment_of_sample: np.ndarray, initial_yaw_rad: float) -> np.ndarray:
    """Raw yaw (N,) on a grid: each sample follows the mode of its segment, then unwrapped."""
    raw = np.full(times_s.shape, np.nan)
    for k, mode in enumerate(modes):
        sel = segment_of_sample == k
        if not np.any(sel):
            continue
        if mode.mode == "fixed":
            raw[sel] = mode.angle_rad
        elif mode.mode == "lookat":
            d = mode.target_xy[None, :] - position_xyz[sel, :2]
            far = np.hypot(d[:, 0], d[:, 1]) > 0.5  # right above the target the heading is undefined
            vals = np.full(d.shape[0], np.nan)
            vals[far] = np.arctan2(d[far, 1], d[far, 0])
            raw[sel] = vals
        else:
            v = velocity_xyz[sel, :2]
            fast = np.hypot(v[:, 0], v[:, 1]) > YAW_MIN_SPEED_MPS
            vals = np.full(v.shape[0], np.nan)
            vals[fast] = np.arctan2(v[fast, 1], v[fast, 0])
            raw[sel] = vals
    valid = np.flatnonzero(np.isfinite(raw))
    if valid.size == 0:
        return np.full(times_s.shape, initial_yaw_rad)
    # undefined samples take the previous defined heading (the first defined one at the start)
    idx = np.maximum.accumulate(np.where(np.isfinite(raw), np.arange(raw.size), -1))
    idx[idx < 0] = valid[0]
    filled = raw[idx]
    return np.unwrap(filled)


def _with_yaw(name: str, curve, knot_times_s: np.ndarray, knots_xyz: np.ndarray, segment_times_s: np.ndarray,
              modes: list[YawMode], initial_yaw_rad: float) -> Reference:
    """Add the yaw profile to a position curve; ``modes[k]`` holds from ``segment_times_s[k]`` to ``[k + 1]``."""
    duration = float(knot_times_s[-1])
    grid = np.arange(0.0, duration + 0.5 / YAW_GRID_HZ, 1.0 / YAW_GRID_HZ)
    grid[-1] = min(grid[-1], duration)
    if grid.size < 2:
        grid = np.array([0.0, duration])
    seg = np.clip(np.searchsorted(segment_times_s, grid, side="right") - 1, 0, len(modes) - 1)
    pos, vel = curve(grid), curve.derivative(1)(grid)
    yaw = _yaw_profile(grid, vel, pos, modes, seg, initial_yaw_rad)
    yaw = gaussian_filter1d(yaw, YAW_SMOOTHING_S * YAW_GRID_HZ, mode="nearest")
    return Reference(curve, knot_times_s, knots_xyz, grid, yaw, name=name)


# ----------------------------------------------------------------------------- waypoint flights


def _smoothed_ground(path: CornerPath, scene: Terrain, s_m: np.ndarray) -> np.ndarray:
    """Ground height under the path, taken as the highest within 10 m along it and smoothed
    over about 12 m, so that following it asks for little vertical acceleration (m, (N,))."""
    ds = 0.5
    dense_s = np.arange(0.0, path.length_m + ds, ds)
    xy = path.at(dense_s)
    ground = scene.ground_height_m(xy[:, 0], xy[:, 1])
    ground = gaussian_filter1d(maximum_filter1d(ground, size=int(20.0 / ds) + 1), 12.0 / ds, mode="nearest")
    return np.interp(s_m, dense_s, ground)


def plan_waypoints(spec: WaypointFlight, scene: Terrain | None = None) -> Reference:
    """Reference of a :class:`WaypointFlight` (module docstring): rounded path, time law, spline."""
    points = np.array([w.position_xyz for w in spec.waypoints])
    speeds = np.array([w.speed_mps for w in spec.waypoints[1:]], float)
    modes = [w.yaw or spec.yaw for w in spec.waypoints[1:]]
    agl = spec.altitude == "agl"
    if agl:
        if scene is None:
            raise ConfigError(f"flight {spec.name!r} gives altitudes above ground: plan it with a scene")
        if np.any(points[:, 2] <= 0):
            raise ConfigError(f"flight {spec.name!r}: altitudes above ground must be > 0 m")
    path = CornerPath(points, speeds, spec.max_accel_mps2)
    lateral, tangential = 0.8 * spec.max_accel_mps2, 0.75 * spec.max_accel_mps2
    for _ in range(40):
        s, t = time_along(path, lateral, tangential)
        dense_t = np.linspace(0.0, t[-1], max(2, int(math.ceil(t[-1] / DENSE_DT_S))) + 1)
        dense_s = np.interp(dense_t, t, s)
        dense = path.at(dense_s)
        if agl:
            dense[:, 2] += _smoothed_ground(path, scene, dense_s)
        curve, times, knots, shift = smoothed_spline(dense_t, dense, WAYPOINT_SAMPLE_S)
        grid = np.linspace(0.0, times[-1], max(200, int(times[-1] * 50)))
        peak = float(np.max(np.linalg.norm(curve.derivative(2)(grid), axis=1)))
        if peak <= spec.max_accel_mps2 * 1.001:
            break
        lateral *= 0.85
        tangential *= 0.85
    else:
        raise ConfigError(f"flight {spec.name!r}: could not keep the acceleration under max_accel_mps2 = "
                          f"{spec.max_accel_mps2} (peak {peak:.1f} m/s^2)")
    waypoint_times = np.interp(path.waypoint_s_m, s, t) + shift
    waypoint_times[0], waypoint_times[-1] = 0.0, times[-1]  # at rest there (the padding)
    ref = _with_yaw(spec.name, curve, times, knots, waypoint_times, modes, 0.0)
    ref.waypoint_times_s = waypoint_times
    ref.waypoints_xyz = points.copy()
    if agl:
        ref.waypoints_xyz[:, 2] += _smoothed_ground(path, scene, path.waypoint_s_m)
    return ref


# ----------------------------------------------------------------------------- random flights


def random_explore_path(spec: RandomExploreFlight, scene: Terrain, rng: np.random.Generator,
                        dt_s: float = 0.05, duration_s: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Draw a Mid-Air-style random flight: (times (N,), positions (N, 3)) every ``dt_s``.

    Like Mid-Air's recordings it starts in the air: above the scene's spawn, at a height above
    ground drawn from the spec's altitude range (over every obstacle: the range must start above
    the scene's obstacle ceiling). A unicycle then chains manoeuvres of random duration, each with
    a target speed, turn rate and height above ground drawn uniformly from the spec's ranges.
    Speed changes are limited by ``max_accel_mps2``, turns by the same lateral acceleration,
    climbs by ``climb_rate_max_mps``; the height target is taken over the highest ground of the
    next 8 s of travel, and the drone slows to the lowest speed when the ground rises faster than
    it can climb. When the point 3 s ahead leaves the bounds shrunk by ``boundary_margin_m`` it
    turns at the fastest allowed rate towards the centre. It slows to a stop at the end.
    """
    lo_alt, hi_alt = spec.altitude_agl_range_m
    if lo_alt <= scene.obstacle_ceiling_agl_m:
        raise ConfigError(f"flight {spec.name!r}: random flights fly above obstacles; altitude_agl_m must start "
                          f"above this scene's obstacle ceiling of {scene.obstacle_ceiling_agl_m:g} m")
    bmin = np.asarray(scene.bounds.min_xyz, float)[:2] + spec.boundary_margin_m
    bmax = np.asarray(scene.bounds.max_xyz, float)[:2] - spec.boundary_margin_m
    if np.any(bmin >= bmax):
        raise ConfigError(f"flight {spec.name!r}: boundary_margin_m {spec.boundary_margin_m} leaves no room in the scene")
    centre = (bmin + bmax) / 2
    p = np.asarray(scene.spawn_pose.position_xyz, float).copy()
    p[2] = float(scene.ground_height_m(p[0], p[1])) + rng.uniform(lo_alt, hi_alt)
    heading = float(scene.spawn_pose.yaw_rad)
    speed = vz = 0.0
    turn_max = max(abs(spec.turn_rate_range_rad_s[0]), abs(spec.turn_rate_range_rad_s[1]))
    duration_s = spec.duration_s if duration_s is None else duration_s
    n_steps = int(round(duration_s / dt_s))
    left_s = 0.0
    target_speed = target_turn = 0.0
    target_agl = p[2] - float(scene.ground_height_m(p[0], p[1]))
    times, points = [0.0], [p.copy()]
    for step in range(1, n_steps + 1):
        t = step * dt_s
        ground = float(scene.ground_height_m(p[0], p[1]))
        left_s -= dt_s
        if left_s <= 0.0:
            left_s = rng.uniform(*spec.maneuver_range_s)
            target_speed = rng.uniform(*spec.speed_range_mps)
            target_turn = rng.uniform(*spec.turn_rate_range_rad_s)
            target_agl = rng.uniform(lo_alt, hi_alt)
        stopping = duration_s - t < speed / spec.max_accel_mps2 + 1.0
        want_speed = 0.0 if stopping else target_speed
        if p[2] - ground < lo_alt - 1.0:  # the terrain outran the climb: slow down
            want_speed = min(want_speed, spec.speed_range_mps[0])
        speed += float(np.clip(want_speed - speed, -spec.max_accel_mps2 * dt_s, spec.max_accel_mps2 * dt_s))
        turn = target_turn
        ahead = p[:2] + 3.0 * max(speed, 2.0) * np.array([math.cos(heading), math.sin(heading)])
        if np.any(ahead < bmin) or np.any(ahead > bmax) or np.any(p[:2] < bmin) or np.any(p[:2] > bmax):
            to_c = centre - p[:2]
            err = math.atan2(to_c[1], to_c[0]) - heading
            err = (err + math.pi) % (2 * math.pi) - math.pi
            if abs(err) > 0.2:
                turn = math.copysign(turn_max, err)
        turn = float(np.clip(turn, -spec.max_accel_mps2 / max(speed, 1e-3), spec.max_accel_mps2 / max(speed, 1e-3)))
        heading += turn * dt_s
        p[:2] += speed * dt_s * np.array([math.cos(heading), math.sin(heading)])
        # climb early for rising ground: the highest ground over the next LOOKAHEAD_S of travel
        ahead_xy = p[:2, None] + np.outer([math.cos(heading), math.sin(heading)], speed * LOOKAHEAD_S_GRID)
        ground_ahead = float(np.max(scene.ground_height_m(ahead_xy[0], ahead_xy[1])))
        want_vz = float(np.clip(0.8 * (ground_ahead + target_agl - p[2]), -spec.climb_rate_max_mps,
                                spec.climb_rate_max_mps))
        if stopping:
            want_vz = 0.0
        vz += float(np.clip(want_vz - vz, -spec.max_accel_mps2 * dt_s, spec.max_accel_mps2 * dt_s))
        p[2] += vz * dt_s
        times.append(t)
        points.append(p.copy())
    return np.array(times), np.array(points)


def plan_reference(spec: FlightSpec, *, scene: Terrain | None = None, seed: int = 0) -> Reference:
    """Plan the reference of a flight spec.

    Args:
        spec: a :class:`WaypointFlight`, :class:`RandomExploreFlight` or :class:`MotionFlight`.
        scene: the scene (spawn, bounds, ground height); needed for random flights and ``agl`` altitudes;
            motion flights need a ``SceneBundle`` (its model: clearance from the geoms).
        seed: seed of random flights (one ``numpy.random.Generator``); ignored by waypoint flights.

    Raises:
        ConfigError: the spec cannot be planned (no scene where one is needed, no room to fly).
    """
    if isinstance(spec, WaypointFlight):
        return plan_waypoints(spec, scene)
    if isinstance(spec, RandomExploreFlight):
        if scene is None:
            raise ConfigError(f"random flight {spec.name!r} needs a scene (spawn, bounds, ground) to be planned")
        dt = 0.05
        hover_s = 2 * _padding_steps(SMOOTHING_S, dt) * dt  # the smoothing adds rest at both ends
        times, points = random_explore_path(spec, scene, np.random.default_rng(seed), dt,
                                                 max(spec.duration_s - hover_s, 2 * dt))
        curve, knot_t, knots, _ = smoothed_spline(times, points, spec.waypoint_interval_s)
        return _with_yaw(spec.name, curve, knot_t, knots, knot_t[[0, -1]], [spec.yaw],
                         float(scene.spawn_pose.yaw_rad))
    if isinstance(spec, MotionFlight):
        if getattr(scene, "model", None) is None:
            raise ConfigError(f"motion flight {spec.name!r} needs a scene (bounds, ground, geoms) to be planned")
        from simvo.sim.clearance import SceneClearance
        from simvo.sim.motion_flight import DT_S, plan_motion_flight

        hover_s = 2 * _padding_steps(SMOOTHING_S, DT_S) * DT_S  # the smoothing adds rest at both ends
        return plan_motion_flight(spec, scene, SceneClearance(scene), seed, max(spec.duration_s - hover_s, 2 * DT_S))
    raise ConfigError(f"not a flight spec: {type(spec).__name__}")
