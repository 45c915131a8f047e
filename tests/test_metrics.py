"""Metrics between heads (core/metrics.py) against hand-worked cases and trimesh (no bpy)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from headtake.core import edits as E
from headtake.core import metrics as M


def grid_plane(n=21, size=0.1):
    """A square (n*n vertices) in z = 0, size metres wide, two triangles a cell."""
    x, y = np.meshgrid(np.linspace(0, size, n), np.linspace(0, size, n))
    v = np.stack([x.ravel(), y.ravel(), np.zeros(n * n)], 1)
    i = np.arange(n - 1)[:, None] * n + np.arange(n - 1)[None]
    i = i.ravel()
    f = np.concatenate([np.stack([i, i + 1, i + n + 1], 1), np.stack([i, i + n + 1, i + n], 1)])
    return v, f


@pytest.mark.parametrize("shift, fscore", [(0.0005, 1.0), (0.002, 0.0)])
def test_a_plane_against_the_plane_shifted_along_its_normal(shift, fscore):
    v, f = grid_plane()
    other = v + [0, 0, shift]
    r = M.compare_meshes(v, f, other, f, samples=4000, threshold=1e-3)
    # every point's closest point lies straight across: each distance is the shift
    assert np.allclose(r["s2m"], shift, atol=1e-12)
    assert r["s2m_median_mm"] == pytest.approx(shift * 1e3, abs=1e-9)
    assert r["v2v_mean_mm"] == pytest.approx(shift * 1e3, abs=1e-9)
    assert r["chamfer_mm"] == pytest.approx(shift * 1e3, abs=1e-9)
    assert r["fscore"] == fscore
    assert r["under_1mm"] == fscore


def test_a_sphere_against_the_same_sphere_scaled():
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.1)
    v, f = np.asarray(sphere.vertices), np.asarray(sphere.faces)
    s = 1.05
    d = M.s2m(v, M.Surface(s * v, f))
    # each vertex (at 0.1 m) lies inside the scaled sphere's inscribed ball of radius s * h (h the
    # nearest face plane's distance) and s * v is a vertex of it: s h - 0.1 <= d <= (s - 1) 0.1
    tri = v[f]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    h = np.abs((n * tri[:, 0]).sum(1) / np.linalg.norm(n, axis=1)).min()
    assert (d >= s * h - 0.1 - 1e-12).all() and (d <= (s - 1) * 0.1 + 1e-12).all()
    assert d.min() < d.max()  # the bounds are not both the answer


@pytest.fixture(scope="module")
def sample():
    from headtake.core.pose import rigid_fit
    from headtake.sample_scenes.sample_take import build_sample_take

    take, _tex, _truth = build_sample_take(frame_count=6, texture_size=16)
    rot, _ = rigid_fit(take.vertices[0, take.stable_vertices], take.vertices[:, take.stable_vertices])
    return take, rot


def test_closest_points_agree_with_trimesh_on_the_sample_head(sample):
    take, _rot = sample
    verts, faces = take.vertices[5].astype(np.float64), take.faces
    rng = np.random.default_rng(3)
    near = take.vertices[0][rng.choice(take.vertex_count, 40, replace=False)].astype(np.float64)
    offsets = rng.normal(size=(20, 3)) * np.array([[0.002], [0.02], [0.3], [1.0]]).repeat(5, 0)
    points = np.concatenate([near, verts[rng.choice(take.vertex_count, 20)] + offsets])  # near and far
    dist, closest, _face = M.Surface(verts, faces).closest(points)
    mesh = trimesh.Trimesh(verts, faces, process=False)
    # trimesh's closest_point needs rtree, absent here: its naive query checks every triangle
    their_points, their_dist, _tri = trimesh.proximity.closest_point_naive(mesh, points)
    assert np.abs(dist - their_dist).max() < 1e-6
    assert np.linalg.norm(closest - their_points, axis=1).max() < 1e-6
    assert dist.max() > 0.5  # the far points were reached too


def test_procrustes_recovers_a_known_similarity_exactly():
    rng = np.random.default_rng(7)
    x = rng.normal(size=(200, 3))
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    rot = q * np.sign(np.linalg.det(q))
    scale, t = 1.37, np.array([0.3, -2.0, 0.5])
    s, r, tt = M.similarity_fit(x, scale * x @ rot.T + t)
    assert s == pytest.approx(scale, abs=1e-12)
    assert np.abs(r - rot).max() < 1e-12 and np.abs(tt - t).max() < 1e-12
    with pytest.raises(ValueError, match="at least 3"):
        M.similarity_fit(x[:2], x[:2])


def test_pp_metrics_remove_a_similarity(sample):
    take, _rot = sample
    v = take.vertices[0].astype(np.float64)
    c, s_ = np.cos(0.3), np.sin(0.3)
    moved = 0.9 * v @ np.array([[c, -s_, 0], [s_, c, 0], [0, 0, 1]]).T + [0.01, 0.02, -0.03]
    pp = M.compare_meshes(v, take.faces, moved, take.faces, samples=0, procrustes=True)
    assert np.median(M.v2v(v, moved)) > 0.01
    assert pp["v2v_mean_mm"] < 1e-9 and pp["s2m_mean_mm"] < 1e-9
    assert pp["procrustes"]["scale"] == pytest.approx(1 / 0.9)


def test_a_nose_push_tells_the_per_part_story(sample):
    take, rot = sample
    names = [cp.name for cp in take.control_points]
    k = names.index("nose_tip")
    tip = take.control_points[k].vertex
    v = take.vertices[0].astype(np.float64)
    f = take.faces[(take.faces == tip).any(1)]
    normal = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]).sum(0)
    normal /= np.linalg.norm(normal)
    deltas = np.zeros((len(names), 3))
    deltas[k] = E.delta_from_world(0.010 * normal[None], rot[0])[0]
    controls = take.control_point_positions()
    radii = np.array([cp.radius for cp in take.control_points])
    edited = E.apply_edits(take.vertices, controls, radii, rot, [E.Edit("nose", deltas)], frames=[0])[0]
    labels, part_names = take.parts["labels"], take.parts["names"]
    r = M.compare_meshes(
        edited, take.faces, v, take.faces, labels=labels, part_names=part_names, samples=20000
    )
    nose = part_names.index("nose")
    assert labels[tip] == nose
    assert r["s2m"][tip] == pytest.approx(0.010, abs=1e-3)  # the pushed tip, 10 mm from the old nose
    assert r["parts"]["nose"]["v2v_mean_mm"] > r["v2v_mean_mm"]
    far = np.linalg.norm(v - controls[0, k], axis=1) > 3 * radii[k]
    assert r["s2m"][far].max() < 1e-5  # 0.01 mm
    assert r["parts"]["mouth"]["chamfer_mm"] < r["parts"]["nose"]["chamfer_mm"]
    total = M.combine_frames([r, r], labels)
    assert total["s2m_median_mm"] == pytest.approx(r["s2m_median_mm"])
    assert total["parts"]["nose"]["s2m_mean_mm"] == pytest.approx(r["parts"]["nose"]["s2m_mean_mm"])
    assert set(M.METRIC_KEYS) <= set(M.public(total)) and set(M.METRIC_KEYS) <= set(total["parts"]["eyes"])


def test_different_topologies_measure_s2m_but_not_v2v():
    v, f = grid_plane(11)
    w, g = grid_plane(15)
    r = M.compare_meshes(v, f, w + [0, 0, 0.001], g, samples=2000)
    assert r["v2v_mean_mm"] is None and r["s2m_mean_mm"] == pytest.approx(1.0)
    with pytest.raises(ValueError, match="control points"):
        M.compare_meshes(v, f, w, g, samples=0, procrustes=True)


def test_compare_takes_tool_prints_one_json_object(small_take, tmp_path):
    import dataclasses
    import json
    import subprocess
    import sys
    from pathlib import Path

    from headtake.core.take import write_take

    folder, take = small_take
    lifted = take.vertices.copy()
    lifted[:, take.parts["labels"] == take.parts["names"].index("nose")] += np.float32([0, -0.002, 0])
    other = tmp_path / "pushed"
    write_take(dataclasses.replace(take, vertices=lifted), other)
    tool = Path(__file__).resolve().parent.parent / "tools" / "compare_takes.py"
    run = subprocess.run(
        [
            sys.executable,
            str(tool),
            str(folder),
            str(other),
            "--json",
            "--samples",
            "3000",
            "--frames",
            "0",
            "3",
        ],
        capture_output=True,
        text=True,
    )
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout)
    assert set(M.METRIC_KEYS) <= set(out) and len(out["frames"]) == 2
    # the nose moved 2 mm as one: its v2v is exactly that, the rest none
    assert out["parts"]["nose"]["v2v_median_mm"] == pytest.approx(2.0, abs=1e-4)
    assert out["parts"]["mouth"]["v2v_mean_mm"] == 0.0 and out["parts"]["mouth"]["s2m_mean_mm"] < 1e-9
    assert out["landmark_mean_mm"] > 0
    direct = M.compare_meshes(
        take.vertices[3],
        take.faces,
        lifted[3],
        take.faces,
        take.parts["labels"],
        take.parts["names"],
        samples=0,
    )
    assert out["frames"][1]["s2m_mean_mm"] == pytest.approx(direct["s2m_mean_mm"], rel=1e-6)
    bad = subprocess.run(
        [sys.executable, str(tool), str(folder), str(tmp_path / "none")], capture_output=True, text=True
    )
    assert bad.returncode == 1 and "none" in bad.stderr
