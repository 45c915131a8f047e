"""A take as a radiance field: a thin density shell around each frame's mesh, coloured by the texture.

The canonical part is fixed for the whole take: the topology, the shared UV layout and the explicit
texture T_E. Each frame places it with that frame's vertices (the tracked mesh, or the edited one
from core/edits.py), which carries every expression exactly: an open mouth or a closed lid is where
the frame's mesh puts it. This is NeP's time-conditioned residual taken to its explicit limit.

At a point x of a frame, with p the closest point of the frame's mesh and d = |x - p|:

    sigma(x)  = (tau / w) * max(0, 1 - d / w)      a shell of half-thickness w, optical depth tau
    colour(x) = T_E(uv(p))                          eq. 7 with the residual T_I = 0

Unsigned distance, not signed: captured heads are open sheets (eye and mouth slits, the neck), where
an inside is not defined; a shell renders both sides as Cycles does. The density is exactly zero
beyond w, so empty space skipping changes nothing, and the silhouette grows by at most w. The
closest point p is canonical space: its face and barycentric coordinates are the same on every frame.

Two renderers of this one field:
- render_view: the dense reference. 64 stratified samples over the whole box, then 64 importance
  samples; the field is evaluated exactly at every sample (a uniform grid of triangles). A shell
  thinner than a coarse bin falls between coarse samples, so the fine samples are drawn from a
  conservative proposal (each bin that may reach an occupied grid cell), not from the coarse weights.
- render_view_fast: the same field with empty space skipped. Rasterizing the frame's mesh gives each
  pixel's first surface; there the shell is the hit face's own plane (exact while the closest point
  stays on that face), sampled 64 + 64 across it. Pixels where that may not hold (silhouettes, depth
  discontinuities, grazing rays) and the pixels around them take the dense path.
"""

from __future__ import annotations

import functools
import os
import threading
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass

import numpy as np

from ..project import bilinear
from . import volume
from .closest import (
    TriangleGrid,
    _dot,
    barycentric,
    face_normals,
    face_normals_of,
)  # noqa: F401


@dataclass
class FrameWarp:
    """Per-frame warp parameters (core/warp.py): where an edit moves each frame's control points.
    T frames, K control points."""

    controls: np.ndarray  # (T, K, 3) float32 tracked control points
    displacements: np.ndarray  # (T, K, 3) float32 propagated edit displacements (world)
    radii: np.ndarray  # (T, K) float32
    rotations: np.ndarray  # (T, 3, 3) float32 head pose relative to the rest frame
    translations: np.ndarray  # (T, 3) float32
    mode: str = "LOCAL"
    background: float = 0.1

    def apply(self, vertices: np.ndarray, frame: int) -> np.ndarray:
        """Frame `frame`'s tracked vertices (N, 3), edited: + the warp's displacement."""
        from .. import warp as warp_math

        v = np.asarray(vertices, np.float64)
        if not np.any(self.displacements[frame]):
            return v
        return v + warp_math.warp_displacement(
            v, self.controls[frame], self.displacements[frame], self.radii[frame], self.mode, self.background
        )


def warp_from_edits(
    controls: np.ndarray,
    radii: np.ndarray,
    rotations: np.ndarray,
    translations: np.ndarray,
    edits,
    mode: str = "LOCAL",
    background: float = 0.1,
) -> FrameWarp:
    """The per-frame warp of a take's edits (core/edits.py): controls (T, K, 3), radii (K,), head
    pose rotations (T, 3, 3) and translations (T, 3); muted edits left out."""
    from .. import edits as core_edits

    frames = len(controls)
    for e in edits:
        core_edits.validate_edit(e, np.shape(controls)[1])
    live = [e for e in edits if not e.muted]
    disp = (
        core_edits.propagated_displacements(rotations, live, frames) if live else np.zeros(np.shape(controls))
    )
    return FrameWarp(
        controls=np.asarray(controls, np.float32),
        displacements=np.asarray(disp, np.float32),
        radii=np.asarray(core_edits.propagated_radii(radii, live, frames), np.float32),
        rotations=np.asarray(rotations, np.float32),
        translations=np.asarray(translations, np.float32),
        mode=mode,
        background=float(background),
    )


