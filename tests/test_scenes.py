"""Scenes and the quadrotor model: every scene x condition x season compiles and simulates
without MuJoCo warnings, procedural scenes are reproducible from their seed, the class table
covers every geom, and the drone's mass, cameras, hover and rotor spin directions are right."""

from __future__ import annotations

import re

import mujoco
import numpy as np
import pytest

from simvo import geometry as geo
from simvo.errors import ConfigError
from simvo.sim import batching
from simvo.sim.drone import HOVER_THRUST_N, MOTOR_NAMES, drone_from_model
from simvo.sim.scene import (CLASS_IDS, CLASS_NAMES, CONDITION_DIGIT, CONDITIONS, SCENE_NAMES, SCENES_DIR, SEASONS,
                             build_scene, configure_onboard_rendering)

_CACHE: dict = {}


def scene(name="ci_small", condition="sunny", season="summer", seed=0):
    key = (name, condition, season, seed)
    if key not in _CACHE:
        _CACHE[key] = build_scene(name, condition, season, seed=seed, render_size=(64, 64))
    return _CACHE[key]


def hover(model, seconds: float) -> mujoco.MjData:
    """Start from the ``hover`` keyframe and step open loop."""
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("hover").id)
    for _ in range(int(round(seconds / model.opt.timestep))):
        mujoco.mj_step(model, data)
    return data


def warnings_of(data) -> dict[str, int]:
    return {mujoco.mjtWarning(i).name: int(w.number) for i, w in enumerate(data.warning) if w.number}


# ----------------------------------------------------------------------------- scenes


@pytest.mark.slow
@pytest.mark.parametrize("condition", CONDITIONS)
@pytest.mark.parametrize("name", SCENE_NAMES)
def test_every_scene_and_condition_simulates_one_second_without_warnings(name, condition):
    b = scene(name, condition)
    data = hover(b.model, 1.0)
    assert warnings_of(data) == {}
    assert data.ncon == 0  # the spawn is clear
    assert np.linalg.norm(data.qpos[:3] - b.spawn_pose.position_xyz) < 0.01


@pytest.mark.slow
@pytest.mark.parametrize("season", SEASONS)
@pytest.mark.parametrize("name", SCENE_NAMES)
def test_every_scene_and_season_simulates_one_second_without_warnings(name, season):
    b = scene(name, "cloudy", season)
    data = hover(b.model, 1.0)
    assert warnings_of(data) == {}
    assert np.linalg.norm(data.qpos[:3] - b.spawn_pose.position_xyz) < 0.01


def test_conditions_set_light_sky_and_fog():
    m = {c: scene("ci_small", c).model for c in CONDITIONS}
    extent = m["sunny"].stat.extent
    assert extent == pytest.approx(100.0)
    fogend_m = {c: m[c].vis.map.fogend * extent for c in CONDITIONS}
    assert fogend_m["foggy"] == pytest.approx(120.0, rel=1e-6)
    assert fogend_m["foggy"] < fogend_m["cloudy"] < fogend_m["sunset"] < fogend_m["sunny"]
    sun_elevation_deg = {c: np.degrees(np.arcsin(-m[c].light("sun").dir[2] / np.linalg.norm(m[c].light("sun").dir)))
                         for c in CONDITIONS}
    assert sun_elevation_deg["sunset"] < 10 < 50 < sun_elevation_deg["sunny"]
    assert m["sunset"].light("sun").diffuse[0] > 1.5 * m["sunset"].light("sun").diffuse[2]  # orange
    assert bool(m["sunny"].light("sun").castshadow) and not bool(m["cloudy"].light("sun").castshadow)
    skies = {c: m[c].tex_data[m[c].tex_adr[m[c].texture("sky").id]:][:3].tolist() for c in CONDITIONS}
    assert len({tuple(v) for v in skies.values()}) == 4
    assert CONDITION_DIGIT == {"sunny": 0, "sunset": 1, "foggy": 2, "cloudy": 3}


def test_seasons_change_the_palettes():
    rgba = {s: {n: scene("ci_small", "sunny", s).model.material(n).rgba.copy() for n in ("ground", "crown_0")}
            for s in SEASONS}
    assert rgba["winter"]["ground"][:3].min() > 0.9  # snow
    assert rgba["fall"]["crown_0"][0] > rgba["fall"]["crown_0"][1] > rgba["summer"]["crown_0"][2]  # orange leaves
    assert rgba["summer"]["crown_0"][1] > rgba["summer"]["crown_0"][0]  # green leaves
    assert len({tuple(v["crown_0"]) for v in rgba.values()}) == 4


