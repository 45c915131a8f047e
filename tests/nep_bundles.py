"""A small NeP edit bundle built by hand for the tests: a sphere of vertices, 96 control points, a
known per-frame affine that is not its own inverse, and the known world geometry of frame 0."""

from __future__ import annotations

import numpy as np


def rotation(axis, angle):
    a = np.asarray(axis, np.float64) / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def sphere(rows=8, cols=12, radius=0.4):
    """Vertices (N, 3), triangles (F, 3) and NeP UVs (N, 2) in [-1, 1] of a closed lat-long sphere."""
    verts = [(0.0, -radius, 0.0)]
    uvs = [(0.0, -1.0)]
    for i in range(1, rows):
        th = np.pi * i / rows
        for j in range(cols):
            ph = 2 * np.pi * j / cols
            verts.append(
                (radius * np.sin(th) * np.cos(ph), -radius * np.cos(th), radius * np.sin(th) * np.sin(ph))
            )
            uvs.append((2 * j / cols - 1 + 0.01, 2 * i / rows - 1))
    verts.append((0.0, radius, 0.0))
    uvs.append((0.0, 1.0))
    n = len(verts)
    ring = lambda i, j: 1 + (i - 1) * cols + j % cols  # noqa: E731
    faces = []
    for j in range(cols):
        faces.append((0, ring(1, j + 1), ring(1, j)))
        faces.append((n - 1, ring(rows - 1, j), ring(rows - 1, j + 1)))
    for i in range(1, rows - 1):
        for j in range(cols):
            a, b, c, d = ring(i, j), ring(i, j + 1), ring(i + 1, j + 1), ring(i + 1, j)
            faces += [(a, b, c), (a, c, d)]
    return np.array(verts), np.array(faces, np.int32), np.array(uvs)


def affine(t):
    """A_t (3, 4): rotation, anisotropic scale and a shift; not its own inverse."""
    m = rotation((0.3, 1.0, 0.2), 0.25 + 0.1 * t) @ np.diag([1.1, 0.9, 1.05 + 0.02 * t])
    return np.concatenate([m, np.array([[0.05 + 0.01 * t], [-0.1], [0.2]])], axis=1)


def bundle_data(frames=3, seed=0, brute_force=None):
    """(canonical (N, 3), faces, uvs (N, 2), arrays of cpoint.npz, world0 (N, 3) frame 0 in NeP world).

    The canonical mesh is frame 0's known world sphere taken forward through A_0 and the warp
    (`brute_force`, the test's own transcription), so frame 0 of an import must be that sphere."""
    rng = np.random.default_rng(seed)
    world0, faces, uvs = sphere()
    world0 = world0 + rng.normal(scale=0.01, size=world0.shape)
    d = rng.normal(size=(96, 3))
    cano = 0.45 * d / np.linalg.norm(d, axis=1, keepdims=True) + rng.normal(scale=0.03, size=(96, 3))
    cpts = np.stack([cano + rng.normal(scale=0.015, size=(96, 3)) for _ in range(frames)])
    radius = rng.uniform(4.0, 12.0, size=(frames, 96, 3))
    trans = np.stack([affine(t) for t in range(frames)])
    a_space = world0 @ trans[0, :, :3].T + trans[0, :, 3]
    canonical = brute_force(a_space, cpts[0], cano, radius[0])
    arrays = {"cpts": cpts, "cano": cano[None], "radius": radius, "trans": trans, "frameidx": np.array(7)}
    return canonical, faces, uvs, arrays, world0
