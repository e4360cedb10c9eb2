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
"""

from __future__ import annotations

import functools
import struct
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import mujoco
import numpy as np

from simvo.errors import ConfigError
from simvo.sim.procedural import GeomSpec, Heightmap

#: Geom group of the visual-only batched meshes (drawn by default, like group 0).
VISUAL_BATCH_GROUP = 1
#: Geom group the batched geoms are moved to: kept for physics, hidden from renders.
COLLISION_ONLY_GROUP = 4
#: Default tile edge in metres: merged meshes never span more than this on the ground.
DEFAULT_TILE_M = 250.0
#: Coarser levels of detail written per batch (:func:`lod_tessellations`).
DEFAULT_LOD_LEVELS = 3
#: Name suffix of a batch's level-of-detail geom and mesh: ``<batch>__lod<k>``.
LOD_SUFFIX = "__lod"
#: Prefix of the custom numeric holding a level-of-detail geom's geometric error in metres.
LOD_NUMERIC_PREFIX = "lod_error_m:"
#: Name prefix of the terrain's mesh tiles (``terrain_<ix>_<iy>``).
TERRAIN_PREFIX = "terrain_"
#: MJCF files whose ``<mesh>`` assets batched mesh geoms may reference.
MESH_FILES = ("common/trees.xml",)


@dataclass(frozen=True)
class Tessellation:
    """MuJoCo's ``<visual><quality numslices numstacks numquads>`` of the scene."""

    slices: int
    stacks: int
    quads: int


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


# ----------------------------------------------------------------------------- templates


@dataclass(frozen=True)
class _Template:
    """An indexed unit shape: object coordinates (what MuJoCo passes to glVertex), normals, faces."""

    xyz: np.ndarray  # (V, 3) float64
    normal: np.ndarray  # (V, 3) unit, object frame
    faces: np.ndarray  # (F, 3) int32, counter-clockwise seen from outside
    cube_uv: np.ndarray  # (V, 2) cube-map projection of xyz, per triangle's face (see module doc)
    face_uv: np.ndarray | None = None  # (V, 2) boxes: per-face 2D coordinates in [0, 1] (module doc)


def _cube_uv(tri_xyz: np.ndarray) -> np.ndarray:
    """(T, 3, 2) texture coordinates of triangle corners (T, 3, 3) on the cube face of each centroid.

    OpenGL's cube-map face selection: major axis of the direction, then (sc, tc, ma) per face
    (+x: -z, -y; -x: +z, -y; +y: +x, +z; -y: +x, -z; +z: +x, -y; -z: -x, -y), s = (sc/|ma|+1)/2.
    """
    centroid = tri_xyz.mean(axis=1)
    axis = np.argmax(np.abs(centroid), axis=1)
    sign = np.sign(centroid[np.arange(len(axis)), axis])
    x, y, z = tri_xyz[..., 0], tri_xyz[..., 1], tri_xyz[..., 2]
    a = np.take_along_axis(tri_xyz, axis[:, None, None].repeat(3, 1), axis=2)[..., 0]
    # a corner barely (or not) on the centroid's side of the cube (a cone's apex seen from a side
    # face) would project to infinity: clamp its major-axis part to half its length
    ma = np.maximum(a * sign[:, None], 0.5 * np.linalg.norm(tri_xyz, axis=2))
    s_axis = np.where(axis[:, None] == 0, -sign[:, None] * z, x * np.where(axis[:, None] == 2, sign[:, None], 1.0))
    t_axis = np.where(axis[:, None] == 1, sign[:, None] * z, -y)
    return np.stack([(s_axis / ma + 1) / 2, (t_axis / ma + 1) / 2], axis=-1)


def _indexed(tri_xyz: np.ndarray, tri_normal: np.ndarray) -> _Template:
    """Index a triangle soup (T, 3, 3), merging corners equal in position, normal and cube uv."""
    uv = _cube_uv(tri_xyz)
    rows = np.concatenate([tri_xyz, tri_normal, uv], axis=-1).reshape(-1, 8)
    keys = np.round(rows, 6)
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)  # keep first-seen order: deterministic and cache friendly
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    unique = rows[first[order]]
    faces = rank[inverse.ravel()].reshape(-1, 3).astype(np.int32)
    return _Template(xyz=unique[:, :3], normal=unique[:, 3:6], faces=faces, cube_uv=unique[:, 6:8])


def _quads_to_tris(quads: list) -> list:
    return [t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))]