@pytest.mark.slow
def test_every_geom_has_a_class_and_the_table_matches_the_mjcf():
    for name in SCENE_NAMES:
        b = scene(name)
        m = b.model
        assert b.class_id_of_geom.shape == (m.ngeom,)
        assert b.class_names == CLASS_NAMES and CLASS_IDS["sky"] == 0
        drone = drone_from_model(m)
        assert np.all(b.class_id_of_geom[drone.geom_ids] == CLASS_IDS["drone"])
        others = np.setdiff1d(np.arange(m.ngeom), drone.geom_ids)
        assert np.all((b.class_id_of_geom[others] >= 1) & (b.class_id_of_geom[others] < CLASS_IDS["drone"]))
    # classes.xml states the ids by class name
    text = (SCENES_DIR / "common" / "classes.xml").read_text()
    for cls, user in re.findall(r'<default class="(\w+)"><geom user="(\d+)"/>', text):
        assert CLASS_IDS[cls] == int(user)
    m = scene("outdoor").model
    ids = scene("outdoor").class_id_of_geom
    assert ids[m.geom("terrain").id] == CLASS_IDS["ground"]
    assert ids[m.geom("tree_0000_crown").id] == CLASS_IDS["tree"]
    assert ids[m.geom("rock_000").id] == CLASS_IDS["rock"]
    assert ids[m.geom("house_00_roof").id] == CLASS_IDS["building"]
    assert {CLASS_NAMES[i] for i in np.unique(scene("urban").class_id_of_geom)} >= {"ground", "road", "building", "tree"}


def test_class_image_maps_background_to_sky():
    b = scene("ci_small")
    g = b.model.geom("box_a").id
    img = b.class_image(np.array([[-1, g], [b.model.geom("ground").id, -1]]))
    assert img.tolist() == [[0, CLASS_IDS["obstacle"]], [CLASS_IDS["ground"], 0]]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["outdoor", "urban"])
def test_procedural_scenes_are_reproducible_from_the_seed(name):
    a = build_scene(name, seed=3, render_size=(32, 32))
    b = build_scene(name, seed=3, render_size=(32, 32))
    c = build_scene(name, seed=4, render_size=(32, 32))
    assert a.mjcf_xml == b.mjcf_xml
    assert a.mjcf_xml != c.mjcf_xml
    assert a.model.ngeom == b.model.ngeom


def test_ci_small_is_static_and_cheap_to_render():
    assert build_scene("ci_small", seed=1).mjcf_xml == build_scene("ci_small", seed=2).mjcf_xml
    m = build_scene("ci_small", render_size=(320, 200)).model
    assert (m.vis.global_.offwidth, m.vis.global_.offheight) == (320, 200)
    assert m.vis.quality.shadowsize == 0 and m.vis.quality.offsamples == 0
    assert build_scene("ci_small", shadow_size=1024).model.vis.quality.shadowsize == 1024


def test_bad_build_arguments_raise_config_error():
    for kwargs in ({"name": "moon"}, {"condition": "rainy"}, {"season": "monsoon"}, {"render_size": (0, 64)},
                   {"render_size": "big"}, {"quality": "ultra"}):
        with pytest.raises(ConfigError):
            build_scene(**kwargs)


def test_fast_quality_drops_shadows_and_multisampling_only():
    full, fast = scene("urban").model, build_scene("urban", render_size=(64, 64), quality="fast").model
    assert (full.vis.quality.shadowsize, full.vis.quality.offsamples) == (2048, 4)
    assert (fast.vis.quality.shadowsize, fast.vis.quality.offsamples) == (0, 0)
    assert fast.ngeom == full.ngeom and np.array_equal(fast.geom_pos, full.geom_pos)
    assert build_scene("urban", quality="fast", shadow_size=512).model.vis.quality.shadowsize == 512


@pytest.mark.slow
def test_outdoor_ground_height_matches_the_rendered_terrain():
    """The planner's ground height, the physics hfield and the drawn terrain tiles agree (rays)."""
    b = scene("outdoor")
    m = b.model
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    terrain = m.geom("terrain").id
    tiles = {i for i in range(m.ngeom) if (m.geom(i).name.startswith("terrain_")
                                           and batching.LOD_SUFFIX not in m.geom(i).name)}
    assert m.geom_group[terrain] == batching.COLLISION_ONLY_GROUP and len(tiles) == 64
    physics_only = np.array([g == batching.COLLISION_ONLY_GROUP for g in range(6)], np.uint8)
    rng = np.random.default_rng(0)
    checked = 0
    geomid = np.array([-1], dtype=np.int32)
    for x, y in rng.uniform(-400, 400, size=(60, 2)):
        start = np.array([x, y, 500.0])
        down = np.array([0.0, 0.0, -1.0])
        dist_physics = mujoco.mj_ray(m, d, start, down, physics_only, 1, -1, geomid)
        if geomid[0] != terrain:
            continue  # a tree or rock is in the way
        hits = [h for h in (mujoco.mj_rayMesh(m, d, t, start, down) for t in tiles) if h >= 0]
        assert len(hits) == 1  # the full-detail tiles cover the ground once
        dist_drawn = hits[0]
        assert 500.0 - dist_physics == pytest.approx(float(b.ground_height_m(x, y)), abs=0.15)
        assert dist_drawn == pytest.approx(dist_physics, abs=2e-3)  # same triangles, float32 vertices
        checked += 1
    assert checked > 30
    assert b.ground_height_m(0.0, 0.0) == pytest.approx(0.0, abs=1e-6)  # the clearing
    assert b.bounds.contains(b.spawn_pose.position_xyz)