@dataclass
class HeadField:
    faces: np.ndarray  # (F, 3) int
    face_uvs: np.ndarray  # (F, 3, 2) float32 per-corner UVs
    texture: np.ndarray  # (S, S, 3) float32 in [0, 1], row 0 = v 1
    width: float = 0.000025  # metres: the shell's half-thickness w
    optical_depth: float = 20.0  # tau through the shell at normal incidence: transmittance e^-tau
    warp: FrameWarp | None = None  # per-frame edits, optional
    box: np.ndarray | None = None  # (2, 3) the take's bounds over all frames, optional

    def frame(self, vertices: np.ndarray) -> FrameField:
        """The field on one frame: vertices (N, 3) of that frame (tracked or edited)."""
        return FrameField(self, vertices)

    def vertices(self, tracked: np.ndarray, frame: int) -> np.ndarray:
        """The mesh the field places on take frame `frame`: the tracked vertices, edited by the
        field's warp when it has one."""
        if self.warp is None:
            return np.asarray(tracked, np.float64)
        if not 0 <= frame < len(self.warp.controls):
            raise ValueError(f"frame {frame} is outside the field's warp ({len(self.warp.controls)} frames)")
        return self.warp.apply(tracked, frame)

    def colour_at(self, face: np.ndarray, bary: np.ndarray) -> np.ndarray:
        """T_E at surface points given by face (n,) and barycentric coordinates (n, 3)."""
        uv = np.einsum("nk,nkc->nc", bary, self.face_uvs[face].astype(np.float64))
        h, w = self.texture.shape[:2]
        return bilinear(self.texture, uv[:, 0] * w - 0.5, (1.0 - uv[:, 1]) * h - 0.5)


def from_take(
    faces: np.ndarray,
    uvs: np.ndarray,
    texture: np.ndarray,
    width: float = 0.000025,
    optical_depth: float = 20.0,
) -> HeadField:
    """A field from a take's topology, per-corner UVs (F, 3, 2) and texture (8-bit or float): the
    canonical part; every frame brings its vertices."""
    tex = np.asarray(texture, np.float32)
    if tex.max() > 1.5:
        tex = tex / 255.0
    if not (width > 0 and np.isfinite(width)):
        raise ValueError(f"shell width {width} must be a positive number of metres")
    return HeadField(
        faces=np.asarray(faces, np.int64),
        face_uvs=np.asarray(uvs, np.float32),
        texture=tex[..., :3],
        width=float(width),
        optical_depth=float(optical_depth),
    )


# --- the field of one frame ----------------------------------------------------------------------


