"""A take as a radiance field: canonical surface samples carried by every frame's mesh.

The canonical part is fixed for the whole take: M surface samples, each a face and barycentric
coordinates on the rest frame, with its UV in the shared layout, plus the explicit texture T_E.
Each frame places the same samples with that frame's vertices (the tracked mesh, or the edited one
from core/edits.py), which carries every expression exactly: an open mouth or a closed lid is where
the frame's mesh puts it. This is NeP's time-conditioned residual taken to its explicit limit.

At a point x of frame t the field is: signed distance s = (x - p) . n to the nearest sample p (with
normal n), density sigma = sigmoid(-s / width) / width, colour = T_E(uv of that sample) (eq. 7 with
the residual T_I = 0).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import radiance
from .project import bilinear, vertex_normals


@dataclass
class HeadField:
    faces: np.ndarray        # (F, 3) int
    sample_face: np.ndarray  # (M,) int32
    sample_bary: np.ndarray  # (M, 3) float32
    sample_uv: np.ndarray    # (M, 2) float32
    texture: np.ndarray      # (S, S, 3) float32, row 0 = v 1
    face_uvs: np.ndarray = None  # (F, 3, 2) float32 per-corner UVs
    width: float = 0.0015    # metres: the surface's soft thickness
    edge_reach: float = 0.002  # metres: a nearest sample further sideways than this means "past an edge"

    def frame(self, vertices: np.ndarray) -> "FrameField":
        """The field on one frame: vertices (N, 3) of that frame (tracked or edited)."""
        v = np.asarray(vertices, np.float64)
        tri = v[self.faces[self.sample_face]]                                # (M, 3, 3)
        pos = np.einsum("mk,mkc->mc", self.sample_bary, tri)
        vn = vertex_normals(v, self.faces)[self.faces[self.sample_face]]
        nor = np.einsum("mk,mkc->mc", self.sample_bary, vn)
        nor /= np.maximum(np.linalg.norm(nor, axis=1, keepdims=True), 1e-30)
        return FrameField(self, pos.astype(np.float32), nor.astype(np.float32))


FORMAT = "headtake.field"
FORMAT_VERSION = 1
_KEYS = ("faces", "sample_face", "sample_bary", "sample_uv", "face_uvs", "texture")


def save(field: HeadField, path) -> None:
    """Write a field as .npz: format, format_version, width and edge_reach (metres) and the arrays
    faces (F, 3) int32, sample_face (M,) int32, sample_bary (M, 3) float32, sample_uv (M, 2)
    float32, face_uvs (F, 3, 2) float32, texture (S, S, 3) float32. Written atomically."""
    import os
    from pathlib import Path
    path = Path(path)
    tmp = path.with_name(path.name + ".partial.npz")
    np.savez_compressed(tmp, format=np.array(FORMAT), format_version=np.array(FORMAT_VERSION),
                        width=np.array(field.width), edge_reach=np.array(field.edge_reach),
                        **{k: np.asarray(getattr(field, k)) for k in _KEYS})
    os.replace(tmp, path)


def load(path) -> HeadField:
    """Read a field written by save(); errors name the file."""
    from pathlib import Path
    from .errors import TakeError
    path = Path(path)
    try:
        data = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError) as exc:
        raise TakeError(f"not a readable field file: {exc}", path) from None
    with data:
        missing = [k for k in ("format", "format_version", "width", "edge_reach", *_KEYS) if k not in data.files]
        if missing:
            raise TakeError(f"missing {', '.join(missing)}", path)
        if str(data["format"]) != FORMAT or int(data["format_version"]) != FORMAT_VERSION:
            raise TakeError(f"not a {FORMAT} version {FORMAT_VERSION} file", path)
        try:
            arrays = {k: data[k] for k in _KEYS}
            width, edge = float(data["width"]), float(data["edge_reach"])
        except (ValueError, TypeError) as exc:  # object arrays (pickles) and the like
            raise TakeError(f"unreadable arrays: {exc}", path) from None
    m, f = len(arrays["sample_face"]), len(arrays["faces"])
    if arrays["sample_bary"].shape != (m, 3) or arrays["sample_uv"].shape != (m, 2) \
            or arrays["face_uvs"].shape != (f, 3, 2) or (m and arrays["sample_face"].max() >= f):
        raise TakeError("array shapes disagree", path)
    if not (width > 0 and np.isfinite(width)):
        raise TakeError(f"width {width} must be > 0", path)
    return HeadField(faces=arrays["faces"].astype(np.int64), sample_face=arrays["sample_face"].astype(np.int32),
                     sample_bary=arrays["sample_bary"].astype(np.float32), sample_uv=arrays["sample_uv"].astype(np.float32),
                     texture=arrays["texture"].astype(np.float32), width=width, edge_reach=edge,
                     face_uvs=arrays["face_uvs"].astype(np.float32))


def from_take(vertices0: np.ndarray, faces: np.ndarray, uvs: np.ndarray, texture: np.ndarray,
              density: float = 4.0e6, seed: int = 0, width: float = 0.0015) -> HeadField:
    """Canonical samples spread by area over the rest frame (about `density` per square metre)."""
    v = np.asarray(vertices0, np.float64)
    f = np.asarray(faces)
    area = 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    count = int(max(area.sum() * density, len(f)))
    rng = np.random.default_rng(seed)
    face = rng.choice(len(f), size=count, p=area / area.sum()).astype(np.int32)
    r1, r2 = rng.random(count), rng.random(count)
    s = np.sqrt(r1)
    bary = np.stack([1 - s, s * (1 - r2), s * r2], 1).astype(np.float32)
    uv = np.einsum("mk,mkc->mc", bary, np.asarray(uvs, np.float64)[face]).astype(np.float32)
    tex = np.asarray(texture, np.float32)
    if tex.max() > 1.5:
        tex = tex / 255.0
    return HeadField(faces=f, sample_face=face, sample_bary=bary, sample_uv=uv, texture=tex[..., :3], width=width,
                     face_uvs=np.asarray(uvs, np.float32))


class FrameField:
    """Query the field of one frame: (sigma, colour) at points, through a KD-tree of its samples."""

    def __init__(self, head: HeadField, positions: np.ndarray, normals: np.ndarray):
        import cv2
        self.head, self.positions, self.normals = head, positions, normals
        self.index = cv2.flann_Index(positions, dict(algorithm=1, trees=4))

    def nearest(self, points: np.ndarray) -> np.ndarray:
        idx, _ = self.index.knnSearch(np.ascontiguousarray(points, np.float32), 1, params=dict(checks=32))
        return idx[:, 0]

    def __call__(self, points: np.ndarray):
        k = self.nearest(points)
        offset = points - self.positions[k]
        along = np.einsum("mc,mc->m", offset, self.normals[k])
        # Beyond an open edge (lips, lids, the neck) the nearest sample lies sideways: outside.
        sideways = np.linalg.norm(offset - along[:, None] * self.normals[k], axis=1)
        sd = np.where(sideways > self.head.edge_reach, np.linalg.norm(offset, axis=1), along)
        sigma = radiance.sdf_to_density(sd, self.head.width)
        size = self.head.texture.shape[0]
        uv = self.head.sample_uv[k].astype(np.float64)
        colour = bilinear(self.head.texture, uv[:, 0] * size - 0.5, (1.0 - uv[:, 1]) * size - 0.5)
        return sigma, colour


def render_view(field: FrameField, K: np.ndarray, camera_to_world: np.ndarray, width: int, height: int,
                box_min, box_max, coarse: int = 64, fine: int = 64, rng=None):
    """Premultiplied colour (H, W, 3), alpha (H, W) and depth (H, W) of one camera."""
    o, d = radiance.camera_rays(K, camera_to_world, width, height)
    colour, alpha, depth = radiance.render(field, o, d, box_min, box_max, coarse, fine, rng)
    return colour.reshape(height, width, -1), alpha.reshape(height, width), depth.reshape(height, width)


def render_view_fast(head: HeadField, vertices: np.ndarray, K: np.ndarray, camera_to_world: np.ndarray,
                     width: int, height: int, coarse: int = 64, fine: int = 64):
    """The same image as render_view, with empty space skipped: rasterizing the frame's mesh gives
    each pixel's first surface, so the 64 + 64 samples go into a thin interval around it, and the
    field there is the hit face's tangent plane (signed distance along the ray, that face's UV).
    Pixels whose ray meets no triangle are empty. Returns colour (H, W, 3), alpha, depth."""
    from . import cameras as cam_math
    from . import raster
    v = np.asarray(vertices, np.float64)
    vp, vz = cam_math.project(v, K, camera_to_world)
    face, bary, zbuf = raster.rasterize(vp, head.faces, height, width, depth=vz)
    hit = face >= 0
    colour = np.zeros((height, width, 3))
    alpha = np.zeros((height, width))
    depth = np.zeros((height, width))
    if not hit.any():
        return colour, alpha, depth
    f = face[hit]
    b = bary[hit].astype(np.float64)
    o, d = radiance.camera_rays(K, camera_to_world, width, height)
    d = d.reshape(height, width, 3)[hit]
    n = vertex_normals(v, head.faces)[head.faces[f]]
    n = np.einsum("rk,rkc->rc", b, n)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
    t_hit = zbuf[hit] / np.maximum(d @ np.asarray(camera_to_world)[:3, 2], 1e-12)   # planar depth -> distance
    cos = np.abs(np.einsum("rc,rc->r", d, n)).clip(0.05, 1.0)
    half = 8.0 * head.width / cos                                                  # the shell along the ray
    near, far = t_hit - half, t_hit + half
    t = radiance.stratified(near, far, coarse)
    sd = (t - t_hit[:, None]) * cos[:, None]
    w = radiance.weights(radiance.sdf_to_density(sd, head.width), radiance.deltas(t, near, far))
    if fine > 0:
        t2 = radiance.importance(radiance.edges(t, near, far), w, fine)
        t = np.sort(np.concatenate([t, t2], axis=1), axis=1)
        sd = (t - t_hit[:, None]) * cos[:, None]
        w = radiance.weights(radiance.sdf_to_density(sd, head.width), radiance.deltas(t, near, far))
    uv = np.einsum("rk,rkc->rc", b, head_uvs(head)[f])
    size = head.texture.shape[0]
    tex = bilinear(head.texture, uv[:, 0] * size - 0.5, (1.0 - uv[:, 1]) * size - 0.5)
    a = w.sum(axis=1)
    colour[hit] = a[:, None] * tex
    alpha[hit] = a
    depth[hit] = (w * t).sum(axis=1) / np.maximum(a, 1e-30)
    return colour, alpha, depth


def head_uvs(head: HeadField) -> np.ndarray:
    """Per-corner UVs (F, 3, 2) the field was built with."""
    return head.face_uvs