def test_the_map_says_where_the_ground_is_level():
    """ci_small and urban stand on a level plane at z = 0 (the VIO's ground ratios refer to it);
    outdoor's terrain is not level, so there is no flat-ground prior to give the flight stack."""
    assert scene("ci_small").level_ground_z_m() == 0.0
    assert scene("urban").level_ground_z_m() == 0.0
    assert scene("outdoor").level_ground_z_m() is None


def test_onboard_rendering_flags():
    b = scene("ci_small")
    scn = mujoco.MjvScene(b.model, maxgeom=100)
    opt = mujoco.MjvOption()
    configure_onboard_rendering(scn, opt)
    assert scn.flags[mujoco.mjtRndFlag.mjRND_FOG] == 1
    assert opt.geomgroup[2] == 0 and opt.geomgroup[3] == 0 and opt.geomgroup[0] == 1
    assert set(b.model.geom_group[drone_from_model(b.model).geom_ids]) <= {2, 3}
    # scene geoms: drawn as written (0), merged visual meshes (1) or physics-only (4), never the drone's groups
    assert set(b.model.geom_group[b.class_id_of_geom != CLASS_IDS["drone"]]) == {0, 1, 4}
    assert opt.geomgroup[1] == 1 and opt.geomgroup[4] == 0


# ----------------------------------------------------------------------------- the quadrotor


def drone_scene() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(SCENES_DIR / "drone" / "scene.xml"))


def test_drone_mass_inertia_and_rotors():
    m = drone_scene()
    drone = drone_from_model(m)
    assert drone.mass_kg == pytest.approx(1.325)
    # 0.725 kg box 0.18 x 0.12 x 0.06 m + 4 x 0.15 kg at (+-0.14, +-0.18, 0) m (README)
    box = 0.725 / 12 * np.array([0.12**2 + 0.06**2, 0.18**2 + 0.06**2, 0.18**2 + 0.12**2])
    rotors = 4 * 0.15 * np.array([0.18**2, 0.14**2, 0.14**2 + 0.18**2])
    np.testing.assert_allclose(drone.inertia_kgm2, box + rotors, rtol=1e-6)
    np.testing.assert_allclose(np.abs(drone.rotor_xy_m), [[0.14, 0.18]] * 4)
    np.testing.assert_allclose(drone.thrust_range_n, [[0.0, 13.0]] * 4)
    assert HOVER_THRUST_N == pytest.approx(3.2496, abs=1e-4)
    # diagonally opposite rotors spin the same way: equal reaction-torque signs on each diagonal
    k = dict(zip(MOTOR_NAMES, drone.yaw_torque_per_thrust_m))
    assert k["thrust_fr"] == k["thrust_rl"] == pytest.approx(-0.0201)
    assert k["thrust_fl"] == k["thrust_rr"] == pytest.approx(0.0201)
    f = np.array([1.0, 2.0, 3.0, 4.0])
    wrench = drone.mixer @ f
    np.testing.assert_allclose(drone.thrusts_from_wrench(wrench[0], wrench[1:]), f)
    assert np.allclose(m.site("imu").pos, 0.0) and m.site("imu").bodyid == drone.body_id


def test_drone_hover_keyframe_holds_position_for_two_seconds():
    for model in (drone_scene(), scene("ci_small").model):
        start = model.key("hover").qpos[:3].copy()
        data = hover(model, 2.0)
        assert np.linalg.norm(data.qpos[:3] - start) < 0.03
        assert np.linalg.norm(data.qvel) < 0.02
        assert warnings_of(data) == {}


def _spin(delta_n: dict[str, float], seconds: float = 0.5):
    m = drone_scene()
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("hover").id)
    drone = drone_from_model(m)
    for name, delta in delta_n.items():
        d.ctrl[drone.actuator_ids[MOTOR_NAMES.index(name)]] += delta
    for _ in range(int(seconds / m.opt.timestep)):
        mujoco.mj_step(m, d)
    return d.qvel[3:6].copy(), d.qpos[3:7].copy()


def test_raising_the_cw_rotors_yaws_the_body_counter_clockwise():
    # front-left and rear-right spin clockwise seen from above: their drag torque on the air is
    # clockwise, so the reaction on the body is counter-clockwise (+z in the z-up world)
    rate, quat = _spin({"thrust_fl": 0.3, "thrust_rr": 0.3, "thrust_fr": -0.3, "thrust_rl": -0.3})
    yaw = geo.rotmat_to_euler_yxz(geo.quat_to_rotmat(quat))  # pure yaw: only the z angle moves
    expected_rate = 4 * 0.3 * 0.0201 / 0.0340275 * 0.5  # tau_z / I_zz * t
    assert rate[2] == pytest.approx(expected_rate, rel=0.02)
    assert abs(rate[0]) < 1e-6 and abs(rate[1]) < 1e-6
    assert yaw[2] > 0


def test_roll_and_pitch_commands_do_not_couple_into_yaw():
    roll_rate, _ = _spin({"thrust_fl": 0.1, "thrust_rl": 0.1, "thrust_fr": -0.1, "thrust_rr": -0.1}, 0.3)
    assert roll_rate[0] > 0.3  # left side up: positive roll about the FLU x axis
    assert abs(roll_rate[2]) < 1e-6
    pitch_rate, _ = _spin({"thrust_fl": -0.1, "thrust_fr": -0.1, "thrust_rl": 0.1, "thrust_rr": 0.1}, 0.3)
    assert pitch_rate[1] > 0.3  # rear up: nose down, positive pitch about the FLU y axis
    assert abs(pitch_rate[2]) < 1e-6


