"""Seeded procedural parts of the scenes: terrain heightfield, forest, rocks, houses, city blocks.

numpy/scipy only: each builder takes a ``numpy.random.Generator`` and returns a :class:`Layout`
holding MJCF fragments (``<asset>`` and ``<worldbody>`` children), the static geoms as
:class:`GeomSpec` records (the scene builder writes them and merges their visuals, see
:mod:`simvo.sim.batching`) and the numbers the flight planner needs (spawn pose, flyable
bounds, ground height, obstacle ceiling). The fragments and geoms reference the default
classes of ``scenes/common/classes.xml`` (one per segmentation kind) and the materials of
``scenes/common/`` and ``scenes/common/seasons/``; the scene builder (:mod:`simvo.sim.scene`)
wraps them around the static MJCF of each scene folder.

Frames: MuJoCo z-up world (x north, y west, z up), metres, radians. Every number is printed
with a fixed format so that one seed gives byte-identical XML.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage


def _fmt(values) -> str:
    """Space-separated fixed-point numbers (mm precision): deterministic XML text."""
    if np.isscalar(values):
        return f"{float(values):.3f}"
    return " ".join([f"{float(v):.3f}" for v in values])


def _rounded(values, digits: int) -> tuple[float, ...]:
    """Values as printed with ``digits`` decimals (``round`` is correctly rounded, like formatting)."""
    return tuple(round(float(v), digits) for v in np.atleast_1d(values))


@dataclass(frozen=True)
class GeomSpec:
    """One static scene geom, as written to the MJCF (numbers already rounded as printed).

    Attributes:
        name: geom name.
        cls: default class of ``scenes/common/classes.xml`` (ground, tree, rock, building, road,
            obstacle), which sets the segmentation class id (geom ``user[0]``).
        gtype: MuJoCo geom type (``box``, ``cylinder``, ``ellipsoid``, ``sphere``, ``mesh``, ``plane``).
        pos: (3,) position in the z-up world, metres (mm precision).
        size: MuJoCo size parameters in metres (mm precision), or None (meshes).
        quat: (4,) orientation w, x, y, z (5 decimals as printed, not normalised), or None.
        mesh: mesh asset name for ``mesh`` geoms.
        material: material name, or None.
        capped: False for a cylinder whose end caps can never be seen (a trunk: the bottom below
            the ground, the top inside the crown), which merged visual meshes may then omit.
            Not written to the MJCF: the geom itself is unchanged.
    """

    name: str
    cls: str
    gtype: str
    pos: tuple[float, ...]
    size: tuple[float, ...] | None = None
    quat: tuple[float, ...] | None = None
    mesh: str | None = None
    material: str | None = None
    capped: bool = True

    @classmethod
    def make(cls, name: str, kind: str, gtype: str, pos, size=None, *, material: str | None = None,
             quat=None, mesh: str | None = None, capped: bool = True) -> "GeomSpec":
        """A geom of scene kind ``kind``, rounded to the printed precision (mm, 5-digit quaternions)."""
        return cls(name=name, cls=kind, gtype=gtype, pos=_rounded(pos, 3),
                   size=None if size is None else _rounded(size, 3),
                   quat=None if quat is None else _rounded(quat, 5), mesh=mesh, material=material,
                   capped=capped)

    def xml(self, group: int | None = None) -> str:
        """The ``<geom>`` element; ``group`` overrides the class's geom group (e.g. hidden collision geoms)."""
        attrs = [f'name="{self.name}"', f'class="{self.cls}"', f'type="{self.gtype}"', f'pos="{_fmt(self.pos)}"']
        if self.size is not None:
            attrs.append(f'size="{_fmt(self.size)}"')
        if self.quat is not None:
            attrs.append(f'quat="{" ".join(f"{q:.5f}" for q in self.quat)}"')
        if self.mesh is not None:
            attrs.append(f'mesh="{self.mesh}"')
        if self.material is not None:
            attrs.append(f'material="{self.material}"')
        if group is not None:
            attrs.append(f'group="{int(group)}"')
        return "<geom " + " ".join(attrs) + "/>"


