"""Off-screen rendering of MuJoCo cameras: colour and planar depth from one pass, segmentation.

``mujoco.Renderer`` draws the scene once per buffer it returns (colour, then depth again). We
set up the same public pieces (GL context, ``MjvScene``, ``MjrContext``) ourselves so that one
``mjr_render`` fills both the colour and the depth buffer, which are then read together: on
Mesa's llvmpipe that halves the cost of a colour + depth frame. The depth conversion follows
MuJoCo's reversed-Z projection exactly as its own renderer does.

``MUJOCO_GL`` must be set (``egl`` or ``osmesa``) before mujoco is imported; :mod:`simvo.sim`
sets ``egl`` when it is unset.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from simvo import geometry as geo
from simvo.errors import ConfigError

#: Geom groups of the drone's own geoms (visual 2, collision 3): hidden from its onboard cameras,
#: which sit at the body origin inside them (a Mid-Air camera never sees the drone).
DRONE_GEOM_GROUPS = (2, 3)
#: Geom groups not drawn by default: the drone's, and group 4, the scene geoms kept for physics
#: only because merged visual meshes draw them (simvo.sim.batching.COLLISION_ONLY_GROUP).
HIDDEN_GEOM_GROUPS = (*DRONE_GEOM_GROUPS, 4)
#: Default on-screen error of the levels of detail the renderer may draw, pixels (FrustumCuller).
DEFAULT_LOD_TOLERANCE_PX = 0.5
#: The process that made this process's first GL context (None: none yet). A process forked from
#: it inherits Mesa's renderer threads in a broken state: a new context there blocks forever in
#: the driver (seen with EGL on llvmpipe), so :class:`OffscreenRenderer` refuses instead.
_GL_PID: int | None = None


def _shadow_lights(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """(ids of the active shadow-casting lights, whether each is directional)."""
    casting = np.flatnonzero(model.light_castshadow.astype(bool) & model.light_active.astype(bool))
    if hasattr(model, "light_type"):
        return casting, model.light_type[casting] == mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
    return casting, model.light_directional[casting].astype(bool)


class FrustumCuller:
    """Which merged visual meshes (:mod:`simvo.sim.batching`) a camera frame draws, and at what detail.

    MuJoCo draws every geom of the scene in every pass (shadow map, colour), whatever the camera
    sees; on llvmpipe the outdoor scene's ~570k triangles then dominate a frame. Batches are
    static world geoms (one per material, class and ground tile), so each gets a world bounding
    sphere once. A frame skips a batch when its sphere lies wholly outside one plane of the
    camera's view frustum (side, top, bottom and near planes; ``margin_m`` of slack) -- and, when
    the model has shadows, when the sphere swept along the light down to the lowest ground point
    (the shadow it can cast) lies outside that plane too, so no shadow that reaches the image is
    lost. Shadows from lights other than a single directional one keep everything (no culling).

    Level of detail: a batch may have coarser twins ``<batch>__lod<k>`` (written hidden, with their
    geometric error in metres in the custom numeric ``lod_error_m:<name>``). Each frame draws, per
    batch, the coarsest level whose error, seen from the camera at the distance of the batch's
    sphere, spans at most ``lod_tolerance_px`` pixels (error x focal length in pixels / distance);
    None draws full detail only. Fewer triangles far away; near batches keep full detail.

    Geoms are hidden or shown for one ``mjv_updateScene`` by setting their ``geom_rgba`` alpha
    (MuJoCo adds no geom whose alpha is 0) and restored at once; nothing else of the model changes.

    Args:
        model: the compiled model. aspect: image width / height. height_px: image height (pixels).
        margin_m: slack added to every sphere radius, metres.
        lod_tolerance_px: largest on-screen geometric error of a coarser level, pixels; or None.
        sun: the renderer's :class:`SunShadow`: batches outside its shadow box cast nothing, so
            out of view they are skipped even where their shadow would fall into the view.
    """

    def __init__(self, model: mujoco.MjModel, aspect: float, margin_m: float = 1.0, height_px: int | None = None,
                 lod_tolerance_px: float | None = None, sun: "SunShadow | None" = None):
        from simvo.sim.batching import LOD_NUMERIC_PREFIX, LOD_SUFFIX, VISUAL_BATCH_GROUP

        self.model = model
        self.aspect = float(aspect)
        self._normals_cam: dict[float, np.ndarray] = {}
        ids = np.flatnonzero((model.geom_group == VISUAL_BATCH_GROUP) & (model.geom_bodyid == 0))
        self.geom_ids = ids
        R = geo.quat_to_rotmat(model.geom_quat[ids]).reshape(-1, 3, 3)
        aabb = model.geom_aabb[ids]  # (n, 6): centre and half sizes in the geom frame
        self.centres_xyz = model.geom_pos[ids] + np.einsum("nij,nj->ni", R, aabb[:, :3])
        self.radii_m = np.linalg.norm(aabb[:, 3:], axis=1) + float(margin_m)
        self._alpha = model.geom_rgba[ids, 3].copy()
        self._shown_alpha = np.where(self._alpha > 0, self._alpha, 1.0)
        # level-of-detail groups: level 0 is the batch itself, level k its twin <batch>__lod<k>
        names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, int(g)) or "" for g in ids]
        bases, self.levels = [], np.zeros(ids.size, np.int64)
        for i, name in enumerate(names):
            base, sep, level = name.rpartition(LOD_SUFFIX)
            if sep and level.isdigit():
                bases.append(base)
                self.levels[i] = int(level)
            else:
                bases.append(name)
        group_names, self.group_of = np.unique(np.array(bases, dtype=str), return_inverse=True)
        self._num_groups = group_names.size
        self.lod_error_m = np.zeros(ids.size)
        for i in np.flatnonzero(self.levels):
            nid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, LOD_NUMERIC_PREFIX + names[i])
            self.lod_error_m[i] = model.numeric_data[model.numeric_adr[nid]] if nid >= 0 else np.inf
        self._has_levels = bool(self.levels.any())
        self.height_px = None if height_px is None else int(height_px)
        self.lod_tolerance_px = None if lod_tolerance_px is None else float(lod_tolerance_px)
        self.sun = sun
        self.shadow_dir = None  # unit direction the light travels, when shadows must be kept
        self.enabled = ids.size > 0
        if self.enabled and model.vis.quality.shadowsize > 0:
            casting, directional = _shadow_lights(model)
            if casting.size == 1 and directional.all() and model.light_dir[casting[0], 2] < -0.05:
                d = model.light_dir[casting[0]].astype(float)
                self.shadow_dir = d / np.linalg.norm(d)
                lowest = min(self.centres_xyz[:, 2].min() - self.radii_m.max(), 0.0)
                self._sweep_m = (self.centres_xyz[:, 2] - lowest + self.radii_m) / -self.shadow_dir[2]
            elif casting.size:
                self.enabled = False

    def _plane_normals_cam(self, fovy_deg: float) -> np.ndarray:
        """(5, 3) inward unit normals of the side, top, bottom and near planes, camera frame."""
        if fovy_deg not in self._normals_cam:
            ty = np.tan(np.deg2rad(fovy_deg) / 2.0)
            tx = ty * self.aspect
            n = np.array([[-1.0, 0.0, -tx], [1.0, 0.0, -tx], [0.0, -1.0, -ty], [0.0, 1.0, -ty], [0.0, 0.0, -1.0]])
            self._normals_cam[fovy_deg] = n / np.linalg.norm(n, axis=1, keepdims=True)
        return self._normals_cam[fovy_deg]

    def visible(self, T_world_glcam: np.ndarray, fovy_deg: float) -> np.ndarray:
        """(n,) bool: batches that may touch the image of a camera at ``T_world_glcam`` (OpenGL axes)."""
        n_world = self._plane_normals_cam(float(fovy_deg)) @ T_world_glcam[:3, :3].T  # (5, 3) inward normals
        dist = (self.centres_xyz - T_world_glcam[:3, 3]) @ n_world.T  # (n, 5)
        outside = dist < -self.radii_m[:, None]
        in_view = ~outside.any(axis=1)
        if self.shadow_dir is None:
            return in_view
        swept = dist + (self._sweep_m[:, None] * (n_world @ self.shadow_dir)[None, :])
        casts_into_view = ~(outside & (swept < -self.radii_m[:, None])).any(axis=1)
        if self.sun is not None and self.sun.enabled:
            # only what lies in the shadow map's box casts: within the box's circumscribed
            # cylinder around the light direction through its centre
            rel = self.centres_xyz - self.sun.centre_xyz(T_world_glcam)
            off_axis = np.linalg.norm(rel - np.outer(rel @ self.shadow_dir, self.shadow_dir), axis=1)
            casts_into_view &= off_axis <= np.sqrt(2.0) * self.sun.half_width_m + self.radii_m
        return in_view | casts_into_view

    def detail_levels(self, T_world_glcam: np.ndarray, fovy_deg: float) -> np.ndarray:
        """(n,) bool: the geoms at the level of detail their batch is drawn at from this camera."""
        if not self._has_levels or self.lod_tolerance_px is None or self.height_px is None:
            return self.levels == 0
        chosen = np.zeros(self._num_groups, np.int64)
        focal_px = 0.5 * self.height_px / np.tan(np.deg2rad(fovy_deg) / 2.0)
        dist_m = np.maximum(np.linalg.norm(self.centres_xyz - T_world_glcam[:3, 3], axis=1) - self.radii_m, 1e-3)
        fine_enough = self.lod_error_m * focal_px / dist_m <= self.lod_tolerance_px
        np.maximum.at(chosen, self.group_of[fine_enough], self.levels[fine_enough])
        return self.levels == chosen[self.group_of]

    def draw_mask(self, T_world_glcam: np.ndarray, fovy_deg: float) -> np.ndarray:
        """(n,) bool: the geoms drawn for a camera at ``T_world_glcam``: in view, at their batch's level."""
        return self.visible(T_world_glcam, fovy_deg) & self.detail_levels(T_world_glcam, fovy_deg)

    def hide(self, T_world_glcam: np.ndarray, fovy_deg: float) -> bool:
        """Show the geoms a camera at ``T_world_glcam`` draws and hide the rest (until :meth:`restore`)."""
        if not self.enabled:
            return False
        draw = self.draw_mask(T_world_glcam, fovy_deg)
        self.model.geom_rgba[self.geom_ids, 3] = np.where(draw, self._shown_alpha, 0.0)
        return True

    def restore(self) -> None:
        """Undo :meth:`hide`: every batch's alpha as compiled."""
        self.model.geom_rgba[self.geom_ids, 3] = self._alpha