def _sphere_point(az: float, el: float) -> tuple:
    p = (np.cos(az) * np.cos(el), np.sin(az) * np.cos(el), np.sin(el))
    return p, p


@functools.lru_cache(maxsize=16)
def sphere_template(slices: int, stacks: int) -> _Template:
    """MuJoCo's builtin unit sphere (``render_context.c: sphere``): pole fans and quad rings."""
    tris, normals = [], []
    half = stacks // 2
    az = [2 * np.pi * j / slices for j in range(slices + 1)]
    for sign in (-1, 1):
        el1 = 0.5 * np.pi * sign * (half - 1) / half
        pole = ((0.0, 0.0, float(sign)), (0.0, 0.0, float(sign)))
        for j in range(slices):
            v1, v2 = _sphere_point(az[j], el1), _sphere_point(az[j + 1], el1)
            corners = (v1, v2, pole) if sign > 0 else (pole, v2, v1)
            tris.append([c[0] for c in corners])
            normals.append([c[1] for c in corners])
    for sign in (-1, 1):
        for i in range(half - 1):
            el1, el2 = 0.5 * np.pi * sign * i / half, 0.5 * np.pi * sign * (i + 1) / half
            for j in range(slices):
                q = [_sphere_point(az[j], el1), _sphere_point(az[j + 1], el1),
                     _sphere_point(az[j + 1], el2), _sphere_point(az[j], el2)]
                q = q if sign > 0 else q[::-1]
                for t in _quads_to_tris([q]):
                    tris.append([c[0] for c in t])
                    normals.append([c[1] for c in t])
    return _indexed(np.array(tris, float), np.array(normals, float))


@functools.lru_cache(maxsize=16)
def cylinder_template(slices: int, capped: bool = True) -> _Template:
    """Unit cylinder (radius 1, z in [-1, 1]): MuJoCo's ``numslices`` sides, one stack, fan caps (if ``capped``)."""
    tris, normals = [], []
    az = [2 * np.pi * j / slices for j in range(slices + 1)]
    ring = [(np.cos(a), np.sin(a)) for a in az]
    for j in range(slices):
        (c1, s1), (c2, s2) = ring[j], ring[j + 1]
        quad = [(c1, s1, -1.0), (c2, s2, -1.0), (c2, s2, 1.0), (c1, s1, 1.0)]
        quad_n = [(c1, s1, 0.0), (c2, s2, 0.0), (c2, s2, 0.0), (c1, s1, 0.0)]
        tris += _quads_to_tris([quad])
        normals += _quads_to_tris([quad_n])
        for sign in (-1.0, 1.0) if capped else ():  # caps: counter-clockwise seen from outside
            corners = [(c1, s1, sign), (c2, s2, sign), (0.0, 0.0, sign)]
            tris.append(corners if sign > 0 else corners[::-1])
            normals.append([(0.0, 0.0, sign)] * 3)
    return _indexed(np.array(tris, float), np.array(normals, float))


@functools.lru_cache(maxsize=16)
def box_template(quads: int) -> _Template:
    """MuJoCo's builtin unit box (``render_context.c: makeBuiltin``): ``numquads`` x ``numquads`` per face."""
    d = 2.0 / quads
    tris, normals = [], []
    faces = (  # (normal, corner (a, b) -> xyz) in MuJoCo's vertex order
        ((0, 0, 1), lambda a, b: (a, b, 1.0), False), ((0, 0, -1), lambda a, b: (a, b, -1.0), True),
        ((1, 0, 0), lambda a, b: (1.0, a, b), False), ((-1, 0, 0), lambda a, b: (-1.0, a, b), True),
        ((0, -1, 0), lambda a, b: (a, -1.0, b), False), ((0, 1, 0), lambda a, b: (a, 1.0, b), True),
    )
    for x in range(quads):
        for y in range(quads):
            a0, a1, b0, b1 = d * x - 1, d * (x + 1) - 1, d * y - 1, d * (y + 1) - 1
            for normal, at, flipped in faces:
                corners = ([at(a0, b1), at(a1, b1), at(a1, b0), at(a0, b0)] if flipped
                           else [at(a0, b0), at(a1, b0), at(a1, b1), at(a0, b1)])
                tris += _quads_to_tris([corners])
                normals += [[normal] * 3, [normal] * 3]
    t = _indexed(np.array(tris, float), np.array(normals, float))
    axis = np.argmax(np.abs(t.normal), axis=1)  # face: z -> (x, y), x -> (y, z), y -> (x, z)
    a = np.where(axis == 0, t.xyz[:, 1], t.xyz[:, 0])
    b = np.where(axis == 2, t.xyz[:, 1], t.xyz[:, 2])
    return _Template(t.xyz, t.normal, t.faces, t.cube_uv, np.stack([(a + 1) / 2, (1 - b) / 2], axis=1))


