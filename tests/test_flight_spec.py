"""Flight specs (parsing, errors) and the planner (waypoints, timing, yaw modes, random flights)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from simvo.errors import ConfigError
from simvo.sim.flight_spec import (FLIGHTS_DIR, RandomExploreFlight, Rates, WaypointFlight, YawMode, check_rates,
                                   load_flight_spec, parse_flight_spec)
from simvo.sim.planner import plan_reference


def waypoint_spec(**overrides) -> dict:
    spec = {
        "name": "t", "type": "waypoints",
        "waypoints": [{"position_m": [0, 0, 2]}, {"position_m": [20, 0, 2], "speed_mps": 4.0},
                      {"position_m": [20, 20, 4], "speed_mps": 3.0}],
    }
    spec.update(overrides)
    return spec


def random_spec(**overrides) -> dict:
    spec = {"name": "r", "type": "random", "duration_s": 20.0, "speed_mps": [2.0, 4.0],
            "altitude_agl_m": [13.0, 17.0], "turn_rate_deg_s": [-40.0, 40.0], "maneuver_s": [2.0, 5.0],
            "boundary_margin_m": 3.0, "max_accel_mps2": 2.0}
    spec.update(overrides)
    return spec


@pytest.fixture(scope="module")
def ci_scene():
    from simvo.sim.scene import build_scene
    return build_scene("ci_small", render_size=(32, 32))


# ----------------------------------------------------------------------------- parsing


def test_every_preset_parses_and_names_its_scene():
    presets = sorted(FLIGHTS_DIR.glob("*.yaml"))
    assert {p.stem for p in presets} >= {"ci_small_short", "outdoor_survey", "random_explore"}
    for path in presets:
        spec = load_flight_spec(path)
        assert spec.name == path.stem
        assert spec.scene in ("ci_small", "outdoor", "urban")
        assert spec.rates == Rates()
    short = load_flight_spec("ci_small_short")  # by preset name
    assert isinstance(short, WaypointFlight) and short.scene == "ci_small"
    assert isinstance(load_flight_spec("random_explore"), RandomExploreFlight)


def test_parsed_values_and_units():
    spec = parse_flight_spec(waypoint_spec(
        yaw={"mode": "fixed", "angle_deg": 90},
        rates={"physics_hz": 1000, "control_hz": 500, "groundtruth_hz": 100, "camera_hz": 20}))
    assert spec.yaw.mode == "fixed" and spec.yaw.angle_rad == pytest.approx(math.pi / 2)
    assert spec.rates == Rates(1000, 500, 100, 20)
    assert spec.waypoints[0].speed_mps is None and spec.waypoints[2].speed_mps == 3.0
    np.testing.assert_array_equal(spec.waypoints[2].position_xyz, [20, 20, 4])
    r = parse_flight_spec(random_spec())
    assert r.turn_rate_range_rad_s == pytest.approx((-math.radians(40), math.radians(40)))
    assert r.speed_range_mps == (2.0, 4.0)


BAD_SPECS = {
    "nan position": waypoint_spec(waypoints=[{"position_m": [0, 0, float("nan")]},
                                             {"position_m": [5, 0, 2], "speed_mps": 2}]),
    "negative speed": waypoint_spec(waypoints=[{"position_m": [0, 0, 2]}, {"position_m": [5, 0, 2], "speed_mps": -1}]),
    "zero speed": waypoint_spec(waypoints=[{"position_m": [0, 0, 2]}, {"position_m": [5, 0, 2], "speed_mps": 0}]),
    "missing speed": waypoint_spec(waypoints=[{"position_m": [0, 0, 2]}, {"position_m": [5, 0, 2]}]),
    "missing name": {k: v for k, v in waypoint_spec().items() if k != "name"},
    "missing waypoints": {k: v for k, v in waypoint_spec().items() if k != "waypoints"},
    "one waypoint": waypoint_spec(waypoints=[{"position_m": [0, 0, 2]}]),
    "speed on the start": waypoint_spec(waypoints=[{"position_m": [0, 0, 2], "speed_mps": 3},
                                                   {"position_m": [5, 0, 2], "speed_mps": 2}]),
    "repeated waypoint": waypoint_spec(waypoints=[{"position_m": [0, 0, 2]}, {"position_m": [0, 0, 2], "speed_mps": 2}]),
    "short position": waypoint_spec(waypoints=[{"position_m": [0, 0]}, {"position_m": [5, 0, 2], "speed_mps": 2}]),
    "string number": waypoint_spec(max_accel_mps2="fast"),
    "unknown type": waypoint_spec(type="teleport"),
    "unknown key": waypoint_spec(sped=3),
    "unknown yaw mode": waypoint_spec(yaw={"mode": "spin"}),
    "fixed yaw without angle": waypoint_spec(yaw={"mode": "fixed"}),
    "lookat without target": waypoint_spec(yaw={"mode": "lookat"}),
    "control does not divide physics": waypoint_spec(rates={"physics_hz": 500, "control_hz": 300}),
    "groundtruth does not divide physics": waypoint_spec(rates={"physics_hz": 500, "groundtruth_hz": 300}),
    "camera does not divide groundtruth": waypoint_spec(rates={"groundtruth_hz": 100, "camera_hz": 30}),
    "fractional rate": waypoint_spec(rates={"physics_hz": 500.5}),
    "negative rate": waypoint_spec(rates={"control_hz": -250}),
    "bad altitude mode": waypoint_spec(altitude="sea"),
    "random range reversed": random_spec(speed_mps=[5.0, 2.0]),
    "random negative altitude": random_spec(altitude_agl_m=[-1.0, 5.0]),
    "random nan duration": random_spec(duration_s=float("nan")),
    "random too short": random_spec(duration_s=1.0),
    "random missing turn rate": {k: v for k, v in random_spec().items() if k != "turn_rate_deg_s"},
    "not a mapping": ["name", "t"],
}


@pytest.mark.parametrize("case", sorted(BAD_SPECS))
def test_bad_specs_raise_config_error(case):
    with pytest.raises(ConfigError):
        parse_flight_spec(BAD_SPECS[case], source=case)


def test_errors_name_the_file_and_key(tmp_path: Path):
    path = tmp_path / "bad.yaml"
    path.write_text("name: x\ntype: waypoints\nwaypoints:\n  - {position_m: [0, 0, 1]}\n"
                    "  - {position_m: [1, 0, 1], speed_mps: .nan}\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml.*waypoints\[1\]\.speed_mps must be finite"):
        load_flight_spec(path)
    path.write_text("name: [unclosed\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_flight_spec(path)
    with pytest.raises(ConfigError, match="presets: .*ci_small_short"):
        load_flight_spec("no_such_flight")


def test_check_rates():
    assert check_rates(500, 250, 100, 25) == (500, 250, 100, 25)
    assert check_rates(400.0, 200, 100) == (400, 200, 100)
    for bad in ((500, 300, 100), (500, 250, 70), (500, 250, 100, 30), (0, 250, 100), (True, 1, 1)):
        with pytest.raises(ConfigError):
            check_rates(*bad)


# ----------------------------------------------------------------------------- planner


def test_waypoint_reference_follows_the_rounded_path_and_starts_and_ends_at_rest():
    spec = parse_flight_spec(waypoint_spec(max_accel_mps2=3.0))
    ref = plan_reference(spec)
    points = np.array([w.position_xyz for w in spec.waypoints])
    np.testing.assert_allclose(ref.waypoints_xyz, points)
    miss = np.linalg.norm(ref.positions(ref.waypoint_times_s) - points, axis=1)
    assert miss[0] < 1e-3 and miss[-1] < 1e-3
    # the 90 deg corner is cut at 0.41 r, r = max(1, v^2 / a) = 3 m from the waypoint
    assert miss[1] == pytest.approx(3.0 * (math.sqrt(2) - 1), abs=0.1)
    for t in (0.0, ref.duration_s):
        s = ref.sample(t)
        assert np.linalg.norm(s.velocity_xyz) < 1e-9 and np.linalg.norm(s.acceleration_xyz) < 1e-9
    after = ref.sample(ref.duration_s + 5.0)
    np.testing.assert_allclose(after.position_xyz, ref.positions([ref.duration_s])[0], atol=1e-12)
    t = np.linspace(0, ref.duration_s, 3000)
    p = ref.positions(t)
    assert np.max(np.linalg.norm(ref.accelerations(t), axis=1)) <= 3.0 * 1.001
    # on the first leg (y = 0, z = 2) until the arc starts 3 m before the corner (the smoothing
    # blurs its start over about a metre)
    on_leg1 = p[:, 0] < 16.0
    assert np.max(np.abs(p[on_leg1, 1])) < 0.02 and np.max(np.abs(p[on_leg1, 2] - 2.0)) < 1e-3
    # the corner arc (radius 3 m) is flown at most at sqrt(0.8 a R)
    v_corner = np.linalg.norm(ref.sample(ref.waypoint_times_s[1]).velocity_xyz)
    assert v_corner <= math.sqrt(0.8 * 3.0 * 3.0) + 0.05
    # the climb on the last leg neither dips below nor overshoots the waypoints' heights
    assert p[:, 2].min() >= 2.0 - 1e-3 and p[:, 2].max() <= 4.0 + 1e-3


def test_long_straight_legs_fly_at_the_requested_speed():
    spec = parse_flight_spec(waypoint_spec(
        waypoints=[{"position_m": [0, 0, 5]}, {"position_m": [100, 0, 5], "speed_mps": 6.0},
                   {"position_m": [200, 0, 5], "speed_mps": 6.0}]))
    ref = plan_reference(spec)
    mid = ref.sample(ref.waypoint_times_s[1])
    np.testing.assert_allclose(mid.position_xyz, [100, 0, 5], atol=1e-6)  # straight on: passed exactly
    np.testing.assert_allclose(mid.velocity_xyz, [6.0, 0.0, 0.0], atol=1e-3)  # at full speed
    t = np.linspace(0, ref.duration_s, 2000)
    assert np.max(np.linalg.norm(ref.velocities(t), axis=1)) <= 6.0 + 1e-3
    assert np.max(np.abs(ref.positions(t)[:, 1:] - [0, 5])) < 1e-9  # never leaves the line
    # 200 m at 6 m/s, plus speeding up and slowing down at 0.75 x 4 m/s^2 (v / a in all) and the
    # 2 x 3 sigma = 1.2 s of rest the smoothing adds
    assert ref.duration_s == pytest.approx(200 / 6 + 6 / 3 + 6 * 0.2, abs=0.1)


def test_yaw_modes():
    spec = parse_flight_spec(waypoint_spec(
        waypoints=[{"position_m": [0, 0, 5]},
                   {"position_m": [40, 0, 5], "speed_mps": 5.0},
                   {"position_m": [40, 40, 5], "speed_mps": 5.0, "yaw": {"mode": "fixed", "angle_deg": -90}},
                   {"position_m": [0, 40, 5], "speed_mps": 5.0, "yaw": {"mode": "lookat", "target_m": [20, 20]}}]))
    ref = plan_reference(spec)
    k = ref.waypoint_times_s

    def wrapped(a):
        return (a + np.pi) % (2 * np.pi) - np.pi

    # velocity: facing north along the first leg
    assert wrapped(ref.sample((k[0] + k[1]) / 2).yaw_rad) == pytest.approx(0.0, abs=0.01)
    # fixed: -90 deg (east) in the middle of the second leg, while flying west
    assert wrapped(ref.sample((k[1] + k[2]) / 2).yaw_rad) == pytest.approx(-np.pi / 2, abs=1e-2)
    # lookat: facing the centre of the square from the middle of the third leg
    s = ref.sample((k[2] + k[3]) / 2)
    to_target = np.arctan2(20 - s.position_xyz[1], 20 - s.position_xyz[0])
    assert wrapped(s.yaw_rad - to_target) == pytest.approx(0.0, abs=0.05)
    # smooth: the yaw rate is the derivative of the yaw and stays bounded
    t = np.linspace(0, ref.duration_s, 4000)
    rate = np.array([ref.sample(x).yaw_rate_rad_s for x in t])
    np.testing.assert_allclose(rate[1:-1], np.gradient(ref.yaws(t), t)[1:-1], atol=2e-3)
    assert np.max(np.abs(rate)) < 2.5


def test_agl_waypoints_need_a_scene_and_follow_the_ground(ci_scene):
    spec = parse_flight_spec(waypoint_spec(altitude="agl"))
    with pytest.raises(ConfigError, match="above ground"):
        plan_reference(spec)
    ref = plan_reference(spec, scene=ci_scene)  # flat ground at z = 0: same heights
    np.testing.assert_allclose(ref.positions([ref.duration_s])[0], [20, 20, 4], atol=1e-4)

    class Hills:  # rolling ground 3 sin(x / 20) m
        def ground_height_m(self, x, y):
            return 3.0 * np.sin(np.asarray(x, float) / 20.0) + 0.0 * np.asarray(y, float)

    spec = parse_flight_spec(waypoint_spec(altitude="agl", max_accel_mps2=3.0, waypoints=[
        {"position_m": [0, 0, 10]}, {"position_m": [200, 0, 10], "speed_mps": 6.0}]))
    ref = plan_reference(spec, scene=Hills())
    t = np.linspace(0, ref.duration_s, 3000)
    p = ref.positions(t)
    agl = p[:, 2] - Hills().ground_height_m(p[:, 0], p[:, 1])
    assert agl.min() > 10.0 - 0.3 and agl.max() < 10.0 + 3.0  # over the hill tops, not into them
    assert np.max(np.linalg.norm(ref.accelerations(t), axis=1)) <= 3.0 * 1.001


def test_random_flights_are_seeded_and_stay_in_the_scene(ci_scene):
    spec = parse_flight_spec(random_spec())
    a = plan_reference(spec, scene=ci_scene, seed=1)
    b = plan_reference(spec, scene=ci_scene, seed=1)
    c = plan_reference(spec, scene=ci_scene, seed=2)
    t = np.linspace(0, spec.duration_s, 1000)
    np.testing.assert_array_equal(a.positions(t), b.positions(t))
    assert np.max(np.abs(a.positions(t) - c.positions(t))) > 1.0
    assert a.duration_s == pytest.approx(spec.duration_s)
    for ref in (a, c):
        p = ref.positions(t)
        assert np.all(ci_scene.bounds.contains(p))
        speed = np.linalg.norm(ref.velocities(t)[:, :2], axis=1)
        assert speed.max() <= spec.speed_range_mps[1] * 1.1
        # starts in the air above the spawn and stays in its altitude range (flat ground at z = 0)
        np.testing.assert_allclose(p[0, :2], ci_scene.spawn_pose.position_xyz[:2], atol=1e-3)
        assert np.all(p[:, 2] > spec.altitude_agl_range_m[0] - 0.5)
        assert np.all(p[:, 2] < spec.altitude_agl_range_m[1] + 0.5)
        np.testing.assert_allclose(ref.sample(ref.duration_s).velocity_xyz, 0.0, atol=1e-9)


def test_random_flights_refuse_to_fly_among_obstacles(ci_scene):
    spec = parse_flight_spec(random_spec(altitude_agl_m=[3.0, 8.0]))
    with pytest.raises(ConfigError, match="obstacle ceiling"):
        plan_reference(spec, scene=ci_scene)
    with pytest.raises(ConfigError, match="needs a scene"):
        plan_reference(parse_flight_spec(random_spec()))
    with pytest.raises(ConfigError, match="no room"):
        plan_reference(parse_flight_spec(random_spec(boundary_margin_m=30.0)), scene=ci_scene)


def test_yaw_mode_dataclass_defaults():
    assert YawMode().mode == "velocity"
