"""Volume rendering as small pure functions over arrays (NeP eq. 9), vectorized over rays and samples.

Shapes: R rays, S samples per ray, C channels. Distances in metres along unit ray directions.

    rays = camera_rays(K, c2w, w, h)                      # OpenCV camera, pixel centres at integers
    near, far, hit = ray_box(origins, dirs, lo, hi)       # clip to the axis-aligned box
    t = stratified(near, far, 64, rng)                    # coarse samples
    sigma, rgb = field(points)                            # any field: density (R, S), colour (R, S, C)
    w = weights(sigma, deltas(t, near, far))              # T_i (1 - exp(-sigma_i delta_i))
    t2 = importance(edges(t, near, far), w, 64, rng)      # fine samples where the weight is
    colour, alpha, depth = composite(w, rgb, t)           # premultiplied colour, no background

`render` chains them for a field function, in chunks of rays so memory stays bounded.
"""

from __future__ import annotations

import numpy as np


def camera_rays(K: np.ndarray, camera_to_world: np.ndarray, width: int, height: int):
    """Origins (H * W, 3) and unit directions (H * W, 3), row-major from the top-left pixel."""
    ys, xs = np.mgrid[0:height, 0:width].astype(np.float64)
    x = (xs.ravel() - K[0, 2]) / K[0, 0]
    y = (ys.ravel() - K[1, 2]) / K[1, 1]
    d_cam = np.stack([x, y, np.ones_like(x)], 1)
    c2w = np.asarray(camera_to_world, np.float64)
    d = d_cam @ c2w[:3, :3].T
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return np.broadcast_to(c2w[:3, 3], d.shape).copy(), d