@dataclass(frozen=True)
class _MeshTemplate:
    template: _Template
    pos: np.ndarray  # (3,) mesh frame in the geom's XML frame (MuJoCo's mesh_pos)
    rot: np.ndarray  # (3, 3) from mesh_quat


@functools.lru_cache(maxsize=4)
def _mesh_templates(files: tuple[tuple[str, bytes], ...]) -> dict[str, _MeshTemplate]:
    """Compile the mesh assets of ``files`` alone and read them back as MuJoCo draws them."""
    xml = "<mujoco>" + "".join(f'<include file="{name}"/>' for name, _ in files) + "</mujoco>"
    m = mujoco.MjModel.from_xml_string(xml, dict(files))
    out = {}
    for i in range(m.nmesh):
        va, nv = m.mesh_vertadr[i], m.mesh_vertnum[i]
        fa, nf = m.mesh_faceadr[i], m.mesh_facenum[i]
        vert = m.mesh_vert[va:va + nv].astype(float)
        face = m.mesh_face[fa:fa + nf]
        normal = m.mesh_normal[m.mesh_normaladr[i]:][m.mesh_facenormal[fa:fa + nf]].astype(float)  # (F, 3, 3)
        tri = vert[face]
        fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        fn /= np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-12)
        # mjr_uploadMesh without texture coordinates: vertex normals more than acos(0.8) off the
        # face normal are replaced by the face normal
        off = np.einsum("fkc,fc->fk", normal, fn) < 0.8
        normal = np.where(off[..., None], fn[:, None, :], normal)
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, m.mesh_quat[i])
        out[mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_MESH, i)] = _MeshTemplate(
            _indexed(tri, normal), m.mesh_pos[i].astype(float).copy(), rot.reshape(3, 3))
    return out


# ----------------------------------------------------------------------------- materials


@dataclass(frozen=True)
class _Material:
    name: str  # material the batch geom uses
    kind: str  # "none", "2d" or "cube"
    texuniform: bool
    texrepeat: tuple[float, float]


def _asset_elements(assets: dict[str, bytes]) -> tuple[dict[str, ET.Element], dict[str, ET.Element]]:
    materials, textures = {}, {}
    for name, blob in assets.items():
        if not name.endswith(".xml"):
            continue
        root = ET.fromstring(blob)
        for el in root.iter("material"):
            materials[el.get("name")] = el
        for el in root.iter("texture"):
            if el.get("name"):
                textures[el.get("name")] = el
    return materials, textures


def _attrs(el: ET.Element, skip: tuple[str, ...]) -> str:
    return " ".join(f'{k}="{v}"' for k, v in el.attrib.items() if k not in skip)


class _MaterialTable:
    """How each material's texture maps, and the 2D twins cube-textured batches need."""

    def __init__(self, assets: dict[str, bytes]):
        self._materials, self._textures = _asset_elements(assets)
        self._resolved: dict[str, _Material | None] = {}
        self.asset_xml: list[str] = []
        self._twinned_textures: set[str] = set()

    def get(self, name: str | None) -> _Material | None:
        """The batch material of ``name``, or None if geoms of it must stay unbatched."""
        if name not in self._resolved:
            self._resolved[name] = self._resolve(name)
        return self._resolved[name]

    def _resolve(self, name: str | None) -> _Material | None:
        if name is None:
            return None  # geom colour from rgba/defaults: not handled
        el = self._materials.get(name)
        if el is None or len(el):
            return None  # unknown, or with <layer> children
        repeat = tuple(float(v) for v in el.get("texrepeat", "1 1").split())
        uniform = el.get("texuniform", "false") == "true"
        tex_name = el.get("texture")
        if tex_name is None:
            return _Material(name, "none", uniform, repeat)
        tex = self._textures.get(tex_name)
        if tex is None:
            return None
        ttype = tex.get("type", "cube")
        if ttype == "2d":
            kind, twin_tex = "2d", tex_name
        else:
            one_file = tex.get("file") is not None and tex.get("gridsize") in (None, "1 1") and not tex.get("builtin")
            if ttype != "cube" or uniform or not one_file:
                return None
            kind, twin_tex = "cube", f"{tex_name}__2d"
            if twin_tex not in self._twinned_textures:
                self._twinned_textures.add(twin_tex)
                self.asset_xml.append(f'<texture name="{twin_tex}" type="2d" {_attrs(tex, ("name", "type"))}/>')
        # the batch's texture coordinates are final: the twin neither repeats nor scales them
        twin = f"{name}__uv"
        rest = _attrs(el, ("name", "texture", "texuniform", "texrepeat"))
        self.asset_xml.append(f'<material name="{twin}" texture="{twin_tex}"{" " + rest if rest else ""}/>')
        return _Material(twin, kind, uniform, repeat)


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