def test_cameras_follow_mid_air_layout():
    m = drone_scene()
    drone = drone_from_model(m)
    for name in ("color_left", "color_right", "color_down"):
        cam = m.camera(name)
        assert cam.bodyid == drone.body_id and cam.fovy == pytest.approx(90.0)
    R = {n: geo.quat_to_rotmat(m.camera(n).quat) for n in ("color_left", "color_right", "color_down")}
    # MuJoCo cameras look along -z with +y up; axes expressed in the FLU body
    np.testing.assert_allclose(-R["color_left"][:, 2], [1, 0, 0], atol=1e-12)  # forward
    np.testing.assert_allclose(R["color_left"][:, 1], [0, 0, 1], atol=1e-12)  # image up = body up
    np.testing.assert_allclose(R["color_left"][:, 0], [0, -1, 0], atol=1e-12)  # image right = body right
    np.testing.assert_allclose(R["color_right"], R["color_left"], atol=1e-12)
    np.testing.assert_allclose(m.camera("color_right").pos, [0, -1, 0])  # 1 m to the right (FLU -y)
    np.testing.assert_allclose(m.camera("color_left").pos, [0, 0, 0])
    np.testing.assert_allclose(-R["color_down"][:, 2], [0, 0, -1], atol=1e-12)  # looks down
    np.testing.assert_allclose(R["color_down"][:, 1], [1, 0, 0], atol=1e-12)  # image top = forward
    # in OpenCV axes (x right, y down, z forward) color_left matches geometry.R_BODY_CAM via FRD
    R_frd_cv = geo.R_FRD_FLU @ R["color_left"] @ geo.R_CV_GL
    np.testing.assert_allclose(R_frd_cv, geo.R_BODY_CAM, atol=1e-12)


# ----------------------------------------------------------------------------- batched visuals

_UNBATCHED: dict = {}


def unbatched(name: str):
    """The same scene drawn geom by geom (no merged visual meshes), cached."""
    if name not in _UNBATCHED:
        _UNBATCHED[name] = build_scene(name, render_size=(64, 64), batch_visuals=False)
    return _UNBATCHED[name]


def _drawn_geoms(model: mujoco.MjModel) -> int:
    """Geoms an onboard camera draws (mjv_updateScene skips hidden groups)."""
    scn = mujoco.MjvScene(model, maxgeom=20000)
    opt = mujoco.MjvOption()
    configure_onboard_rendering(scn, opt)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    cam = mujoco.MjvCamera()
    cam.type, cam.fixedcamid = mujoco.mjtCamera.mjCAMERA_FIXED, model.camera("color_left").id
    mujoco.mjv_updateScene(model, data, opt, None, cam, mujoco.mjtCatBit.mjCAT_ALL, scn)
    return scn.ngeom


@pytest.mark.parametrize("name", ["ci_small", "outdoor", "urban"])
def test_batching_keeps_every_collision_geom_and_hides_it_from_cameras(name):
    a, b = unbatched(name).model, scene(name).model
    names = [a.geom(i).name for i in range(a.ngeom)]
    ids = np.array([b.geom(n).id for n in names])
    for field in ("geom_type", "geom_size", "geom_pos", "geom_quat", "geom_contype", "geom_conaffinity",
                  "geom_condim", "geom_friction", "geom_user", "geom_dataid", "geom_matid"):
        np.testing.assert_array_equal(getattr(b, field)[ids], getattr(a, field), err_msg=field)
    hidden = b.geom_group[ids] == batching.COLLISION_ONLY_GROUP
    assert set(b.geom_group[ids][~hidden]) <= {0, 2, 3}
    # ci_small: its 38 tree and building geoms; its checkered obstacles (builtin cube maps) stay drawn
    assert hidden.sum() > {"outdoor": 0.9, "urban": 0.8, "ci_small": 0.55}[name] * a.ngeom
    # the visual meshes: no contacts, no mass, a scene class, drawn group
    extra = np.setdiff1d(np.arange(b.ngeom), ids)
    assert extra.size and np.all(b.geom_type[extra] == mujoco.mjtGeom.mjGEOM_MESH)
    assert np.all((b.geom_contype[extra] == 0) & (b.geom_conaffinity[extra] == 0))
    assert np.all(b.geom_group[extra] == batching.VISUAL_BATCH_GROUP) and np.all(b.geom_bodyid[extra] == 0)
    cls = scene(name).class_id_of_geom[extra]
    assert np.all((cls >= 1) & (cls < CLASS_IDS["drone"]))
    # every hidden geom's material and class is drawn by a visual mesh
    kinds = {(b.material(b.geom_matid[g]).name.removesuffix("__uv"), int(b.geom_user[g, 0])) for g in extra}
    assert {(a.material(a.geom_matid[g]).name, int(a.geom_user[g, 0])) for g in np.flatnonzero(hidden)} <= kinds
    assert _drawn_geoms(b) < _drawn_geoms(a) / {"outdoor": 15, "urban": 3, "ci_small": 2.5}[name]


