"""A scene's static shapes as plain data, for other renderers (the PyBullet comparison of ``simvo bench render``).

Each drawn, non-drone geom becomes a :class:`StaticShape` in the world frame at the model's
reference configuration. The merged visual meshes are skipped: their geoms (kept for physics)
carry the real shapes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_KINDS = {"mjGEOM_PLANE": "plane", "mjGEOM_BOX": "box", "mjGEOM_SPHERE": "sphere", "mjGEOM_ELLIPSOID": "ellipsoid",
          "mjGEOM_CAPSULE": "capsule", "mjGEOM_CYLINDER": "cylinder", "mjGEOM_HFIELD": "hfield", "mjGEOM_MESH": "mesh"}


@dataclass(frozen=True)
class StaticShape:
    """One geom as plain data (z-up world, metres).

    Attributes:
        kind: plane, box, sphere, ellipsoid, capsule, cylinder, hfield or mesh.
        size: (3,) MuJoCo's geom size (half extents, radius, half length); hfield: its (x, y, z, base) size.
        rgba: (4,) the material's colour (or the geom's).
        position_xyz: (3,) world position; quat_wxyz: (4,) orientation.
        aabb_half_extents: (3,) half extents of the geom's local bounding box (meshes).
    """

    kind: str
    size: np.ndarray
    rgba: np.ndarray
    position_xyz: np.ndarray
    quat_wxyz: np.ndarray
    aabb_half_extents: np.ndarray


def static_shapes(model, skip_groups: tuple[int, ...]) -> list[StaticShape]:
    """The model's geoms outside ``skip_groups`` as :class:`StaticShape` (types other renderers know)."""
    import mujoco

    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    out = []
    for g in range(model.ngeom):
        if model.geom_group[g] in skip_groups:
            continue
        kind = _KINDS.get(mujoco.mjtGeom(model.geom_type[g]).name)
        if kind is None:
            continue
        rgba = model.mat_rgba[model.geom_matid[g]].copy() if model.geom_matid[g] >= 0 else model.geom_rgba[g].copy()
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, data.geom_xmat[g])
        size = model.hfield_size[model.geom_dataid[g]].copy() if kind == "hfield" else model.geom_size[g].copy()
        out.append(StaticShape(kind, size, rgba, data.geom_xpos[g].copy(), quat, model.geom_aabb[g][3:].copy()))
    return out