def _msh_bytes(xyz: np.ndarray, normal: np.ndarray, uv: np.ndarray | None, faces: np.ndarray) -> bytes:
    """MuJoCo's binary mesh: int32 nvertex, nnormal, ntexcoord, nface; float32 data; int32 faces."""
    nv = len(xyz)
    head = struct.pack("<4i", nv, nv, 0 if uv is None else nv, len(faces))
    parts = [head, xyz.astype("<f4").tobytes(), normal.astype("<f4").tobytes()]
    if uv is not None:
        parts.append(uv.astype("<f4").tobytes())
    parts.append(faces.astype("<i4").tobytes())
    return b"".join(parts)


# ----------------------------------------------------------------------------- static MJCF geoms

#: Orientation attributes :func:`static_geoms_from_mjcf` does not convert (such geoms stay as they are).
_UNSUPPORTED_FRAME_ATTRS = ("axisangle", "xyaxes", "zaxis", "fromto")


def _floats(text: str | None) -> tuple[float, ...] | None:
    return None if text is None else tuple(float(v) for v in text.split())


def static_geoms_from_mjcf(xml: bytes) -> list[GeomSpec]:
    """The ``<worldbody>``'s direct ``<geom>`` children of a hand-written scene file, as GeomSpecs.

    So that static scenes (``scenes/ci_small``) are drawn through merged meshes like procedural
    ones. Read: ``name``, ``class``, ``type``, ``pos``, ``size``, ``quat`` or ``euler``, ``mesh``,
    ``material``. ``euler`` is taken in radians with MuJoCo's default sequence ``xyz`` (intrinsic:
    R = Rx Ry Rz), as simvo's scenes compile (``<compiler angle="radian"/>``, no ``eulerseq``).
    Geoms without a name, class or material, with an explicit ``group``, or posed by
    ``axisangle``/``xyaxes``/``zaxis``/``fromto`` are not returned (they stay drawn as written).
    Frame: z-up world, metres; values at full precision (not rounded as GeomSpec.make does).
    """
    from scipy.spatial.transform import Rotation

    root = ET.fromstring(xml)
    out: list[GeomSpec] = []
    for body in root.iter("worldbody"):
        for el in body.findall("geom"):
            a = el.attrib
            if not all(k in a for k in ("name", "class", "material")) or "group" in a:
                continue
            if any(k in a for k in _UNSUPPORTED_FRAME_ATTRS):
                continue
            quat = _floats(a.get("quat"))
            if quat is None and "euler" in a:
                x, y, z, w = Rotation.from_euler("XYZ", _floats(a["euler"])).as_quat()
                quat = (float(w), float(x), float(y), float(z))
            out.append(GeomSpec(name=a["name"], cls=a["class"], gtype=a.get("type", "sphere"),
                                pos=_floats(a.get("pos", "0 0 0")), size=_floats(a.get("size")), quat=quat,
                                mesh=a.get("mesh"), material=a["material"]))
    return out


def hide_geoms_in_mjcf(xml: bytes, names: set[str], group: int = COLLISION_ONLY_GROUP) -> bytes:
    """The scene file with ``group="<group>"`` set on the named worldbody geoms (nothing else changed
    but comments, which are dropped)."""
    root = ET.fromstring(xml)
    for body in root.iter("worldbody"):
        for el in body.findall("geom"):
            if el.get("name") in names:
                el.set("group", str(int(group)))
    return ET.tostring(root, encoding="utf-8")


#: Size of each level's tessellation relative to the scene's (numslices, numstacks), level 1 on.
LOD_SCALES = (0.7, 0.5, 0.3)


