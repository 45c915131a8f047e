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
    width: float = 0.0015    # metres: the surface's soft thickness

    def frame(self, vertices: np.ndarray) -> "FrameField":
        """The field on one frame: vertices (N, 3) of that frame (tracked or edited)."""
        v = np.asarray(vertices, np.float64)
        tri = v[self.faces[self.sample_face]]                                # (M, 3, 3)
        pos = np.einsum("mk,mkc->mc", self.sample_bary, tri)
        vn = vertex_normals(v, self.faces)[self.faces[self.sample_face]]
        nor = np.einsum("mk,mkc->mc", self.sample_bary, vn)
        nor /= np.maximum(np.linalg.norm(nor, axis=1, keepdims=True), 1e-30)
        return FrameField(self, pos.astype(np.float32), nor.astype(np.float32))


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
    return HeadField(faces=f, sample_face=face, sample_bary=bary, sample_uv=uv, texture=tex[..., :3], width=width)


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
        sd = np.einsum("mc,mc->m", points - self.positions[k], self.normals[k])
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