class FrameField:
    """The shell field of one frame, evaluated exactly through a TriangleGrid (cells of max(5 w,
    1 mm), radius 4 w): exact closest points within w give the field, exact distances within 4 w
    the last steps of the dense path's sphere tracing. A second, coarser grid (cells of two, radius
    2.5) bounds the distance for the steps before (built on first use)."""

    def __init__(
        self,
        head: HeadField,
        vertices: np.ndarray,
        cell: float | None = None,
        faces: np.ndarray | None = None,
        executor=None,
    ):
        """faces (K,) optional: only these faces (the rest never come within w of the rays asked).
        executor optional: builds the bounding grid on it meanwhile."""
        self.head = head
        v = np.asarray(vertices, np.float64)
        if v.ndim != 2 or v.shape[1] != 3 or not np.isfinite(v).all():
            raise ValueError("frame vertices must be finite (N, 3)")
        self.vertices = v
        self.face_ids = np.arange(len(head.faces)) if faces is None else np.asarray(faces, np.int64)
        self.tri = v[head.faces[self.face_ids]]  # (F, 3, 3)
        w = head.width
        self.box_min = v.min(0) - 2.0 * w
        self.box_max = v.max(0) + 2.0 * w
        self.cell = float(cell or max(5.0 * w, 0.001))
        self._bounds = None
        self._lock = threading.Lock()
        pending = executor.submit(self.bounds) if executor is not None else None
        self.grid = TriangleGrid(self.tri, self.box_min, self.box_max, self.cell, 4.0 * w)
        if pending is not None:
            pending.result()

    def bounds(self) -> TriangleGrid:
        """The coarser grid that bounds distances far from the mesh."""
        with self._lock:
            if self._bounds is None:
                cell = max(2.0 * self.cell, 0.002)
                self._bounds = TriangleGrid(self.tri, self.box_min, self.box_max, cell, 1.25 * cell)
                self._bounds.lower_bound(self.box_min[None])  # its Chebyshev distances, once
            return self._bounds

    def closest(self, points: np.ndarray):
        """Distance (n,) to the mesh where under w (inf elsewhere), closest face (n,), barycentrics."""
        dist, face, bary = self.grid.closest(points, self.head.width)
        return dist, self.face_ids[face], bary

    def __call__(self, points: np.ndarray):
        """(sigma (n,), colour (n, 3)) at points (n, 3)."""
        dist, face, bary = self.grid.closest(points, self.head.width)
        sigma = shell_density(dist, self.head.width, self.head.optical_depth)
        colour = np.zeros((len(points), 3))
        hit = np.isfinite(dist)
        if hit.any():
            colour[hit] = self.head.colour_at(self.face_ids[face[hit]], bary[hit])
        return sigma, colour

    def proposal(self, o, d, near, far, t, w, entry=None):
        """Where the dense path draws its fine samples (volume.render's proposal). Coarse samples
        fall between the two faces of a shell thinner than a bin, so each ray is sphere-traced to the
        shell's entry on a conservative distance bound (Hart 1996); the fine samples then span the
        shell there, 2.2 w / cos long for a ray at cos to the face. Rays that meet no shell keep the
        coarse bins and weights."""
        bin_edges, pdf = volume.edges(t, near, far), w.copy()
        entry = self.trace(o, d, near, far) if entry is None else entry
        found = np.flatnonzero(np.isfinite(entry))
        if len(found):
            p = o[found] + entry[found, None] * d[found]
            _dist, face, _bary = self.closest(p)
            n = face_normals_of(self.vertices[self.head.faces[face]])
            cos = np.abs(_dot(d[found], n)).clip(0.05, 1.0)
            lo = np.maximum(entry[found] - 2.5 * self.head.width, near[found])
            hi = np.minimum(entry[found] + 2.2 * self.head.width / cos, far[found])
            u = np.linspace(0.0, 1.0, t.shape[1] + 1)
            bin_edges[found] = lo[:, None] + (hi - lo)[:, None] * u
            pdf[found] = 1.0
        return bin_edges, pdf

    def skip_to_candidate(self, o, d, near, far, coarse: int) -> np.ndarray:
        """Where to start tracing each ray (R,): the start of the first of its `coarse` equal bins
        whose centre's distance bound is within the bin's half-length plus w (no shell lies before),
        or far when none is."""
        t = volume.stratified(near, far, coarse)
        half = ((far - near) / (2 * coarse))[:, None]
        lb = (
            self.bounds()
            .cell_bound((o[:, None, :] + d[:, None, :] * t[..., None]).reshape(-1, 3))
            .reshape(t.shape)
        )
        maybe = lb <= half + self.head.width
        first = maybe.argmax(1)
        return np.where(maybe.any(1), t[np.arange(len(t)), first] - half[:, 0], far)

    def trace(self, o, d, near, far, max_steps: int = 400) -> np.ndarray:
        """Distance along each ray (R,) to its first point within w of the mesh, nan where none
        in [near, far]. Steps by the distance to the mesh less w (so no shell is stepped into): the
        cheap bound far from it, the exact distance within 4 w; at least 2 w, which cannot carry a
        ray from outside a (locally flat) shell past its far side: the entry found is at most 2 w
        past the true one."""
        w = self.head.width
        bounds = self.bounds()
        t = np.asarray(near, np.float64).copy()
        entry = np.full(len(t), np.nan)
        active = np.flatnonzero(np.asarray(far) > t)
        for _ in range(max_steps):
            if not len(active):
                break
            p = o[active] + t[active, None] * d[active]
            dist = bounds.lower_bound(p)
            close = np.flatnonzero(dist <= 4.0 * w)
            inside = np.zeros(len(active), bool)
            if len(close):
                exact = self.grid.closest(p[close])[0]  # inf: farther than 4 w
                dist[close] = np.where(np.isfinite(exact), exact, np.maximum(dist[close], 4.0 * w))
                inside[close] = exact <= w
            entry[active[inside]] = t[active[inside]]
            t[active] += np.maximum(dist - w, 2.0 * w)
            active = active[~inside & (t[active] <= far[active])]
            if len(active) < self.MARCH_BELOW:
                break
        return self._march(o, d, t, far, entry, active)

    MARCH_BELOW = 512  # rays left: march them in blocks rather than one sphere step per call
    MARCH_BLOCK = 32  # points per ray per block, 2 w apart

    def _march(self, o, d, t, far, entry, active, max_blocks: int = 2000):
        """Finish the rays sphere tracing leaves (those running alongside a surface, where its
        steps shrink to 2 w): a block of points 2 w apart per call, or one sphere step where the
        distance bound allows more."""
        w = self.head.width
        k = np.arange(self.MARCH_BLOCK) * 2.0 * w
        for _ in range(max_blocks):
            if not len(active):
                break
            lb = self.bounds().lower_bound(o[active] + t[active, None] * d[active])
            leap = lb - w > k[-1] + 2.0 * w
            jump = active[leap]
            t[jump] += lb[leap] - w
            walk = active[~leap]
            if len(walk):
                ts = t[walk, None] + k[None, :]
                pts = o[walk, None, :] + ts[..., None] * d[walk, None, :]
                inside = np.isfinite(self.grid.closest(pts.reshape(-1, 3), w)[0]).reshape(ts.shape)
                inside &= ts <= far[walk, None]
                got = inside.any(1)
                entry[walk[got]] = ts[got, inside[got].argmax(1)]
                t[walk] += k[-1] + 2.0 * w
                walk = walk[~got]
            active = np.concatenate([jump, walk])
            active = active[t[active] <= far[active]]
        return entry