def lod_tessellations(base: Tessellation, levels: int) -> list[Tessellation]:
    """``base`` and ``levels`` coarser tessellations: level k scales ``numslices`` and ``numstacks``
    by :data:`LOD_SCALES` [k - 1] (at least 4 and 2: an octahedron-like bipyramid; stacks even).
    outdoor's (14, 8): (10, 6), (7, 4), (4, 2). Boxes keep their ``numquads``: their shape is exact
    at any subdivision, but MuJoCo lights and fogs per vertex, so fewer quads change the shading
    of a large face (a street) even near the camera, which no geometric error measures."""
    if not 0 <= levels <= len(LOD_SCALES):
        raise ConfigError(f"lod_levels must be 0..{len(LOD_SCALES)}, got {levels}")
    return [base, *(Tessellation(slices=max(4, round(base.slices * f)), stacks=max(2, 2 * round(base.stacks * f / 2)),
                                 quads=base.quads) for f in LOD_SCALES[:levels])]


def _face_planes(tri: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(unit normals (F', 3), a point on each (F', 3)) of the non-degenerate triangles (F, 3, 3)."""
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    ok = np.linalg.norm(n, axis=1) > 1e-12
    return n[ok] / np.linalg.norm(n[ok], axis=1, keepdims=True), tri[ok, 0]


@functools.lru_cache(maxsize=32)
def _unit_error(shape: str, slices: int, stacks: int) -> float:
    """Largest distance from a unit shape's true surface to its tessellation (metres per metre of size).

    Spheres: 1 - the smallest distance of a face plane from the centre; cylinders: the chord
    sagitta 1 - cos(pi / slices); boxes and meshes are exact at every level.
    """
    if shape in ("sphere", "ellipsoid"):
        t = sphere_template(slices, stacks)
        n, p = _face_planes(t.xyz[t.faces])
        return float(1.0 - np.abs(np.einsum("fc,fc->f", n, p)).min())
    if shape in ("cylinder", "cylinder_open"):
        return float(1.0 - np.cos(np.pi / slices))
    return 0.0


def _mesh_lod_error(fine: _MeshTemplate, coarse: _MeshTemplate) -> float:
    """How far the fine mesh's vertices stand outside the coarse (convex) one, metres, geom frame."""
    a = fine.pos + fine.template.xyz @ fine.rot.T
    b = coarse.pos + coarse.template.xyz @ coarse.rot.T
    n, p = _face_planes(b[coarse.template.faces])
    outside = np.einsum("vfc,fc->vf", a[:, None, :] - p[None], n)
    return float(max(outside.max(axis=1).max(), 0.0))


def _mesh_level(meshes: dict[str, _MeshTemplate], name: str, level: int) -> str:
    """The mesh drawn for ``name`` at ``level``: its coarsest ``<name>__lod<k>`` twin with k <= level."""
    for k in range(level, 0, -1):
        if _lod_name(name, k) in meshes:
            return _lod_name(name, k)
    return name


def _lod_name(name: str, level: int) -> str:
    return name if level == 0 else f"{name}{LOD_SUFFIX}{level}"


def _heightmap_tile(h: np.ndarray, xs: np.ndarray, ys: np.ndarray, r0: int, r1: int, c0: int, c1: int,
                    stride: int, scl: np.ndarray):
    """(origin, xyz, normal, uv, faces, error_m) of the terrain tile between grid rows r0..r1 and
    columns c0..c1 (inclusive) at grid ``stride`` (see :func:`_heightmap_tiles`)."""
    hc = h[r0:r1 + 1:stride, c0:c1 + 1:stride]
    gx, gy = np.meshgrid(xs[c0:c1 + 1:stride], ys[r0:r1 + 1:stride])
    grid = np.stack([gx, gy, hc], axis=-1)  # (rows, cols, 3)
    a, b = grid[:-1, :-1].reshape(-1, 3), grid[:-1, 1:].reshape(-1, 3)
    c, d = grid[1:, :-1].reshape(-1, 3), grid[1:, 1:].reshape(-1, 3)
    tri = np.concatenate([np.stack([c, a, d], 1), np.stack([a, b, d], 1)])  # (F, 3, 3)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    error_m = 0.0
    if stride > 1:
        # vertical gap between the full grid and this coarse surface at every full grid point
        fine = h[r0:r1 + 1, c0:c1 + 1]
        v, u = (np.mgrid[0:fine.shape[0], 0:fine.shape[1]] / stride)
        i, j = np.minimum(v.astype(int), hc.shape[0] - 2), np.minimum(u.astype(int), hc.shape[1] - 2)
        fv, fu = v - i, u - j
        ha, hb, hcc, hd = hc[i, j], hc[i, j + 1], hc[i + 1, j], hc[i + 1, j + 1]
        coarse = np.where(fu >= fv, ha + fu * (hb - ha) + fv * (hd - hb), ha + fv * (hcc - ha) + fu * (hd - hcc))
        error_m = float(np.abs(fine - coarse).max())
        # skirts: vertical strips hanging from the tile's edges, both windings, hide the cracks
        # (at most error_m high) where a coarse tile meets a finer neighbour
        depth = error_m + 0.05
        cells = (grid.shape[0] - 1, grid.shape[1] - 1, 3)
        n_cad, n_abd = n[:len(a)].reshape(cells), n[len(a):].reshape(cells)  # per cell, per triangle
        # each edge segment with the normal of the triangle of its cell that holds it
        edges = [(grid[0, :-1], grid[0, 1:], n_abd[0]), (grid[-1, :-1], grid[-1, 1:], n_cad[-1]),
                 (grid[:-1, 0], grid[1:, 0], n_cad[:, 0]), (grid[:-1, -1], grid[1:, -1], n_abd[:, -1])]
        skirt, skirt_n = [], []
        for p, q, en in edges:
            p2, q2 = p - [0, 0, depth], q - [0, 0, depth]
            for t in (np.stack([p, q, q2], 1), np.stack([p, q2, p2], 1)):
                skirt += [t, t[:, ::-1]]
                skirt_n += [en, en]
        tri = np.concatenate([tri, *skirt])
        n = np.concatenate([n, *skirt_n])
    xyz = tri.reshape(-1, 3)
    uv = np.stack([0.5 * scl[0] * xyz[:, 0] - 0.5, -0.5 * scl[1] * xyz[:, 1] - 0.5], axis=1)
    origin = np.round([(xs[c0] + xs[c1]) / 2, (ys[r0] + ys[r1]) / 2, 0.0], 3)  # as printed
    faces = np.arange(len(xyz), dtype=np.int32).reshape(-1, 3)
    return origin, xyz - origin, np.repeat(n, 3, axis=0), uv, faces, error_m


def _heightmap_tiles(heightmap: Heightmap, mat: _Material, tile_cells: int, levels: int):
    """Yield (ix, iy, level, origin_xyz, xyz, normal, uv, faces, error_m) of the terrain in tiles.

    Level 0 has the triangles MuJoCo draws for an hfield (``mjr_uploadHField``): per cell with
    corners a = (row r, col c), b = (r, c + 1), c' = (r + 1, c), d = (r + 1, c + 1) the triangles
    (c', a, d) and (a, b, d), counter-clockwise from above, each with its face normal (flat
    shading: vertices are not shared), at the heights MuJoCo compiles. Level k keeps every 2**k-th
    grid point (same triangulation), adds skirts along the tile edges, and reports the largest
    vertical gap to level 0 as its error. Texture coordinates are MuJoCo's 2D texgen of the
    hfield's local x, y (``settexture``): s = sx x / 2 - 1/2 and t = -sy y / 2 - 1/2 with
    sx, sy = texrepeat (texuniform) or texrepeat / half size. The hfield's sides and bottom are not
    drawn (scenes hide them behind their rim).
    """
    h = heightmap.compiled_heights_m()
    nrow, ncol = h.shape
    hx, hy = heightmap.half_size_xy_m
    xs, ys = np.linspace(-hx, hx, ncol), np.linspace(-hy, hy, nrow)
    scl = np.array(mat.texrepeat, float)
    if not mat.texuniform:
        scl = scl / np.array([hx, hy])
    for iy, r0 in enumerate(range(0, nrow - 1, tile_cells)):
        for ix, c0 in enumerate(range(0, ncol - 1, tile_cells)):
            r1, c1 = min(r0 + tile_cells, nrow - 1), min(c0 + tile_cells, ncol - 1)
            for level in range(levels + 1):
                stride = 2 ** level
                if (r1 - r0) % stride or (c1 - c0) % stride or (r1 - r0) // stride < 2 or (c1 - c0) // stride < 2:
                    break
                yield (ix, iy, level, *_heightmap_tile(h, xs, ys, r0, r1, c0, c1, stride, scl))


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
