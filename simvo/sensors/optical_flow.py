"""Exact optical flow of a frame pair from rendered depth and ground-truth motion (numpy only).

What a VO network must read from two frames: the displacement of every pixel of the earlier frame
(issue 14: at 64 px from 14 m up a CI flight's translation moves the image by about 0.1 px). Every
pixel centre ``u = (col + 0.5, row + 0.5)`` of frame i is back-projected with its **planar z-depth**
``z`` (metres along the optical axis, what MuJoCo renders), ``X_i = z K^-1 [u, 1]``, moved into
frame j by the ground truth, ``X_j = inv(T_i_j) X_i`` (``T_i_j``: pose of camera j in camera i's
frame, OpenCV/KITTI axes x right, y down, z forward; the motion the network's targets describe),
and projected, ``u' = K X_j / z_j``. The flow is ``u' - u`` in pixels of the depth image.

Its **rotational part** is the flow of the same pixel at infinite depth (``u'_rot ~ K R_j_i K^-1
[u, 1]``, independent of depth); the **translational part** ``u' - u'_rot`` is what carries
translation (and scale) and shrinks as 1/depth.

Sky: MuJoCo renders the background at its far plane (3 km for simvo's scenes); pixels at or beyond
:data:`SKY_DEPTH_M` see no surface, hence no texture whose motion could be read, and are left out of
the per-pair summaries (:func:`surface_mask`). Their fraction is reported beside the flow.

Flow in pixels scales with the image: at a network input ``width_px`` wide (same field of view)
it is the native flow times ``width_px / W`` (:func:`scale_flow_px`). Mid-Air's depth files hold
Euclidean range instead of z (FACTS section 1): convert with :func:`range_to_z_depth` first.
"""

from __future__ import annotations

import numpy as np

from simvo import geometry as geo

#: Depth (m) from which a pixel counts as sky (no surface): simvo's far plane is 3,000 m, its scenes < 1 km.
SKY_DEPTH_M = 1000.0


def pixel_rays(K: np.ndarray, height_px: int, width_px: int) -> np.ndarray:
    """(H, W, 3) rays ``K^-1 [u, v, 1]`` through the pixel centres (z component 1)."""
    u, v = np.meshgrid(np.arange(width_px) + 0.5, np.arange(height_px) + 0.5)
    return np.stack([u, v, np.ones_like(u)], -1) @ np.linalg.inv(np.asarray(K, dtype=np.float64)).T


def range_to_z_depth(range_m: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Euclidean range (distance from the focal point, Mid-Air's depth) (H, W) -> planar z-depth (H, W), m.

    ``z = d / |K^-1 [u, v, 1]|`` at each pixel centre (the public Mid-Air loaders'
    ``z = d f / sqrt((u - cx)^2 + (v - cy)^2 + f^2)`` for fx = fy = f).
    """
    from simvo.sensors.camera import zdepth_from_range

    return zdepth_from_range(range_m, K)  # one conversion for the whole project


def flow_from_z_depth(z_depth_m: np.ndarray, K: np.ndarray, T_i_j: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                                                           np.ndarray]:
    """Optical flow of frame i's pixels into frame j (module docstring).

    Args:
        z_depth_m: (H, W) planar z-depth of frame i, metres (not range: see :func:`range_to_z_depth`).
        K: (3, 3) intrinsics of the depth image, pixels.
        T_i_j: (4, 4) pose of camera j in camera i's frame (OpenCV axes).

    Returns:
        ``(flow, flow_rotation, valid)``: (H, W, 2) total flow and (H, W, 2) its rotational part in
        pixels of the depth image, and (H, W) bool: pixels with a finite positive depth that stay in
        front of camera j (flow elsewhere is NaN).
    """
    z = np.asarray(z_depth_m, dtype=np.float64)
    K = np.asarray(K, dtype=np.float64)
    rays = pixel_rays(K, *z.shape)
    T_j_i = geo.se3_inverse(np.asarray(T_i_j, dtype=np.float64))
    R, t = T_j_i[:3, :3], T_j_i[:3, 3]
    uv = rays[..., :2] @ K[:2, :2].T + K[:2, 2]  # the pixel centres themselves
    good = np.isfinite(z) & (z > 0)
    X_j = (rays * np.where(good, z, 1.0)[..., None]) @ R.T + t
    r_j = rays @ R.T  # the same rays at infinity
    with np.errstate(divide="ignore", invalid="ignore"):
        proj = X_j @ K.T
        uv_j = proj[..., :2] / proj[..., 2:3]
        rot = r_j @ K.T
        uv_rot = rot[..., :2] / rot[..., 2:3]
    valid = good & (X_j[..., 2] > 1e-9) & (r_j[..., 2] > 1e-9)
    flow = np.where(valid[..., None], uv_j - uv, np.nan)
    flow_rot = np.where(valid[..., None], uv_rot - uv, np.nan)
    return flow, flow_rot, valid


def surface_mask(z_depth_m: np.ndarray, valid: np.ndarray, sky_depth_m: float = SKY_DEPTH_M) -> np.ndarray:
    """(H, W) bool: valid pixels that see a surface nearer than ``sky_depth_m`` (the pixels a network can read)."""
    return np.asarray(valid) & (np.asarray(z_depth_m, dtype=np.float64) < sky_depth_m)


def scale_flow_px(flow_px, native_width_px: int, input_width_px: int):
    """Flow in pixels of a ``native_width_px`` image -> pixels of the same view resized to ``input_width_px``."""
    return np.asarray(flow_px, dtype=np.float64) * (float(input_width_px) / float(native_width_px))


def pair_flow_summary(flow: np.ndarray, flow_rotation: np.ndarray, mask: np.ndarray) -> dict[str, float]:
    """Per-pair figures over the pixels of ``mask`` (e.g. :func:`surface_mask`): the median of |flow|, of its
    translational part and of its rotational part (pixels, the flow's units), and the fraction of pixels in
    the mask; NaN medians when the mask is empty."""
    if not np.any(mask):
        return {"median_px": float("nan"), "translation_median_px": float("nan"),
                "rotation_median_px": float("nan"), "mask_fraction": 0.0}
    f, fr = flow[mask], flow_rotation[mask]
    return {"median_px": float(np.median(np.linalg.norm(f, axis=1))),
            "translation_median_px": float(np.median(np.linalg.norm(f - fr, axis=1))),
            "rotation_median_px": float(np.median(np.linalg.norm(fr, axis=1))),
            "mask_fraction": float(np.mean(mask))}
