"""The dense reference renderer of the shell field (shell.py), and the worker pool of its rays.

render_view: 64 stratified samples over the whole box, then 64 importance samples; the field is
evaluated exactly at every sample (a uniform grid of triangles). A shell thinner than a coarse bin
falls between coarse samples, so the fine samples are drawn from a conservative proposal (each bin
that may reach an occupied grid cell), not from the coarse weights. dense_rays renders any rays so,
on a pool of threads: render_fast.py sends it the pixels its plane model cannot take.
"""

from __future__ import annotations

import functools
import os
from concurrent.futures import ThreadPoolExecutor, as_completed

import numpy as np

from . import volume
from .shell import FrameField


def _workers(workers):
    """Threads for the dense rays: as many as asked, else the machine's cores; 1 to 8."""
    return max(1, min(workers or os.cpu_count() or 1, 8))


def dense_rays(field: FrameField, o, d, coarse, fine, workers, chunk=2048, progress=None, cancelled=None):
    """The dense reference on rays (R, 3): colour (R, 3), alpha (R,), depth (R,). progress(f) is
    called on the calling thread after each chunk; once cancelled() is true the remaining chunks
    are skipped (left empty)."""
    out = (np.zeros((len(o), 3)), np.zeros(len(o)), np.zeros(len(o)))
    starts = list(range(0, len(o), chunk))
    near, far, hit = volume.ray_box(o, d, field.box_min, field.box_max)
    far = np.where(hit, far, near)
    n_workers = _workers(workers)
    halves = np.array_split(np.arange(len(o)), n_workers)
    # the sphere tracing first, over all rays at once (its cost is per step, not per ray)

    def trace(i):
        return field.trace(o[i], d[i], field.skip_to_candidate(o[i], d[i], near[i], far[i], coarse), far[i])

    if n_workers == 1:
        entry = trace(np.arange(len(o)))
    else:
        with ThreadPoolExecutor(n_workers) as pool:
            entry = np.concatenate(list(pool.map(trace, halves)))

    def run(s):
        if cancelled is not None and cancelled():
            return s, None
        sl = slice(s, s + chunk)
        return s, volume.render(
            field,
            o[sl],
            d[sl],
            field.box_min,
            field.box_max,
            coarse,
            fine,
            chunk=chunk,
            proposal=functools.partial(field.proposal, entry=entry[sl]),
        )

    def take(done, result):
        s, part = result
        if part is not None:
            for arr, val in zip(out, part):
                arr[s : s + chunk] = val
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
    return out


def render_view(
    field: FrameField,
    K: np.ndarray,
    camera_to_world: np.ndarray,
    width: int,
    height: int,
    coarse: int = 64,
    fine: int = 64,
    workers: int | None = None,
    progress=None,
    cancelled=None,
):
    """The dense reference: premultiplied colour (H, W, 3), alpha (H, W) and depth (H, W)."""
    o, d = volume.camera_rays(K, camera_to_world, width, height)
    colour, alpha, depth = dense_rays(
        field, o, d, coarse, fine, workers, progress=progress, cancelled=cancelled
    )
    return colour.reshape(height, width, 3), alpha.reshape(height, width), depth.reshape(height, width)
