"""Visual-only batched meshes of a scene's static geoms: one draw call per material, class and tile.

MuJoCo's renderer issues one draw call per geom and pass (colour, and with shadows the shadow
map and the lit pass again); on Mesa's llvmpipe each call costs tens of microseconds, which
dominates scenes of thousands of geoms (``outdoor``: ~7000 trees, rocks and house parts).
:func:`batch_static_geoms` merges the static geoms of one material and one segmentation class
inside one square tile of the ground into one mesh, drawn by one visual-only geom:

* the visual geom is ``type="mesh"``, ``contype="0" conaffinity="0"``, in group
  :data:`VISUAL_BATCH_GROUP`, of the same default class as its geoms (so geom ``user[0]``, the
  segmentation class id, is theirs) and in the worldbody (no mass);
* the original geoms stay in the model unchanged for physics (contacts, rays, distances), only
  moved to group :data:`COLLISION_ONLY_GROUP`, which :class:`~simvo.sim.render.OffscreenRenderer`
  and :func:`~simvo.sim.scene.configure_onboard_rendering` hide (MuJoCo's own default
  ``MjvOption`` hides groups 3-5 too). Hidden geoms cost nothing to draw.

Fidelity: the meshes reproduce what MuJoCo draws for each geom (``src/render/classic``):

* tessellation: MuJoCo's builtin sphere/ellipsoid (``numslices`` x ``numstacks``) and box
  (``numquads`` x ``numquads`` per face) exactly; cylinders with MuJoCo's ``numslices`` but one
  side stack and fan caps (the flat subdivisions only move per-vertex specular highlights),
  without caps where the geom says they are never seen (``GeomSpec.capped``: tree trunks);
  meshes (the conifer crowns of ``scenes/common/trees.xml``) as MuJoCo compiles them, with the
  face normals its display lists substitute for vertex normals more than ~37 deg off;
* normals: the unit primitive's through the inverse-transpose of the size scaling, normalised
  (what ``GL_NORMALIZE`` does to the builtin shapes);
* texture coordinates, as measured on MuJoCo 4.0.1 (render a UV-gradient texture, fit s and t
  per face). 2D textures on boxes: per-face u = (a + 1) / 2, v = (1 - b) / 2 of the face's two
  unit coordinates (a, b) = (x, y) on the z faces, (y, z) on the x faces, (x, z) on the y
  faces, times texrepeat (times size x and size y on every face if texuniform): linear, so
  per-vertex coordinates are exact. Cube textures (bark, foliage, rock): ``GL_OBJECT_LINEAR``
  texgen of the unit shape's (or mesh frame's) coordinates into the cube map; a mesh with
  texture coordinates needs a 2D texture, here the same single-image file as a 2D texture
  (``<texture>__2d``), and each triangle is projected onto the cube face of its centroid's
  direction as the lookup does (OpenGL's face table): only the perspective division inside a
  triangle and the filtering across cube edges differ. MuJoCo multiplies a mesh's explicit
  coordinates by texrepeat too (and by the geom size if texuniform), so a textured batch uses
  a twin of its material (``<material>__uv``: same attributes, texrepeat 1, not texuniform).

Height fields: MuJoCo draws a whole hfield in every pass (outdoor: 131k triangles); a scene's
terrain is drawn instead as square mesh tiles with the triangles, face normals and 2D texgen
coordinates MuJoCo uses for the hfield (``_heightmap_tiles``), which the renderer can cull.

Levels of detail: every batch (and terrain tile) gets coarser twins ``<batch>__lod<k>``
(:func:`lod_tessellations`: round shapes coarser, boxes as they are; terrain: every 2**k-th
grid point plus edge skirts), written hidden
(``rgba`` alpha 0, so any plain MuJoCo renderer draws full detail only) with their geometric error
in metres as a custom numeric; :class:`~simvo.sim.render.FrustumCuller` picks one level per batch
and frame from the error's size on screen.

Geoms that cannot be reproduced this way stay drawn as they are: planes, meshes not in the
templates, 2D textures on anything but boxes, materials with a builtin, multi-file or texuniform
cube map. Frames: z-up world, metres. Vertices are stored relative to the tile
centre (the geom's position) in MuJoCo's binary ``.msh`` format (int32 counts, float32
vertices, normals and texture coordinates, int32 faces), passed as in-memory assets.

Modules: ``tessellation`` (unit shapes), ``materials``, ``mjcf`` (reading and hiding geoms),
``heightfield`` (terrain tiles), ``lod`` (levels of detail), ``meshfile`` (``.msh`` bytes); this
package merges geoms into batches (:func:`batch_static_geoms`) and re-exports every name the
scene builder, the renderer and the tests use.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from simvo.errors import ConfigError
from simvo.sim.procedural import GeomSpec, Heightmap
from simvo.sim.batching._common import (COLLISION_ONLY_GROUP, DEFAULT_LOD_LEVELS, DEFAULT_TILE_M,  # noqa: F401
                                        LOD_NUMERIC_PREFIX, LOD_SUFFIX, MESH_FILES, TERRAIN_PREFIX,
                                        VISUAL_BATCH_GROUP, Tessellation)
from simvo.sim.batching.heightfield import _heightmap_tiles
from simvo.sim.batching.lod import (LOD_SCALES, _lod_name, _mesh_level, _mesh_lod_error,  # noqa: F401
                                    _unit_error, lod_tessellations)
from simvo.sim.batching.materials import _Material, _MaterialTable
from simvo.sim.batching.meshfile import _msh_bytes
from simvo.sim.batching.mjcf import hide_geoms_in_mjcf, static_geoms_from_mjcf  # noqa: F401
from simvo.sim.batching.tessellation import (_cube_uv, _mesh_templates, _MeshTemplate, _Template,  # noqa: F401
                                             box_template, cylinder_template, sphere_template)


@dataclass
class VisualBatches:
    """What :func:`batch_static_geoms` adds to a scene.

    Attributes:
        asset_xml: ``<texture>``/``<material>`` twins and ``<mesh>`` elements (children of ``<asset>``).
        world_xml: the visual-only mesh ``<geom>`` elements (children of ``<worldbody>``).
        assets: ``.msh`` file name -> bytes, for ``MjModel.from_xml_string``.
        batched_names: names of the geoms now drawn by a batch (write them in
            :data:`COLLISION_ONLY_GROUP`).
        num_triangles: triangles in all batched meshes at full detail.
        custom_xml: ``<numeric>`` elements (children of ``<custom>``): the geometric error of
            each level-of-detail geom.
    """

    asset_xml: list[str] = field(default_factory=list)
    world_xml: list[str] = field(default_factory=list)
    assets: dict[str, bytes] = field(default_factory=dict)
    batched_names: set[str] = field(default_factory=set)
    num_triangles: int = 0
    custom_xml: list[str] = field(default_factory=list)



# ----------------------------------------------------------------------------- batching


def _rotations(quats: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotation matrices of (N, 4) w, x, y, z quaternions (normalised first, as MuJoCo does)."""
    q = quats / np.linalg.norm(quats, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
                     2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                     2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=1).reshape(-1, 3, 3)


