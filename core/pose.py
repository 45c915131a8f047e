"""Rigid head pose per frame: a least-squares rotation and translation (Kabsch) from a rest frame.

Convention: x_frame = R[t] @ x_rest + translation[t], with x in metres.
"""

from __future__ import annotations

import numpy as np


def rigid_fit(rest: np.ndarray, frames: np.ndarray, weights: np.ndarray | None = None):
    """Best rotation and translation taking `rest` onto each frame.

    rest: (N, 3) float, frames: (T, N, 3) float, weights: optional (N,) float >= 0.
    Returns rotations (T, 3, 3) float64 (proper, det +1) and translations (T, 3) float64.
    """
    rest = np.asarray(rest, dtype=np.float64)
    frames = np.asarray(frames, dtype=np.float64)
    w = np.ones(len(rest)) if weights is None else np.asarray(weights, dtype=np.float64)
    w = w / w.sum()
    rest_centre = w @ rest  # (3,)
    frame_centres = np.einsum("n,tnc->tc", w, frames)  # (T, 3)
    a = rest - rest_centre  # (N, 3)
    b = frames - frame_centres[:, None, :]  # (T, N, 3)
    cov = np.einsum("n,ni,tnj->tij", w, a, b)  # (T, 3, 3): sum w a b^T
    u, _s, vt = np.linalg.svd(cov)
    # Flip the weakest axis where needed so every R is a rotation, never a reflection.
    d = np.sign(np.linalg.det(np.einsum("tij,tjk->tik", u, vt)))
    d[d == 0] = 1.0
    fix = np.ones((len(frames), 3))
    fix[:, 2] = d
    rotations = np.einsum("tji,tj,tkj->tik", vt, fix, u)  # V diag(fix) U^T
    translations = frame_centres - np.einsum("tij,j->ti", rotations, rest_centre)
    return rotations, translations


def head_poses(take, rest_frame: int = 0):
    """Rotations (T, 3, 3) and translations (T, 3) of a take's head (core/take.py's Take) relative to
    `rest_frame`: the rigid fit of its stable vertices (all vertices when it names none)."""
    idx = take.stable_vertices if take.stable_vertices is not None else slice(None)
    frames = np.asarray(take.vertices[:, idx], dtype=np.float64)
    return rigid_fit(frames[rest_frame], frames)


def matrix_to_quaternion(rotations: np.ndarray) -> np.ndarray:
    """Rotation matrices (T, 3, 3) to unit quaternions (T, 4) as (w, x, y, z).

    Signs are chosen so consecutive quaternions have a positive dot product: interpolating
    between keyframes then takes the short way round.
    """
    m = np.asarray(rotations, dtype=np.float64)
    t = len(m)
    q = np.empty((t, 4))
    trace = np.trace(m, axis1=1, axis2=2)
    # Pick, per frame, the largest of 4w^2, 4x^2, 4y^2, 4z^2 to divide by (Shepperd's method).
    cands = np.stack([trace, m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]], axis=1)
    pick = np.argmax(cands, axis=1)
    for k in range(4):
        sel = pick == k
        if not sel.any():
            continue
        r = m[sel]
        if k == 0:
            s = np.sqrt(1.0 + trace[sel]) * 2
            q[sel] = np.stack(
                [
                    0.25 * s,
                    (r[:, 2, 1] - r[:, 1, 2]) / s,
                    (r[:, 0, 2] - r[:, 2, 0]) / s,
                    (r[:, 1, 0] - r[:, 0, 1]) / s,
                ],
                1,
            )
        else:
            i = k - 1
            j, n = (i + 1) % 3, (i + 2) % 3
            s = np.sqrt(1.0 + r[:, i, i] - r[:, j, j] - r[:, n, n]) * 2
            out = np.empty((sel.sum(), 4))
            out[:, 0] = (r[:, n, j] - r[:, j, n]) / s
            out[:, 1 + i] = 0.25 * s
            out[:, 1 + j] = (r[:, j, i] + r[:, i, j]) / s
            out[:, 1 + n] = (r[:, n, i] + r[:, i, n]) / s
            q[sel] = out
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    for i in range(1, t):
        if q[i] @ q[i - 1] < 0:
            q[i] = -q[i]
    return q


def rotation_angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle in degrees of the rotation between matrices a and b, both (..., 3, 3).

    atan2 of the relative rotation's sine and cosine parts: arccos alone loses small angles
    (a float32 matrix would read as 0.01 degrees off).
    """
    rel = np.einsum("...ji,...jk->...ik", np.asarray(a, np.float64), np.asarray(b, np.float64))
    cos = (np.trace(rel, axis1=-2, axis2=-1) - 1.0) / 2.0
    axis = np.stack(
        [rel[..., 2, 1] - rel[..., 1, 2], rel[..., 0, 2] - rel[..., 2, 0], rel[..., 1, 0] - rel[..., 0, 1]],
        -1,
    )
    sin = 0.5 * np.linalg.norm(axis, axis=-1)
    return np.degrees(np.arctan2(sin, cos))
