"""Build a scene (world + quadrotor) for one condition and season: :func:`build_scene`.

A scene is composed from MJCF files under ``scenes/`` (included, not copied):

* ``common/visual.xml`` (extent pinned to 100 m, clip planes), ``common/classes.xml`` (one
  default class per segmentation kind; geom ``user[0]`` is the class id), ``common/materials.xml``,
  ``common/trees.xml`` (conifer crown meshes), ``common/seasons/<season>.xml`` (vegetation,
  rock and ground palettes) and ``common/conditions/<condition>.xml`` (sun, sky, fog, haze);
* the PNG textures of :mod:`simvo.sim.textures` (fixed seed), passed as in-memory assets;
* ``drone/drone.xml`` (the quadrotor, its cameras, IMU site and motors);
* ``<scene>/<scene>.xml`` (the scene's static part) plus the procedural part built in code from
  the seed (:mod:`simvo.sim.procedural`), written inline into the top-level XML.

The offscreen buffer size, shadow map size and multisampling are build parameters. Frames:
MuJoCo z-up world (x north, y west, z up) and FLU body, metres, radians.

Draw calls: MuJoCo draws each geom with its own call, which dominates render time on llvmpipe
for thousands of geoms. ``outdoor`` and ``urban`` therefore draw their procedural geoms through
visual-only meshes merged per material, class and tile (:mod:`simvo.sim.batching`, group 1);
the geoms themselves stay for physics in group 4, hidden from cameras (``batch_visuals``).

Rendering notes for the renderer (which is not built here): conditions use fog, which MuJoCo
draws only when ``scene.flags[mjRND_FOG]`` is set, onboard cameras sit inside the drone's
geoms (groups 2 and 3), which must be hidden, and batched geoms (group 4) must stay hidden:
:func:`configure_onboard_rendering` does all three. Segmentation renders give geom ids, -1 for
the sky: :meth:`SceneBundle.class_image` maps them (a batched mesh carries its geoms' class).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Literal, get_args

import mujoco
import numpy as np

from simvo.errors import ConfigError
from simvo.resources import data_dir
from simvo.sim import batching, procedural
from simvo.sim.drone import HOVER_THRUST_N, drone_from_model
from simvo.sim.textures import texture_assets

SceneName = Literal["ci_small", "outdoor", "urban"]
Condition = Literal["sunny", "sunset", "foggy", "cloudy"]
Season = Literal["spring", "summer", "fall", "winter"]

SCENE_NAMES: tuple[str, ...] = get_args(SceneName)
CONDITIONS: tuple[str, ...] = get_args(Condition)
SEASONS: tuple[str, ...] = get_args(Season)

#: Mid-Air trajectory numbering: the thousands digit encodes the condition (FACTS 1).
CONDITION_DIGIT: dict[str, int] = {"sunny": 0, "sunset": 1, "foggy": 2, "cloudy": 3}

#: Segmentation classes, Mid-Air style; the index is the class id. 0 "sky" is the background
#: (no geom). Must agree with the ``user`` values of scenes/common/classes.xml and drone.xml.
CLASS_NAMES: tuple[str, ...] = ("sky", "ground", "road", "tree", "rock", "building", "obstacle", "drone")
CLASS_IDS: dict[str, int] = {name: i for i, name in enumerate(CLASS_NAMES)}

#: Root of the MJCF scene folders (the repository's scenes/).
SCENES_DIR = data_dir("scenes")

#: Geom groups of the quadrotor: visual 2, collision 3 (scene geoms use group 0).
DRONE_GEOM_GROUPS = (2, 3)
#: Geom groups onboard cameras must not draw: the drone's and the batched scene geoms (their
#: visual-only meshes, group 1, draw them). Same as :data:`simvo.sim.render.HIDDEN_GEOM_GROUPS`.
HIDDEN_GEOM_GROUPS = (*DRONE_GEOM_GROUPS, batching.COLLISION_ONLY_GROUP)


@dataclass(frozen=True)
class SpawnPose:
    """A safe start for flights: position (3,) m in the z-up world and heading (rad, 0 = north, CCW)."""

    position_xyz: np.ndarray
    yaw_rad: float


@dataclass(frozen=True)
class SceneBounds:
    """Axis-aligned box (z-up world, metres) flights must stay in."""

    min_xyz: np.ndarray
    max_xyz: np.ndarray

    def contains(self, points_xyz) -> np.ndarray:
        """Whether each point (..., 3) lies inside the box: (...,) bool."""
        p = np.asarray(points_xyz, dtype=float)
        return np.all((p >= self.min_xyz) & (p <= self.max_xyz), axis=-1)


@dataclass(frozen=True, eq=False)
class SceneBundle:
    """A compiled scene and everything known about it.

    Attributes:
        name, condition, season, seed: what was built.
        render_size: (W, H) of the offscreen buffer, pixels.
        model: the compiled ``mujoco.MjModel`` (world + quadrotor; keyframe ``hover`` at the spawn).
        mjcf_xml: the top-level MJCF; its ``<include>`` files are in ``assets``.
        assets: include file and texture name -> bytes, as passed to ``MjModel.from_xml_string``
            (the MJCF files of scenes/ and the PNGs of :mod:`simvo.sim.textures`).
        class_id_of_geom: (ngeom,) int32 class id of every geom (index into ``class_names``).
        class_names: the class table, id -> name (:data:`CLASS_NAMES`).
        spawn_pose: safe start for flights (:class:`SpawnPose`).
        bounds: flyable box (:class:`SceneBounds`).
        obstacle_ceiling_agl_m: height above the ground over which nothing stands.
    """

    name: str
    condition: str
    season: str
    seed: int
    render_size: tuple[int, int]
    model: mujoco.MjModel = field(repr=False)
    mjcf_xml: str = field(repr=False)
    assets: dict[str, bytes] = field(repr=False)
    class_id_of_geom: np.ndarray = field(repr=False)
    class_names: tuple[str, ...] = field(repr=False)
    spawn_pose: SpawnPose
    bounds: SceneBounds
    obstacle_ceiling_agl_m: float
    _ground: Callable[[np.ndarray, np.ndarray], np.ndarray] = field(repr=False)

    @property
    def class_ids(self) -> dict[str, int]:
        """Class name -> id."""
        return {n: i for i, n in enumerate(self.class_names)}

    def ground_height_m(self, x_m, y_m) -> np.ndarray:
        """Ground (terrain) height in metres under world points x, y (arrays broadcast)."""
        return np.asarray(self._ground(np.asarray(x_m, float), np.asarray(y_m, float)))

    def level_ground_z_m(self, tolerance_m: float = 0.01) -> float | None:
        """The ground's height when it is level over the flight bounds (within ``tolerance_m`` on a 64 x 64
        grid), else None (terrain): what a flight stack may assume of the map (a flat-ground prior)."""
        x = np.linspace(self.bounds.min_xyz[0], self.bounds.max_xyz[0], 64)
        y = np.linspace(self.bounds.min_xyz[1], self.bounds.max_xyz[1], 64)
        z = self.ground_height_m(*np.meshgrid(x, y))
        return float(np.median(z)) if float(np.ptp(z)) <= tolerance_m else None

    def class_image(self, geom_ids: np.ndarray) -> np.ndarray:
        """Class ids (H, W) uint8 of a segmentation render's geom ids (H, W); -1 (no geom) is sky."""
        ids = np.asarray(geom_ids)
        out = np.zeros(ids.shape, dtype=np.uint8)
        hit = ids >= 0
        out[hit] = self.class_id_of_geom[ids[hit]]
        return out


