"""``simvo bench render``: frames written per second by our renderer vs PyBullet's CPU renderer.

Both sides draw the same content and write the same files per frame (colour JPEG + float16
depth PNG), along the same camera path (the ci_small default flight's first seconds):

* simvo: the scene's MJCF through :class:`~simvo.sim.render.OffscreenRenderer` (EGL on Mesa
  llvmpipe here), colour and depth from one pass, with its defaults: merged meshes culled to
  the view, levels of detail within 0.5 px of full detail, the sun's shadow box on the camera.
  Quality ``full`` is each scene's own look (outdoor: 2048 px shadow map and 4x multisampling,
  which on llvmpipe cost about 4x); ``fast`` draws neither.
* PyBullet: the scene's primitive geoms (boxes, spheres, capsules, cylinders, the ground plane
  as a large box; a height field as its bounding box, stated in the table) rebuilt in PyBullet,
  rendered with ``getCameraImage`` and its TinyRenderer (``ER_TINY_RENDERER``, the CPU
  renderer), same 90 degree field of view and image size, no shadows, no anti-aliasing: the
  like-for-like simvo rows are ``fast`` (ci_small's ``full`` has neither either).

Real-time factor = frames per second / 25 (the Mid-Air camera rate).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from simvo.io import images

from simvo.rates import MIDAIR_CAMERA_RATE_HZ


def _camera_path(bundle, n_frames: int):
    """(n, 4, 4) camera poses (MuJoCo world, OpenGL camera axes) along a short default flight."""
    from simvo.jobs.generate import Job, fly
    from simvo.sim.cameras import camera_poses_gl, default_qpos

    job = Job(bundle.name, "ci_small_short", 0, "sunny", 0, 64, ("color_left",), "/tmp") if bundle.name == "ci_small" else None
    model = bundle.model
    if job is not None:
        _, flight = fly(job)
        qpos = flight.record.qpos[flight.frame_rows[:n_frames]]
    else:  # fly straight over the scene from its spawn pose
        qpos = np.repeat(default_qpos(model)[None], n_frames, axis=0)
        qpos[:, :3] = np.asarray(bundle.spawn_pose.position_xyz)
        qpos[:, 0] += np.arange(n_frames) * 0.4
    return qpos, camera_poses_gl(model, qpos, "color_left")


def bench_simvo(bundle, qpos: np.ndarray, size_px: int, out_dir: Path) -> float:
    """Frames per second for render + colour JPEG + depth PNG at ``size_px``."""
    from simvo.sim.physics import new_data, pose_recorded_state
    from simvo.sim.render import OffscreenRenderer

    from simvo.io.async_writer import AsyncWriter

    from simvo.geometry import intrinsics_from_fov
    from simvo.sensors import camera

    K = intrinsics_from_fov(size_px, size_px, 90.0)
    data = new_data(bundle.model)
    with OffscreenRenderer(bundle.model, size_px, size_px) as r:
        pose_recorded_state(bundle.model, data, qpos[0])
        r.render(data, "color_left")  # warm-up
        t0 = time.perf_counter()
        with AsyncWriter() as writer:  # as simvo generate writes: encoding overlaps the next render
            for i, q in enumerate(qpos):
                pose_recorded_state(bundle.model, data, q)
                v = r.render(data, "color_left", color=True, depth=True)
                writer.submit(images.write_color_jpeg, out_dir / f"{i:06d}.JPEG", v.color_rgb)
                writer.submit(lambda p, z: images.write_depth_png(p, camera.range_from_zdepth(z, K)),
                              out_dir / f"{i:06d}.PNG", v.depth_m)  # range, as simvo generate writes
        return len(qpos) / (time.perf_counter() - t0)


def pybullet_scene(bundle):
    """Rebuild the scene's primitive geoms in a fresh PyBullet DIRECT client; returns (client, notes)."""
    import pybullet as p

    from simvo.sim.batching import VISUAL_BATCH_GROUP
    from simvo.sim.render import DRONE_GEOM_GROUPS
    from simvo.sim.shapes import static_shapes

    cid = p.connect(p.DIRECT)
    notes = set()
    # the drone's own geoms, and the merged visual meshes (group 4 holds the real shapes)
    for sh in static_shapes(bundle.model, skip_groups=tuple(DRONE_GEOM_GROUPS) + (VISUAL_BATCH_GROUP,)):
        size, rgba, pos = sh.size, sh.rgba, sh.position_xyz
        orn = [sh.quat_wxyz[1], sh.quat_wxyz[2], sh.quat_wxyz[3], sh.quat_wxyz[0]]
        if sh.kind == "plane":
            half = [size[0] or 500.0, size[1] or 500.0, 0.05]
            vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=rgba, physicsClientId=cid)
            pos = pos - np.array([0, 0, 0.05])
        elif sh.kind == "box":
            vis = p.createVisualShape(p.GEOM_BOX, halfExtents=size.tolist(), rgbaColor=rgba, physicsClientId=cid)
        elif sh.kind == "sphere":
            vis = p.createVisualShape(p.GEOM_SPHERE, radius=float(size[0]), rgbaColor=rgba, physicsClientId=cid)
        elif sh.kind == "ellipsoid":
            vis = p.createVisualShape(p.GEOM_SPHERE, radius=float(np.mean(size)), rgbaColor=rgba, physicsClientId=cid)
            notes.add("ellipsoids as spheres")
        elif sh.kind == "capsule":
            vis = p.createVisualShape(p.GEOM_CAPSULE, radius=float(size[0]), length=float(2 * size[1]), rgbaColor=rgba,
                                      physicsClientId=cid)
        elif sh.kind == "cylinder":
            vis = p.createVisualShape(p.GEOM_CYLINDER, radius=float(size[0]), length=float(2 * size[1]), rgbaColor=rgba,
                                      physicsClientId=cid)
        elif sh.kind == "hfield":
            sx, sy, sz, _ = size
            vis = p.createVisualShape(p.GEOM_BOX, halfExtents=[sx, sy, max(sz / 2, 0.05)], rgbaColor=rgba,
                                      physicsClientId=cid)
            pos = pos + np.array([0, 0, sz / 2])
            notes.add("height field as its bounding box")
        else:  # mesh
            vis = p.createVisualShape(p.GEOM_BOX, halfExtents=sh.aabb_half_extents.tolist(), rgbaColor=rgba,
                                      physicsClientId=cid)
            notes.add("meshes as boxes")
        p.createMultiBody(baseMass=0, baseVisualShapeIndex=vis, basePosition=pos.tolist(), baseOrientation=orn,
                          physicsClientId=cid)
    return cid, sorted(notes)


