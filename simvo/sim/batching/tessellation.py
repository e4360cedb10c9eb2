"""Unit shapes as MuJoCo tessellates them (sphere, cylinder, box) and the mesh templates of the tree files."""

from __future__ import annotations

import functools
from dataclasses import dataclass

import mujoco
import numpy as np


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