@pytest.mark.slow
def test_batched_scene_recompiles_from_its_mjcf_and_assets():
    b = scene("outdoor")
    m = mujoco.MjModel.from_xml_string(b.mjcf_xml, b.assets)
    counts = ("ngeom", "nmesh", "nmeshvert", "nmeshface")
    assert [getattr(m, c) for c in counts] == [getattr(b.model, c) for c in counts]
    again = build_scene("outdoor", seed=0, render_size=(64, 64))
    assert again.mjcf_xml == b.mjcf_xml
    assert all(again.assets[k] == v for k, v in b.assets.items() if k.startswith("batch/"))


def _views(name: str) -> list[tuple[np.ndarray, float, float]]:
    """(position, yaw, pitch-down) of test views: the spawn, and one near a forest or down a street."""
    if name == "outdoor":
        m = unbatched(name).model
        trunks = np.array([m.geom_pos[i] for i in range(m.ngeom) if m.geom(i).name.endswith("_trunk")])
        t = trunks[np.argmin(np.hypot(trunks[:, 0] - 120, trunks[:, 1] - 80))]
        p = t + np.array([-30.0, -10.0, 0.0])
        p[2] = float(unbatched(name).ground_height_m(p[0], p[1])) + 8.0
        return [(unbatched(name).spawn_pose.position_xyz, 0.0, 0.0),
                (p, float(np.arctan2(t[1] - p[1], t[0] - p[0])), 0.15)]
    if name == "ci_small":  # the spawn, and towards the house and the ring trees behind it
        return [(unbatched(name).spawn_pose.position_xyz, 0.0, 0.0), (np.array([0.0, 0.0, 6.0]), -2.4, 0.2)]
    return [(np.array([0.0, 0.0, 15.0]), 0.0, 0.0), (np.array([-44.0, 88.0, 12.0]), -np.pi / 2, 0.05),
            (np.array([-150.0, -150.0, 110.0]), np.pi / 4, 0.55)]


def _render_views(bundle, views, lod_tolerance_px=None) -> list:
    """(colour, depth, class image) per view; full detail unless ``lod_tolerance_px`` is given."""
    from simvo.sim.render import OffscreenRenderer

    drone = drone_from_model(bundle.model)
    data = mujoco.MjData(bundle.model)
    out = []
    with OffscreenRenderer(bundle.model, 64, 64, lod_tolerance_px=lod_tolerance_px) as r:
        for pos, yaw, pitch in views:
            R = geo.quat_to_rotmat([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]) @ \
                geo.quat_to_rotmat([np.cos(pitch / 2), 0, np.sin(pitch / 2), 0])
            q = np.empty(4)
            mujoco.mju_mat2Quat(q, R.ravel())
            data.qpos[drone.qpos_adr:drone.qpos_adr + 7] = np.concatenate([pos, q])
            mujoco.mj_forward(bundle.model, data)
            v = r.render(data, "color_left", segmentation=True)
            out.append((v.color_rgb.astype(float), v.depth_m, bundle.class_image(v.geom_id)))
    return out


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ci_small", "outdoor", "urban"])
def test_batched_renders_match_the_geom_by_geom_renders(name):
    views = _views(name)
    before, after = _render_views(unbatched(name), views), _render_views(scene(name), views)
    seen = set()
    for (c0, d0, s0), (c1, d1, s1) in zip(before, after):
        assert (s0 == s1).mean() > 0.99  # segmentation classes where the unbatched scene has them
        np.testing.assert_allclose(d1, d0, rtol=1e-3)  # same surfaces, to float precision
        assert np.abs(c1 - c0).mean() < 3.0  # colour: texture filtering differs, nothing else
        seen |= {CLASS_NAMES[i] for i in np.unique(s0)}
    expected = {"outdoor": {"ground", "tree", "rock", "building"}, "urban": {"sky", "road", "building", "ground"},
                "ci_small": {"sky", "ground", "tree", "building", "obstacle"}}[name]
    assert seen >= expected


@pytest.mark.slow
def test_flying_into_a_batched_tree_is_a_collision():
    from simvo.sim.drone import DroneState
    from simvo.sim.physics import DroneSim
    from simvo.sim.planner import Setpoint

    b = scene("outdoor")
    m = b.model
    trunks = [i for i in range(m.ngeom) if m.geom(i).name.endswith("_trunk")]
    xy = m.geom_pos[trunks, :2]
    gap = np.sort(np.hypot(*(xy[:, None] - xy[None]).transpose(2, 0, 1)), axis=1)[:, 1]
    slope = np.abs(b.ground_height_m(xy[:, 0] - 1.5, xy[:, 1]) - b.ground_height_m(xy[:, 0], xy[:, 1]))
    k = int(np.argmax(np.where(slope < 0.1, gap, 0)))  # an isolated tree on flat ground
    assert m.geom_group[trunks[k]] == batching.COLLISION_ONLY_GROUP
    x, y = xy[k]
    z = float(b.ground_height_m(x, y)) + 0.9  # under every crown
    sim = DroneSim(m, raise_on_collision=False)
    sim.reset(DroneState.at_rest([x - 1.5, y, z]))
    for _ in range(250):
        fly_to(sim, Setpoint.hover([x + 1.0, y, z]))
        if sim.collision is not None:
            break
    assert sim.collision is not None and sim.collision.scene_geom == m.geom(trunks[k]).name
    assert sim.collision.scene_class == "tree"