def configure_onboard_rendering(scene: mujoco.MjvScene, option: mujoco.MjvOption) -> None:
    """Set the flags an onboard-camera render of a simvo scene needs.

    Turns fog on (every condition uses it; MuJoCo's default is off) and hides the quadrotor's
    geom groups, since its cameras sit at the body origin inside them, and the batched scene
    geoms, which their merged visual meshes already draw (:data:`HIDDEN_GEOM_GROUPS`).
    """
    scene.flags[mujoco.mjtRndFlag.mjRND_FOG] = 1
    for group in HIDDEN_GEOM_GROUPS:
        option.geomgroup[group] = 0


@dataclass(frozen=True)
class _Recipe:
    builder: Callable[[np.random.Generator], procedural.Layout]
    shadow_size: int
    offsamples: int
    slices: tuple[int, int]  # <quality numslices numstacks>: tessellation of round geoms
    batch: bool  # draw the procedural geoms through merged visual meshes (simvo.sim.batching)
    # tile edge of the merged meshes: small enough for the renderer's frustum culling to skip
    # most of a forest, large enough to keep draw calls few (each costs ~50 us on llvmpipe)
    batch_tile_m: float = batching.DEFAULT_TILE_M


def _ci_small_layout(rng: np.random.Generator) -> procedural.Layout:
    """ci_small is static (scenes/ci_small/ci_small.xml): only its flight numbers live here."""
    del rng
    return procedural.Layout(spawn_xyz=(-14.0, -8.0, 2.0), spawn_yaw_rad=0.0,
                             bounds_min_xyz=(-21.0, -21.0, 0.5), bounds_max_xyz=(21.0, 21.0, 25.0),
                             obstacle_ceiling_agl_m=12.0)