def _scale_of(g: GeomSpec) -> np.ndarray:
    s = g.size
    if g.gtype == "sphere":
        return np.array([s[0]] * 3)
    if g.gtype == "cylinder":
        return np.array([s[0], s[0], s[1]])
    return np.array(s[:3])


@dataclass(frozen=True)
class _Poses:
    """Where geoms sharing a template stand: positions relative to the batch origin (N, 3),
    rotations (N, 3, 3) and the unit shape's scale (N, 3) of each; computed once for every level."""

    pos: np.ndarray
    R: np.ndarray
    scale: np.ndarray

    @classmethod
    def of(cls, geoms: list[GeomSpec], origin_xyz: np.ndarray) -> "_Poses":
        quats = np.array([g.quat if g.quat is not None else (1.0, 0.0, 0.0, 0.0) for g in geoms], float)
        scale = np.array([_scale_of(g) if g.size is not None else np.ones(3) for g in geoms])
        return cls(np.array([g.pos for g in geoms], float) - origin_xyz, _rotations(quats), scale)


def _instances(poses: _Poses, tmpl: _Template, mesh: _MeshTemplate | None,
               mat: _Material) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """World vertices (relative to origin), normals and texture coordinates of geoms sharing ``tmpl``."""
    pos, R = poses.pos, poses.R
    if mesh is not None:
        local = mesh.pos + tmpl.xyz @ mesh.rot.T
        xyz = pos[:, None, :] + np.einsum("nij,vj->nvi", R, local)
        normal = np.einsum("nij,vj->nvi", R, tmpl.normal @ mesh.rot.T)
        scale = None
    else:
        scale = poses.scale
        xyz = pos[:, None, :] + np.einsum("nij,nvj->nvi", R, tmpl.xyz[None] * scale[:, None, :])
        n = tmpl.normal[None] / scale[:, None, :]
        normal = np.einsum("nij,nvj->nvi", R, n / np.linalg.norm(n, axis=2, keepdims=True))
    if mat.kind == "none":
        uv = None
    elif mat.kind == "cube":
        uv = np.broadcast_to(tmpl.cube_uv, (len(pos), *tmpl.cube_uv.shape))
    else:  # 2D on boxes: per-face coordinates times texrepeat (times size x, y if texuniform)
        r = np.broadcast_to(np.array(mat.texrepeat, float), (len(pos), 2))
        if mat.texuniform:
            r = r * scale[:, :2]
        uv = tmpl.face_uv[None] * r[:, None, :]
    return xyz, normal, uv