def test_batch_templates_are_closed_outward_and_match_mujocos_tessellation():
    for tmpl, volume, ntri in ((batching.sphere_template(14, 8), 4 / 3 * np.pi, 2 * 14 + 4 * 14 * 3),
                               (batching.box_template(4), 8.0, 6 * 16 * 2),
                               (batching.cylinder_template(14), 2 * np.pi, 14 * 4)):
        tri = tmpl.xyz[tmpl.faces]
        face_n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        assert len(tmpl.faces) == ntri
        # divergence theorem: a closed, consistently outward surface encloses its volume
        enclosed = np.einsum("fi,fi->", tri[:, 0], face_n) / 6
        assert enclosed == pytest.approx(volume, rel=0.1)
        np.testing.assert_allclose(np.linalg.norm(tmpl.normal, axis=1), 1.0, atol=1e-9)
        assert np.all(np.einsum("fki,fi->fk", tmpl.normal[tmpl.faces], face_n) > 0)
    assert len(batching.cylinder_template(14, capped=False).faces) == 28


def test_cube_texture_coordinates_follow_opengl_face_selection():
    # +x face: s = (-z/x + 1) / 2, t = (-y/x + 1) / 2; -z face: s = (-x/|z| + 1) / 2, t = (-y/|z| + 1) / 2
    tri = np.array([[[1.0, 0.5, -0.25]] * 3, [[0.2, -0.4, -1.0]] * 3])
    uv = batching._cube_uv(tri)
    np.testing.assert_allclose(uv[0, 0], [0.625, 0.25])
    np.testing.assert_allclose(uv[1, 0], [0.4, 0.7])


def test_batching_does_not_change_the_physics():
    from simvo.sim import render
    from simvo.sim.scene import HIDDEN_GEOM_GROUPS

    a, b = hover(unbatched("outdoor").model, 0.5), hover(scene("outdoor").model, 0.5)
    np.testing.assert_array_equal(b.qpos, a.qpos)
    np.testing.assert_array_equal(b.qvel, a.qvel)
    assert render.HIDDEN_GEOM_GROUPS == HIDDEN_GEOM_GROUPS == (2, 3, batching.COLLISION_ONLY_GROUP)
    opt = mujoco.MjvOption()
    configure_onboard_rendering(mujoco.MjvScene(scene("outdoor").model, maxgeom=10), opt)
    assert opt.geomgroup[batching.COLLISION_ONLY_GROUP] == 0 and opt.geomgroup[batching.VISUAL_BATCH_GROUP] == 1


def test_static_scene_geoms_are_read_with_the_poses_mujoco_compiles():
    """ci_small's hand-written geoms, as batching reads them, sit where MuJoCo puts them (euler included)."""
    from simvo.sim.scene import _read_assets

    specs = batching.static_geoms_from_mjcf(_read_assets(["ci_small/ci_small.xml"])["ci_small/ci_small.xml"])
    m = unbatched("ci_small").model
    assert len(specs) == 47 and any(g.name == "box_b" and g.quat is not None for g in specs)
    for g in specs:
        if g.gtype == "mesh":  # MuJoCo moves mesh geoms to the mesh's inertial frame
            continue
        np.testing.assert_allclose(m.geom(g.name).pos, g.pos, atol=1e-12, err_msg=g.name)
        q = np.asarray(g.quat if g.quat is not None else (1.0, 0.0, 0.0, 0.0))
        np.testing.assert_allclose(m.geom(g.name).quat, q / np.linalg.norm(q), atol=1e-9, err_msg=g.name)
    hidden = batching.hide_geoms_in_mjcf(b"<mujoco><worldbody><geom name='a' class='tree'/><geom name='b'/>"
                                         b"</worldbody></mujoco>", {"a"})
    assert b'group="4"' in hidden and hidden.count(b"group") == 1


