"""The camera's height above the ground from range depth and ground-truth poses (numpy only).

What a VO that predicts **translation over height** (``simvo train --translation-target
ground-height``) is trained on: flow from translation scales as ``t / depth``, and over the ground a
camera ``h`` metres up sees depths proportional to ``h``, so ``t / h`` is what the pixels determine
and the metric ``t`` is not (simvo's ground texture is self-similar across octaves on purpose, so
its appearance does not give the scale away either).

* One frame (:func:`ground_plane_in_camera`): the pixels of the lower image (rows from
  ``lower_from_fraction`` of the height down) that see a surface are back-projected with their range
  (Mid-Air's depth: Euclidean distance from the focal point, ``X = d K^-1 u / |K^-1 u|``) and a plane
  is fitted: the candidate through three of them (64 seeded triples) that has the most points within
  3 % of its distance (2 cm at least), then least squares on those points, refitted three times with the
  points within the same band of the last plane. Its distance from the camera centre is the height; its
  normal (towards the camera, camera axes) says which way is up.
* A flight (:func:`flight_ground_heights_m`): single frames fail where a box or a wall fills the
  lower image (the fit then finds that face), so the heights are tied together by the ground
  truth's motion: with ``n`` the ground's normal in the world (the median of the frames' normals
  rotated into the world, the frames with a fit only), ``up_i = n . p_i`` is how far camera ``i`` is
  above camera 0 and ``h_i = up_i + median_k(d_k - up_k)`` over the fitted frames ``k``.

A flight over terrain that is not level gets the height above the mean local plane; a flight that
never sees the ground raises.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from simvo.errors import FormatError
from simvo.sensors.optical_flow import SKY_DEPTH_M, pixel_rays

#: Points (of the lower image) a plane fit needs.
MIN_PLANE_POINTS = 20
#: Candidate planes (random triples of points, seeded) the fit starts from.
RANSAC_CANDIDATES = 64
#: Points the candidates are scored on at most (a seeded sample of the lower image's).
RANSAC_SCORE_POINTS = 4096


def ground_plane_in_camera(range_m: np.ndarray, K: np.ndarray, *, lower_from_fraction: float = 0.55,
                           iterations: int = 3) -> tuple[float, np.ndarray] | None:
    """``(distance_m, normal_cam)`` of the dominant plane in the lower image, or None (too few surface points).

    Args:
        range_m: (H, W) Euclidean range, metres (sky at or beyond :data:`~simvo.sensors.optical_flow.SKY_DEPTH_M`;
            NaN, inf and non-positive values are ignored).
        K: (3, 3) intrinsics of the depth image (pixel corners at integers, as :func:`simvo.geometry.intrinsics_from_fov`).
        lower_from_fraction: first row used, as a fraction of the height.
        iterations: least-squares refits after the candidate planes.

    Returns:
        The plane's distance from the camera centre (m) and its unit normal pointing towards the camera
        (OpenCV camera axes: for a level camera over level ground about ``(0, -1, 0)``).
    """
    r = np.asarray(range_m, dtype=np.float64)
    H, W = r.shape
    rays = pixel_rays(K, H, W)
    rays /= np.linalg.norm(rays, axis=-1, keepdims=True)
    rows = np.arange(H)[:, None] >= lower_from_fraction * H
    use = rows & np.isfinite(r) & (r > 0) & (r < SKY_DEPTH_M)
    pts = rays[use] * r[use][:, None]
    if len(pts) < MIN_PLANE_POINTS:
        return None
    # RANSAC over seeded triples (the plane with the most points within 3 % of its distance, 2 cm at least),
    # then least squares on its points, refitted `iterations` times
    rng = np.random.default_rng(0)
    tri = pts[rng.integers(0, len(pts), (RANSAC_CANDIDATES, 3))]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    ok = np.linalg.norm(normals, axis=1) > 1e-9
    if not ok.any():
        return None
    normals = normals[ok] / np.linalg.norm(normals[ok], axis=1, keepdims=True)
    offsets = np.einsum("ij,ij->i", normals, tri[ok, 0])
    # candidates scored on at most RANSAC_SCORE_POINTS of the points (a 1024 px depth image has ~470k)
    scored = pts if len(pts) <= RANSAC_SCORE_POINTS else pts[rng.choice(len(pts), RANSAC_SCORE_POINTS, replace=False)]
    resid = np.abs(scored @ normals.T - offsets)  # (points, candidates)
    inliers = resid < np.maximum(0.03 * np.abs(offsets), 0.02)
    best = int(np.argmax(inliers.sum(axis=0)))
    keep = np.abs(pts @ normals[best] - offsets[best]) < max(0.03 * abs(float(offsets[best])), 0.02)
    for _ in range(max(int(iterations), 1)):
        if keep.sum() < MIN_PLANE_POINTS:
            return None
        centre = pts[keep].mean(axis=0)
        normal = np.linalg.svd(pts[keep] - centre, full_matrices=False)[2][-1]
        dist = np.abs((pts - centre) @ normal)
        keep = dist < max(0.03 * abs(float(centre @ normal)), 0.02)
    offset = float(centre @ normal)  # the plane is normal . X = offset; the camera centre lies -offset from it
    if offset > 0:  # make the normal point towards the camera
        normal, offset = -normal, -offset
    return -offset, normal


def flight_ground_heights_m(planes: Mapping[int, tuple[float, np.ndarray] | None], T_w_cam: np.ndarray) -> np.ndarray:
    """(F,) height of every camera of a flight above the ground (module docstring).

    Args:
        planes: frame index -> :func:`ground_plane_in_camera`'s result (or None) for the frames fitted
            (every frame, or every k-th).
        T_w_cam: (F, 4, 4) the ground-truth camera poses (any world frame, e.g. KITTI's first camera).

    Raises:
        FormatError: no frame saw a plane.
    """
    T = np.asarray(T_w_cam, dtype=np.float64)
    fits = {int(i): p for i, p in planes.items() if p is not None}
    if not fits:
        raise FormatError("no frame of the flight sees the ground in its depth (the lower image is sky or empty)")
    normals_w = np.stack([T[i, :3, :3] @ n for i, (_, n) in fits.items()])
    n_w = np.median(normals_w, axis=0)
    n_w /= np.linalg.norm(n_w)
    up = T[:, :3, 3] @ n_w
    idx = np.array(list(fits))
    d = np.array([fits[i][0] for i in idx])
    return up + float(np.median(d - up[idx]))
