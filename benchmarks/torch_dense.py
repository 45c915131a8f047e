"""The dense reference of core/field/render_dense.py written with torch on the CPU, for benchmarks/radiance.py.

Not part of the extension (torch is never one of its dependencies). Same algorithm, step for step:
the frame's triangle grids (built once by the NumPy core and shared, as tensors), sphere tracing to
the shell's entry (the last rays marched in blocks), 64 stratified samples over the box, 64 samples across the shell found (or from
the coarse weights), exact closest points for every sample, compositing.
"""

from __future__ import annotations

import numpy as np
import torch


class TorchGrid:
    def __init__(self, grid):
        t = lambda a, dt=torch.float64: torch.as_tensor(np.ascontiguousarray(a), dtype=dt)  # noqa: E731
        self.tri, self.normal = t(grid.tri), t(grid.normal)
        self.box_min, self.cell, self.radius = t(grid.box_min), float(grid.cell), float(grid.radius)
        self.dims = torch.as_tensor(grid.dims, dtype=torch.int64)
        self.cell_start = t(grid.cell_start, torch.int64)
        self.cell_tris = t(grid.cell_tris, torch.int64)
        grid.lower_bound(grid.box_min[None])
        self.cheb = t(grid._chebyshev.astype(np.int64), torch.int64)
        self.block = grid.BLOCK
        self.tri_lo, self.tri_hi = self.tri.min(1).values, self.tri.max(1).values

    def cells(self, p):
        ijk = torch.floor((p - self.box_min) / self.cell).long()
        inside = ((ijk >= 0) & (ijk < self.dims)).all(1)
        ijk = torch.minimum(torch.clamp(ijk, min=0), self.dims - 1)
        cid = (ijk[:, 2] * self.dims[1] + ijk[:, 1]) * self.dims[0] + ijk[:, 0]
        return torch.where(inside, cid, torch.full_like(cid, -1))

    def _pairs(self, p):
        cid = self.cells(p)
        idx = torch.nonzero(cid >= 0).flatten()
        start, stop = self.cell_start[cid[idx]], self.cell_start[cid[idx] + 1]
        some = stop > start
        idx, start, stop = idx[some], start[some], stop[some]
        count = stop - start
        first = torch.cumsum(count, 0) - count
        pair_point = torch.repeat_interleave(torch.arange(len(idx)), count)
        pair_tri = self.cell_tris[
            torch.repeat_interleave(start - first, count) + torch.arange(int(count.sum()))
        ]
        return cid, idx, pair_point, pair_tri

    def closest(self, p, limit):
        n = len(p)
        dist = torch.full((n,), float("inf"), dtype=torch.float64)
        face = torch.zeros(n, dtype=torch.int64)
        bary = torch.zeros((n, 3), dtype=torch.float64)
        _cid, idx, pp, pt = self._pairs(p)
        if not len(idx):
            return dist, face, bary
        q = p[idx][pp]
        plane = torch.abs(((q - self.tri[pt, 0]) * self.normal[pt]).sum(1)) <= limit
        d2 = torch.full((len(q),), float("inf"), dtype=torch.float64)
        bc = torch.zeros((len(q), 3), dtype=torch.float64)
        tri = self.tri[pt[plane]]
        bc[plane] = closest_on_triangles(q[plane], tri[:, 0], tri[:, 1], tri[:, 2])
        d2[plane] = ((torch.einsum("nk,nkc->nc", bc[plane], tri) - q[plane]) ** 2).sum(1)
        best = torch.full((len(idx),), float("inf"), dtype=torch.float64).scatter_reduce(0, pp, d2, "amin")
        at_min = torch.nonzero(d2 == best[pp]).flatten()
        owner = pp[at_min]
        keep = torch.ones(len(owner), dtype=torch.bool)
        keep[1:] = owner[1:] != owner[:-1]
        chosen = at_min[keep]
        near = best <= limit**2
        sel = idx[near]
        dist[sel] = torch.sqrt(best[near])
        face[sel] = pt[chosen[near]]
        bary[sel] = bc[chosen[near]]
        return dist, face, bary

    def lower_bound(self, p, pairs=True):
        cid = self.cells(p)
        ijk = torch.floor((p - self.box_min) / (self.cell * self.block)).long()
        shape = torch.as_tensor(self.cheb.shape[::-1])
        ijk = torch.minimum(torch.clamp(ijk, min=0), shape - 1)
        c = self.cheb[ijk[:, 2], ijk[:, 1], ijk[:, 0]].double()
        away = torch.clamp(self.block * (c - 1.0) + 1.0, min=0.0)
        bound = self.radius + torch.clamp(away - 1.0, min=0.0) * self.cell
        outside = cid < 0
        if outside.any():
            box_max = self.box_min + self.dims * self.cell
            bound[outside] = torch.maximum(self.box_min - p[outside], p[outside] - box_max).max(1).values
        _cid, idx, pp, pt = self._pairs(p)
        if not pairs:
            bound[idx] = 0.0
        elif len(idx):
            q = p[idx][pp]
            plane = torch.abs(((q - self.tri[pt, 0]) * self.normal[pt]).sum(1))
            box = torch.clamp(torch.maximum(self.tri_lo[pt] - q, q - self.tri_hi[pt]), min=0.0)
            lb = torch.maximum(plane, torch.sqrt((box**2).sum(1)))
            seg = torch.full((len(idx),), float("inf"), dtype=torch.float64).scatter_reduce(0, pp, lb, "amin")
            bound[idx] = torch.clamp(seg, max=self.radius)
        return bound