@pytest.mark.slow
@pytest.mark.parametrize("condition", ["sunny", "sunset"])
def test_frustum_culling_changes_no_pixel_and_skips_batches(condition):
    """Culled renders equal full renders (shadows of unseen batches included); some batches are skipped."""
    from simvo.sim.render import OffscreenRenderer

    b = scene("outdoor", condition=condition)
    drone = drone_from_model(b.model)
    data = mujoco.MjData(b.model)
    views = [(b.spawn_pose.position_xyz + [0.0, 0.0, 10.0], 0.0), (np.array([100.0, 50.0, 40.0]), 2.0),
             (np.array([400.0, 0.0, 30.0]), 0.0), (np.array([-300.0, -300.0, 30.0]), 0.8)]
    skipped, rgba = [], b.model.geom_rgba.copy()
    with (OffscreenRenderer(b.model, 64, 64, cull=False) as full,
          OffscreenRenderer(b.model, 64, 64, lod_tolerance_px=None) as culled):
        cam = culled.camera_id("color_left")
        for pos, yaw in views:
            data.qpos[drone.qpos_adr:drone.qpos_adr + 7] = [*pos, np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
            mujoco.mj_forward(b.model, data)
            a, c = full.render(data, cam, segmentation=True), culled.render(data, cam, segmentation=True)
            np.testing.assert_array_equal(c.color_rgb, a.color_rgb)
            np.testing.assert_array_equal(c.depth_m, a.depth_m)
            np.testing.assert_array_equal(c.geom_id, a.geom_id)
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = data.cam_xmat[cam].reshape(3, 3), data.cam_xpos[cam]
            skipped.append(int((~culled._culler.visible(T, float(b.model.cam_fovy[cam]))).sum()))
    assert culled._culler.enabled and culled._culler.shadow_dir is not None
    assert max(skipped) > 0.5 * culled._culler.geom_ids.size  # looking out of the forest's edge
    np.testing.assert_array_equal(b.model.geom_rgba, rgba)  # every hidden batch restored


def test_levels_of_detail_are_hidden_twins_with_their_error():
    """Every LOD geom is written hidden (alpha 0: plain MuJoCo renderers draw full detail only), with
    its geometric error, and has fewer triangles than the level before."""
    m = scene("outdoor").model
    names = [m.geom(i).name for i in range(m.ngeom)]
    lods = [i for i, n in enumerate(names) if batching.LOD_SUFFIX in n]
    assert len(lods) > 300
    for i in lods:
        base, _, level = names[i].rpartition(batching.LOD_SUFFIX)
        finer = m.geom(base if level == "1" else f"{base}{batching.LOD_SUFFIX}{int(level) - 1}").id
        assert m.geom_rgba[i, 3] == 0 and (m.geom_rgba[finer, 3] > 0) == (level == "1")
        assert m.mesh_facenum[m.geom_dataid[i]] < m.mesh_facenum[m.geom_dataid[finer]]
        assert m.geom_user[i, 0] == m.geom_user[finer, 0]  # same segmentation class
        error = m.numeric(batching.LOD_NUMERIC_PREFIX + names[i]).data[0]
        assert 0 <= error < 20.0  # metres; the largest (13.5): stride-8 terrain where the rim hills meet at a corner


def test_unit_errors_of_coarse_tessellations():
    assert batching._unit_error("sphere", 4, 2) == pytest.approx(1 - 1 / np.sqrt(3))  # octahedron
    assert batching._unit_error("cylinder", 6, 2) == pytest.approx(1 - np.cos(np.pi / 6))
    assert batching._unit_error("sphere", 14, 8) < batching._unit_error("sphere", 7, 4) < 0.5
    assert batching._unit_error("box", 4, 2) == 0.0
    assert batching.lod_tessellations(batching.Tessellation(14, 8, 4), 3) == [
        batching.Tessellation(14, 8, 4), batching.Tessellation(10, 6, 4), batching.Tessellation(7, 4, 4),
        batching.Tessellation(4, 2, 4)]
    with pytest.raises(ConfigError):
        batching.lod_tessellations(batching.Tessellation(14, 8, 4), 4)


def test_mesh_levels_of_detail_use_the_coarser_cones_and_measure_their_error():
    from simvo.sim.scene import _read_assets

    meshes = batching._mesh_templates(tuple(_read_assets(["common/trees.xml"]).items()))
    assert batching._mesh_level(meshes, "conifer_s", 1) == "conifer_s__lod1"
    assert batching._mesh_level(meshes, "conifer_s", 3) == "conifer_s__lod2"  # the coarsest there is
    assert batching._mesh_level(meshes, "conifer_s", 0) == "conifer_s"
    # conifer_s (base radius 1.4 m, height 4.5 m): the 12-gon's corners between two hexagon corners
    # stand r (1 - cos 30 deg) outside the hexagon's edge, seen along the tilted face's normal
    r, h = 1.4, 4.5
    expected = r * (1 - np.cos(np.pi / 6)) * h / np.hypot(h, r * np.cos(np.pi / 6))
    assert batching._mesh_lod_error(meshes["conifer_s"], meshes["conifer_s__lod1"]) == pytest.approx(expected, rel=1e-3)


def test_terrain_levels_report_their_largest_gap_and_carry_skirts():
    from simvo.sim.procedural import Heightmap

    rng = np.random.default_rng(3)
    n = 33
    x = np.linspace(-64.0, 64.0, n)
    plane = Heightmap(heights_m=0.1 * x[None, :] + 0.05 * x[:, None], half_size_xy_m=(64.0, 64.0))
    bumpy = Heightmap(heights_m=rng.normal(0, 1.0, (n, n)), half_size_xy_m=(64.0, 64.0))
    mat = batching._Material("ground__uv", "2d", True, (0.04, 0.04))
    tiles = {(hm, lvl): t for hm, m in (("plane", plane), ("bumpy", bumpy))
             for *_, lvl, o, xyz, nrm, uv, f, err in [tuple(t) for t in batching._heightmap_tiles(m, mat, 32, 2)]
             for t in [(o, xyz, nrm, uv, f, err)]}
    assert tiles["plane", 1][5] == pytest.approx(0.0, abs=2e-3) and tiles["plane", 2][5] == pytest.approx(0.0, abs=2e-3)
    h = bumpy.compiled_heights_m()
    gap = np.abs(h[1::2, 1::2] - (h[:-1:2, :-1:2] + h[2::2, 2::2]) / 2).max()  # cell centres on the diagonal
    assert tiles["bumpy", 1][5] >= gap - 1e-9
    assert tiles["bumpy", 2][5] >= tiles["bumpy", 1][5] * 0.5
    level0, level1 = tiles["bumpy", 0], tiles["bumpy", 1]
    assert len(level0[4]) == 2 * 32 * 32
    assert len(level1[4]) == 2 * 16 * 16 + 4 * 16 * 4  # + skirts: 4 edges x 16 segments x 2 quads x 2 windings
    world = level1[1] + level1[0]
    west = np.abs(world[:, 0] + 64.0) < 1e-6  # the tile's x = -64 m edge: coarse grid points and skirt
    assert world[west, 2].min() == pytest.approx(h[::2, 0].min() - level1[5] - 0.05, abs=1e-4)


@pytest.mark.slow
def test_levels_of_detail_change_few_pixels_and_draw_fewer_triangles():
    """Outdoor at 64 px, default tolerance vs full detail: far batches drawn coarser, pixels barely differ."""
    from simvo.sim.render import DEFAULT_LOD_TOLERANCE_PX, OffscreenRenderer

    b = scene("outdoor")
    m = b.model
    drone = drone_from_model(m)
    data = mujoco.MjData(m)
    views = [(b.spawn_pose.position_xyz, 0.0), (np.array([100.0, 50.0, 40.0]), 2.0),
             (np.array([-300.0, -300.0, float(b.ground_height_m(-300.0, -300.0)) + 30.0]), 0.8)]
    tris = np.array([m.mesh_facenum[m.geom_dataid[g]] for g in range(m.ngeom)])
    with (OffscreenRenderer(m, 64, 64, lod_tolerance_px=None) as full,
          OffscreenRenderer(m, 64, 64, lod_tolerance_px=DEFAULT_LOD_TOLERANCE_PX) as lod):
        cam = lod.camera_id("color_left")
        for pos, yaw in views:
            data.qpos[drone.qpos_adr:drone.qpos_adr + 7] = [*pos, np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
            mujoco.mj_forward(m, data)
            a, c = full.render(data, cam, segmentation=True), lod.render(data, cam, segmentation=True)
            # measured: 0.39-0.65 grey levels, 0.5-1.2 % of depths, 99.4 % of classes (aliasing of far crowns)
            assert np.abs(a.color_rgb.astype(float) - c.color_rgb).mean() < 1.0  # grey levels
            rel = np.abs(c.depth_m - a.depth_m) / a.depth_m
            assert (rel > 0.01).mean() < 0.03
            assert (b.class_image(c.geom_id) == b.class_image(a.geom_id)).mean() > 0.97
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = data.cam_xmat[cam].reshape(3, 3), data.cam_xpos[cam]
            fovy = float(m.cam_fovy[cam])
            drawn_full = tris[full._culler.geom_ids[full._culler.draw_mask(T, fovy)]].sum()
            drawn_lod = tris[lod._culler.geom_ids[lod._culler.draw_mask(T, fovy)]].sum()
            assert drawn_lod < 0.7 * drawn_full
            assert lod._culler.levels[lod._culler.draw_mask(T, fovy)].max() >= 2  # coarse levels are used


def test_levels_of_detail_leave_boxes_as_they_are():
    """Boxes keep their quads at every level: MuJoCo lights and fogs per vertex, so one quad per
    face would shade a street under the camera differently (measured: up to 6/255 at 256 px)."""
    from simvo.sim.render import OffscreenRenderer

    b = scene("urban")
    m = b.model
    names = [m.geom(i).name for i in range(m.ngeom)]
    for i, n in enumerate(names):
        if batching.LOD_SUFFIX in n:  # only batches with round shapes get coarser twins
            assert m.mesh_facenum[m.geom_dataid[i]] < m.mesh_facenum[m.geom_dataid[m.geom(n.split(batching.LOD_SUFFIX)[0]).id]]
    assert not any(batching.LOD_SUFFIX in n for n in names if "_road_" in n or "_building_" in n)
    drone = drone_from_model(m)
    data = mujoco.MjData(m)
    data.qpos[drone.qpos_adr:drone.qpos_adr + 7] = [0.0, 0.0, 15.0, 1.0, 0.0, 0.0, 0.0]  # down the street
    mujoco.mj_forward(m, data)
    with OffscreenRenderer(m, 64, 64, lod_tolerance_px=None) as full, OffscreenRenderer(m, 64, 64) as lod:
        np.testing.assert_array_equal(lod.render(data, "color_left").color_rgb, full.render(data, "color_left").color_rgb)


def fly_to(sim, setpoint, controller=None):
    """One control period of the cascaded controller on the true state towards ``setpoint``."""
    from simvo.flight.controller import CascadedController

    if controller is None:
        controller = sim.__dict__.setdefault("_test_controller", CascadedController(sim.drone, sim.control_rate_hz))
    return sim.step_thrusts(controller.compute(sim.state, setpoint))