def shell_density(distance: np.ndarray, width: float, optical_depth: float) -> np.ndarray:
    """(tau / w) max(0, 1 - d / w): a tent of half-width w whose integral across it is tau."""
    d = np.asarray(distance, np.float64)
    return (optical_depth / width) * np.clip(1.0 - d / width, 0.0, None)


# --- rendering -----------------------------------------------------------------------------------


def _workers(workers):
    return max(1, min(workers or os.cpu_count() or 1, 8))


def _dense_rays(field: FrameField, o, d, coarse, fine, workers, chunk=2048, progress=None, cancelled=None):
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
    colour, alpha, depth = _dense_rays(
        field, o, d, coarse, fine, workers, progress=progress, cancelled=cancelled
    )
    return colour.reshape(height, width, 3), alpha.reshape(height, width), depth.reshape(height, width)


GRAZING_COS = 0.15  # rays this oblique to the hit face take the dense path
STEP_TOLERANCE = 0.001  # metres: a neighbour further than this from the hit face's plane is a step


@dataclass
class _Pixels:
    """What rasterizing a frame tells each pixel (flattened, row-major)."""

    face: np.ndarray  # (P,) int, -1 where the ray meets no triangle
    o: np.ndarray  # (P, 3) ray origins
    d: np.ndarray  # (P, 3) unit ray directions
    t_hit: np.ndarray  # (P,) distance to the hit face's plane (inf where none)
    cos: np.ndarray  # (P,) |cos| between the ray and that face's normal
    normal: np.ndarray  # (P, 3) the hit face's unit normal
    plane: np.ndarray  # (H, W) bool: the plane model holds
    dense: np.ndarray  # (H, W) bool: take the dense path
    vp: np.ndarray  # (N, 2) projected vertices
    vz: np.ndarray  # (N,) their depths