def ray_box(origins: np.ndarray, dirs: np.ndarray, box_min, box_max):
    """Slab test: entry and exit distances (R,), clamped to t >= 0, and whether each ray hits."""
    lo, hi = np.asarray(box_min, np.float64), np.asarray(box_max, np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / dirs
        t0 = (lo - origins) * inv
        t1 = (hi - origins) * inv
    # a zero direction component: inside the slab means no constraint, outside means no hit
    parallel = dirs == 0
    inside = (origins >= lo) & (origins <= hi)
    t0 = np.where(parallel, np.where(inside, -np.inf, np.inf), t0)
    t1 = np.where(parallel, np.inf, t1)  # outside a slab it is parallel to: entry at infinity, a miss
    near = np.maximum(np.minimum(t0, t1).max(axis=1), 0.0)
    far = np.maximum(t0, t1).min(axis=1)
    hit = np.isfinite(near) & (far > near)
    return np.where(hit, near, 0.0), np.where(hit, far, 0.0), hit


def stratified(near: np.ndarray, far: np.ndarray, count: int, rng: np.random.Generator | None = None):
    """`count` samples (R, count) per ray, one in each equal bin of [near, far] (bin centres without rng)."""
    u = (
        (np.arange(count) + 0.5)[None, :]
        if rng is None
        else np.arange(count)[None, :] + rng.random((len(near), count))
    )
    return near[:, None] + (far - near)[:, None] * (u / count)


def edges(t: np.ndarray, near: np.ndarray, far: np.ndarray) -> np.ndarray:
    """Bin edges (R, S + 1) around sorted samples t (R, S): midpoints, closed by near and far."""
    mid = 0.5 * (t[:, 1:] + t[:, :-1])
    return np.concatenate([near[:, None], mid, far[:, None]], axis=1)


def deltas(t: np.ndarray, near: np.ndarray, far: np.ndarray) -> np.ndarray:
    """Interval lengths (R, S): each sample stands for its bin between the midpoints to its
    neighbours (closed by near and far), so the lengths add up to far - near exactly."""
    return np.diff(edges(t, near, far), axis=1).clip(min=0.0)


def weights(sigma: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """Compositing weights (R, S): T_i (1 - exp(-sigma_i delta_i)), T_i = exp(-sum_{j<i} sigma_j delta_j)."""
    tau = np.asarray(sigma, np.float64) * delta
    before = np.concatenate([np.zeros((len(tau), 1)), np.cumsum(tau, axis=1)[:, :-1]], axis=1)
    return np.exp(-before) * (1.0 - np.exp(-tau))


def importance(
    bin_edges: np.ndarray, bin_weights: np.ndarray, count: int, rng: np.random.Generator | None = None
) -> np.ndarray:
    """`count` samples (R, count), sorted, drawn from the piecewise-constant pdf of the weights.

    bin_edges (R, S + 1), bin_weights (R, S). Without rng, evenly spaced quantiles."""
    w = np.asarray(bin_weights, np.float64) + 1e-12  # a ray with no weight samples uniformly
    cdf = np.cumsum(w, axis=1)
    cdf = np.concatenate([np.zeros((len(w), 1)), cdf / cdf[:, -1:]], axis=1)  # (R, S + 1)
    u = (
        ((np.arange(count) + 0.5) / count)[None, :].repeat(len(w), 0)
        if rng is None
        else np.sort(rng.random((len(w), count)), axis=1)
    )
    idx = _searchsorted_rows(cdf, u, w.shape[1])
    lo_c = np.take_along_axis(cdf, idx, 1)
    hi_c = np.take_along_axis(cdf, idx + 1, 1)
    lo_e = np.take_along_axis(bin_edges, idx, 1)
    hi_e = np.take_along_axis(bin_edges, idx + 1, 1)
    frac = np.where(hi_c > lo_c, (u - lo_c) / np.maximum(hi_c - lo_c, 1e-30), 0.5)
    return lo_e + frac * (hi_e - lo_e)


def _searchsorted_rows(cdf: np.ndarray, u: np.ndarray, bins: int) -> np.ndarray:
    """Row-wise searchsorted without a Python loop: offset each row into its own range."""
    rows = np.arange(len(cdf))[:, None]
    flat = (cdf + rows * 2.0).ravel()  # rows no longer overlap (each cdf lies in [0, 1])
    pos = np.searchsorted(flat, (u + rows * 2.0).ravel(), side="right").reshape(u.shape)
    return np.clip(pos - rows * (bins + 1) - 1, 0, bins - 1)


def composite(w: np.ndarray, values: np.ndarray, t: np.ndarray):
    """Premultiplied colour (R, C) = sum w c, alpha (R,) = sum w, expected depth (R,) = sum w t / alpha
    (0 where alpha is 0)."""
    alpha = w.sum(axis=1)
    colour = np.einsum("rs,rsc->rc", w, values)
    depth = np.where(alpha > 0, (w * t).sum(axis=1) / np.maximum(alpha, 1e-30), 0.0)
    return colour, alpha, depth


def sdf_to_density(sdf: np.ndarray, width: float) -> np.ndarray:
    """Density from signed distance (negative inside): sigmoid(-d / width) / width (Dey, eq. of
    the SDF-to-density mapping); a surface of thickness ~ width, integral through it ~ 1 / width."""
    x = np.clip(-np.asarray(sdf, np.float64) / width, -60.0, 60.0)
    return 1.0 / (1.0 + np.exp(-x)) / width


def render(
    field,
    origins: np.ndarray,
    dirs: np.ndarray,
    box_min,
    box_max,
    coarse: int = 64,
    fine: int = 64,
    rng: np.random.Generator | None = None,
    chunk: int = 4096,
    proposal=None,
):
    """Colour (R, C), alpha (R,) and depth (R,) of `field` along the rays: `coarse` stratified samples,
    then `fine` importance samples from the coarse weights, composited over both sets.

    field(points (M, 3)) -> (sigma (M,), colour (M, C)).
    proposal(o, d, near, far, t, w) -> (bin edges (R, S + 1), pdf (R, S)), optional: where to draw
    the fine samples, given the rays, their coarse samples t (R, S) and weights w (R, S); by default
    the coarse bins and weights (NeRF's hierarchical sampling).
    """
    near, far, hit = ray_box(origins, dirs, box_min, box_max)
    out_c = out_a = out_d = None
    for s in range(0, len(origins), chunk):
        o, d, n, f, h = (
            origins[s : s + chunk],
            dirs[s : s + chunk],
            near[s : s + chunk],
            far[s : s + chunk],
            hit[s : s + chunk],
        )
        t = stratified(n, f, coarse, rng)
        sig, col = _query(field, o, d, t)
        w = weights(sig, deltas(t, n, f))
        w[~h] = 0.0
        if fine > 0:
            e, pdf = (edges(t, n, f), w) if proposal is None else proposal(o, d, n, f, t, w)
            t2 = importance(e, pdf, fine, rng)
            t = np.sort(np.concatenate([t, t2], axis=1), axis=1)
            sig, col = _query(field, o, d, t)
            w = weights(sig, deltas(t, n, f))
            w[~h] = 0.0
        c, a, dep = composite(w, col, t)
        if out_c is None:
            out_c = np.zeros((len(origins), c.shape[1]))
            out_a = np.zeros(len(origins))
            out_d = np.zeros(len(origins))
        out_c[s : s + chunk], out_a[s : s + chunk], out_d[s : s + chunk] = c, a, dep
    return out_c, out_a, out_d


def _query(field, o, d, t):
    pts = o[:, None, :] + d[:, None, :] * t[..., None]
    sig, col = field(pts.reshape(-1, 3))
    return np.asarray(sig).reshape(t.shape), np.asarray(col).reshape(t.shape + (-1,))
