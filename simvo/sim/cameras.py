"""The drone's cameras as the scene defines them (the forward pair, the down camera).

Every simvo camera has a 90 degree field of view (f = W / 2, FACTS section 4).
"""

from __future__ import annotations

import numpy as np

#: Field of view of every onboard camera, degrees (``scenes/drone/drone.xml``).
FOV_DEG = 90.0


def camera_local_positions(model) -> dict[str, np.ndarray]:
    """Body-frame (FRD) offsets of the drone's cameras, from the model (for ``local_position``)."""
    import mujoco

    from simvo import geometry as geo

    out = {}
    for view in ("color_left", "color_right", "color_down"):
        cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, view)
        if cid >= 0:
            out[view] = geo.R_FRD_FLU @ np.asarray(model.cam_pos[cid], dtype=np.float64)
    return out


def camera_poses_gl(model, qpos: np.ndarray, camera: str = "color_left") -> np.ndarray:
    """(N, 4, 4) world poses of a camera (MuJoCo world, OpenGL camera axes) at recorded states (N, nq)."""
    import mujoco

    data = mujoco.MjData(model)
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
    poses = np.empty((len(qpos), 4, 4))
    for i, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_forward(model, data)
        poses[i] = np.eye(4)
        poses[i, :3, :3] = data.cam_xmat[cam].reshape(3, 3)
        poses[i, :3, 3] = data.cam_xpos[cam]
    return poses


def default_qpos(model) -> np.ndarray:
    """(nq,) the model's first keyframe, else its reference configuration."""
    import mujoco

    return (model.key_qpos[0] if model.nkey else mujoco.MjData(model).qpos).copy()
