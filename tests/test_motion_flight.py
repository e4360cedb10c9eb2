"""Motion flights (type: motions): parsing, limits, primitives, clearance from the scene, and flying them."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from simvo.errors import ConfigError
from simvo.sim.clearance import SceneClearance
from simvo.sim.flight_spec import MOTION_PRIMITIVES, MotionFlight, load_flight_spec, parse_flight_spec
from simvo.sim.motion_flight import trapezoid_profile
from simvo.sim.physics import simulate_flight
from simvo.sim.planner import plan_reference
from simvo.sim.scene import build_scene

SEEDS = range(8)


@pytest.fixture(scope="module")
def ci():
    return build_scene("ci_small", render_size=(16, 16))


@pytest.fixture(scope="module")
def clearance(ci):
    return SceneClearance(ci)


@pytest.fixture(scope="module")
def spec():
    return load_flight_spec("ci_motion")


@pytest.fixture(scope="module")
def refs(ci, spec):
    return {seed: plan_reference(spec, scene=ci, seed=seed) for seed in SEEDS}


def test_the_preset_parses_with_the_mission_limits(spec):
    assert isinstance(spec, MotionFlight) and spec.scene == "ci_small" and spec.duration_s == 20.0
    assert spec.altitude_agl_range_m == (2.0, 6.0)
    assert spec.speed_range_mps == (1.0, 5.0) and spec.climb_rate_range_mps == (0.5, 2.0)
    assert spec.yaw_rate_range_rad_s[1] == pytest.approx(math.radians(57.2)) and spec.yaw_rate_range_rad_s[1] < 1.0
    assert dict(spec.primitive_weights)["forward"] == 2.5 and [p for p, _ in spec.primitive_weights] == list(
        MOTION_PRIMITIVES)
    assert spec.clearance_m == 1.5


def motions(**kw):
    d = {"name": "m", "type": "motions", "duration_s": 10.0}
    d.update(kw)
    return d


@pytest.mark.parametrize("bad, match", [
    (motions(primitives={"hover": 0.0}), "at least one primitive"),
    (motions(primitives={"loop": 1.0}), "unknown key"),
    (motions(yaw={"mode": "velocity"}), "chooses its own headings"),
    (motions(altitude_agl_m=[3.0, 3.5]), "at least 1 m"),
    (motions(speed_mps=[2.0, 1.0]), "min <= max"),
    (motions(clearance_m=-1.0), ">= 0"),
    (motions(duration_s=0.0), "> 0"),
])
def test_bad_motion_specs(bad, match):
    with pytest.raises(ConfigError, match=match):
        parse_flight_spec(bad, "test.yaml")


def test_trapezoid_profile():
    s = trapezoid_profile(10.0, 5.0, 2.5, dt_s=0.01)
    v = np.diff(s) / 0.01
    # the steepest step straddles the peak: 5 m/s less half a step of 2.5 m/s^2
    assert s[0] == 0.0 and s[-1] == 10.0 and v.max() == pytest.approx(5.0 - 2.5 * 0.01 / 2, abs=1e-9)
    # 2 s up to 5 m/s (5 m), 0 s of cruise, 2 s down: 4 s in all
    assert (len(s) - 1) * 0.01 == pytest.approx(4.0, abs=0.011)
    short = trapezoid_profile(-1.0, 5.0, 2.5, dt_s=0.01)  # a triangle to sqrt(2.5) m/s, backwards
    step_s = 2 * math.sqrt(1.0 / 2.5) / (len(short) - 1)  # the samples spread evenly over the move
    top = np.abs(np.diff(short) / step_s).max()
    assert short[-1] == -1.0 and math.sqrt(2.5) - 2.5 * step_s <= top <= math.sqrt(2.5)
    assert trapezoid_profile(0.0, 1.0, 1.0).tolist() == [0.0]


def test_flights_are_seeded_low_within_the_limits_and_clear_of_the_scene(ci, spec, refs, clearance):
    again = plan_reference(spec, scene=ci, seed=3)
    t = np.linspace(0.0, 20.0, 2001)
    np.testing.assert_array_equal(again.positions(t), refs[3].positions(t))
    assert np.max(np.abs(refs[3].positions(t) - refs[4].positions(t))) > 1.0
    lo_xy = np.asarray(ci.bounds.min_xyz)[:2] + spec.boundary_margin_m
    hi_xy = np.asarray(ci.bounds.max_xyz)[:2] - spec.boundary_margin_m
    for seed, ref in refs.items():
        assert ref.duration_s == pytest.approx(spec.duration_s, abs=0.06)
        tt = np.arange(0.0, ref.duration_s, 0.01)
        p, v, a = ref.positions(tt), ref.velocities(tt), ref.accelerations(tt)
        yaw_rate = np.array([s.yaw_rate_rad_s for s in ref.sample_many(tt)])
        agl = p[:, 2] - ci.ground_height_m(p[:, 0], p[:, 1])
        assert np.all((agl > 2.0 - 0.02) & (agl < 6.0 + 0.02)), (seed, agl.min(), agl.max())
        assert np.all((p[:, :2] > lo_xy - 0.02) & (p[:, :2] < hi_xy + 0.02)), seed
        assert np.hypot(v[:, 0], v[:, 1]).max() <= 5.0 * 1.01
        assert np.abs(v[:, 2]).max() <= 2.0 * 1.01
        assert np.abs(yaw_rate).max() <= 1.0
        assert np.linalg.norm(a, axis=1).max() <= spec.max_accel_mps2 * 1.05
        # from rest, to rest
        np.testing.assert_allclose(ref.sample(0.0).velocity_xyz, 0.0, atol=1e-9)
        np.testing.assert_allclose(ref.sample(ref.duration_s).velocity_xyz, 0.0, atol=1e-9)
        # the planned path keeps its clearance (the smoothing rounds stops between legs by centimetres)
        assert clearance(p[::10]).min() >= spec.clearance_m - 0.05, seed
        # primitives tile the flight in order
        ends = [(a0, b0) for _, a0, b0 in ref.primitives]
        assert all(b0 > a0 for a0, b0 in ends) and all(ends[i][1] == pytest.approx(ends[i + 1][0])
                                                      for i in range(len(ends) - 1))


def test_flights_hold_every_motion_missions_produce(refs):
    """Over the seeds: every primitive, hovers (speed 0), and speeds spread from 0 to near the 5 m/s limit."""
    names = {n for ref in refs.values() for n, _, _ in ref.primitives}
    assert names == set(MOTION_PRIMITIVES)
    speeds = np.concatenate([np.linalg.norm(r.velocities(np.arange(0, r.duration_s, 0.04))[:, :2], axis=1)
                             for r in refs.values()])
    assert np.mean(speeds < 0.05) > 0.1 and speeds.max() > 4.0
    assert np.mean(speeds > 2.0) > 0.1


@pytest.mark.parametrize("seed", [0, 5])
def test_flying_a_motion_flight_touches_nothing(ci, spec, clearance, seed):
    """The physics raises at the first contact with the scene; the flown path keeps its clearance."""
    rec = simulate_flight(ci, spec, seed=seed)
    assert rec.position_error_m().max() < 0.05
    assert clearance(rec.position_xyz[::10]).min() > spec.clearance_m - 0.1


def test_clearance_is_the_gap_between_the_drone_and_the_nearest_geom(ci, clearance):
    """Right above ball_a (a sphere) the gap is from the drone's lowest collision geom bottom to the ball's top."""
    m = ci.model
    gid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "ball_a")
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    centre, radius = d.geom_xpos[gid].copy(), float(m.geom_size[gid, 0])
    drone = clearance.drone
    half = [m.geom_size[g, 2] if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX else m.geom_size[g, 1]
            for g in drone.collision_geom_ids]
    bottom = min(m.geom_pos[g, 2] - h for g, h in zip(drone.collision_geom_ids, half))
    p = centre + [0.0, 0.0, radius + 0.8]
    name, gap = clearance.nearest_geom(p)
    assert name == "ball_a" and gap == pytest.approx(0.8 + bottom, abs=1e-6)
    # pruning by bounding spheres gives the brute-force minimum
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(-18, 18, 40), rng.uniform(-18, 18, 40), rng.uniform(1, 8, 40)])
    ft = np.zeros(6)
    brute = []
    for q in pts:
        clearance._place(q)
        brute.append(min(mujoco.mj_geomDistance(m, clearance.data, int(g), int(s), 20.0, ft)
                         for g in drone.collision_geom_ids for s in clearance.scene_geom_ids))
    np.testing.assert_allclose(clearance(pts), brute, atol=1e-12)


def test_recipe_v2_mixes_motion_and_explore_flights_that_keep_their_clearance(tmp_path, ci, clearance):
    """model/ci/recipe_v2.yaml: 12 low motion and 4 high explore training flights per climate (two
    splits), 2+2 in validation and test, no seed shared between splits, and every motion flight of it
    plans clear of the scene."""
    from simvo.jobs.generate import plan_recipe
    from simvo.resources import data_dir

    jobs = plan_recipe(data_dir("model") / "ci" / "recipe_v2.yaml", tmp_path)
    by_split: dict[str, list] = {}
    for j in jobs:
        by_split.setdefault(Path(j.out_root).name, []).append(j)
    counts = {s: {f: sum(1 for j in js if j.flight == f and j.climate == "sunny") for f in ("ci_motion", "ci_explore")}
              for s, js in by_split.items()}
    assert counts == {"train": {"ci_motion": 12, "ci_explore": 0}, "train_high": {"ci_motion": 0, "ci_explore": 4},
                      "val": {"ci_motion": 2, "ci_explore": 2}, "test": {"ci_motion": 2, "ci_explore": 2}}
    assert all(j.resolution_px == 128 and "depth" in j.views for j in jobs)
    seeds = {s: {(j.flight, j.seed) for j in js} for s, js in by_split.items()}
    splits = list(seeds)
    for i, a in enumerate(splits):
        for b in splits[i + 1:]:
            assert not seeds[a] & seeds[b], (a, b)
    spec = load_flight_spec("ci_motion")
    for _, seed in sorted(s for split in seeds.values() for s in split if s[0] == "ci_motion"):
        ref = plan_reference(spec, scene=ci, seed=seed)
        p = ref.positions(np.arange(0.0, ref.duration_s, 0.1))
        assert clearance(p).min() >= spec.clearance_m - 0.05, seed