def bench_pybullet(cid: int, cam_poses: np.ndarray, size_px: int, out_dir: Path) -> float:
    """Frames per second of PyBullet's TinyRenderer for colour + depth + the same files."""
    import pybullet as p

    near, far = 0.05, 1000.0
    proj = p.computeProjectionMatrixFOV(fov=90.0, aspect=1.0, nearVal=near, farVal=far)

    def view_matrix(T):
        eye = T[:3, 3]
        forward = -T[:3, 2]  # OpenGL camera looks along -z, +y up
        return p.computeViewMatrix(eye.tolist(), (eye + forward).tolist(), T[:3, 1].tolist())

    p.getCameraImage(size_px, size_px, view_matrix(cam_poses[0]), proj, renderer=p.ER_TINY_RENDERER, physicsClientId=cid)
    from simvo.io.async_writer import AsyncWriter

    t0 = time.perf_counter()
    with AsyncWriter() as writer:  # the same file writing as the simvo side
        for i, T in enumerate(cam_poses):
            w, h, rgba, zbuf, _ = p.getCameraImage(size_px, size_px, view_matrix(T), proj,
                                                   renderer=p.ER_TINY_RENDERER, physicsClientId=cid)
            rgb = np.ascontiguousarray(np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)[..., :3])
            z = np.asarray(zbuf, dtype=np.float32).reshape(h, w)
            depth = far * near / (far - (far - near) * z)
            writer.submit(images.write_color_jpeg, out_dir / f"{i:06d}.JPEG", rgb)
            writer.submit(images.write_depth_png, out_dir / f"{i:06d}.PNG", depth)
    return len(cam_poses) / (time.perf_counter() - t0)


def bench_render(scenes=(("ci_small", "full"), ("outdoor", "full"), ("outdoor", "fast")),
                 sizes=(64, 128, 256, 512, 1024), frames: int = 50, with_pybullet: bool = True,
                 quick: bool = False) -> list[dict]:
    """Rows of the render benchmark (one per scene, render quality and size).

    ``scenes``: (scene, quality) pairs; quality is a :data:`simvo.sim.scene.QUALITIES` preset
    (``full``: the scene's shadows and multisampling; ``fast``: neither). PyBullet draws each
    scene once per size (it has no such settings); its figure is shared by a scene's rows.
    """
    if quick:
        frames = 10
    from simvo.sim.scene import build_scene

    rows = []
    pybullet_fps: dict[tuple[str, int], float] = {}
    for scene in dict.fromkeys(name for name, _ in scenes):
        bundle = build_scene(scene, condition="sunny", season="summer", seed=0, render_size=(max(sizes), max(sizes)))
        qpos, cam_poses = _camera_path(bundle, frames)
        cid, notes = (None, [])
        if with_pybullet:
            try:
                cid, notes = pybullet_scene(bundle)
            except ImportError:
                with_pybullet = False
        for quality in (q for name, q in scenes if name == scene):
            for size in sizes:
                # as `simvo generate --resolution size` does: an offscreen buffer of the image's size
                # (clearing a larger buffer costs about 15% at 64 px)
                sized = build_scene(scene, condition="sunny", season="summer", seed=0, render_size=(size, size),
                                    quality=quality)
                with tempfile.TemporaryDirectory() as tmp:
                    fps = bench_simvo(sized, qpos, size, Path(tmp))
                row = {"scene": scene, "quality": quality, "size_px": size, "simvo_fps": fps, "simvo_rtf": fps / MIDAIR_CAMERA_RATE_HZ}
                if cid is not None:
                    if (scene, size) not in pybullet_fps:
                        with tempfile.TemporaryDirectory() as tmp:
                            pybullet_fps[scene, size] = bench_pybullet(cid, cam_poses, size, Path(tmp))
                    pb = pybullet_fps[scene, size]
                    row.update({"pybullet_fps": pb, "ratio": fps / pb, "pybullet_notes": "; ".join(notes) or "-"})
                rows.append(row)
        if cid is not None:
            import pybullet as p

            p.disconnect(cid)
    return rows
