"""Camera products derived from rendered depth (numpy only): range, stereo disparity, occlusion, normals.

Cameras follow OpenCV axes (x right, y down, z forward) with intrinsics K; pixel (row i,
column j) has its centre at (u, v) = (j + 0.5, i + 0.5) (corners at integers, as K's principal
point W/2, H/2 assumes). The stereo pair is rectified by construction (both cameras share
orientation and intrinsics; the right camera sits ``baseline_m`` along the left camera's +x),
so a left pixel (u, v) at depth Z appears in the right image at (u - f B / Z, v).

Two depths: *planar* z-depth Z (what MuJoCo renders, along the optical axis) and *range* d,
the Euclidean distance from the focal point to the surface (what Mid-Air's depth maps hold).
Along the ray of pixel (u, v): ``d = Z sqrt(((u - cx) / fx)^2 + ((v - cy) / fy)^2 + 1)``.
"""

from __future__ import annotations

import functools

import numpy as np


def ray_length_factors(K: np.ndarray, height_px: int, width_px: int) -> np.ndarray:
    """(H, W) float64 range / z-depth of every pixel centre: ``sqrt(((u-cx)/fx)^2 + ((v-cy)/fy)^2 + 1)``.

    1 at the principal point; sqrt(3) = 1.732 at the corners of a 90 degree square image.
    """
    K = np.asarray(K, dtype=np.float64)
    return _ray_length_factors(float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]),
                               int(height_px), int(width_px))


@functools.lru_cache(maxsize=8)
def _ray_length_factors(fx: float, fy: float, cx: float, cy: float, h: int, w: int) -> np.ndarray:
    u = (np.arange(w) + 0.5 - cx) / fx
    v = (np.arange(h) + 0.5 - cy) / fy
    out = np.sqrt(v[:, None] ** 2 + u[None, :] ** 2 + 1.0)
    out.flags.writeable = False  # shared by every caller (cached per camera)
    return out


def range_from_zdepth(zdepth_m: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Euclidean range (H, W) float64 metres from planar z-depth (H, W) metres, per pixel, in float64."""
    z = np.asarray(zdepth_m, dtype=np.float64)
    return z * ray_length_factors(K, *z.shape)


def zdepth_from_range(range_m: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Planar z-depth (H, W) float64 metres from Euclidean range (H, W) metres (Mid-Air depth maps).

    The public Mid-Air loaders' conversion, ``z = d f / sqrt((u - cx)^2 + (v - cy)^2 + f^2)``.
    """
    d = np.asarray(range_m, dtype=np.float64)
    return d / ray_length_factors(K, *d.shape)


def disparity_from_depth(depth_m: np.ndarray, focal_px: float, baseline_m: float) -> np.ndarray:
    """Left-image disparity (H, W) float32 pixels, ``f B / Z`` of planar depth Z; 0 where Z is not positive.

    ``focal_px`` sets the pixel scale: the image's own f for matching pixels, or
    :data:`simvo.io.midair.DISPARITY_FOCAL_PX` (512, Mid-Air's 1024 px scale) for the files.
    """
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