def _classify(head: HeadField, v: np.ndarray, K, camera_to_world, width: int, height: int) -> _Pixels:
    from .. import cameras as cam_math
    from .. import raster

    vp, vz = cam_math.project(v, K, camera_to_world)
    face = raster.rasterize(vp, head.faces, height, width, depth=vz)[0]
    o, d = volume.camera_rays(K, camera_to_world, width, height)
    hit = (face >= 0).ravel()
    f = face.ravel()[hit]
    n = face_normals(v, head.faces)[f]
    a = v[head.faces[f, 0]]
    dn = _dot(d[hit], n)
    t_hit = np.full(height * width, np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_hit[hit] = _dot(a - o[hit], n) / dn  # the exact ray-plane crossing
    cos = np.zeros(height * width)
    cos[hit] = np.abs(dn)

    # pixels the plane model may get wrong: grazing, next to a miss, or next to a step in depth
    doubt = (~hit) | (cos < GRAZING_COS) | ~np.isfinite(t_hit)
    normal = np.zeros((height * width, 3))
    normal[hit] = n
    point = o + np.where(np.isfinite(t_hit), t_hit, 0.0)[:, None] * d
    img = lambda x: x.reshape(height, width, *x.shape[1:])  # noqa: E731
    H_, P_, N_, T_, D_, O_ = img(hit), img(point), img(normal), img(t_hit), img(d), img(o)
    step = np.zeros((height, width), bool)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            if dx == dy == 0:
                continue
            ys = slice(max(dy, 0), height + min(dy, 0))
            yd = slice(max(-dy, 0), height + min(-dy, 0))
            xs = slice(max(dx, 0), width + min(dx, 0))
            xd = slice(max(-dx, 0), width + min(-dx, 0))
            # neighbour (ys, xs) seen from pixel (yd, xd): where its ray meets this pixel's plane
            nb_d, nb_o, nb_t, nb_h = D_[ys, xs], O_[ys, xs], T_[ys, xs], H_[ys, xs]
            nrm, pt = N_[yd, xd], P_[yd, xd]
            with np.errstate(divide="ignore", invalid="ignore"):
                pred = np.einsum("hwc,hwc->hw", pt - nb_o, nrm) / np.einsum("hwc,hwc->hw", nb_d, nrm)
            bad = ~nb_h | ~(
                np.abs(nb_t - pred) <= STEP_TOLERANCE / np.maximum(cos.reshape(height, width)[yd, xd], 1e-3)
            )
            step[yd, xd] |= bad & H_[yd, xd]
    doubt_img = doubt.reshape(height, width) | step
    import cv2

    kernel = np.ones((3, 3), np.uint8)
    near_hit = cv2.dilate(H_.astype(np.uint8), kernel) > 0
    # a surface within w (under a pixel) of a ray shows in that pixel's or a neighbour's rasterization
    dense = (doubt_img & H_) | (near_hit & ~H_)
    plane = H_ & ~dense
    return _Pixels(face.ravel(), o, d, t_hit, cos, normal, plane, dense, vp, vz)


def render_view_fast(
    head: HeadField,
    vertices: np.ndarray,
    K: np.ndarray,
    camera_to_world: np.ndarray,
    width: int,
    height: int,
    coarse: int = 64,
    fine: int = 64,
    workers: int | None = None,
    field: FrameField | None = None,
    progress=None,
    cancelled=None,
):
    """The field of render_view with empty space skipped; returns colour (H, W, 3), alpha, depth and
    agrees with render_view (see the module's docstring for how). progress(f in [0, 1]) is called on
    the calling thread; when cancelled() turns true the doubtful pixels left are left empty."""
    report = progress or (lambda f: None)
    v = np.asarray(vertices, np.float64)
    px = _classify(head, v, K, camera_to_world, width, height)
    face, o, d, t_hit, cos, normal, plane, dense, vp, vz = (
        px.face,
        px.o,
        px.d,
        px.t_hit,
        px.cos,
        px.normal,
        px.plane,
        px.dense,
        px.vp,
        px.vz,
    )
    colour = np.zeros((height * width, 3))
    alpha = np.zeros(height * width)
    depth = np.zeros(height * width)
    band = np.flatnonzero(dense.ravel())
    with ThreadPoolExecutor(2) as pool:
        if len(band) and field is None:
            # only faces that come near these pixels: a point within w of a ray projects within
            # f w / z of its pixel; a pixel more is kept
            margin = 1.0 + K[0, 0] * head.width / max(float(vz.min()), 1e-3)
            near_faces = _faces_near(vp, head.faces, dense, margin)
            building = pool.submit(FrameField, head, v, None, near_faces, pool)  # meanwhile, the planes
        pick = np.flatnonzero(plane.ravel())
        if len(pick):
            al, de, bary = _plane_shell(
                head, v, face[pick], o[pick], d[pick], t_hit[pick], cos[pick], normal[pick], coarse, fine
            )
            colour[pick], alpha[pick], depth[pick] = al[:, None] * head.colour_at(face[pick], bary), al, de
        if len(band) and field is None:
            field = building.result()
    if len(band):
        report(0.3)
        c, al, de = _dense_rays(
            field,
            o[band],
            d[band],
            coarse,
            fine,
            workers,
            progress=lambda f: report(0.3 + 0.7 * f),
            cancelled=cancelled,
        )
        colour[band], alpha[band], depth[band] = c, al, de
    return colour.reshape(height, width, 3), alpha.reshape(height, width), depth.reshape(height, width)


def surface_pixels(
    head: HeadField,
    vertices: np.ndarray,
    K: np.ndarray,
    camera_to_world: np.ndarray,
    width: int,
    height: int,
    coarse: int = 64,
    fine: int = 64,
    doubtful: bool = False,
):
    """The pixels the fast path renders on the plane model (away from silhouettes and steps), where
    the core's colour is alpha * T_E at one surface point: pixel indices (n,) (row-major), face (n,),
    barycentric coordinates (n, 3) and alpha (n,). Linear in T_E: what fitting it needs.
    doubtful: also the pixels whose ray meets a face but take the dense path (grazing, steps), with
    the plane model's approximation of their colour."""
    v = np.asarray(vertices, np.float64)
    px = _classify(head, v, K, camera_to_world, width, height)
    usable = px.plane.ravel() | (
        (px.face >= 0) & np.isfinite(px.t_hit) & (px.cos > 0.02) if doubtful else False
    )
    pick = np.flatnonzero(usable)
    alpha, _depth, bary = _plane_shell(
        head,
        v,
        px.face[pick],
        px.o[pick],
        px.d[pick],
        px.t_hit[pick],
        px.cos[pick],
        px.normal[pick],
        coarse,
        fine,
    )
    return pick, px.face[pick], bary, alpha


def _faces_near(points2d: np.ndarray, faces: np.ndarray, mask: np.ndarray, margin: float) -> np.ndarray:
    """Faces whose projected box, grown by `margin` pixels, covers a pixel of mask (H, W)."""
    h, w = mask.shape
    tri = points2d[faces]
    x0 = np.clip(np.floor(tri[..., 0].min(1) - margin), 0, w).astype(np.int64)
    x1 = np.clip(np.ceil(tri[..., 0].max(1) + margin) + 1, 0, w).astype(np.int64)
    y0 = np.clip(np.floor(tri[..., 1].min(1) - margin), 0, h).astype(np.int64)
    y1 = np.clip(np.ceil(tri[..., 1].max(1) + margin) + 1, 0, h).astype(np.int64)
    s = np.zeros((h + 1, w + 1), np.int64)
    s[1:, 1:] = mask.astype(np.int64).cumsum(0).cumsum(1)
    covered = s[y1, x1] - s[y0, x1] - s[y1, x0] + s[y0, x0]
    return np.flatnonzero(covered > 0)


def _plane_shell(head: HeadField, v, f, o, d, t_hit, cos, n, coarse, fine):
    """Rays (R,) crossing face f (R,) of the frame at t_hit, at |cos| to its normal n: 64 + 64 samples
    across the shell of that face's plane, where the distance to the mesh is |t - t_hit| cos.
    Returns alpha (R,), depth (R,) and the barycentric coordinates (R, 3) on f whose colour is theirs.

    In units of w / cos from the crossing, the samples, densities and weights depend on the ray only
    through cos, so the 64 + 64-sample integral is computed once for a table of angles and each ray
    reads its alpha and depth from the table."""
    table_cos, table_alpha, table_depth = _shell_table(head.width, head.optical_depth, coarse, fine)
    c = np.clip(cos, table_cos[0], 1.0)
    alpha = np.interp(c, table_cos, table_alpha)
    depth = t_hit + np.interp(c, table_cos, table_depth) * head.width / c
    # the closest point of a sample is its projection on the face's plane: linear in t, so the
    # colour of the weighted mean sample (texture locally linear at the shell's scale)
    x = o + depth[:, None] * d
    x -= _dot(x - v[head.faces[f, 0]], n)[:, None] * n
    tri = v[head.faces[f]]
    return alpha, depth, barycentric(x, tri[:, 0], tri[:, 1], tri[:, 2])


@functools.lru_cache(maxsize=8)
def _shell_table(width: float, optical_depth: float, coarse: int, fine: int):
    """A table of angles |cos| (K,) from just under GRAZING_COS to 1, and for each the alpha and
    mean depth (in units of w / cos past the crossing) of the 64 + 64-sample render of the plane
    shell. Computed once per shell and sample counts (read-only arrays)."""
    cos = np.linspace(GRAZING_COS * 0.9, 1.0, 256)
    half = 1.5 * width / cos
    near, far = -half, half
    t = volume.stratified(near, far, coarse)
    sigma = shell_density(np.abs(t) * cos[:, None], width, optical_depth)
    w = volume.weights(sigma, volume.deltas(t, near, far))
    if fine > 0:
        t2 = volume.importance(volume.edges(t, near, far), w, fine)
        t = np.sort(np.concatenate([t, t2], axis=1), axis=1)
        sigma = shell_density(np.abs(t) * cos[:, None], width, optical_depth)
        w = volume.weights(sigma, volume.deltas(t, near, far))
    alpha = w.sum(1)
    depth = (w * t).sum(1) / np.maximum(alpha, 1e-30)
    out = (cos, alpha, depth * cos / width)
    for a in out:
        a.setflags(write=False)
    return out


# --- file format ---------------------------------------------------------------------------------

FORMAT = "headtake.field"
FORMAT_VERSION = 2
_KEYS = ("faces", "face_uvs", "texture")
_WARP_KEYS = ("warp_controls", "warp_displacements", "warp_radii", "head_rotations", "head_translations")


def save(field: HeadField, path) -> None:
    """Write a field as .npz (written atomically): format, format_version, width (metres),
    optical_depth and the arrays faces (F, 3) int32, face_uvs (F, 3, 2) float32, texture (S, S, 3)
    float32; optionally box (2, 3) and the per-frame warp: warp_controls, warp_displacements
    (T, K, 3), warp_radii (T, K), head_rotations (T, 3, 3), head_translations (T, 3) float32,
    warp_mode ("LOCAL" or "NEP"), warp_background."""
    from pathlib import Path

    path = Path(path)
    tmp = path.with_name(path.name + ".partial.npz")
    extra = {}
    if field.box is not None:
        extra["box"] = np.asarray(field.box, np.float64)
    if field.warp is not None:
        w = field.warp
        extra.update(
            warp_controls=w.controls,
            warp_displacements=w.displacements,
            warp_radii=w.radii,
            head_rotations=w.rotations,
            head_translations=w.translations,
            warp_mode=np.array(w.mode),
            warp_background=np.array(w.background),
        )
    np.savez_compressed(
        tmp,
        format=np.array(FORMAT),
        format_version=np.array(FORMAT_VERSION),
        width=np.array(field.width),
        optical_depth=np.array(field.optical_depth),
        faces=np.asarray(field.faces, np.int32),
        face_uvs=np.asarray(field.face_uvs, np.float32),
        texture=np.asarray(field.texture, np.float32),
        **extra,
    )
    os.replace(tmp, path)


def load(path) -> HeadField:
    """Read a field written by save(); errors name the file."""
    from pathlib import Path

    from ..errors import TakeError
    from ..warp import MODES

    path = Path(path)
    try:
        data = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError) as exc:
        raise TakeError(f"not a readable field file: {exc}", path) from None
    with data:
        missing = [
            k for k in ("format", "format_version", "width", "optical_depth", *_KEYS) if k not in data.files
        ]
        if missing:
            raise TakeError(f"missing {', '.join(missing)}", path)
        try:
            if str(data["format"]) != FORMAT or int(data["format_version"]) != FORMAT_VERSION:
                raise TakeError(f"not a {FORMAT} version {FORMAT_VERSION} file", path)
            arrays = {k: data[k] for k in _KEYS}
            width, tau = float(data["width"]), float(data["optical_depth"])
            box = data["box"].astype(np.float64) if "box" in data.files else None
            present = [k for k in _WARP_KEYS if k in data.files]
            if present and len(present) != len(_WARP_KEYS):
                raise TakeError(
                    f"an incomplete warp: {', '.join(sorted(set(_WARP_KEYS) - set(present)))} missing", path
                )
            warp = None
            if present:
                warp_arrays = {k: data[k].astype(np.float32) for k in _WARP_KEYS}
                mode = str(data["warp_mode"]) if "warp_mode" in data.files else "LOCAL"
                background = float(data["warp_background"]) if "warp_background" in data.files else 0.1
        except TakeError:
            raise
        except (ValueError, TypeError) as exc:  # object arrays (pickles) and the like
            raise TakeError(f"unreadable arrays: {exc}", path) from None
    faces, uvs, tex = arrays["faces"], arrays["face_uvs"], arrays["texture"]
    if (
        faces.ndim != 2
        or faces.shape[1] != 3
        or uvs.shape != (len(faces), 3, 2)
        or tex.ndim != 3
        or tex.shape[2] != 3
        or faces.dtype.kind not in "iu"
        or (faces.size and faces.min() < 0)
    ):
        raise TakeError("array shapes disagree", path)
    if not (width > 0 and np.isfinite(width)) or not (tau > 0 and np.isfinite(tau)):
        raise TakeError(f"width {width} and optical depth {tau} must be > 0", path)
    if not (np.isfinite(uvs).all() and np.isfinite(tex).all()):
        raise TakeError("UVs and texture must be finite", path)
    if box is not None and (box.shape != (2, 3) or not np.isfinite(box).all() or (box[1] < box[0]).any()):
        raise TakeError("box must be finite (2, 3), min then max", path)
    if present:
        c, dsp, r = warp_arrays["warp_controls"], warp_arrays["warp_displacements"], warp_arrays["warp_radii"]
        rot, tr = warp_arrays["head_rotations"], warp_arrays["head_translations"]
        t = len(c)
        if (
            c.ndim != 3
            or c.shape[2] != 3
            or dsp.shape != c.shape
            or r.shape[:2] != c.shape[:2]
            or rot.shape != (t, 3, 3)
            or tr.shape != (t, 3)
        ):
            raise TakeError("warp array shapes disagree", path)
        if not all(np.isfinite(a).all() for a in warp_arrays.values()):
            bad = next(k for k, a in warp_arrays.items() if not np.isfinite(a).all())
            raise TakeError(
                f"{bad} is not finite", path, frame=int(np.argwhere(~np.isfinite(warp_arrays[bad]))[0][0])
            )
        if (r <= 0).any():
            raise TakeError("warp radii must be > 0", path, frame=int(np.argwhere(r <= 0)[0][0]))
        if mode not in MODES or not (background > 0 and np.isfinite(background)):
            raise TakeError(f"warp mode {mode!r} / background {background} invalid", path)
        warp = FrameWarp(
            controls=c,
            displacements=dsp,
            radii=r,
            rotations=rot,
            translations=tr,
            mode=mode,
            background=background,
        )
    return HeadField(
        faces=faces.astype(np.int64),
        face_uvs=uvs.astype(np.float32),
        texture=tex.astype(np.float32),
        width=width,
        optical_depth=tau,
        warp=warp,
        box=box,
    )
