"""Flight specs: the one place that parses ``flights/*.yaml`` into dataclasses.

Two kinds of flight (see ``flights/README.md`` for the file format):

* :class:`WaypointFlight` (``type: waypoints``): a start point and waypoints, each with the
  cruise speed of the segment that arrives at it and an optional yaw mode for that segment:
  ``velocity`` (face the direction of travel), ``fixed`` (an angle) or ``lookat`` (a point).
  The planner rounds turning waypoints (:mod:`simvo.sim.paths`).
* :class:`RandomExploreFlight` (``type: random``): Mid-Air-style random exploration from the
  scene's spawn, drawn from a seed: speeds, altitudes above ground, turn rates and manoeuvre
  durations in given ranges, for a given duration.
* :class:`MotionFlight` (``type: motions``): a low flight among the obstacles chaining the motions
  closed-loop missions produce (hovers, yaw in place, climbs and descents, forward, backward and
  sideways legs, turning legs, each from rest to rest: stop and go), drawn from a seed and kept
  clear of the scene's geoms (planned by :mod:`simvo.sim.motion_flight`).

Positions are in the MuJoCo z-up world (x north, y west, z up), metres; angles in the YAML are
degrees (yaw about z-up, 0 = north, counter-clockwise, so 90 = west), radians in the dataclasses.
Every malformed spec raises :class:`~simvo.errors.ConfigError` naming the file and the key.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Union

import numpy as np

from simvo.config import read_yaml
from simvo.errors import ConfigError
from simvo.resources import data_dir

#: The repository's flights/ folder (presets).
FLIGHTS_DIR = data_dir("flights")

#: Longest flight simvo plans, seconds: 20 minutes, about twice the longest Mid-Air-like flight
#: (4-6 km paths at 3-22 m/s, FACTS section 1) and about a quadrotor battery's endurance.
MAX_FLIGHT_DURATION_S = 1200.0
#: Most physics steps of one flight: 20 minutes at the default 500 Hz (600,000 steps; a 12 s CI
#: flight has 6,000). Faster physics shortens the longest flight accordingly.
MAX_PHYSICS_STEPS = 600_000

#: Fastest speed a spec may ask of the simulated quadrotor, m/s (Mid-Air flies 3-22 m/s, FACTS section 1).
MAX_SPEED_MPS = 30.0
#: Largest acceleration a spec may ask, m/s^2 (about 2 g of horizontal thrust).
MAX_ACCEL_MPS2 = 20.0
#: Smallest goal radius of a mission, metres: the position-hold accuracy of the controller on ground
#: truth is about 0.1 m, so a smaller radius is never reached.
MIN_GOAL_RADIUS_M = 0.1

YawModeName = Literal["velocity", "fixed", "lookat"]
YAW_MODES: tuple[str, ...] = ("velocity", "fixed", "lookat")


def check_rates(physics_hz, control_hz, groundtruth_hz, camera_hz=None, *, where: str = "rates") -> tuple[int, ...]:
    """Validate simulation rates (Hz): positive integers, each dividing the faster one.

    physics must be a multiple of control and of ground truth; ground truth a multiple of the
    camera rate (Mid-Air: camera frame j is ground-truth row 4j). Returns the rates as ints.
    """
    names = ("physics_hz", "control_hz", "groundtruth_hz", "camera_hz")
    values = (physics_hz, control_hz, groundtruth_hz, camera_hz)
    out = []
    for name, v in zip(names, values):
        if v is None and name == "camera_hz":
            continue
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0 or v != int(v):
            raise ConfigError(f"{where}: {name} must be a positive whole number of Hz, got {v!r}")
        out.append(int(v))
    physics, control, gt = out[:3]
    if physics % control:
        raise ConfigError(f"{where}: control rate {control} Hz does not divide the physics rate {physics} Hz")
    if physics % gt:
        raise ConfigError(f"{where}: ground-truth rate {gt} Hz does not divide the physics rate {physics} Hz")
    if len(out) == 4 and gt % out[3]:
        raise ConfigError(f"{where}: camera rate {out[3]} Hz does not divide the ground-truth rate {gt} Hz")
    return tuple(out)


@dataclass(frozen=True)
class Rates:
    """Simulation rates in Hz (validated by :func:`check_rates`)."""

    physics_hz: int = 500
    control_hz: int = 250
    groundtruth_hz: int = 100
    camera_hz: int = 25

    def __post_init__(self) -> None:
        check_rates(self.physics_hz, self.control_hz, self.groundtruth_hz, self.camera_hz)


@dataclass(frozen=True)
class YawMode:
    """How the heading is chosen on a segment.

    Attributes:
        mode: ``velocity`` (yaw = direction of horizontal travel), ``fixed`` or ``lookat``.
        angle_rad: the heading of ``fixed`` (about z-up, 0 = north, counter-clockwise).
        target_xy: (2,) the point ``lookat`` faces, world metres.
    """

    mode: str = "velocity"
    angle_rad: float | None = None
    target_xy: np.ndarray | None = None


@dataclass(frozen=True)
class Waypoint:
    """A point the flight passes through.

    Attributes:
        position_xyz: (3,) world metres; z is above ground when the flight's altitude is ``agl``.
        speed_mps: cruise speed on the segment that arrives here (None for the start).
        yaw: yaw mode of that segment (None: the flight's default).
    """

    position_xyz: np.ndarray
    speed_mps: float | None = None
    yaw: YawMode | None = None


@dataclass(frozen=True)
class WaypointFlight:
    """A flight through waypoints (``type: waypoints``); starts and ends at rest."""

    name: str
    waypoints: tuple[Waypoint, ...]
    yaw: YawMode = field(default_factory=YawMode)
    altitude: Literal["absolute", "agl"] = "absolute"
    max_accel_mps2: float = 4.0
    scene: str | None = None
    rates: Rates = field(default_factory=Rates)
    description: str = ""


@dataclass(frozen=True)
class RandomExploreFlight:
    """Random exploration (``type: random``) from the scene's spawn; drawn from the seed.

    Ranges are (min, max). Speeds m/s, altitudes m above ground, turn rates rad/s, durations s.
    ``boundary_margin_m``: distance from the scene's bounds at which the drone turns back;
    ``waypoint_interval_s``: spacing of the reference spline's knots.
    """

    name: str
    duration_s: float
    speed_range_mps: tuple[float, float]
    altitude_agl_range_m: tuple[float, float]
    turn_rate_range_rad_s: tuple[float, float]
    maneuver_range_s: tuple[float, float] = (3.0, 8.0)
    climb_rate_max_mps: float = 2.0
    max_accel_mps2: float = 2.5
    boundary_margin_m: float = 10.0
    waypoint_interval_s: float = 1.0
    yaw: YawMode = field(default_factory=YawMode)
    scene: str | None = None
    rates: Rates = field(default_factory=Rates)
    description: str = ""


#: Motion primitives of a :class:`MotionFlight` (see :mod:`simvo.sim.motion_flight`).
MOTION_PRIMITIVES: tuple[str, ...] = ("hover", "yaw", "climb", "descend", "forward", "backward", "sideways", "turn")


@dataclass(frozen=True)
class MotionFlight:
    """A low flight of motion primitives (``type: motions``); drawn from the seed.

    Ranges are (min, max). Altitudes m above ground, horizontal speeds m/s (peak of a leg),
    climb rates m/s, yaw rates rad/s (peak of a yaw), hovers s, leg lengths m, turns rad.
    ``clearance_m``: least distance from the drone's collision geoms to any scene geom (other
    than the ground) along the planned path; ``boundary_margin_m``: distance kept from the
    scene's bounds; ``primitive_weights``: relative frequency of each of :data:`MOTION_PRIMITIVES`.
    """

    name: str
    duration_s: float
    altitude_agl_range_m: tuple[float, float] = (2.0, 6.0)
    speed_range_mps: tuple[float, float] = (0.5, 5.0)
    climb_rate_range_mps: tuple[float, float] = (0.5, 2.0)
    yaw_rate_range_rad_s: tuple[float, float] = (0.3, 1.0)
    yaw_angle_range_rad: tuple[float, float] = (math.radians(30.0), math.radians(180.0))
    turn_angle_range_rad: tuple[float, float] = (math.radians(15.0), math.radians(60.0))
    hover_range_s: tuple[float, float] = (0.5, 2.5)
    leg_length_range_m: tuple[float, float] = (2.0, 15.0)
    max_accel_mps2: float = 2.5
    max_yaw_accel_rad_s2: float = 2.0
    clearance_m: float = 1.5
    boundary_margin_m: float = 3.0
    primitive_weights: tuple[tuple[str, float], ...] = tuple((p, 1.0) for p in MOTION_PRIMITIVES)
    scene: str | None = None
    rates: Rates = field(default_factory=Rates)
    description: str = ""


FlightSpec = Union[WaypointFlight, RandomExploreFlight, MotionFlight]
#: The spec classes (for isinstance checks).
FLIGHT_SPEC_TYPES: tuple[type, ...] = (WaypointFlight, RandomExploreFlight, MotionFlight)


# ----------------------------------------------------------------------------- parsing helpers


class _Reader:
    """Typed access to one YAML mapping with error messages that name the file and key path."""

    def __init__(self, data: Any, where: str):
        if not isinstance(data, dict):
            raise ConfigError(f"{where}: expected a mapping, got {type(data).__name__}")
        self.data, self.where, self.used = data, where, set()

    def _path(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, default: Any = ...) -> Any:
        self.used.add(key)
        if key not in self.data:
            if default is ...:
                raise ConfigError(f"{self._path(key)} is missing")
            return default
        return self.data[key]

    def number(self, key: str, default: Any = ..., *, positive: bool = False, nonneg: bool = False) -> float:
        v = self.raw(key, default)
        return _as_number(v, self._path(key), positive=positive, nonneg=nonneg)

    def vector(self, key: str, size: int | tuple[int, ...], default: Any = ...) -> np.ndarray:
        v = self.raw(key, default)
        sizes = (size,) if isinstance(size, int) else size
        if not isinstance(v, (list, tuple)) or len(v) not in sizes:
            raise ConfigError(f"{self._path(key)} must be a list of {' or '.join(map(str, sizes))} numbers, got {v!r}")
        return np.array([_as_number(x, f"{self._path(key)}[{i}]") for i, x in enumerate(v)])

    def range(self, key: str, default: Any = ..., *, positive: bool = False, nonneg: bool = False) -> tuple[float, float]:
        lo, hi = self.vector(key, 2, default)
        path = self._path(key)
        if lo > hi:
            raise ConfigError(f"{path} must be [min, max] with min <= max, got [{lo}, {hi}]")
        if positive and lo <= 0:
            raise ConfigError(f"{path} must be > 0, got [{lo}, {hi}]")
        if nonneg and lo < 0:
            raise ConfigError(f"{path} must be >= 0, got [{lo}, {hi}]")
        return float(lo), float(hi)

    def text(self, key: str, default: Any = ..., choices: tuple[str, ...] | None = None) -> str:
        v = self.raw(key, default)
        if not isinstance(v, str):
            raise ConfigError(f"{self._path(key)} must be a string, got {v!r}")
        if choices is not None and v not in choices:
            raise ConfigError(f"{self._path(key)} must be one of {', '.join(choices)}, got {v!r}")
        return v

    def sub(self, key: str) -> "_Reader":
        return _Reader(self.raw(key), self._path(key))

    def finish(self) -> None:
        unknown = sorted(set(map(str, self.data)) - self.used)
        if unknown:
            raise ConfigError(f"{self.where or 'spec'}: unknown key(s) {', '.join(unknown)}")


def _as_number(v: Any, path: str, *, positive: bool = False, nonneg: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ConfigError(f"{path} must be a number, got {v!r}")
    v = float(v)
    if not math.isfinite(v):
        raise ConfigError(f"{path} must be finite, got {v}")
    if positive and v <= 0:
        raise ConfigError(f"{path} must be > 0, got {v}")
    if nonneg and v < 0:
        raise ConfigError(f"{path} must be >= 0, got {v}")
    return v


def _yaw(r: _Reader) -> YawMode:
    mode = r.text("mode", choices=YAW_MODES)
    if mode == "fixed":
        out = YawMode("fixed", angle_rad=math.radians(r.number("angle_deg")))
    elif mode == "lookat":
        out = YawMode("lookat", target_xy=r.vector("target_m", (2, 3))[:2])
    else:
        out = YawMode("velocity")
    r.finish()
    return out


def _rates(root: _Reader) -> Rates:
    if not root.has("rates"):
        root.used.add("rates")
        return Rates()
    r = root.sub("rates")
    d = Rates()
    values = [r.raw(k, getattr(d, k)) for k in ("physics_hz", "control_hz", "groundtruth_hz", "camera_hz")]
    r.finish()
    return Rates(*check_rates(*values, where=r.where))


def _waypoints(root: _Reader) -> tuple[Waypoint, ...]:
    items = root.raw("waypoints")
    if not isinstance(items, list) or len(items) < 2:
        raise ConfigError(f"{root._path('waypoints')} must be a list of at least 2 waypoints (the first is the start)")
    out = []
    for i, item in enumerate(items):
        r = _Reader(item, f"{root._path('waypoints')}[{i}]")
        pos = r.vector("position_m", 3)
        if i == 0:
            if r.has("speed_mps") or r.has("yaw"):
                raise ConfigError(f"{r.where}: the first waypoint is the start; speed_mps and yaw belong to later "
                                  "waypoints (they describe the segment arriving there)")
            speed, yaw = None, None
        else:
            speed = r.number("speed_mps", positive=True)
            yaw = _yaw(r.sub("yaw")) if r.has("yaw") else None
        r.finish()
        if out and np.linalg.norm(pos - out[-1].position_xyz) < 1e-3:
            raise ConfigError(f"{r.where}: repeats the previous waypoint's position")
        out.append(Waypoint(pos, speed, yaw))
    return tuple(out)


def parse_flight_spec(data: Any, source: str = "flight spec") -> FlightSpec:
    """Turn a parsed YAML mapping into a :class:`WaypointFlight` or :class:`RandomExploreFlight`."""
    root = _Reader(data, "")
    root.where = source
    kind = root.text("type", choices=("waypoints", "random", "motions"))
    name = root.text("name")
    scene = root.text("scene") if root.has("scene") else None
    root.used.add("scene")
    description = root.text("description", "")
    rates = _rates(root)
    yaw = _yaw(root.sub("yaw")) if root.has("yaw") else YawMode()
    root.used.add("yaw")
    if kind == "motions":
        spec = _motion_flight(root, name, scene, rates, description)
        if root.has("yaw"):
            raise ConfigError(f"{source}.yaw: a motions flight chooses its own headings (primitives), not a yaw mode")
    elif kind == "waypoints":
        spec: FlightSpec = WaypointFlight(
            name=name, waypoints=_waypoints(root), yaw=yaw,
            altitude=root.text("altitude", "absolute", choices=("absolute", "agl")),  # type: ignore[arg-type]
            max_accel_mps2=root.number("max_accel_mps2", 4.0, positive=True),
            scene=scene, rates=rates, description=description)
    else:
        turn_deg = root.range("turn_rate_deg_s")
        spec = RandomExploreFlight(
            name=name, duration_s=root.number("duration_s", positive=True),
            speed_range_mps=root.range("speed_mps", positive=True),
            altitude_agl_range_m=root.range("altitude_agl_m", positive=True),
            turn_rate_range_rad_s=(math.radians(turn_deg[0]), math.radians(turn_deg[1])),
            maneuver_range_s=root.range("maneuver_s", [3.0, 8.0], positive=True),
            climb_rate_max_mps=root.number("climb_rate_mps", 2.0, positive=True),
            max_accel_mps2=root.number("max_accel_mps2", 2.5, positive=True),
            boundary_margin_m=root.number("boundary_margin_m", 10.0, nonneg=True),
            waypoint_interval_s=root.number("waypoint_interval_s", 1.0, positive=True),
            yaw=yaw, scene=scene, rates=rates, description=description)
        if spec.duration_s < 2 * spec.waypoint_interval_s:
            raise ConfigError(f"{source}: duration_s must cover at least two waypoint intervals")
    root.finish()
    _check_speeds(spec, source)
    _check_length(spec, source)
    return spec


def _check_speeds(spec: FlightSpec, source: str) -> None:
    """Speeds and accelerations within what the simulated quadrotor can fly (:data:`MAX_SPEED_MPS`,
    :data:`MAX_ACCEL_MPS2`)."""
    speeds: list[tuple[str, float]] = []
    if isinstance(spec, WaypointFlight):
        speeds = [(f"waypoints[{i + 1}].speed_mps", float(w.speed_mps)) for i, w in enumerate(spec.waypoints[1:])]
    else:
        speeds = [("speed_mps", float(spec.speed_range_mps[1]))]
        if isinstance(spec, RandomExploreFlight):
            speeds.append(("climb_rate_mps", float(spec.climb_rate_max_mps)))
        else:
            speeds.append(("climb_rate_mps", float(spec.climb_rate_range_mps[1])))
    for key, v in speeds:
        if v > MAX_SPEED_MPS:
            raise ConfigError(f"{source}.{key} {v:g} m/s is above the limit of {MAX_SPEED_MPS:g} m/s (the simulated "
                              "quadrotor's top speed)")
    if spec.max_accel_mps2 > MAX_ACCEL_MPS2:
        raise ConfigError(f"{source}.max_accel_mps2 {spec.max_accel_mps2:g} is above the limit of {MAX_ACCEL_MPS2:g} "
                          "m/s^2")


def planned_duration_lower_bound_s(spec: FlightSpec) -> float:
    """A lower bound of the flight's planned duration, seconds (cheap, before any planning).

    Random and motion flights: ``duration_s``. Waypoint flights: the larger of the legs flown at their
    cruise speeds (sum of ``length / speed_mps``) and a rest-to-rest bang-bang flight of the whole
    path at the planner's tangential acceleration (75 % of ``max_accel_mps2``).
    """
    if not isinstance(spec, WaypointFlight):  # random explorations and motion flights state their duration
        return float(spec.duration_s)
    pts = np.array([w.position_xyz for w in spec.waypoints])
    legs_m = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    speeds = np.array([w.speed_mps for w in spec.waypoints[1:]], float)
    cruise_s = float(np.sum(legs_m / speeds))
    accel_s = 2.0 * math.sqrt(float(legs_m.sum()) / (0.75 * spec.max_accel_mps2))
    return max(cruise_s, accel_s)


def _check_length(spec: FlightSpec, source: str) -> None:
    """Bound the planned duration and the number of physics steps (:data:`MAX_FLIGHT_DURATION_S`,
    :data:`MAX_PHYSICS_STEPS`), so a tiny speed or acceleration cannot plan a flight of days."""
    t_s = planned_duration_lower_bound_s(spec)
    if t_s > MAX_FLIGHT_DURATION_S:
        why = "its speeds and max_accel_mps2" if isinstance(spec, WaypointFlight) else "duration_s"
        raise ConfigError(f"{source}: the flight would last at least {t_s:,.0f} s ({why}); the limit is "
                          f"{MAX_FLIGHT_DURATION_S:g} s (20 min)")
    steps = t_s * spec.rates.physics_hz
    if steps > MAX_PHYSICS_STEPS:
        raise ConfigError(f"{source}: at least {steps:,.0f} physics steps ({t_s:,.0f} s at {spec.rates.physics_hz} Hz); "
                          f"the limit is {MAX_PHYSICS_STEPS:,} - lower rates.physics_hz or fly a shorter flight")


def _motion_flight(root: _Reader, name: str, scene: str | None, rates: Rates, description: str) -> MotionFlight:
    d = MotionFlight(name="defaults", duration_s=1.0)
    deg = math.degrees
    weights = dict(d.primitive_weights)
    if root.has("primitives"):
        w = root.sub("primitives")
        weights = {p: w.number(p, 0.0, nonneg=True) for p in MOTION_PRIMITIVES}
        w.finish()
        if not any(v > 0 for v in weights.values()):
            raise ConfigError(f"{w.where}: at least one primitive needs a positive weight")
    root.used.add("primitives")
    alt = root.range("altitude_agl_m", list(d.altitude_agl_range_m), positive=True)
    spec = MotionFlight(
        name=name, duration_s=root.number("duration_s", positive=True),
        altitude_agl_range_m=alt,
        speed_range_mps=root.range("speed_mps", list(d.speed_range_mps), positive=True),
        climb_rate_range_mps=root.range("climb_rate_mps", list(d.climb_rate_range_mps), positive=True),
        yaw_rate_range_rad_s=tuple(math.radians(v) for v in root.range(
            "yaw_rate_deg_s", [deg(v) for v in d.yaw_rate_range_rad_s], positive=True)),
        yaw_angle_range_rad=tuple(math.radians(v) for v in root.range(
            "yaw_angle_deg", [deg(v) for v in d.yaw_angle_range_rad], positive=True)),
        turn_angle_range_rad=tuple(math.radians(v) for v in root.range(
            "turn_angle_deg", [deg(v) for v in d.turn_angle_range_rad], positive=True)),
        hover_range_s=root.range("hover_s", list(d.hover_range_s), positive=True),
        leg_length_range_m=root.range("leg_m", list(d.leg_length_range_m), positive=True),
        max_accel_mps2=root.number("max_accel_mps2", d.max_accel_mps2, positive=True),
        max_yaw_accel_rad_s2=math.radians(root.number("max_yaw_accel_deg_s2", deg(d.max_yaw_accel_rad_s2),
                                                      positive=True)),
        clearance_m=root.number("clearance_m", d.clearance_m, nonneg=True),
        boundary_margin_m=root.number("boundary_margin_m", d.boundary_margin_m, nonneg=True),
        primitive_weights=tuple((p, float(weights[p])) for p in MOTION_PRIMITIVES),
        scene=scene, rates=rates, description=description)
    if alt[1] - alt[0] < 1.0 and (weights["climb"] > 0 or weights["descend"] > 0):
        raise ConfigError(f"{root.where}.altitude_agl_m: climbs and descents need a range of at least 1 m, got "
                          f"[{alt[0]:g}, {alt[1]:g}]")
    return spec


def _read_flight_yaml(path_or_name: str | Path) -> tuple[Path, Any]:
    path = Path(path_or_name)
    if path.suffix == "" and len(path.parts) == 1:
        path = FLIGHTS_DIR / f"{path_or_name}.yaml"
    presets = sorted(p.stem for p in FLIGHTS_DIR.glob("*.yaml")) if FLIGHTS_DIR.is_dir() else []
    return path, read_yaml(path, "flight spec", f"; presets: {', '.join(presets)}" if presets else "")


def load_flight_spec(path_or_name: str | Path) -> FlightSpec:
    """Read a flight spec from a YAML file, or by preset name from ``flights/`` (e.g. ``ci_small_short``)."""
    path, data = _read_flight_yaml(path_or_name)
    return parse_flight_spec(data, source=str(path))


def flight_spec_digest(path_or_name: str | Path) -> str:
    """SHA-256 (hex) of a flight spec's parsed content (canonical JSON: comments and layout do not count).

    Two specs with the same digest fly the same flight for the same seed and scene.
    """
    import hashlib
    import json

    path, data = _read_flight_yaml(path_or_name)
    parse_flight_spec(data, source=str(path))  # only valid specs get a digest
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode("utf-8")).hexdigest()


# ----------------------------------------------------------------------------- missions


@dataclass(frozen=True)
class MissionSpec:
    """A closed-loop navigation mission (``type: mission``): fly through waypoints to a goal.

    Attributes:
        name, scene, condition, description: what and where.
        start_xyz: (3,) take-off position (z-up world, m); start_yaw_rad its heading.
        waypoints_xyz: (K, 3) waypoints to reach in order; the last one is the goal.
        hold_s: (K,) time to hover within ``goal_radius_m`` of each waypoint before the next
            one (0 = pass through); YAML: a waypoint as ``{position_m: [x, y, z], hold_s: 3}``.
        goal_radius_m: a waypoint counts as reached within this distance (the env switches on
            the *estimated* distance and judges success on the true one).
        arrival_radius_m: the estimated distance within which the drone holds at a waypoint or
            declares arrival at the goal (default half ``goal_radius_m``: it aims at the point,
            the judge allows the radius); pass-through waypoints switch at ``goal_radius_m``.
        time_limit_s: the episode is truncated after this much simulated time.
        cruise_speed_mps: the speed the built-in waypoint policy flies at.
    """

    name: str
    scene: str
    start_xyz: np.ndarray
    start_yaw_rad: float
    waypoints_xyz: np.ndarray
    goal_radius_m: float
    time_limit_s: float
    cruise_speed_mps: float = 3.0
    condition: str = "sunny"
    description: str = ""
    hold_s: np.ndarray | None = None
    arrival_radius_m: float | None = None

    def __post_init__(self):
        if self.hold_s is None:
            object.__setattr__(self, "hold_s", np.zeros(len(self.waypoints_xyz)))
        if self.arrival_radius_m is None:
            object.__setattr__(self, "arrival_radius_m", 0.5 * self.goal_radius_m)

    def switch_radius_m(self, index: int) -> float:
        """Estimated distance at which waypoint ``index`` counts as reached (arrival or pass-through)."""
        last = index == len(self.waypoints_xyz) - 1
        return float(self.arrival_radius_m if last or self.hold_s[index] > 0 else self.goal_radius_m)

    @property
    def goal_xyz(self) -> np.ndarray:
        return self.waypoints_xyz[-1]

    @property
    def path_length_m(self) -> float:
        """Straight-line length start -> waypoints -> goal, m."""
        pts = np.vstack([self.start_xyz[None], self.waypoints_xyz])
        return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())


def parse_mission(data: Any, source: str = "mission") -> MissionSpec:
    """Turn a parsed YAML mapping of ``type: mission`` into a :class:`MissionSpec`."""
    root = _Reader(data, "")
    root.where = source
    root.text("type", choices=("mission",))
    name = root.text("name")
    scene = root.text("scene")
    start = root.sub("start")
    start_xyz = start.vector("position_m", 3)
    start_yaw = math.radians(start.number("yaw_deg", 0.0))
    start.finish()
    items = root.raw("waypoints")
    if not isinstance(items, list) or not items:
        raise ConfigError(f"{source}.waypoints must be a non-empty list of [x, y, z] positions")
    wps, holds = [], []
    for i, item in enumerate(items):
        hold = 0.0
        if isinstance(item, dict):
            wp = _Reader(item, f"waypoints[{i}]")
            wp.where = f"{source}.waypoints[{i}]"
            xyz = list(wp.vector("position_m", 3))
            hold = wp.number("hold_s", 0.0)
            wp.finish()
            if hold < 0:
                raise ConfigError(f"{source}.waypoints[{i}].hold_s must be >= 0 s, got {hold:g}")
            item = xyz
        if not isinstance(item, (list, tuple)) or len(item) != 3:
            raise ConfigError(f"{source}.waypoints[{i}] must be [x, y, z] in metres or "
                              f"{{position_m: [x, y, z], hold_s: s}}, got {item!r}")
        wps.append([_as_number(v, f"{source}.waypoints[{i}][{j}]") for j, v in enumerate(item)])
        holds.append(hold)
    spec = MissionSpec(
        name=name, scene=scene, start_xyz=start_xyz, start_yaw_rad=start_yaw, waypoints_xyz=np.array(wps),
        hold_s=np.array(holds, dtype=float),
        goal_radius_m=root.number("goal_radius_m", positive=True),
        arrival_radius_m=root.number("arrival_radius_m", positive=True) if root.has("arrival_radius_m") else None,
        time_limit_s=root.number("time_limit_s", positive=True),
        cruise_speed_mps=root.number("cruise_speed_mps", 3.0, positive=True),
        condition=root.text("condition", "sunny"),
        description=root.text("description", ""),
    )
    root.finish()
    _check_mission_bounds(spec, source)
    if spec.arrival_radius_m > spec.goal_radius_m:
        raise ConfigError(f"{source}: arrival_radius_m {spec.arrival_radius_m:g} must not exceed "
                          f"goal_radius_m {spec.goal_radius_m:g} (the drone would declare arrival outside the goal)")
    if (spec.time_limit_s - float(spec.hold_s.sum())) * spec.cruise_speed_mps < spec.path_length_m:
        raise ConfigError(f"{source}: time_limit_s {spec.time_limit_s:g} is too short to fly "
                          f"{spec.path_length_m:.1f} m at {spec.cruise_speed_mps:g} m/s")
    return spec


def _check_mission_bounds(spec: MissionSpec, source: str) -> None:
    """Numbers that size an episode or decide it, against the drone's limits: the time limit at most
    :data:`MAX_FLIGHT_DURATION_S`, the cruise speed at most :data:`MAX_SPEED_MPS`, the goal radius at
    least :data:`MIN_GOAL_RADIUS_M` and smaller than the distance from the start to the goal (else
    the mission succeeds where it starts)."""
    if spec.time_limit_s > MAX_FLIGHT_DURATION_S:
        raise ConfigError(f"{source}.time_limit_s {spec.time_limit_s:g} s is above the limit of "
                          f"{MAX_FLIGHT_DURATION_S:g} s (20 min)")
    if spec.cruise_speed_mps > MAX_SPEED_MPS:
        raise ConfigError(f"{source}.cruise_speed_mps {spec.cruise_speed_mps:g} m/s is above the limit of "
                          f"{MAX_SPEED_MPS:g} m/s (the simulated quadrotor's top speed)")
    for key, r in (("goal_radius_m", spec.goal_radius_m), ("arrival_radius_m", spec.arrival_radius_m)):
        if r < MIN_GOAL_RADIUS_M:
            raise ConfigError(f"{source}.{key} {r:g} m is below the limit of {MIN_GOAL_RADIUS_M:g} m (the drone "
                              "cannot hold a position that closely; the mission could never succeed)")
    to_goal_m = float(np.linalg.norm(spec.goal_xyz - spec.start_xyz))
    if spec.goal_radius_m >= to_goal_m:
        raise ConfigError(f"{source}.goal_radius_m {spec.goal_radius_m:g} m is not below the {to_goal_m:.2f} m from the "
                          "start to the goal: the mission would succeed where it starts")
    if float(spec.hold_s.sum()) > spec.time_limit_s:
        raise ConfigError(f"{source}: the waypoints' hold_s ({float(spec.hold_s.sum()):g} s) exceed time_limit_s "
                          f"{spec.time_limit_s:g} s")


def load_mission(path_or_name: str | Path) -> MissionSpec:
    """Read a mission from a YAML file, or by name from ``flights/missions/`` (e.g. ``ci_small_hop``)."""
    path = Path(path_or_name)
    if path.suffix == "" and len(path.parts) == 1:
        path = FLIGHTS_DIR / "missions" / f"{path_or_name}.yaml"
    return parse_mission(read_yaml(path, "mission"), source=str(path))