def closest_on_triangles(p, a, b, c):
    dot = lambda x, y: (x * y).sum(1)  # noqa: E731
    ab, ac = b - a, c - a
    d1, d2 = dot(ab, p - a), dot(ac, p - a)
    d3, d4 = dot(ab, p - b), dot(ac, p - b)
    d5, d6 = dot(ab, p - c), dot(ac, p - c)
    vc, vb, va = d1 * d4 - d3 * d2, d5 * d2 - d1 * d6, d3 * d6 - d5 * d4
    s_ab, s_ac = d1 / (d1 - d3), d2 / (d2 - d6)
    s_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
    den = va + vb + vc
    v, w = vb / den, vc / den
    zero, one = torch.zeros_like(d1), torch.ones_like(d1)
    cases = [
        ((va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0), 1 - s_bc, s_bc),
        ((vb <= 0) & (d2 >= 0) & (d6 <= 0), zero, s_ac),
        ((d6 >= 0) & (d5 <= d6), zero, one),
        ((vc <= 0) & (d1 >= 0) & (d3 <= 0), s_ab, zero),
        ((d3 >= 0) & (d4 <= d3), one, zero),
        ((d1 <= 0) & (d2 <= 0), zero, zero),
    ]
    for cond, cv, cw in cases:  # lowest priority first, as np.select reversed
        v, w = torch.where(cond, cv, v), torch.where(cond, cw, w)
    bad = ~(torch.isfinite(v) & torch.isfinite(w))
    v, w = torch.where(bad, zero, v), torch.where(bad, zero, w)
    return torch.stack([1.0 - v - w, v, w], 1)


