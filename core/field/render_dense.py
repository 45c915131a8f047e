"""The dense renderer of a field: hierarchical sampling over an occupancy grid (nerfacc-style), and
the worker pool of its rays.

1. An occupancy grid over the field's box says which cells may hold density (occupancy_grid): for
   the shell field, the cells of its bounding TriangleGrid that list a triangle (conservative: a
   point within w of the mesh lies in such a cell); a field may give its own (`field.occupancy()`);
   any other field is probed at points in each cell, as nerfacc updates its grid.
2. Each ray is marched through the grid in steps of half a cell, the grid dilated by one cell so a
   step is flagged whenever its segment touches an occupied cell (march). Empty space is squeezed
   out: s(t), the occupied length before t, is the ray's new coordinate; a ray with no occupied
   length is done without one field query.
3. `coarse` samples evenly in s, each standing for its s-bin (its delta is occupied length only).
4. `fine` samples: where the field proposes its own (the shell sphere-traces each ray from its first
   occupied step to the shell's entry, shell.FrameField.proposal), there; elsewhere by the coarse
   weights in s (NeRF's hierarchical sampling). Both sets are composited together (NeP eq. 9).

render_view renders a camera; dense_rays any rays, on a pool of threads (render_fast.py sends it
the pixels its plane model cannot take). `stats` (a dict, optional) receives the sample counts.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass

import numpy as np

from . import volume


@dataclass
class OccupancyGrid:
    """Which cells of a box may hold density: occupied (X, Y, Z) bool, cells of `cell` metres from
    box_min (3,) (cell (i, j, k) spans box_min + cell * [i, i + 1] x ...)."""

    box_min: np.ndarray
    cell: float
    occupied: np.ndarray

    def dilated(self) -> OccupancyGrid:
        """Occupied where any of the 27 cells around is (one cell of margin for the march)."""
        o = self.occupied
        for axis in range(3):
            grown = o.copy()
            lo = [slice(None)] * 3
            hi = [slice(None)] * 3
            lo[axis], hi[axis] = slice(1, None), slice(None, -1)
            grown[tuple(lo)] |= o[tuple(hi)]
            grown[tuple(hi)] |= o[tuple(lo)]
            o = grown
        return OccupancyGrid(self.box_min, self.cell, o)

    def lookup(self, points: np.ndarray) -> np.ndarray:
        """(M,) bool: the cell of each point (M, 3) is occupied (False outside the grid)."""
        idx = np.floor((points - self.box_min) / self.cell).astype(np.int64)
        dims = np.array(self.occupied.shape)
        inside = ((idx >= 0) & (idx < dims)).all(1)
        out = np.zeros(len(points), bool)
        i = idx[inside]
        out[inside] = self.occupied[i[:, 0], i[:, 1], i[:, 2]]
        return out


def occupancy_grid(field, cell: float | None = None, probes: int = 3) -> OccupancyGrid:
    """The field's occupancy grid over [field.box_min, field.box_max]: its own (`occupancy()`), the
    shell's bounding triangle grid, or, for any other field, the cells where one of probes^3
    points has density (nerfacc's grid update: not conservative below the probe spacing)."""
    if hasattr(field, "occupancy"):
        return field.occupancy()
    if hasattr(field, "bounds"):  # the shell field: cells listing a triangle within 1.25 cells
        b = field.bounds()
        listed = (np.diff(b.cell_start) > 0).reshape(tuple(b.dims[::-1]))  # (Z, Y, X)
        return OccupancyGrid(np.asarray(b.box_min, np.float64), float(b.cell), listed.transpose(2, 1, 0))
    lo, hi = np.asarray(field.box_min, np.float64), np.asarray(field.box_max, np.float64)
    cell = float(cell or (hi - lo).max() / 32)
    dims = np.maximum(np.ceil((hi - lo) / cell).astype(np.int64), 1)
    corner = lo + cell * np.stack(np.meshgrid(*(np.arange(n) for n in dims), indexing="ij"), -1).reshape(
        -1, 3
    )
    u = (np.arange(probes) + 0.5) / probes
    offsets = cell * np.stack(np.meshgrid(u, u, u, indexing="ij"), -1).reshape(-1, 3)
    occupied = np.zeros(len(corner), bool)
    for s in range(0, len(corner), 8192):
        pts = (corner[s : s + 8192, None, :] + offsets[None]).reshape(-1, 3)
        sigma = np.asarray(field(pts)[0]).reshape(-1, len(offsets))
        occupied[s : s + 8192] = (sigma > 0).any(1)
    return OccupancyGrid(lo, cell, occupied.reshape(tuple(dims)))


def march(grid: OccupancyGrid, o, d, near, far):
    """Steps of each ray (R, 3) through the (dilated) grid over [near, far]: step length (R,), and
    the knots (R, K + 1) of s, the occupied length before each step's start (s[:, -1] the ray's
    total); K steps of at most half a cell."""
    length = np.maximum(far - near, 0.0)
    k = max(int(np.ceil(length.max(initial=0.0) / (0.5 * grid.cell))), 1)
    step = length / k
    t = near[:, None] + step[:, None] * (np.arange(k) + 0.5)[None, :]
    occ = grid.lookup((o[:, None, :] + d[:, None, :] * t[..., None]).reshape(-1, 3)).reshape(t.shape)
    knots = np.concatenate([np.zeros((len(o), 1)), np.cumsum(occ * step[:, None], axis=1)], axis=1)
    return step, knots


def s_to_t(s, near, step, knots):
    """Ray distance t (R, S) of occupied lengths s (R, S) (inverse of t_to_s within occupied steps)."""
    k = knots.shape[1] - 1
    scale = np.maximum(knots[:, -1:], 1e-30)  # rows in [0, 1], as the row-wise search wants
    idx = np.clip(volume._searchsorted_rows(knots / scale, s / scale, k), 0, k - 1)
    lo, hi = np.take_along_axis(knots, idx, 1), np.take_along_axis(knots, idx + 1, 1)
    frac = np.where(hi > lo, (s - lo) / np.maximum(hi - lo, 1e-30), 0.5)
    return near[:, None] + step[:, None] * (idx + frac.clip(0.0, 1.0))


def t_to_s(t, near, step, knots):
    """Occupied length s (R, S) before ray distances t (R, S)."""
    k = knots.shape[1] - 1
    x = (t - near[:, None]) / np.maximum(step[:, None], 1e-30)
    idx = np.clip(np.floor(x).astype(np.int64), 0, k - 1)
    lo, hi = np.take_along_axis(knots, idx, 1), np.take_along_axis(knots, idx + 1, 1)
    return lo + (hi - lo) * (x - idx).clip(0.0, 1.0)


def _workers(workers):
    """Threads for the dense rays: as many as asked, else the machine's cores; 1 to 8."""
    return max(1, min(workers or os.cpu_count() or 1, 8))


def _render_chunk(field, o, d, near, far, step, knots, entry, coarse, fine):
    """Colour (R, C), alpha, depth of rays that have occupied length; and the samples queried."""
    total = knots[:, -1]
    u = (np.arange(coarse) + 0.5)[None, :] / coarse
    s = total[:, None] * u
    t = s_to_t(s, near, step, knots)
    sig, col = volume._query(field, o, d, t)
    s_edges = volume.edges(s, np.zeros(len(s)), total)
    w = volume.weights(sig, np.diff(s_edges, axis=1).clip(min=0.0))
    queried = t.size
    if fine > 0:
        t_fine = s_to_t(volume.importance(s_edges, w, fine), near, step, knots)
        if entry is not None and hasattr(field, "proposal"):
            found = np.flatnonzero(np.isfinite(entry))
            if len(found):
                e, pdf = field.proposal(
                    o[found], d[found], near[found], far[found], t[found], w[found], entry=entry[found]
                )
                t_fine[found] = volume.importance(e, pdf, fine)
        sig_f, col_f = volume._query(field, o, d, t_fine)  # the coarse samples' values are kept
        queried += t_fine.size
        order = np.argsort(np.concatenate([t, t_fine], axis=1), axis=1, kind="stable")
        t = np.take_along_axis(np.concatenate([t, t_fine], axis=1), order, 1)
        sig = np.take_along_axis(np.concatenate([sig, sig_f], axis=1), order, 1)
        col = np.take_along_axis(np.concatenate([col, col_f], axis=1), order[..., None], 1)
        s = t_to_s(t, near, step, knots)
        w = volume.weights(sig, np.diff(volume.edges(s, np.zeros(len(s)), total), axis=1).clip(min=0.0))
    c, a, dep = volume.composite(w, col, t)
    return (c, a, dep), queried


def dense_rays(
    field,
    o,
    d,
    coarse,
    fine,
    workers,
    chunk=2048,
    progress=None,
    cancelled=None,
    grid: OccupancyGrid | None = None,
    stats: dict | None = None,
):
    """The dense render of rays (R, 3): colour (R, 3), alpha (R,), depth (R,). progress(f) is called
    on the calling thread after each chunk; once cancelled() is true the remaining chunks are
    skipped (left empty). grid: the field's occupancy grid (built when None). stats, a dict: gets
    "samples" (field queries), "samples_without_grid" (R (coarse + fine)), "rays_skipped"."""
    out = (np.zeros((len(o), 3)), np.zeros(len(o)), np.zeros(len(o)))
    near, far, hit = volume.ray_box(o, d, field.box_min, field.box_max)
    far = np.where(hit, far, near)
    grid = (grid or occupancy_grid(field)).dilated()
    n_workers = _workers(workers)

    def first_steps(s):  # which rays have occupied length, and where their first occupied step starts
        sl = slice(s, s + chunk)
        step, knots = march(grid, o[sl], d[sl], near[sl], far[sl])
        occupied = np.diff(knots, axis=1) > 0
        return knots[:, -1] > 0, near[sl] + step * occupied.argmax(1)

    with ThreadPoolExecutor(n_workers) as pool:
        got = list(pool.map(first_steps, range(0, len(o), chunk)))
    live = np.concatenate([g[0] for g in got]) if got else np.zeros(0, bool)
    first = np.concatenate([g[1] for g in got]) if got else np.zeros(0)
    rays = np.flatnonzero(live)
    entry = None
    if hasattr(field, "trace") and len(rays):  # the shell: each ray traced from its first occupied step
        entry = np.full(len(o), np.nan)

        def trace(i):
            return field.trace(o[i], d[i], first[i], far[i])

        with ThreadPoolExecutor(n_workers) as pool:
            entry[rays] = np.concatenate(list(pool.map(trace, np.array_split(rays, n_workers))))
    starts = list(range(0, len(rays), chunk))
    queried = [0]

    def run(s):
        if cancelled is not None and cancelled():
            return None
        idx = rays[s : s + chunk]
        step, knots = march(grid, o[idx], d[idx], near[idx], far[idx])
        e = None if entry is None else entry[idx]
        return idx, *_render_chunk(field, o[idx], d[idx], near[idx], far[idx], step, knots, e, coarse, fine)

    def take(done, result):
        if result is not None:
            idx, part, count = result
            for arr, val in zip(out, part):
                arr[idx] = val
            queried[0] += count
        if progress is not None:
            progress(done / len(starts))

    if n_workers == 1 or len(starts) <= 1:
        for n, s in enumerate(starts, 1):
            take(n, run(s))
    else:
        with ThreadPoolExecutor(n_workers) as pool:
            futures = [pool.submit(run, s) for s in starts]
            for n, fut in enumerate(as_completed(futures), 1):
                take(n, fut.result())
    if not starts and progress is not None:
        progress(1.0)
    if stats is not None:
        stats.update(
            samples=int(queried[0]),
            samples_without_grid=int(len(o) * (coarse + fine)),
            rays_skipped=int(len(o) - len(rays)),
        )
    return out


def render_view(
    field,
    K: np.ndarray,
    camera_to_world: np.ndarray,
    width: int,
    height: int,
    coarse: int = 64,
    fine: int = 64,
    workers: int | None = None,
    progress=None,
    cancelled=None,
    grid: OccupancyGrid | None = None,
    stats: dict | None = None,
):
    """The dense render of a camera: premultiplied colour (H, W, 3), alpha (H, W) and depth (H, W)."""
    o, d = volume.camera_rays(K, camera_to_world, width, height)
    colour, alpha, depth = dense_rays(
        field, o, d, coarse, fine, workers, progress=progress, cancelled=cancelled, grid=grid, stats=stats
    )
    return colour.reshape(height, width, 3), alpha.reshape(height, width), depth.reshape(height, width)