def _quat_z(yaw_rad: float) -> np.ndarray:
    return np.array([np.cos(yaw_rad / 2), 0.0, 0.0, np.sin(yaw_rad / 2)])


def _random_quat(rng: np.random.Generator) -> np.ndarray:
    q = rng.standard_normal(4)
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


# ----------------------------------------------------------------------------- terrain


@dataclass(frozen=True)
class Heightmap:
    """Terrain heights on a regular grid, the source of a MuJoCo hfield.

    Attributes:
        heights_m: (nrow, ncol) heights in metres; row i lies at ``y = -half_y + i * dy`` and
            column j at ``x = -half_x + j * dx`` (MuJoCo's hfield_data order; the XML
            ``elevation`` attribute lists rows from +y down, which :meth:`hfield_xml` handles).
        half_size_xy_m: (half_x, half_y) of the covered rectangle, centred on the origin.
    """

    heights_m: np.ndarray
    half_size_xy_m: tuple[float, float]

    def height_at(self, x_m, y_m) -> np.ndarray:
        """Bilinear terrain height (m) at world points; clamps outside the grid. Shapes broadcast.

        MuJoCo renders and collides with two triangles per cell, so this differs from the
        hfield surface by at most the cell's bilinear-vs-planar gap (centimetres here).
        """
        nrow, ncol = self.heights_m.shape
        hx, hy = self.half_size_xy_m
        col = np.clip((np.asarray(x_m, float) + hx) / (2 * hx) * (ncol - 1), 0, ncol - 1)
        row = np.clip((np.asarray(y_m, float) + hy) / (2 * hy) * (nrow - 1), 0, nrow - 1)
        row, col = np.broadcast_arrays(row, col)
        coords = np.stack([row.ravel(), col.ravel()])
        return ndimage.map_coordinates(self.heights_m, coords, order=1, mode="nearest").reshape(row.shape)

    def _elevation(self) -> tuple[float, float, np.ndarray]:
        """(lowest height m, height span m, (nrow, ncol) elevation fractions as written to the XML)."""
        h = self.heights_m
        lo = _rounded(h.min(), 3)[0]  # the geom's z as printed
        span = _rounded(max(float(h.max()) - lo, 1e-3), 3)[0]
        return lo, span, np.clip(np.round((h - lo) / span, 4), 0.0, 1.0)

    def compiled_heights_m(self) -> np.ndarray:
        """(nrow, ncol) heights of the grid points as MuJoCo compiles :meth:`hfield_xml` (the
        elevation text has 4 decimals: up to ~1 cm from :attr:`heights_m` on a 100 m span)."""
        lo, span, frac = self._elevation()
        return lo + frac.astype(np.float32).astype(float) * span

    def hfield_xml(self, name: str, material: str, base_depth_m: float = 5.0,
                   group: int | None = None) -> tuple[str, str]:
        """(asset XML, geom XML) of this terrain as a MuJoCo hfield of class ``ground``
        (in geom ``group`` when given: batched scenes draw it through meshes and hide it)."""
        lo, span, frac = self._elevation()
        elevation = " ".join(f"{v:.4f}" for v in frac[::-1].ravel())
        nrow, ncol = frac.shape
        hx, hy = self.half_size_xy_m
        asset = (f'<hfield name="{name}" nrow="{nrow}" ncol="{ncol}" '
                 f'size="{_fmt([hx, hy, span, base_depth_m])}" elevation="{elevation}"/>')
        grp = "" if group is None else f' group="{int(group)}"'
        geom = (f'<geom name="{name}" class="ground" type="hfield" hfield="{name}" '
                f'pos="{_fmt([0.0, 0.0, lo])}" material="{material}"{grp}/>')
        return asset, geom


def fractal_heights(rng: np.random.Generator, n: int, octaves) -> np.ndarray:
    """(n, n) smooth random heights: sum over ``(amplitude_m, cells)`` of cubic-upsampled noise."""
    out = np.zeros((n, n))
    for amplitude_m, cells in octaves:
        coarse = rng.standard_normal((cells + 1, cells + 1))
        out += amplitude_m * ndimage.zoom(coarse, n / (cells + 1), order=3, mode="nearest",
                                          grid_mode=True)[:n, :n]
    return out


# ----------------------------------------------------------------------------- layout