def render(
    frame_field, origins: np.ndarray, dirs: np.ndarray, coarse: int = 64, fine: int = 64, chunk: int = 2048
):
    """Colour (R, 3), alpha (R,) of the dense reference, with torch."""
    from headtake.core.field import volume

    head = frame_field.head
    w = head.width
    tau = head.optical_depth
    grid, bounds = TorchGrid(frame_field.grid), TorchGrid(frame_field.bounds())
    face_uvs = torch.as_tensor(head.face_uvs[frame_field.face_ids], dtype=torch.float64)
    texture = torch.as_tensor(head.texture, dtype=torch.float64)
    near_np, far_np, hit = volume.ray_box(origins, dirs, frame_field.box_min, frame_field.box_max)
    far_np = np.where(hit, far_np, near_np)
    out_c, out_a = np.zeros((len(origins), 3)), np.zeros(len(origins))

    def field(p):
        dist, face, bary = grid.closest(p, w)
        sigma = (tau / w) * torch.clamp(1.0 - dist / w, min=0.0)
        colour = torch.zeros((len(p), 3), dtype=torch.float64)
        ok = torch.isfinite(dist)
        if ok.any():
            uv = torch.einsum("nk,nkc->nc", bary[ok], face_uvs[face[ok]])
            colour[ok] = bilinear(texture, uv)
        return sigma, colour

    for s in range(0, len(origins), chunk):
        o = torch.as_tensor(origins[s : s + chunk])
        d = torch.as_tensor(dirs[s : s + chunk])
        near = torch.as_tensor(near_np[s : s + chunk])
        far = torch.as_tensor(far_np[s : s + chunk])
        r = len(o)
        u = (torch.arange(coarse, dtype=torch.float64) + 0.5) / coarse
        t = near[:, None] + (far - near)[:, None] * u
        # skip to the first candidate bin, then sphere-trace
        half = ((far - near) / (2 * coarse))[:, None]
        lb = bounds.lower_bound((o[:, None] + d[:, None] * t[..., None]).reshape(-1, 3), pairs=False).reshape(
            t.shape
        )
        maybe = lb <= half + w
        first = maybe.long().argmax(1)
        tt = torch.where(maybe.any(1), t[torch.arange(r), first] - half[:, 0], far)
        entry = torch.full((r,), float("nan"), dtype=torch.float64)
        active = torch.nonzero(far > tt).flatten()
        for _ in range(400):
            if not len(active):
                break
            p = o[active] + tt[active, None] * d[active]
            dist = bounds.lower_bound(p)
            close = torch.nonzero(dist <= 4 * w).flatten()
            inside = torch.zeros(len(active), dtype=torch.bool)
            if len(close):
                exact = grid.closest(p[close], 4 * w)[0]
                dist[close] = torch.where(torch.isfinite(exact), exact, torch.clamp(dist[close], min=4 * w))
                inside[close] = exact <= w
            entry[active[inside]] = tt[active[inside]]
            tt[active] += torch.clamp(dist - w, min=2 * w)
            active = active[~inside & (tt[active] <= far[active])]
            if len(active) < frame_field.MARCH_BELOW:
                break
        k = torch.arange(frame_field.MARCH_BLOCK, dtype=torch.float64) * 2 * w
        for _ in range(2000):  # the rays left, in blocks of points 2 w apart
            if not len(active):
                break
            lb = bounds.lower_bound(o[active] + tt[active, None] * d[active])
            leap = lb - w > k[-1] + 2 * w
            jump = active[leap]
            tt[jump] += lb[leap] - w
            walk = active[~leap]
            if len(walk):
                ts = tt[walk, None] + k[None, :]
                pts = o[walk, None, :] + ts[..., None] * d[walk, None, :]
                inside = torch.isfinite(grid.closest(pts.reshape(-1, 3), w)[0]).reshape(ts.shape)
                inside &= ts <= far[walk, None]
                got = inside.any(1)
                entry[walk[got]] = ts[got, inside[got].long().argmax(1)]
                tt[walk] += k[-1] + 2 * w
                walk = walk[~got]
            active = torch.cat([jump, walk])
            active = active[tt[active] <= far[active]]
        sig, col = field((o[:, None] + d[:, None] * t[..., None]).reshape(-1, 3))
        sig, col = sig.reshape(t.shape), col.reshape(r, coarse, 3)
        edges = torch.cat([near[:, None], 0.5 * (t[:, 1:] + t[:, :-1]), far[:, None]], 1)
        wts = weights(sig, torch.diff(edges, dim=1).clamp(min=0))
        pdf = wts.clone()
        found = torch.nonzero(torch.isfinite(entry)).flatten()
        if len(found):
            pe = o[found] + entry[found, None] * d[found]
            _dist, face, _bary = grid.closest(pe, w)
            tri = grid.tri[face]
            n = torch.linalg.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
            n = n / torch.clamp(torch.linalg.norm(n, dim=1, keepdim=True), min=1e-30)
            cos = torch.abs((d[found] * n).sum(1)).clamp(0.05, 1.0)
            lo = torch.maximum(entry[found] - 2.5 * w, near[found])
            hi = torch.minimum(entry[found] + 2.2 * w / cos, far[found])
            edges[found] = lo[:, None] + (hi - lo)[:, None] * torch.linspace(
                0, 1, coarse + 1, dtype=torch.float64
            )
            pdf[found] = 1.0
        t2 = importance(edges, pdf, fine)
        t = torch.sort(torch.cat([t, t2], 1), 1).values
        sig, col = field((o[:, None] + d[:, None] * t[..., None]).reshape(-1, 3))
        sig, col = sig.reshape(t.shape), col.reshape(r, -1, 3)
        edges = torch.cat([near[:, None], 0.5 * (t[:, 1:] + t[:, :-1]), far[:, None]], 1)
        wts = weights(sig, torch.diff(edges, dim=1).clamp(min=0))
        out_c[s : s + chunk] = torch.einsum("rs,rsc->rc", wts, col).numpy()
        out_a[s : s + chunk] = wts.sum(1).numpy()
    return out_c, out_a


def weights(sigma, delta):
    tau = sigma * delta
    before = torch.cat([torch.zeros((len(tau), 1), dtype=tau.dtype), torch.cumsum(tau, 1)[:, :-1]], 1)
    return torch.exp(-before) * (1.0 - torch.exp(-tau))


def importance(edges, w, count):
    w = w + 1e-12
    cdf = torch.cumsum(w, 1)
    cdf = torch.cat([torch.zeros((len(w), 1), dtype=w.dtype), cdf / cdf[:, -1:]], 1)
    u = ((torch.arange(count, dtype=w.dtype) + 0.5) / count).expand(len(w), count).contiguous()
    idx = torch.clamp(torch.searchsorted(cdf, u, right=True) - 1, 0, w.shape[1] - 1)
    lo_c, hi_c = torch.gather(cdf, 1, idx), torch.gather(cdf, 1, idx + 1)
    lo_e, hi_e = torch.gather(edges, 1, idx), torch.gather(edges, 1, idx + 1)
    frac = torch.where(hi_c > lo_c, (u - lo_c) / torch.clamp(hi_c - lo_c, min=1e-30), torch.full_like(u, 0.5))
    return lo_e + frac * (hi_e - lo_e)


def bilinear(image, uv):
    h, w = image.shape[:2]
    x = torch.clamp(uv[:, 0] * w - 0.5, 0, w - 1)
    y = torch.clamp((1.0 - uv[:, 1]) * h - 0.5, 0, h - 1)
    x0 = torch.clamp(torch.floor(x).long(), max=w - 2)
    y0 = torch.clamp(torch.floor(y).long(), max=h - 2)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    top = image[y0, x0] * (1 - fx) + image[y0, x0 + 1] * fx
    bottom = image[y0 + 1, x0] * (1 - fx) + image[y0 + 1, x0 + 1] * fx
    return top * (1 - fy) + bottom * fy
