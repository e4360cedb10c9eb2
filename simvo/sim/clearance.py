"""Clearance of the quadrotor from a scene's geoms at given positions (``mj_geomDistance``).

:class:`SceneClearance` places the drone, level and heading north, at each query point and returns
the least distance between any of its collision geoms (body box and rotor discs) and any scene geom
that can collide with it, except the ground plane (heights above ground are the planner's business).
A flight that keeps ``clearance_m`` of it along the path, with ``clearance_m`` larger than the
rotor span times the sine of the largest tilt plus the tracking error, does not touch the scene.

Distances beyond ``max_distance_m`` are reported as ``max_distance_m`` (MuJoCo's ``distmax``).
Frames: MuJoCo z-up world, metres.
"""

from __future__ import annotations

import mujoco
import numpy as np

from simvo.sim.drone import drone_from_model

#: Distances are computed up to this far (m); anything farther reads as this.
DEFAULT_MAX_DISTANCE_M = 20.0


class SceneClearance:
    """Distance from the drone to the nearest scene geom at query positions.

    Args:
        scene: a ``SceneBundle`` or a compiled ``mujoco.MjModel`` that includes the drone.
        max_distance_m: cut-off of the distance query.
    """

    def __init__(self, scene, max_distance_m: float = DEFAULT_MAX_DISTANCE_M):
        self.model = scene if isinstance(scene, mujoco.MjModel) else scene.model
        self.data = mujoco.MjData(self.model)
        self.drone = drone_from_model(self.model)
        m = self.model
        collides = (m.geom_contype != 0) | (m.geom_conaffinity != 0)
        is_drone = m.geom_bodyid == self.drone.body_id
        is_plane = m.geom_type == mujoco.mjtGeom.mjGEOM_PLANE
        self.scene_geom_ids = np.flatnonzero(collides & ~is_drone & ~is_plane)
        self.max_distance_m = float(max_distance_m)
        self._fromto = np.zeros(6)
        # static geoms: their centres and bounding radii, to skip those that cannot be nearer than the best so far
        mujoco.mj_kinematics(m, self.data)
        self._centres = self.data.geom_xpos[self.scene_geom_ids].copy()
        self._radii = m.geom_rbound[self.scene_geom_ids].copy()
        self._drone_radius_m = float(np.max(np.linalg.norm(m.geom_pos[self.drone.collision_geom_ids], axis=1)
                                            + m.geom_rbound[self.drone.collision_geom_ids]))

    def _place(self, p) -> None:
        adr = self.drone.qpos_adr
        self.data.qpos[adr:adr + 3] = p
        self.data.qpos[adr + 3:adr + 7] = (1.0, 0.0, 0.0, 0.0)
        mujoco.mj_kinematics(self.model, self.data)

    def _candidates(self, p) -> np.ndarray:
        """Scene geoms in order of their lower distance bound (centre distance - both bounding radii)."""
        lower = np.linalg.norm(self._centres - p, axis=1) - self._radii - self._drone_radius_m
        order = np.argsort(lower)
        return order, lower[order]

    def __call__(self, points_xyz) -> np.ndarray:
        """Clearance (N,) in metres at positions (N, 3) (or (3,) -> scalar array); <= 0 means contact."""
        pts = np.asarray(points_xyz, dtype=float)
        flat = pts.reshape(-1, 3)
        out = np.empty(len(flat))
        for k, p in enumerate(flat):
            out[k] = self.nearest_geom(p)[1]
        return out.reshape(pts.shape[:-1])

    def nearest_geom(self, point_xyz) -> tuple[str, float]:
        """(name, distance m) of the scene geom nearest the drone at one position (for messages)."""
        p = np.asarray(point_xyz, float)
        self._place(p)
        best, name = self.max_distance_m, ""
        order, lower = self._candidates(p)
        for j, lb in zip(order, lower):
            if lb >= best:
                break  # every later geom is at least this far
            s = int(self.scene_geom_ids[j])
            for g in self.drone.collision_geom_ids:
                dist = mujoco.mj_geomDistance(self.model, self.data, int(g), s, best, self._fromto)
                if dist < best:
                    best, name = dist, self.model.geom(s).name
        return name, float(best)
