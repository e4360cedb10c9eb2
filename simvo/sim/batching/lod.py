"""Levels of detail: coarser tessellations and their geometric error in metres."""

from __future__ import annotations

import functools

import numpy as np

from simvo.errors import ConfigError
from simvo.sim.batching._common import LOD_SUFFIX, Tessellation
from simvo.sim.batching.tessellation import _MeshTemplate, sphere_template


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
