"""Camera products derived from rendered depth (numpy only): stereo disparity, occlusion, normals.

Cameras follow OpenCV axes (x right, y down, z forward) with intrinsics K. The stereo pair is
rectified by construction (both cameras share orientation and intrinsics; the right camera sits
``baseline_m`` along the left camera's +x), so a left pixel (u, v) at depth Z appears in the
right image at (u - f B / Z, v).
"""

from __future__ import annotations

import numpy as np


def disparity_from_depth(depth_m: np.ndarray, focal_px: float, baseline_m: float) -> np.ndarray:
    """Left-image disparity (H, W) float32 pixels, ``f B / Z``; 0 where depth is not positive."""
    z = np.asarray(depth_m, dtype=np.float64)
    with np.errstate(divide="ignore"):
        d = np.where(z > 0, focal_px * baseline_m / z, 0.0)
    return d.astype(np.float32)


def stereo_occlusion(depth_left_m: np.ndarray, depth_right_m: np.ndarray, focal_px: float, baseline_m: float,
                     rel_tol: float = 0.03) -> np.ndarray:
    """Mask (H, W) uint8 of left pixels not visible in the right image (1 = occluded or out of view).

    A left pixel is occluded when its match in the right image is outside the image or the
    right camera sees a surface nearer than the point by more than ``rel_tol`` (relative).
    """
    zl = np.asarray(depth_left_m, dtype=np.float64)
    zr = np.asarray(depth_right_m, dtype=np.float64)
    h, w = zl.shape
    disp = disparity_from_depth(zl, focal_px, baseline_m)
    u = np.arange(w)[None, :] + 0.5
    ur = u - disp
    col = np.floor(ur).astype(np.int64)
    out_of_view = (col < 0) | (col >= w)
    z_seen = zr[np.arange(h)[:, None], np.clip(col, 0, w - 1)]
    hidden = z_seen < zl * (1.0 - rel_tol)
    return (out_of_view | hidden).astype(np.uint8)


def normals_from_depth(depth_m: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Camera-frame unit surface normals (H, W, 3) float32 from planar depth, facing the camera.

    Back-projects every pixel centre to ``X = Z K^-1 [u, v, 1]`` and takes the cross product of
    the central differences along image rows and columns (one-sided at the borders).
    """
    z = np.asarray(depth_m, dtype=np.float64)
    h, w = z.shape
    u, v = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    X = np.stack([(u - cx) / fx * z, (v - cy) / fy * z, z], axis=-1)
    dXdu = np.gradient(X, axis=1)
    dXdv = np.gradient(X, axis=0)
    n = np.cross(dXdu, dXdv)
    norm = np.linalg.norm(n, axis=-1, keepdims=True)
    n = np.where(norm > 0, n / np.where(norm > 0, norm, 1.0), np.array([0.0, 0.0, -1.0]))
    facing = np.sum(n * X, axis=-1, keepdims=True) > 0
    return np.where(facing, -n, n).astype(np.float32)


def warp_to_target(source_rgb: np.ndarray, target_depth_m: np.ndarray, K: np.ndarray,
                   T_source_target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Predict the target image by sampling the source image through the target's depth.

    Every target pixel centre is back-projected with its depth, moved into the source camera by
    ``T_source_target`` (OpenCV camera axes), projected with K and sampled bilinearly.

    Returns:
        ``(warped_rgb, valid)``: (H, W, 3) float32 image and (H, W) bool mask of pixels whose
        source projection lies inside the source image and in front of the camera.
    """
    import cv2

    z = np.asarray(target_depth_m, dtype=np.float64)
    h, w = z.shape
    u, v = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    Kinv = np.linalg.inv(K)
    rays = np.stack([u, v, np.ones_like(u)], -1) @ Kinv.T
    X_t = rays * z[..., None]
    R, t = T_source_target[:3, :3], T_source_target[:3, 3]
    X_s = X_t @ R.T + t
    zs = X_s[..., 2]
    uv = X_s @ np.asarray(K, dtype=np.float64).T
    with np.errstate(divide="ignore", invalid="ignore"):
        us, vs = uv[..., 0] / zs, uv[..., 1] / zs
    valid = (zs > 1e-3) & (us >= 0.5) & (us <= w - 0.5) & (vs >= 0.5) & (vs <= h - 0.5)
    map_x = np.where(valid, us - 0.5, -1).astype(np.float32)
    map_y = np.where(valid, vs - 0.5, -1).astype(np.float32)
    warped = cv2.remap(np.asarray(source_rgb, dtype=np.float32), map_x, map_y, cv2.INTER_LINEAR,
                       borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    return warped, valid