@dataclass
class Layout:
    """What a scene builder produces (see the module docstring); all lengths in metres.

    Attributes:
        asset_xml: children of an extra ``<asset>`` element, may be empty.
        world_xml: children of an extra ``<worldbody>`` element written before ``geoms``, may be empty.
        geoms: the static procedural geoms (trees, rocks, houses, streets, buildings) as
            :class:`GeomSpec`; the scene builder writes them and may batch their visuals.
        spawn_xyz: safe start position of a flight, z-up world.
        spawn_yaw_rad: heading at the spawn (about z-up, 0 = north).
        bounds_min_xyz / bounds_max_xyz: box the flights must stay in.
        heightmap: terrain, or None for a flat ground at ``ground_z_m``. The scene builder
            writes it as the hfield geom ``terrain`` of class ``ground`` (physics) and, when it
            batches visuals, draws it through culled mesh tiles (:mod:`simvo.sim.batching`).
        terrain_material: material of the terrain.
        ground_z_m: ground height of flat scenes.
        obstacle_ceiling_agl_m: height above the ground over which nothing stands.
    """

    spawn_xyz: tuple[float, float, float]
    spawn_yaw_rad: float
    bounds_min_xyz: tuple[float, float, float]
    bounds_max_xyz: tuple[float, float, float]
    obstacle_ceiling_agl_m: float
    heightmap: Heightmap | None = None
    terrain_material: str = "ground"
    ground_z_m: float = 0.0
    asset_xml: list[str] = field(default_factory=list)
    world_xml: list[str] = field(default_factory=list)
    geoms: list[GeomSpec] = field(default_factory=list)

    def ground_height_m(self, x_m, y_m) -> np.ndarray:
        """Ground height (m) at world x, y (arrays broadcast)."""
        if self.heightmap is None:
            return np.zeros(np.broadcast(np.asarray(x_m), np.asarray(y_m)).shape) + self.ground_z_m
        return self.heightmap.height_at(x_m, y_m)


def tree_geoms(name: str, base_xyz, rng: np.random.Generator, *, conifer: bool) -> tuple[list[GeomSpec], float]:
    """A tree (cylinder trunk + cone or ellipsoid crown) standing on ``base_xyz``.

    Returns the geoms and the tree's height above its base in metres. Conifer
    crowns use the cone meshes of ``scenes/common/trees.xml``; broadleaf crowns are ellipsoids.
    """
    x, y, z = (float(v) for v in base_xyz)
    sink_m = 0.5  # trunks start below the surface so slopes never show a gap
    if conifer:
        variant, _, height_m = CONIFER_CROWNS[int(rng.integers(len(CONIFER_CROWNS)))]
        trunk_r = rng.uniform(0.15, 0.3)
        crown_base = rng.uniform(1.2, 3.0)
        trunk_top = crown_base + 0.4 * height_m
        parts = [GeomSpec.make(f"{name}_trunk", "tree", "cylinder",
                               [x, y, z + (trunk_top - sink_m) / 2], [trunk_r, (trunk_top + sink_m) / 2],
                               material="bark", capped=False),  # top at 0.4 of the crown's height
                 GeomSpec.make(f"{name}_crown", "tree", "mesh", [x, y, z + crown_base], mesh=variant,
                               quat=_quat_z(rng.uniform(0, 2 * np.pi)), material="conifer")]
        return parts, crown_base + height_m
    trunk_r = rng.uniform(0.18, 0.4)
    trunk_h = rng.uniform(2.0, 4.0)
    rx, ry, rz = rng.uniform(1.8, 3.8), rng.uniform(1.8, 3.8), rng.uniform(1.8, 3.4)
    crown_z = trunk_h + 0.7 * rz
    parts = [GeomSpec.make(f"{name}_trunk", "tree", "cylinder",
                           [x, y, z + (trunk_h + 0.5 * rz - sink_m) / 2],
                           [trunk_r, (trunk_h + 0.5 * rz + sink_m) / 2], material="bark",
                           capped=False),  # top 0.2 rz under the crown's centre
             GeomSpec.make(f"{name}_crown", "tree", "ellipsoid", [x, y, z + crown_z], [rx, ry, rz],
                           quat=_quat_z(rng.uniform(0, 2 * np.pi)),
                           material=f"crown_{int(rng.integers(3))}")]
    return parts, crown_z + rz


