"""Terrain as culled mesh tiles reproducing MuJoCo's hfield drawing (and its coarser levels)."""

from __future__ import annotations

import numpy as np

from simvo.sim.procedural import Heightmap
from simvo.sim.batching.materials import _Material


def _heightmap_tile(h: np.ndarray, xs: np.ndarray, ys: np.ndarray, r0: int, r1: int, c0: int, c1: int,
                    stride: int, scl: np.ndarray):
    """(origin, xyz, normal, uv, faces, error_m) of the terrain tile between grid rows r0..r1 and
    columns c0..c1 (inclusive) at grid ``stride`` (see :func:`_heightmap_tiles`)."""
    hc = h[r0:r1 + 1:stride, c0:c1 + 1:stride]
    gx, gy = np.meshgrid(xs[c0:c1 + 1:stride], ys[r0:r1 + 1:stride])
    grid = np.stack([gx, gy, hc], axis=-1)  # (rows, cols, 3)
    a, b = grid[:-1, :-1].reshape(-1, 3), grid[:-1, 1:].reshape(-1, 3)
    c, d = grid[1:, :-1].reshape(-1, 3), grid[1:, 1:].reshape(-1, 3)
    tri = np.concatenate([np.stack([c, a, d], 1), np.stack([a, b, d], 1)])  # (F, 3, 3)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    error_m = 0.0
    if stride > 1:
        # vertical gap between the full grid and this coarse surface at every full grid point
        fine = h[r0:r1 + 1, c0:c1 + 1]
        v, u = (np.mgrid[0:fine.shape[0], 0:fine.shape[1]] / stride)
        i, j = np.minimum(v.astype(int), hc.shape[0] - 2), np.minimum(u.astype(int), hc.shape[1] - 2)
        fv, fu = v - i, u - j
        ha, hb, hcc, hd = hc[i, j], hc[i, j + 1], hc[i + 1, j], hc[i + 1, j + 1]
        coarse = np.where(fu >= fv, ha + fu * (hb - ha) + fv * (hd - hb), ha + fv * (hcc - ha) + fu * (hd - hcc))
        error_m = float(np.abs(fine - coarse).max())
        # skirts: vertical strips hanging from the tile's edges, both windings, hide the cracks
        # (at most error_m high) where a coarse tile meets a finer neighbour
        depth = error_m + 0.05
        cells = (grid.shape[0] - 1, grid.shape[1] - 1, 3)
        n_cad, n_abd = n[:len(a)].reshape(cells), n[len(a):].reshape(cells)  # per cell, per triangle
        # each edge segment with the normal of the triangle of its cell that holds it
        edges = [(grid[0, :-1], grid[0, 1:], n_abd[0]), (grid[-1, :-1], grid[-1, 1:], n_cad[-1]),
                 (grid[:-1, 0], grid[1:, 0], n_cad[:, 0]), (grid[:-1, -1], grid[1:, -1], n_abd[:, -1])]
        skirt, skirt_n = [], []
        for p, q, en in edges:
            p2, q2 = p - [0, 0, depth], q - [0, 0, depth]
            for t in (np.stack([p, q, q2], 1), np.stack([p, q2, p2], 1)):
                skirt += [t, t[:, ::-1]]
                skirt_n += [en, en]
        tri = np.concatenate([tri, *skirt])
        n = np.concatenate([n, *skirt_n])
    xyz = tri.reshape(-1, 3)
    uv = np.stack([0.5 * scl[0] * xyz[:, 0] - 0.5, -0.5 * scl[1] * xyz[:, 1] - 0.5], axis=1)
    origin = np.round([(xs[c0] + xs[c1]) / 2, (ys[r0] + ys[r1]) / 2, 0.0], 3)  # as printed
    faces = np.arange(len(xyz), dtype=np.int32).reshape(-1, 3)
    return origin, xyz - origin, np.repeat(n, 3, axis=0), uv, faces, error_m


def _heightmap_tiles(heightmap: Heightmap, mat: _Material, tile_cells: int, levels: int):
    """Yield (ix, iy, level, origin_xyz, xyz, normal, uv, faces, error_m) of the terrain in tiles.

    Level 0 has the triangles MuJoCo draws for an hfield (``mjr_uploadHField``): per cell with
    corners a = (row r, col c), b = (r, c + 1), c' = (r + 1, c), d = (r + 1, c + 1) the triangles
    (c', a, d) and (a, b, d), counter-clockwise from above, each with its face normal (flat
    shading: vertices are not shared), at the heights MuJoCo compiles. Level k keeps every 2**k-th
    grid point (same triangulation), adds skirts along the tile edges, and reports the largest
    vertical gap to level 0 as its error. Texture coordinates are MuJoCo's 2D texgen of the
    hfield's local x, y (``settexture``): s = sx x / 2 - 1/2 and t = -sy y / 2 - 1/2 with
    sx, sy = texrepeat (texuniform) or texrepeat / half size. The hfield's sides and bottom are not
    drawn (scenes hide them behind their rim).
    """
    h = heightmap.compiled_heights_m()
    nrow, ncol = h.shape
    hx, hy = heightmap.half_size_xy_m
    xs, ys = np.linspace(-hx, hx, ncol), np.linspace(-hy, hy, nrow)
    scl = np.array(mat.texrepeat, float)
    if not mat.texuniform:
        scl = scl / np.array([hx, hy])
    for iy, r0 in enumerate(range(0, nrow - 1, tile_cells)):
        for ix, c0 in enumerate(range(0, ncol - 1, tile_cells)):
            r1, c1 = min(r0 + tile_cells, nrow - 1), min(c0 + tile_cells, ncol - 1)
            for level in range(levels + 1):
                stride = 2 ** level
                if (r1 - r0) % stride or (c1 - c0) % stride or (r1 - r0) // stride < 2 or (c1 - c0) // stride < 2:
                    break
                yield (ix, iy, level, *_heightmap_tile(h, xs, ys, r0, r1, c0, c1, stride, scl))
