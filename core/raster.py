"""A small vectorized triangle rasterizer: which triangle covers each pixel, where, and how deep.

Pixel (row i, column j) has its centre at (x, y) = (j, i), as in OpenCV. Used for depth maps seen
from calibrated cameras (visibility) and for texel -> surface maps in UV space.
"""

from __future__ import annotations

import numpy as np


def rasterize(
    points: np.ndarray,
    faces: np.ndarray,
    height: int,
    width: int,
    depth: np.ndarray | None = None,
    chunk: int = 400_000,
):
    """Rasterize triangles.

    points (N, 2) float pixel coordinates (x right, y down), faces (F, 3) int, depth (N,) optional:
    each point's depth along a perspective camera's axis (metres, > 0 in front). With depth, the
    nearest triangle wins and depth and barycentrics are interpolated perspective-correctly (1 / z is
    linear in screen space); a triangle with a vertex at or behind the camera plane is not drawn
    (there is no near clipping: such a triangle's projection is mirrored). Without depth, for 2D
    layouts, the last triangle drawn wins and barycentrics are the screen-space ones.
    Returns face (H, W) int32 (-1 where empty), bary (H, W, 3) float32, z (H, W) float32 (inf empty).
    """
    p = np.asarray(points, np.float64)
    tri = p[faces]  # (F, 3, 2)
    zt = None if depth is None else np.asarray(depth, np.float64)[faces]
    lo = np.clip(np.ceil(tri.min(axis=1)), 0, None).astype(np.int64)  # (F, 2)
    hi = np.floor(tri.max(axis=1)).astype(np.int64)
    hi[:, 0] = np.minimum(hi[:, 0], width - 1)
    hi[:, 1] = np.minimum(hi[:, 1], height - 1)
    nx, ny = hi[:, 0] - lo[:, 0] + 1, hi[:, 1] - lo[:, 1] + 1
    in_front = np.ones(len(tri), bool) if zt is None else (zt > 0).all(axis=1)
    keep = np.flatnonzero((nx > 0) & (ny > 0) & in_front)
    area = (tri[:, 1, 0] - tri[:, 0, 0]) * (tri[:, 2, 1] - tri[:, 0, 1]) - (tri[:, 2, 0] - tri[:, 0, 0]) * (
        tri[:, 1, 1] - tri[:, 0, 1]
    )
    keep = keep[np.abs(area[keep]) > 1e-12]
    face_map = np.full(height * width, -1, np.int32)
    z_map = np.full(height * width, np.inf)
    bary_map = np.zeros((height * width, 3), np.float32)
    counts = (nx[keep] * ny[keep]).astype(np.int64)
    # process triangles in groups whose pixel candidates fit in `chunk`
    bounds = np.searchsorted(np.cumsum(counts), np.arange(chunk, counts.sum() + chunk, chunk))
    start = 0
    for stop in np.unique(np.append(bounds, len(keep))):
        if stop <= start:
            continue
        f = keep[start:stop]
        c = counts[start:stop]
        start = stop
        owner = np.repeat(np.arange(len(f)), c)
        local = np.arange(c.sum()) - np.repeat(np.cumsum(c) - c, c)
        x = lo[f, 0][owner] + local % nx[f][owner]
        y = lo[f, 1][owner] + local // nx[f][owner]
        t = tri[f][owner]
        a = area[f][owner]
        w0 = ((t[:, 1, 0] - x) * (t[:, 2, 1] - y) - (t[:, 2, 0] - x) * (t[:, 1, 1] - y)) / a
        w1 = ((t[:, 2, 0] - x) * (t[:, 0, 1] - y) - (t[:, 0, 0] - x) * (t[:, 2, 1] - y)) / a
        w2 = 1.0 - w0 - w1
        inside = (w0 >= 0) & (w1 >= 0) & (w2 >= 0)
        if not inside.any():
            continue
        pix = (y * width + x)[inside]
        fid = f[owner[inside]]
        bw = np.stack([w0, w1, w2], 1)[inside]
        if zt is None:
            face_map[pix] = fid
            bary_map[pix] = bw
            continue
        inv = bw / zt[fid]  # perspective-correct: weights over depth interpolate linearly on screen
        z = 1.0 / inv.sum(1)
        bw = inv * z[:, None]
        order = np.lexsort((z, pix))  # nearest first within each pixel
        pix, fid, bw, z = pix[order], fid[order], bw[order], z[order]
        first = np.ones(len(pix), bool)
        first[1:] = pix[1:] != pix[:-1]
        pix, fid, bw, z = pix[first], fid[first], bw[first], z[first]
        nearer = z < z_map[pix]
        pix, fid, bw, z = pix[nearer], fid[nearer], bw[nearer], z[nearer]
        face_map[pix], bary_map[pix], z_map[pix] = fid, bw, z
    return (
        face_map.reshape(height, width),
        bary_map.reshape(height, width, 3),
        z_map.reshape(height, width).astype(np.float32),
    )


def coverage_counts(
    points: np.ndarray, faces: np.ndarray, height: int, width: int, margin: float = 1e-6
) -> np.ndarray:
    """How many triangles strictly cover each pixel centre, (H, W) int32 (overlap test)."""
    p = np.asarray(points, np.float64)
    tri = p[faces]
    counts = np.zeros(height * width, np.int32)
    lo = np.clip(np.ceil(tri.min(axis=1)), 0, None).astype(np.int64)
    hi = np.floor(tri.max(axis=1)).astype(np.int64)
    hi[:, 0] = np.minimum(hi[:, 0], width - 1)
    hi[:, 1] = np.minimum(hi[:, 1], height - 1)
    nx, ny = hi[:, 0] - lo[:, 0] + 1, hi[:, 1] - lo[:, 1] + 1
    area = (tri[:, 1, 0] - tri[:, 0, 0]) * (tri[:, 2, 1] - tri[:, 0, 1]) - (tri[:, 2, 0] - tri[:, 0, 0]) * (
        tri[:, 1, 1] - tri[:, 0, 1]
    )
    keep = np.flatnonzero((nx > 0) & (ny > 0) & (np.abs(area) > 1e-12))
    c = (nx[keep] * ny[keep]).astype(np.int64)
    owner = np.repeat(np.arange(len(keep)), c)
    local = np.arange(c.sum()) - np.repeat(np.cumsum(c) - c, c)
    f = keep[owner]
    x = lo[f, 0] + local % nx[f]
    y = lo[f, 1] + local // nx[f]
    t = tri[f]
    a = area[f]
    w0 = ((t[:, 1, 0] - x) * (t[:, 2, 1] - y) - (t[:, 2, 0] - x) * (t[:, 1, 1] - y)) / a
    w1 = ((t[:, 2, 0] - x) * (t[:, 0, 1] - y) - (t[:, 0, 0] - x) * (t[:, 2, 1] - y)) / a
    w2 = 1.0 - w0 - w1
    inside = (w0 > margin) & (w1 > margin) & (w2 > margin)  # strictly inside: shared edges don't count
    np.add.at(counts, (y * width + x)[inside], 1)
    return counts.reshape(height, width)