#: (mesh name, base radius m, height m) of scenes/common/trees.xml.
CONIFER_CROWNS = (("conifer_s", 1.4, 4.5), ("conifer_m", 2.0, 6.5), ("conifer_l", 2.7, 8.5),
                  ("conifer_xl", 3.3, 11.0), ("conifer_slim", 1.6, 7.5), ("conifer_wide", 3.0, 6.0))


def house_geoms(name: str, center_xy, ground_z_m: float,
                rng: np.random.Generator) -> tuple[list[GeomSpec], float, float]:
    """A house: walls box + gable roof (a box turned 45 deg about its ridge).

    Returns (geoms, footprint radius m, height above ground m).
    """
    x, y = (float(v) for v in center_xy)
    length, width = rng.uniform(8.0, 16.0), rng.uniform(6.0, 10.0)
    wall_h = rng.uniform(3.0, 7.0)
    yaw = rng.uniform(0, np.pi)
    sink_m = 1.0
    walls = GeomSpec.make(f"{name}_walls", "building", "box", [x, y, ground_z_m + (wall_h - sink_m) / 2],
                          [length / 2, width / 2, (wall_h + sink_m) / 2], quat=_quat_z(yaw),
                          material=("facade_plaster", "facade_brick")[int(rng.integers(2))])
    half_diag = width / 2 / np.sqrt(2.0) * 1.05
    q_yaw = _quat_z(yaw)
    q_ridge = np.array([np.cos(np.pi / 8), np.sin(np.pi / 8), 0.0, 0.0])  # 45 deg about body x
    w1, x1, y1, z1 = q_yaw
    w2, x2, y2, z2 = q_ridge
    quat = np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])
    roof = GeomSpec.make(f"{name}_roof", "building", "box", [x, y, ground_z_m + wall_h],
                         [length / 2 + 0.4, half_diag, half_diag], quat=quat, material="roof")
    return [walls, roof], 0.5 * np.hypot(length, width), wall_h + half_diag * np.sqrt(2.0)


# ----------------------------------------------------------------------------- outdoor


