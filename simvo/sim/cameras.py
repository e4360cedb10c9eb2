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