_RECIPES: dict[str, _Recipe] = {
    # llvmpipe renders are dominated by shadows and multisampling (FACTS 4): CI scene has none.
    # Thousands of trees: coarser tessellation halves outdoor render time on llvmpipe.
    # Every scene's static geoms go through merged meshes: at 64 px on llvmpipe each drawn geom
    # costs ~50 us, so even ci_small's 46 (-> 16 drawn) dominate a frame; outdoor ~7000, urban ~470.
    "ci_small": _Recipe(_ci_small_layout, shadow_size=0, offsamples=0, slices=(20, 12), batch=True),
    "outdoor": _Recipe(procedural.build_outdoor, shadow_size=2048, offsamples=4, slices=(14, 8), batch=True,
                       batch_tile_m=100.0),
    "urban": _Recipe(procedural.build_urban, shadow_size=2048, offsamples=4, slices=(20, 12), batch=True),
}

#: <quality numquads>: subdivisions per box face (MuJoCo's default, written out for the batches).
_NUMQUADS = 4

_COMMON_INCLUDES = ("common/visual.xml", "common/classes.xml", "common/materials.xml", "common/trees.xml")


def _choice(value: str, options: tuple[str, ...], what: str) -> str:
    if value not in options:
        raise ConfigError(f"unknown {what} {value!r}; choose one of {', '.join(options)}")
    return value


def _read_assets(names: list[str]) -> dict[str, bytes]:
    assets = {}
    for name in names:
        path = SCENES_DIR / name
        if not path.is_file():
            raise ConfigError(f"scene file {path} is missing (is the repository's scenes/ folder present?)")
        assets[name] = path.read_bytes()
    return assets


#: Render quality presets: ``full`` = each scene's own defaults (outdoor and urban: 2048 px shadow
#: map, 4x multisampling: the Mid-Air look); ``fast`` = no shadows, no multisampling. On llvmpipe a
#: shadow-casting light multiplies the geometry MuJoCo draws per frame (shadow map, then the lit
#: pass again) and 4x multisampling costs as much again: outdoor at 512 px is ~4x faster in ``fast``.
QUALITIES = ("full", "fast")