def build_outdoor(rng: np.random.Generator) -> Layout:
    """Mid-Air-like countryside, 1000 x 1000 m: rolling hfield terrain, forest patches, rocks, houses.

    Terrain: 257 x 257 grid (3.9 m spacing), three octaves of smooth noise (18 m at ~250 m,
    7 m at ~100 m, 2 m at ~35 m wavelength), flattened into a clearing of radius 40 m at z = 0
    around the spawn, rising by 70 m over the outer 130 m so that the world's edge is hidden.
    About 3400 trees in noise-shaped forest patches (60 % conifers), 120 rocks, 8 houses.
    Nothing stands higher than 16 m above the ground, so flights above that are obstacle-free.
    """
    half_m, n = 500.0, 257
    heights = fractal_heights(rng, n, [(18.0, 4), (7.0, 10), (2.0, 28)])
    axis = np.linspace(-half_m, half_m, n)
    gx, gy = np.meshgrid(axis, axis)  # gy varies along rows: row i <-> y
    radius = np.hypot(gx, gy)
    blend = np.clip((radius - 40.0) / 60.0, 0.0, 1.0)
    blend = blend * blend * (3 - 2 * blend)  # smoothstep from the flat clearing to the hills
    centre = float(ndimage.map_coordinates(heights, [[(n - 1) / 2], [(n - 1) / 2]], order=1)[0])
    heights = (heights - centre) * blend  # the clearing (and the spawn's ground) is at z = 0
    rim = np.clip((np.maximum(np.abs(gx), np.abs(gy)) - 360.0) / 130.0, 0.0, 1.0)
    heights += 70.0 * rim * rim * (3 - 2 * rim)  # hills along the border hide the world's edge
    terrain = Heightmap(heights_m=heights, half_size_xy_m=(half_m, half_m))
    layout = Layout(spawn_xyz=(0.0, 0.0, 20.0), spawn_yaw_rad=0.0,
                    bounds_min_xyz=(-440.0, -440.0, float(heights.min()) + 2.0),
                    bounds_max_xyz=(460.0, 460.0, float(heights.max()) + 150.0),
                    obstacle_ceiling_agl_m=16.0, heightmap=terrain, terrain_material="ground")

    occupied: list[tuple[float, float, float]] = [(0.0, 0.0, 60.0)]  # (x, y, radius) kept free

    def free(x: float, y: float, r: float) -> bool:
        return all(np.hypot(x - ox, y - oy) > r + orad for ox, oy, orad in occupied)

    houses = 0
    while houses < 8:  # a hamlet in the meadows 80-300 m from the spawn
        ang, dist = rng.uniform(0, 2 * np.pi), rng.uniform(80.0, 300.0)
        x, y = dist * np.cos(ang), dist * np.sin(ang)
        if not free(x, y, 12.0):
            continue
        zs = terrain.height_at(x + np.array([-8, 8, -8, 8, 0]), y + np.array([-8, -8, 8, 8, 0]))
        parts, radius_m, _ = house_geoms(f"house_{houses:02d}", (x, y), float(zs.min()), rng)
        layout.geoms += parts
        occupied.append((x, y, radius_m + 4.0))
        houses += 1

    density = fractal_heights(rng, 64, [(1.0, 5), (0.5, 12)])
    spacing_m = 8.0
    cells = np.arange(-half_m + spacing_m / 2, half_m, spacing_m)
    cx, cy = np.meshgrid(cells, cells)
    cx = cx.ravel() + rng.uniform(-0.45, 0.45, cx.size) * spacing_m
    cy = cy.ravel() + rng.uniform(-0.45, 0.45, cy.size) * spacing_m
    d = ndimage.map_coordinates(density, [(cy + half_m) / (2 * half_m) * 63, (cx + half_m) / (2 * half_m) * 63],
                                order=1)
    keep = d > np.quantile(d, 0.78)  # forest patches on about a fifth of the map
    ox, oy, orad = (np.array(v) for v in zip(*occupied))
    clear = np.all(np.hypot(cx[:, None] - ox, cy[:, None] - oy) > orad + 3.5, axis=1)
    tx, ty = cx[keep & clear], cy[keep & clear]
    tz = terrain.height_at(tx, ty)
    conifer = rng.random(tx.size) < 0.6
    for i in range(tx.size):
        parts, _ = tree_geoms(f"tree_{i:04d}", (tx[i], ty[i], tz[i]), rng, conifer=bool(conifer[i]))
        layout.geoms += parts

    for i in range(120):
        x, y = rng.uniform(-half_m + 10, half_m - 10, 2)
        if not free(x, y, 3.0):
            continue
        radii = rng.uniform(0.4, 2.4, 3) * np.array([1.0, 1.0, 0.6])
        z = float(terrain.height_at(x, y)) + 0.2 * radii[2]
        layout.geoms.append(GeomSpec.make(f"rock_{i:03d}", "rock", "ellipsoid", [x, y, z], radii,
                                          quat=_random_quat(rng), material="rock"))
    return layout


# ----------------------------------------------------------------------------- urban