class SunShadow:
    """Keeps a directional sun's shadow map around the camera, and the terrain out of it.

    MuJoCo fits a directional light's shadow map into an orthographic box of half-width
    ``vis.map.shadowclip x stat.extent`` (100 m in simvo's scenes) centred on the light's
    position, which the scene files fix above the world origin: flights a few hundred metres out
    had no shadows at all. Each frame, the light's position in the abstract scene (a per-frame
    copy; the light's direction, which alone sets its shading, is unchanged) is moved so that the
    box is centred ``lead`` x half-width ahead of the camera, along its horizontal view
    direction, and ``back_m`` up-light of that point.

    The terrain tiles (:data:`simvo.sim.batching.TERRAIN_PREFIX`) are drawn but cast no shadow
    (``mjCAT_DECOR`` for the frame): an open height-field surface shadowing itself through the
    ~10 cm texels of the map covers the ground in shadow acne. Slopes turned from the sun stay
    dark (the light's direction shades them); one hill's cast shadow on another is lost, which
    matters only for a low sun (``sunset``).

    Args:
        model: the compiled model. lead: box centre ahead of the camera, in box half-widths.
        back_m: distance from the box centre back towards the sun, metres (inside the depth range).
    """

    def __init__(self, model: mujoco.MjModel, lead: float = 0.6, back_m: float = 500.0):
        from simvo.sim.batching import TERRAIN_PREFIX

        self.half_width_m = float(model.vis.map.shadowclip * model.stat.extent)
        self.lead, self.back_m = float(lead), float(back_m)
        names = (mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, i) or "" for i in range(model.ngeom))
        self.noncasting = frozenset(i for i, n in enumerate(names) if n.startswith(TERRAIN_PREFIX))
        _, directional = _shadow_lights(model)
        self.enabled = bool(model.vis.quality.shadowsize > 0 and directional.any())

    def centre_xyz(self, T_world_glcam: np.ndarray) -> np.ndarray:
        """(3,) centre of the shadow box for a camera at ``T_world_glcam`` (OpenGL axes)."""
        forward = -T_world_glcam[:3, 2]
        horizontal = np.array([forward[0], forward[1], 0.0])
        norm = np.linalg.norm(horizontal)
        ahead = horizontal / norm if norm > 1e-6 else np.zeros(3)
        return T_world_glcam[:3, 3] + self.lead * self.half_width_m * ahead

    def apply(self, scene: mujoco.MjvScene, T_world_glcam: np.ndarray) -> None:
        """Move the directional shadow-casting lights of ``scene`` and mark the terrain non-casting."""
        if not self.enabled:
            return
        centre = self.centre_xyz(T_world_glcam)
        for i in range(scene.nlight):
            light = scene.lights[i]
            if light.castshadow and light.type == mujoco.mjtLightType.mjLIGHT_DIRECTIONAL:
                d = np.asarray(light.dir, float)
                light.pos[:] = centre - self.back_m * d / np.linalg.norm(d)
        if self.noncasting:
            for i in range(scene.ngeom):
                g = scene.geoms[i]
                if g.objtype == mujoco.mjtObj.mjOBJ_GEOM and g.objid in self.noncasting:
                    g.category = mujoco.mjtCatBit.mjCAT_DECOR