def batch_static_geoms(geoms: list[GeomSpec], assets: dict[str, bytes], tessellation: Tessellation,
                       tile_m: float = DEFAULT_TILE_M, heightmap: Heightmap | None = None,
                       heightmap_material: str = "ground", heightmap_tile_cells: int = 32,
                       lod_levels: int = DEFAULT_LOD_LEVELS) -> VisualBatches:
    """Merge the drawable static geoms into visual-only meshes, one per (material, class, tile).

    Args:
        geoms: static scene geoms (worldbody children, world frame poses).
        assets: the scene's MJCF include files (name -> bytes): material and texture definitions
            and the mesh files of :data:`MESH_FILES` are read from them.
        tessellation: the scene's ``<quality numslices numstacks numquads>``.
        tile_m: tile edge in metres; geoms are assigned to tiles (centred on multiples of
            ``tile_m``) by their position's x and y.
        heightmap: the scene's terrain (its hfield geom centred on the origin), drawn as
            ``heightmap_tile_cells`` x ``heightmap_tile_cells`` cell mesh tiles of class ``ground``
            with ``heightmap_material`` (a 2D texture or none), named ``terrain_<ix>_<iy>``;
            the caller hides the hfield geom itself. MuJoCo always draws a whole hfield (131k
            triangles for outdoor's 257 x 257 grid); tiles let the renderer cull what is out of view.
        lod_levels: coarser versions of every batch (:func:`lod_tessellations`; terrain: every
            2**k-th grid point), named ``<batch>__lod<k>``, written hidden (``rgba`` alpha 0) with
            their geometric error in metres as the custom numeric ``lod_error_m:<geom name>``;
            :class:`~simvo.sim.render.FrustumCuller` draws one level per batch. A level that
            would not have fewer triangles than the one before is not written.

    Returns:
        :class:`VisualBatches`; deterministic for the same inputs.

    Raises:
        ConfigError: the heightmap's material is unknown or has a cube texture.
    """
    table = _MaterialTable(assets)
    out = VisualBatches()
    mesh_xml: list[str] = []
    lod_xml: list[str] = []

    def emit(name: str, level: int, cls: str, material: str, origin, xyz, normal, uv, faces, error_m: float) -> None:
        lod = _lod_name(name, level)
        file = f"batch/{lod}.msh"
        out.assets[file] = _msh_bytes(xyz, normal, uv, faces)
        # shell inertia: always defined for open or overlapping surfaces (no mass in the worldbody anyway)
        mesh_xml.append(f'<mesh name="{lod}" file="{file}" inertia="shell"/>')
        hidden = ' rgba="0.5 0.5 0.5 0"' if level else ""
        out.world_xml.append(f'<geom name="{lod}" class="{cls}" type="mesh" mesh="{lod}" material="{material}" '
                             f'pos="{origin[0]:.3f} {origin[1]:.3f} 0" contype="0" conaffinity="0" '
                             f'group="{VISUAL_BATCH_GROUP}"{hidden}/>')
        if level:
            lod_xml.append(f'<numeric name="{LOD_NUMERIC_PREFIX}{lod}" data="{error_m:.4f}"/>')
        else:
            out.num_triangles += len(faces)

    if heightmap is not None:
        mat = table.get(heightmap_material)
        if mat is None or mat.kind == "cube":
            raise ConfigError(f"terrain material {heightmap_material!r} is unknown or cube-textured: "
                              "terrain tiles reproduce 2D textures only")
        for ix, iy, level, origin, xyz, normal, uv, faces, err in _heightmap_tiles(
                heightmap, mat, int(heightmap_tile_cells), int(lod_levels)):
            emit(f"{TERRAIN_PREFIX}{ix}_{iy}", level, "ground", mat.name, origin, xyz, normal,
                 uv if mat.kind == "2d" else None, faces, err)

    meshes = _mesh_templates(tuple((f, assets[f]) for f in MESH_FILES if f in assets))
    levels = lod_tessellations(tessellation, int(lod_levels))
    shapes = [{"sphere": sphere_template(t.slices, t.stacks), "ellipsoid": sphere_template(t.slices, t.stacks),
               "cylinder": cylinder_template(t.slices), "box": box_template(t.quads),
               "cylinder_open": cylinder_template(t.slices, capped=False)} for t in levels]
    groups: dict[tuple, list[GeomSpec]] = {}
    for g in geoms:
        mat = table.get(g.material)
        if mat is None or (mat.kind == "2d" and g.gtype != "box"):
            continue  # unknown material or 2D mapping not reproduced
        drawable = g.gtype in shapes[0] or (g.gtype == "mesh" and g.mesh in meshes)
        if not drawable:
            continue
        # tiles centred on multiples of tile_m: a scene centred on the origin is not cut in four
        key = (mat.name, g.cls, int(np.floor(g.pos[0] / tile_m + 0.5)), int(np.floor(g.pos[1] / tile_m + 0.5)))
        groups.setdefault(key, []).append(g)

    for (mat_name, cls, ix, iy), members in groups.items():
        mat = table.get(members[0].material)
        origin = np.array([ix * tile_m, iy * tile_m, 0.0])
        by_shape: dict[str, list[GeomSpec]] = {}
        for g in members:
            shape = g.mesh if g.gtype == "mesh" else g.gtype
            by_shape.setdefault("cylinder_open" if shape == "cylinder" and not g.capped else shape, []).append(g)
        poses = {shape: _Poses.of(same, origin) for shape, same in by_shape.items()}
        # the size that scales a unit shape's tessellation error: largest radius (round), length (box)
        sizes = {shape: float(np.max(p.scale[:, :2] if shape.startswith("cylinder") else p.scale))
                 for shape, p in poses.items()}
        previous_faces = None
        for level, (tess, level_shapes) in enumerate(zip(levels, shapes)):
            xyz, normal, uv, faces, base, error_m = [], [], [], [], 0, 0.0
            for shape, same in by_shape.items():
                mesh = meshes.get(_mesh_level(meshes, shape, level)) if same[0].gtype == "mesh" else None
                tmpl = mesh.template if mesh is not None else level_shapes[shape]
                v, n, t = _instances(poses[shape], tmpl, mesh, mat)
                nv = tmpl.xyz.shape[0]
                faces.append((tmpl.faces[None] + base + nv * np.arange(len(same))[:, None, None]).reshape(-1, 3))
                xyz.append(v.reshape(-1, 3))
                normal.append(n.reshape(-1, 3))
                if t is not None:
                    uv.append(t.reshape(-1, 2))
                base += nv * len(same)
                if level and mesh is None:
                    error_m = max(error_m, sizes[shape] * _unit_error(shape, tess.slices, tess.stacks))
                elif level:  # meshes are scaled per asset: the error is in metres already
                    error_m = max(error_m, _mesh_lod_error(meshes[shape], mesh))
            all_faces = np.concatenate(faces)
            if previous_faces is not None and len(all_faces) >= previous_faces:
                break
            previous_faces = len(all_faces)
            emit(f"batch_{mat_name}_{cls}_{ix}_{iy}", level, cls, mat_name, origin, np.concatenate(xyz),
                 np.concatenate(normal), np.concatenate(uv) if uv else None, all_faces, error_m)
        out.batched_names.update(g.name for g in members)
    out.asset_xml = table.asset_xml + mesh_xml
    out.custom_xml = lod_xml
    return out