def build_scene(name: str = "ci_small", condition: str = "sunny", season: str = "summer", seed: int = 0,
                render_size: tuple[int, int] = (256, 256), *, quality: str = "full", shadow_size: int | None = None,
                offsamples: int | None = None, batch_visuals: bool | None = None,
                batch_tile_m: float | None = None) -> SceneBundle:
    """Compose, compile and describe one scene.

    Args:
        name: ``ci_small`` (static CI scene), ``outdoor`` or ``urban`` (procedural from ``seed``).
        condition: ``sunny``, ``sunset``, ``foggy`` or ``cloudy`` (light, sky, fog, haze).
        season: ``spring``, ``summer``, ``fall`` or ``winter`` (vegetation/ground palettes, snow).
        seed: seed of the procedural part (one ``numpy.random.Generator``); same seed, same XML.
        render_size: (W, H) offscreen buffer in pixels (``<global offwidth offheight>``): the
            largest image a renderer on this model may ask for.
        quality: a :data:`QUALITIES` preset for the two settings below (they override it).
        shadow_size: shadow map size in pixels (0 = no shadows); default per scene
            (ci_small 0, others 2048).
        offsamples: multisamples of the offscreen buffer; default per scene (ci_small 0, others 4).
        batch_visuals: draw the procedural geoms through visual-only meshes merged per
            material, class and ``batch_tile_m`` tile (:mod:`simvo.sim.batching`); the geoms
            stay for physics in hidden group 4. On by default for every scene (the scene file's own
            static geoms included). Physics is the same either way; images agree to texture filtering.
        batch_tile_m: tile edge of the merged meshes in metres; default per scene (outdoor 100,
            others 250).

    Returns:
        The :class:`SceneBundle`.

    Raises:
        ConfigError: unknown name, condition or season, or a bad render size.
    """
    recipe = _RECIPES[_choice(name, SCENE_NAMES, "scene")]
    _choice(condition, CONDITIONS, "condition")
    _choice(season, SEASONS, "season")
    try:
        width, height = (int(v) for v in render_size)
    except (TypeError, ValueError):
        raise ConfigError(f"render_size must be (width, height) in pixels, got {render_size!r}") from None
    if width <= 0 or height <= 0:
        raise ConfigError(f"render_size must be positive, got {width}x{height}")
    fast = _choice(quality, QUALITIES, "quality") == "fast"
    shadow = (0 if fast else recipe.shadow_size) if shadow_size is None else int(shadow_size)
    samples = (0 if fast else recipe.offsamples) if offsamples is None else int(offsamples)
    if shadow < 0 or samples < 0:
        raise ConfigError(f"shadow_size and offsamples must be >= 0, got {shadow} and {samples}")
    batch = recipe.batch if batch_visuals is None else bool(batch_visuals)
    batch_tile_m = recipe.batch_tile_m if batch_tile_m is None else batch_tile_m
    if not batch_tile_m > 0:
        raise ConfigError(f"batch_tile_m must be positive, got {batch_tile_m!r}")

    layout = recipe.builder(np.random.default_rng(seed))
    includes = [*_COMMON_INCLUDES, f"common/seasons/{season}.xml", f"common/conditions/{condition}.xml",
                "drone/drone.xml", f"{name}/{name}.xml"]
    assets = {**_read_assets(includes), **texture_assets()}
    visuals = batching.VisualBatches()
    hidden = batching.COLLISION_ONLY_GROUP
    if batch:
        tessellation = batching.Tessellation(slices=recipe.slices[0], stacks=recipe.slices[1], quads=_NUMQUADS)
        scene_file = f"{name}/{name}.xml"  # its hand-written static geoms are batched too
        static = batching.static_geoms_from_mjcf(assets[scene_file])
        visuals = batching.batch_static_geoms([*layout.geoms, *static], assets, tessellation, tile_m=batch_tile_m,
                                              heightmap=layout.heightmap, heightmap_material=layout.terrain_material)
        assets.update(visuals.assets)
        static_batched = visuals.batched_names & {g.name for g in static}
        if static_batched:
            assets[scene_file] = batching.hide_geoms_in_mjcf(assets[scene_file], static_batched, hidden)
    terrain_asset, terrain_geom = [], []
    if layout.heightmap is not None:  # physics always; drawn by its batched tiles when batching
        a, g = layout.heightmap.hfield_xml("terrain", material=layout.terrain_material,
                                           group=hidden if batch else None)
        terrain_asset, terrain_geom = [a], [g]
    world_xml = [*terrain_geom, *layout.world_xml,
                 *(g.xml(group=hidden if g.name in visuals.batched_names else None) for g in layout.geoms),
                 *visuals.world_xml]
    asset_xml = [*terrain_asset, *layout.asset_xml, *visuals.asset_xml]
    spawn = np.array(layout.spawn_xyz, dtype=float)
    qpos = np.concatenate([spawn, [np.cos(layout.spawn_yaw_rad / 2), 0, 0, np.sin(layout.spawn_yaw_rad / 2)]])
    lines = [f'<mujoco model="simvo_{name}">',
             '  <compiler angle="radian" autolimits="true"/>',
             '  <!-- air density (kg/m^3) and viscosity (Pa s) at sea level, 15 C (FACTS 5) -->',
             '  <option timestep="0.002" density="1.225" viscosity="1.8e-5" integrator="implicitfast"/>',
             *(f'  <include file="{inc}"/>' for inc in includes),
             f'  <visual><global offwidth="{width}" offheight="{height}"/>'
             f'<quality shadowsize="{shadow}" offsamples="{samples}" numslices="{recipe.slices[0]}" '
             f'numstacks="{recipe.slices[1]}" numquads="{_NUMQUADS}"/></visual>']
    if asset_xml:
        lines += ["  <asset>", *("    " + a for a in asset_xml), "  </asset>"]
    if world_xml:
        lines += ["  <worldbody>", *("    " + g for g in world_xml), "  </worldbody>"]
    if visuals.custom_xml:
        lines += ["  <custom>", *("    " + c for c in visuals.custom_xml), "  </custom>"]
    hover = " ".join(f"{HOVER_THRUST_N:.6f}" for _ in range(4))
    lines += ["  <keyframe>",
              f'    <key name="hover" qpos="{" ".join(f"{v:.6f}" for v in qpos)}" ctrl="{hover}"/>',
              "  </keyframe>", "</mujoco>", ""]
    xml = "\n".join(lines)
    model = mujoco.MjModel.from_xml_string(xml, assets)
    drone = drone_from_model(model)
    model.qpos0[drone.qpos_adr:drone.qpos_adr + 7] = qpos  # mj_resetData starts at the spawn too

    class_id = _class_ids(model)
    ground = layout.ground_height_m
    return SceneBundle(name=name, condition=condition, season=season, seed=int(seed), render_size=(width, height),
                       model=model, mjcf_xml=xml, assets=assets, class_id_of_geom=class_id,
                       class_names=CLASS_NAMES, spawn_pose=SpawnPose(spawn, float(layout.spawn_yaw_rad)),
                       bounds=SceneBounds(np.array(layout.bounds_min_xyz, float), np.array(layout.bounds_max_xyz, float)),
                       obstacle_ceiling_agl_m=float(layout.obstacle_ceiling_agl_m), _ground=ground)


def _class_ids(model: mujoco.MjModel) -> np.ndarray:
    """Per-geom class ids from geom ``user[0]``; every geom must carry a non-sky class."""
    if model.nuser_geom < 1:
        raise ConfigError("scene geoms carry no class (geom user data missing)")
    ids = np.rint(model.geom_user[:, 0]).astype(np.int32)
    bad = np.flatnonzero((ids <= 0) | (ids >= len(CLASS_NAMES)))
    if bad.size:
        names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, int(i)) or f"#{i}" for i in bad[:5]]
        raise ConfigError(f"{bad.size} geoms have no segmentation class (first: {', '.join(names)}); "
                          "give them a class of scenes/common/classes.xml")
    return ids