def build_urban(rng: np.random.Generator) -> Layout:
    """City grid, about 800 x 800 m: 8 x 8 blocks of 70 m between 18 m streets, varied towers.

    Streets run along x and y every 88 m (centre lines at -352, -264, ..., 352 m) with 12 m of
    asphalt and 3 m sidewalks; one block in ten is a park with trees. Building heights fall off
    from downtown: 8 m + up to ~60 m near the centre. Flights along streets at 10-20 m height
    or above 75 m are obstacle-free (roofs at most 70.3 m, plant rooms 73.3 m).
    """
    pitch_m, street_m, asphalt_m = 88.0, 18.0, 12.0
    lines = (np.arange(9) - 4) * pitch_m
    extent_m = lines[-1] + street_m / 2
    layout = Layout(spawn_xyz=(0.0, 0.0, 15.0), spawn_yaw_rad=0.0,
                    bounds_min_xyz=(-extent_m, -extent_m, 2.0), bounds_max_xyz=(extent_m, extent_m, 160.0),
                    obstacle_ceiling_agl_m=75.0)
    w = layout.geoms
    w.append(GeomSpec.make("ground", "ground", "plane", [0, 0, 0], [extent_m + 60, extent_m + 60, 1.0],
                           material="grass"))
    for i, c in enumerate(lines):
        length = 2 * extent_m
        w.append(GeomSpec.make(f"street_x_{i}", "road", "box", [0, c, 0.01], [length / 2, asphalt_m / 2, 0.02],
                               material="asphalt"))
        w.append(GeomSpec.make(f"street_y_{i}", "road", "box", [c, 0, 0.012], [asphalt_m / 2, length / 2, 0.02],
                               material="asphalt"))
    facades = ("facade_concrete", "facade_brick", "facade_glass", "facade_plaster")
    block_m = pitch_m - street_m
    for bi, bx in enumerate(lines[:-1] + pitch_m / 2):
        for bj, by in enumerate(lines[:-1] + pitch_m / 2):
            name = f"block_{bi}{bj}"
            inner = block_m + (street_m - asphalt_m)  # block with its sidewalks
            w.append(GeomSpec.make(f"{name}_sidewalk", "road", "box", [bx, by, 0.06], [inner / 2, inner / 2, 0.06],
                                   material="sidewalk"))
            if rng.random() < 0.1:
                w.append(GeomSpec.make(f"{name}_park", "ground", "box", [bx, by, 0.13],
                                       [block_m / 2 - 1, block_m / 2 - 1, 0.02],
                                       material="grass"))
                for k in range(int(rng.integers(6, 12))):
                    tx, ty = bx + rng.uniform(-28, 28), by + rng.uniform(-28, 28)
                    parts, _ = tree_geoms(f"{name}_tree_{k:02d}", (tx, ty, 0.14), rng, conifer=bool(rng.random() < 0.3))
                    w.extend(parts)
                continue
            downtown = np.exp(-(np.hypot(bx, by) / 260.0) ** 2)
            lots = _split_block(rng, bx, by, block_m)
            for k, (lx, ly, sx, sy) in enumerate(lots):
                setback = rng.uniform(1.0, 3.0)
                hx, hy = sx / 2 - setback, sy / 2 - setback
                height = 8.0 + rng.uniform(0.3, 1.0) * 60.0 * downtown + rng.uniform(0, 8)
                if rng.random() < 0.08:
                    height *= 1.4  # a tower
                height = min(height, 70.0)
                w.append(GeomSpec.make(f"{name}_bldg_{k}", "building", "box", [lx, ly, height / 2],
                                       [hx, hy, height / 2], material=facades[int(rng.integers(len(facades)))]))
                w.append(GeomSpec.make(f"{name}_bldg_{k}_roof", "building", "box", [lx, ly, height + 0.15],
                                       [hx + 0.3, hy + 0.3, 0.15], material="roof_flat"))
                if rng.random() < 0.5:  # rooftop plant room
                    rx, ry = hx * rng.uniform(0.2, 0.4), hy * rng.uniform(0.2, 0.4)
                    top_xyz = [lx + rng.uniform(-0.4, 0.4) * hx, ly + rng.uniform(-0.4, 0.4) * hy, height + 1.8]
                    w.append(GeomSpec.make(f"{name}_bldg_{k}_top", "building", "box", top_xyz,
                                           [rx, ry, 1.5], material="facade_concrete"))
    return layout


def _split_block(rng: np.random.Generator, cx: float, cy: float, size_m: float) -> list[tuple[float, float, float, float]]:
    """Split a square block into 1-4 rectangular lots: (centre x, centre y, size x, size y)."""
    lots = [(cx, cy, size_m, size_m)]
    for _ in range(int(rng.integers(0, 3))):
        i = int(rng.integers(len(lots)))
        x, y, sx, sy = lots.pop(i)
        f = rng.uniform(0.35, 0.65)
        if sx >= sy:
            a = sx * f
            lots += [(x - sx / 2 + a / 2, y, a, sy), (x + a / 2, y, sx - a, sy)]
        else:
            a = sy * f
            lots += [(x, y - sy / 2 + a / 2, sx, a), (x, y + a / 2, sx, sy - a)]
    return lots
