"""Constants and the tessellation record shared by the batching modules."""

from __future__ import annotations

from dataclasses import dataclass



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