@dataclass
class RenderedView:
    """One camera's images. Arrays are top row first (image convention).

    Attributes:
        color_rgb: (H, W, 3) uint8, or None.
        depth_m: (H, W) float32 planar z-depth in metres, or None.
        geom_id: (H, W) int32 geom id per pixel (-1 for sky/background), or None.
    """

    color_rgb: np.ndarray | None = None
    depth_m: np.ndarray | None = None
    geom_id: np.ndarray | None = None


class OffscreenRenderer:
    """Renders named cameras of a model at a fixed size.

    Args:
        model: the compiled model; its ``<visual><global offwidth offheight>`` must be at least
            ``width`` x ``height``.
        width, height: image size in pixels.
        max_geom: capacity of the abstract scene.
        hidden_geom_groups: geom groups not drawn (default: the drone's own geoms and the
            physics-only scene geoms of batched scenes, :data:`HIDDEN_GEOM_GROUPS`).
        fog: draw the model's fog (MuJoCo's default is off; simvo's conditions use it).
        cull: skip the merged visual meshes that cannot touch the image (:class:`FrustumCuller`);
            the pixels are the same, fewer triangles are drawn.
        lod_tolerance_px: with ``cull``, draw each batch at the coarsest level of detail whose
            geometric error spans at most this many pixels (:class:`FrustumCuller`); None: full
            detail everywhere (pixel-identical to ``cull=False``).
    """

    def __init__(self, model: mujoco.MjModel, width: int, height: int, max_geom: int = 20000,
                 hidden_geom_groups: tuple[int, ...] = HIDDEN_GEOM_GROUPS, fog: bool = True, cull: bool = True,
                 lod_tolerance_px: float | None = DEFAULT_LOD_TOLERANCE_PX):
        if width > model.vis.global_.offwidth or height > model.vis.global_.offheight:
            raise ConfigError(
                f"render size {width}x{height} exceeds the model's offscreen buffer "
                f"{model.vis.global_.offwidth}x{model.vis.global_.offheight} (MJCF <visual><global offwidth offheight>)"
            )
        self.model = model
        self.width, self.height = int(width), int(height)
        global _GL_PID
        import os

        if _GL_PID is not None and _GL_PID != os.getpid():
            raise ConfigError(
                f"this process was forked from one that had drawn with OpenGL already (pid {_GL_PID}); a new GL "
                "context here would hang in the driver: start rendering workers with the 'spawn' or 'forkserver' "
                "method (e.g. gymnasium.vector.AsyncVectorEnv(..., context='spawn')), or fork before any rendering")
        self._gl = mujoco.GLContext(self.width, self.height)
        self._gl.make_current()
        _GL_PID = self._pid = os.getpid()
        self._scene = mujoco.MjvScene(model, maxgeom=max_geom)
        self._con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        self._con.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
        self._rect = mujoco.MjrRect(0, 0, self.width, self.height)
        self._opt = mujoco.MjvOption()
        for group in hidden_geom_groups:
            self._opt.geomgroup[group] = 0
        self._fog = bool(fog)
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._rgb = np.empty((self.height, self.width, 3), np.uint8)
        self._zbuf = np.empty((self.height, self.width), np.float32)
        self._sun = SunShadow(model)
        self._culler = (FrustumCuller(model, self.width / self.height, height_px=self.height,
                                      lod_tolerance_px=lod_tolerance_px, sun=self._sun) if cull else None)
        extent = model.stat.extent
        self.znear_m = float(model.vis.map.znear * extent)
        self.zfar_m = float(model.vis.map.zfar * extent)

    def camera_id(self, name: str) -> int:
        cid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, name)
        if cid < 0:
            raise ConfigError(f"model has no camera named {name!r}")
        return cid

    def _update(self, data: mujoco.MjData, camera: str | int, segmentation: bool) -> None:
        self._cam.fixedcamid = camera if isinstance(camera, int) else self.camera_id(camera)
        cid = self._cam.fixedcamid
        T = np.eye(4)
        T[:3, :3] = data.cam_xmat[cid].reshape(3, 3)
        T[:3, 3] = data.cam_xpos[cid]
        culled = self._culler.hide(T, float(self.model.cam_fovy[cid])) if self._culler is not None else False
        try:
            mujoco.mjv_updateScene(self.model, data, self._opt, None, self._cam, mujoco.mjtCatBit.mjCAT_ALL,
                                   self._scene)
        finally:
            if culled:
                self._culler.restore()
        if not segmentation:
            self._sun.apply(self._scene, T)
        self._scene.flags[mujoco.mjtRndFlag.mjRND_FOG] = self._fog and not segmentation
        self._scene.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = segmentation
        self._scene.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = segmentation

    def _depth_from_zbuffer(self, z: np.ndarray) -> np.ndarray:
        # MuJoCo renders with reversed Z; undo its perspective projection (as mujoco.Renderer does).
        zfar, znear = np.float32(self.zfar_m), np.float32(self.znear_m)
        c = -(zfar + znear) / (zfar - znear)
        d = -(np.float32(2) * zfar * znear) / (zfar - znear)
        c = np.float32(-0.5) * c - np.float32(0.5)
        d = np.float32(-0.5) * d
        return (d / (z.astype(np.float64) + c)).astype(np.float32)

    def render(self, data: mujoco.MjData, camera: str | int, *, color: bool = True, depth: bool = True,
               segmentation: bool = False) -> RenderedView:
        """Render one camera for the current ``data`` (call ``mj_forward`` or ``mj_kinematics`` first)."""
        import os

        if self._pid != os.getpid():
            raise ConfigError("this renderer's GL context was made in another process (it was used before a fork): "
                              "make it in the worker process, e.g. gymnasium's AsyncVectorEnv with env factories, or "
                              "context='spawn'")
        self._gl.make_current()
        out = RenderedView()
        if color or depth:
            self._update(data, camera, segmentation=False)
            mujoco.mjr_render(self._rect, self._scene, self._con)
            mujoco.mjr_readPixels(self._rgb if color else None, self._zbuf if depth else None, self._rect, self._con)
            if color:
                out.color_rgb = np.flipud(self._rgb).copy()
            if depth:
                out.depth_m = self._depth_from_zbuffer(np.flipud(self._zbuf))
        if segmentation:
            self._update(data, camera, segmentation=True)
            mujoco.mjr_render(self._rect, self._scene, self._con)
            seg = np.empty((self.height, self.width, 3), np.uint8)
            mujoco.mjr_readPixels(seg, None, self._rect, self._con)
            segid = (seg[..., 0].astype(np.int32) + (seg[..., 1].astype(np.int32) << 8)
                     + (seg[..., 2].astype(np.int32) << 16))  # segid + 1, 0 = background
            lut = np.full(self._scene.ngeom + 1, -1, np.int32)
            for g in self._scene.geoms[: self._scene.ngeom]:
                if g.segid >= 0 and g.objtype == mujoco.mjtObj.mjOBJ_GEOM:
                    lut[g.segid + 1] = g.objid
            out.geom_id = np.flipud(lut[np.clip(segid, 0, lut.size - 1)]).copy()
        return out

    def close(self) -> None:
        if self._con is not None:
            self._gl.make_current()
            self._con.free()
            self._con = None
        if self._gl is not None:
            self._gl.free()
            self._gl = None

    def __enter__(self) -> "OffscreenRenderer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass
