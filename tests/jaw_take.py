"""A take whose lower face opens non-rigidly on top of the sample's known head motion, listing no
stable vertices: the rigid part must be found. Built from the sample head, truth returned."""

from __future__ import annotations

import numpy as np

JAW_HINGE = np.array([0.0, 0.01, -0.02])  # metres, head space: the jaw turns about x through here


def build_jaw_take(vertex_count: int = 10000, frame_count: int = 90):
    """(take, truth): every frame's jaw region (the sample's smooth jaw weights) turned a further
    10 to 20 degrees about the jaw axis, in the head's own frame. truth holds `rotations` (T, 3, 3)
    and `translations` (T, 3) relative to frame 0 (x_t = R x_0 + t), `jaw_degrees` (T,) and
    `jaw_weight` (N,)."""
    from headtake.sample_scenes.sample_take import Performance, build_sample_take

    take, _texture, truth = build_sample_take(
        vertex_count=vertex_count, frame_count=frame_count, texture_size=16
    )
    r, t = truth["rotations"], truth["translations"]
    weight = Performance(truth["head"]).jaw_weight
    phase = np.arange(frame_count) / max(frame_count - 1, 1)
    degrees = 10.0 + 10.0 * (0.5 - 0.5 * np.cos(3 * np.pi * phase))
    out = np.empty(take.vertices.shape, np.float64)
    for f in range(frame_count):
        x = (take.vertices[f].astype(np.float64) - t[f]) @ r[f]  # back into head space: R^T (x - t)
        a = np.radians(degrees[f]) * weight
        c, s = np.cos(a), np.sin(a)
        rel = x - JAW_HINGE
        x[:, 1] = rel[:, 1] * c - rel[:, 2] * s + JAW_HINGE[1]
        x[:, 2] = rel[:, 1] * s + rel[:, 2] * c + JAW_HINGE[2]
        out[f] = x @ r[f].T + t[f]
    take.vertices = out.astype(np.float32)
    take.stable_vertices = None
    take.name = "jaw_take"
    rel = r @ r[0].T
    return take, {
        "rotations": rel,
        "translations": t - np.einsum("tij,j->ti", rel, t[0]),
        "jaw_degrees": degrees,
        "jaw_weight": weight,
        "listed_stable": truth_stable(truth),
    }


def truth_stable(truth) -> np.ndarray:
    from headtake.sample_scenes.sample_take import stable_vertices

    return stable_vertices(truth["head"])
