"""One UV layout for a whole take: xatlas unwrap of a rest frame, its quality, and a UV checker.

A take has one topology, so per-corner UVs made on one frame are the UVs of every frame: the unwrap
runs once, on the rest frame, and the result is shared by construction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import raster


@dataclass
class UnwrapOptions:
    resolution: int = 1024  # atlas size in texels the packing aims at
    padding: int = 4  # texels between charts
    max_iterations: int = 1  # chart growing passes (xatlas ChartOptions.max_iterations)
    normal_deviation_weight: float = 2.0
    roundness_weight: float = 0.01
    straightness_weight: float = 6.0
    max_cost: float = 2.0  # higher: fewer, larger, more distorted charts
    rotate_charts: bool = True


def unwrap(vertices: np.ndarray, faces: np.ndarray, options: UnwrapOptions | None = None):
    """Per-corner UVs (F, 3, 2) float32 in [0, 1] for triangles `faces` over `vertices` (N, 3).

    Returns (uvs, info) with info = {"charts", "utilization", "width", "height"} from xatlas.
    """
    import xatlas

    o = options or UnwrapOptions()
    atlas = xatlas.Atlas()
    atlas.add_mesh(np.ascontiguousarray(vertices, np.float32), np.ascontiguousarray(faces, np.uint32))
    chart = xatlas.ChartOptions()
    chart.max_iterations = o.max_iterations
    chart.normal_deviation_weight = o.normal_deviation_weight
    chart.roundness_weight = o.roundness_weight
    chart.straightness_weight = o.straightness_weight
    chart.max_cost = o.max_cost
    pack = xatlas.PackOptions()
    pack.resolution = o.resolution
    pack.padding = o.padding
    pack.rotate_charts = o.rotate_charts
    pack.bilinear = True
    atlas.generate(chart, pack)
    vmapping, indices, uv = atlas[0]
    if not np.array_equal(vmapping[indices], faces):
        raise RuntimeError("xatlas changed the face order; per-corner UVs would not match the take")
    uvs = uv[indices].astype(np.float32)
    info = {
        "charts": int(atlas.chart_count),
        "utilization": float(atlas.utilization),
        "width": int(atlas.width),
        "height": int(atlas.height),
    }
    return uvs, info


# ----------------------------------------------------------------------------- quality


def _tangent_gradients(vertices, faces, uvs):
    """Surface gradients of u and v on each triangle, (F, 3) each, and the 3D and UV areas (F,)."""
    p = np.asarray(vertices, np.float64)[faces]  # (F, 3, 3)
    t = np.asarray(uvs, np.float64)  # (F, 3, 2)
    e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    n = np.cross(e1, e2)
    area2 = np.linalg.norm(n, axis=1)
    n_hat = n / np.maximum(area2, 1e-30)[:, None]
    du1, du2 = t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]
    # grad f = ((f1 - f0) (e2 x n) + (f2 - f0) (n x e1)) / |n|^2, with n = e1 x e2
    a = np.cross(e2, n_hat) / np.maximum(area2, 1e-30)[:, None]
    b = np.cross(n_hat, e1) / np.maximum(area2, 1e-30)[:, None]
    grad_u = du1[:, 0:1] * a + du2[:, 0:1] * b
    grad_v = du1[:, 1:2] * a + du2[:, 1:2] * b
    uv_area2 = du1[:, 0] * du2[:, 1] - du1[:, 1] * du2[:, 0]
    return grad_u, grad_v, area2 / 2, uv_area2 / 2


def uv_quality(vertices: np.ndarray, faces: np.ndarray, uvs: np.ndarray, resolution: int = 1024) -> dict:
    """Distortion and use of a UV layout.

    Per face (arrays of (F,)): `angle` = |grad u . grad v| / (|grad u| |grad v|) (NeP's "Angle":
    0 when u and v meet at right angles on the surface), `area` = log2 of UV area share over 3D area
    share (0 = fair). Summary: area-weighted means, the share of the texture covered by charts
    (`texel_use`), overlapping texels and flipped faces.
    """
    gu, gv, area3d, area_uv = _tangent_gradients(vertices, faces, uvs)
    nu, nv = np.linalg.norm(gu, axis=1), np.linalg.norm(gv, axis=1)
    angle = np.abs(np.einsum("fi,fi->f", gu, gv)) / np.maximum(nu * nv, 1e-30)
    share3d = area3d / area3d.sum()
    share_uv = np.abs(area_uv) / max(np.abs(area_uv).sum(), 1e-30)
    area_log = np.log2(np.maximum(share_uv, 1e-30) / np.maximum(share3d, 1e-30))
    area_log = np.clip(area_log, -20, 20)
    pts = np.asarray(uvs, np.float64).reshape(-1, 2) * resolution - 0.5
    pts[:, 1] = resolution - 1 - pts[:, 1]
    tri = np.arange(len(faces) * 3).reshape(-1, 3)
    counts = raster.coverage_counts(pts, tri, resolution, resolution)
    w = share3d
    return {
        "angle": angle,
        "area": area_log,
        "angle_mean": float(w @ angle),
        "angle_p95": float(np.percentile(angle, 95)),
        "area_distortion_mean": float(w @ np.abs(area_log)),
        "texel_use": float((counts > 0).mean()),
        "overlap_texels": int((counts > 1).sum()),
        "flipped_faces": int(min((area_uv > 0).sum(), (area_uv < 0).sum())),  # the minority winding
        "faces": int(len(faces)),
    }


def distortion_colours(angle: np.ndarray, area: np.ndarray) -> np.ndarray:
    """Per-face RGBA (F, 4) float: green fair, red angle distortion, blue stretched area."""
    a = np.clip(angle / 0.5, 0, 1)
    s = np.clip(np.abs(area) / 2.0, 0, 1)
    rgba = np.empty((len(angle), 4), np.float32)
    rgba[:, 0] = a
    rgba[:, 1] = (1 - a) * (1 - s) * 0.8 + 0.1
    rgba[:, 2] = s
    rgba[:, 3] = 1.0
    return rgba


def checker_texture(size: int = 1024, squares: int = 16) -> np.ndarray:
    """A UV checker (size, size, 3) uint8 sRGB: alternating squares tinted by their row and column,
    with a dot in each square's corner so orientation and correspondence read at a glance."""
    y, x = np.mgrid[0:size, 0:size] + 0.5
    cell = size / squares
    cx, cy = (x // cell).astype(int), (y // cell).astype(int)
    hue_u, hue_v = cx / (squares - 1), cy / (squares - 1)
    base = np.stack([0.25 + 0.7 * hue_u, 0.3 + 0.4 * (1 - hue_v), 0.25 + 0.7 * hue_v], -1)
    dark = ((cx + cy) % 2 == 0)[..., None]
    img = np.where(dark, base * 0.35, base)
    fx, fy = (x % cell) / cell, (y % cell) / cell
    dot = ((fx - 0.2) ** 2 + (fy - 0.2) ** 2) < 0.08**2
    img = np.where(dot[..., None], np.array([1.0, 1.0, 1.0]), img)
    line = (np.minimum(fx, 1 - fx) < 0.015) | (np.minimum(fy, 1 - fy) < 0.015)
    img = np.where(line[..., None], np.array([0.05, 0.05, 0.05]), img)
    return (np.clip(img, 0, 1) * 255 + 0.5).astype(np.uint8)
