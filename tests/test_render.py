"""The off-screen renderer's per-frame scene preparation: the sun's shadow box follows the camera,
the terrain casts no shadow, and level-of-detail choice follows the on-screen error."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from simvo.sim.render import FrustumCuller, OffscreenRenderer, SunShadow

SIZE = 64

# A floor, a block 400 m from the origin (where the sun's shadow box used to stay) and a block
# named like a terrain tile; a camera 40 m above looking straight down; the sun 45 deg from the
# zenith travelling +x, so a shadow falls 1 m further +x per metre of height.
SHADOW_XML = f"""
<mujoco>
  <statistic extent="100" center="0 0 0"/>
  <visual>
    <global offwidth="{SIZE}" offheight="{SIZE}"/>
    <quality shadowsize="2048"/>
    <map znear="0.001" zfar="30"/>
    <headlight ambient="0.3 0.3 0.3" diffuse="0 0 0" specular="0 0 0"/>
  </visual>
  <worldbody>
    <light name="sun" directional="true" castshadow="true" pos="0 0 100" dir="1 0 -1" diffuse="0.6 0.6 0.6"/>
    <geom name="floor" type="plane" size="0 0 1" rgba="0.8 0.8 0.8 1"/>
    <geom name="block" type="box" pos="400 0 5" size="2 2 0.5" rgba="0.8 0.2 0.2 1"/>
    <geom name="terrain_0_0" type="box" pos="400 20 5" size="2 2 0.5" rgba="0.8 0.2 0.2 1"/>
    <camera name="down" pos="400 10 40" xyaxes="1 0 0 0 1 0" fovy="90"/>
  </worldbody>
</mujoco>
"""


def _pixel(model, data, cam: int, world_xyz) -> tuple[int, int]:
    """(row, col) of a world point in camera ``cam``'s image (MuJoCo camera: x right, y up, -z forward)."""
    R = data.cam_xmat[cam].reshape(3, 3)
    p = R.T @ (np.asarray(world_xyz, float) - data.cam_xpos[cam])
    f = 0.5 * SIZE / np.tan(np.deg2rad(model.cam_fovy[cam]) / 2)
    return int(round(SIZE / 2 - 0.5 - f * p[1] / -p[2])), int(round(SIZE / 2 - 0.5 + f * p[0] / -p[2]))


@pytest.fixture(scope="module")
def shadow_scene():
    model = mujoco.MjModel.from_xml_string(SHADOW_XML)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def _render_grey(model, data, follow: bool) -> np.ndarray:
    with OffscreenRenderer(model, SIZE, SIZE, hidden_geom_groups=()) as r:
        r._sun.enabled = follow
        return r.render(data, "down", depth=False).color_rgb.astype(float).mean(axis=2)


def test_shadows_are_cast_far_from_the_origin_and_not_by_terrain(shadow_scene):
    model, data = shadow_scene
    cam = model.camera("down").id
    grey = _render_grey(model, data, follow=True)
    shadowed = grey[_pixel(model, data, cam, [405.0, 0.0, 0.0])]  # the block's shadow (top at 5.5 m)
    terrain_shadow = grey[_pixel(model, data, cam, [405.0, 20.0, 0.0])]  # where the terrain tile's would be
    lit = grey[_pixel(model, data, cam, [394.0, 10.0, 0.0])]
    assert shadowed < 0.75 * lit
    assert terrain_shadow == pytest.approx(lit, abs=3.0)
    # MuJoCo's own placement (the box around the light's fixed position over the origin): no shadow here
    fixed = _render_grey(model, data, follow=False)
    assert fixed[_pixel(model, data, cam, [405.0, 0.0, 0.0])] == pytest.approx(lit, abs=3.0)


def test_shadow_box_leads_the_camera_horizontally(shadow_scene):
    model, _ = shadow_scene
    sun = SunShadow(model, lead=0.6)
    assert sun.enabled and sun.half_width_m == pytest.approx(100.0)  # shadowclip 1 x extent 100 m
    assert sun.noncasting == {model.geom("terrain_0_0").id}
    T = np.eye(4)
    T[:3, 3] = [10.0, 20.0, 30.0]
    T[:3, :3] = [[0, 0, -1], [-1, 0, 0], [0, 1, 0]]  # OpenGL camera looking along world +x, level
    np.testing.assert_allclose(sun.centre_xyz(T), [70.0, 20.0, 30.0])
    T[:3, :3] = np.eye(3)  # looking straight down: no horizontal direction, the box is centred on it
    np.testing.assert_allclose(sun.centre_xyz(T), [10.0, 20.0, 30.0])


def test_no_shadow_box_without_a_shadow_map():
    model = mujoco.MjModel.from_xml_string(SHADOW_XML.replace('shadowsize="2048"', 'shadowsize="0"'))
    assert not SunShadow(model).enabled


LOD_XML = """
<mujoco>
  <visual><global offwidth="64" offheight="64"/></visual>
  <custom>
    <numeric name="lod_error_m:b__lod1" data="0.1"/>
    <numeric name="lod_error_m:b__lod2" data="0.4"/>
  </custom>
  <worldbody>
    <geom name="b" type="box" size="1 1 1" pos="{x} 0 0" group="1" contype="0" conaffinity="0"/>
    <geom name="b__lod1" type="box" size="1 1 1" pos="{x} 0 0" group="1" rgba="0.5 0.5 0.5 0" contype="0" conaffinity="0"/>
    <geom name="b__lod2" type="box" size="1 1 1" pos="{x} 0 0" group="1" rgba="0.5 0.5 0.5 0" contype="0" conaffinity="0"/>
  </worldbody>
</mujoco>
"""


@pytest.mark.parametrize("distance_m, level", [(5.0, 0), (15.0, 1), (100.0, 2)])
def test_detail_level_follows_the_on_screen_error(distance_m, level):
    """Focal length 32 px (64 px, 90 deg): level k is drawn once error_k x 32 px / (distance to the
    bounding sphere) <= 0.5 px: level 1 from 6.4 m, level 2 from 25.6 m (sphere radius sqrt 3 m)."""
    model = mujoco.MjModel.from_xml_string(LOD_XML.format(x=-distance_m))
    culler = FrustumCuller(model, 1.0, margin_m=0.0, height_px=64, lod_tolerance_px=0.5)
    np.testing.assert_allclose(culler.lod_error_m, [0.0, 0.1, 0.4])
    T = np.eye(4)  # at the origin looking along world -x (OpenGL camera: -z forward, +y up)
    T[:3, :3] = [[0, 0, 1], [1, 0, 0], [0, 1, 0]]
    drawn = culler.draw_mask(T, 90.0)
    assert drawn.sum() == 1 and culler.levels[drawn][0] == level
    no_lod = FrustumCuller(model, 1.0, margin_m=0.0, height_px=64, lod_tolerance_px=None)
    assert no_lod.levels[no_lod.draw_mask(T, 90.0)].tolist() == [0]
