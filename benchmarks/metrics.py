"""Benchmark: the metrics of Compare to Take on a head of NeP's size (core only, no Blender).

    .venv/bin/python benchmarks/metrics.py [--vertices 36942] [--samples 150000] [--peer-points 300]
        [--repeat 3]

The reference is the sample head at --vertices; the other is the same head with every vertex
moved by up to 2 mm (a smooth bump), so distances are what an edit or a fit leaves. Times: s2m of
every reference vertex (grids built included), ours and with the grid settings used before as a
peer, --repeat times each, alternated, the best kept (wall and CPU); symmetric Chamfer and F-score
from --samples samples a side. Peer in the same run: trimesh's closest_point_naive on --peer-points points
(trimesh's closest_point needs rtree, which is not installed), per point and extrapolated to
every vertex, with the largest difference from ours. Part swap: the nose of the head given a
variant's nose (a 4 mm bump at the tip, seen through an affine map), the seam blended over 2 rings
with the cotangent Laplacian; its harmonic solve checked against a dense NumPy solve of the same
system in the same run. Prints a table, then one JSON line with s2m_36942_ms, chamfer_150k_s and
swap_s.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tools"))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vertices", type=int, default=36942)
    parser.add_argument("--samples", type=int, default=150_000)
    parser.add_argument("--peer-points", type=int, default=300)
    parser.add_argument("--repeat", type=int, default=3, help="s2m runs of ours and of the earlier grids")
    args = parser.parse_args(argv)
    import package

    package.load()
    import numpy as np
    import trimesh

    from headtake.core import metrics as M
    from headtake.sample_scenes import head as H

    head = H.build_head(args.vertices)
    ref = np.asarray(head.vertices, np.float64)
    centre = ref.mean(0)
    bump = 0.002 * np.exp(-((np.linalg.norm(ref - centre - [0, -0.08, 0], axis=1) / 0.05) ** 2))
    other = ref + bump[:, None] * np.array([0.0, -1.0, 0.0])

    class EarlierGrids(M.Surface):  # the grid settings before this benchmark's tuning: a peer
        REACH, CELL = 1.0, 0.7

    def timed(surface_type):
        t0, c0 = time.perf_counter(), time.process_time()  # CPU too: the shared machine's load varies
        dist = M.s2m(ref, surface_type(other, head.faces))
        return dist, time.perf_counter() - t0, time.process_time() - c0

    ours, earlier = [], []
    for _ in range(args.repeat):  # alternated, the best of each kept: the load comes and goes
        d, wall, cpu = timed(M.Surface)
        ours.append((wall, cpu))
        d_before, wall, cpu = timed(EarlierGrids)
        earlier.append((wall, cpu))
    (s2m_s, s2m_cpu), (before_s, before_cpu) = min(ours), min(earlier)
    s2m_cpu, before_cpu = min(c for _w, c in ours), min(c for _w, c in earlier)
    t0 = time.perf_counter()
    chamfer, fscores = M.chamfer_fscore(
        M.sample_surface(ref, head.faces, args.samples, 0),
        M.Surface(ref, head.faces),
        M.sample_surface(other, head.faces, args.samples, 1),
        M.Surface(other, head.faces),
        [1e-3],
    )
    chamfer_s = time.perf_counter() - t0
    pick = np.random.default_rng(0).choice(len(ref), min(args.peer_points, len(ref)), replace=False)
    mesh = trimesh.Trimesh(other, head.faces, process=False)
    t0 = time.perf_counter()
    _p, peer_d, _f = trimesh.proximity.closest_point_naive(mesh, ref[pick])
    peer_s = time.perf_counter() - t0
    diff = float(np.abs(peer_d - d[pick]).max())
    peer_all_ms = 1e3 * peer_s / len(pick) * len(ref)
    swap_s, swap_diff, band, part_size = swap_timing(ref, head)
    rows = [
        (
            "s2m, every vertex (ours)",
            f"{1e3 * s2m_s:.0f} ms",
            f"CPU {s2m_cpu:.1f} s, median {1e3 * np.median(d):.3f} mm",
        ),
        (
            "s2m, earlier grids (reach 1 edge, cells 0.7)",
            f"{1e3 * before_s:.0f} ms",
            f"CPU {before_cpu:.1f} s, max diff {np.abs(d_before - d).max():.1e} m",
        ),
        ("s2m (trimesh naive, extrapolated)", f"{peer_all_ms:.0f} ms", f"max diff {diff:.2e} m"),
        (f"Chamfer + F-score, {args.samples:,} a side", f"{chamfer_s:.1f} s", f"{1e3 * chamfer:.3f} mm"),
        (
            f"part swap, nose ({part_size:,} vertices, {band} in the seam)",
            f"{1e3 * swap_s:.0f} ms",
            f"dense solve diff {swap_diff:.1e} m",
        ),
    ]
    print(
        f"{len(ref):,} vertices, {len(head.faces):,} triangles, {platform.processor() or platform.machine()}"
    )
    for r in rows:
        print(f"{r[0]:42}{r[1]:>14}   {r[2]}")
    out = {
        "vertices": len(ref),
        "s2m_36942_ms": round(1e3 * s2m_s, 1) if len(ref) == 36942 else None,
        "s2m_ms": round(1e3 * s2m_s, 1),
        "s2m_earlier_grids_ms": round(1e3 * before_s, 1),
        "s2m_cpu_s": round(s2m_cpu, 2),
        "s2m_earlier_grids_cpu_s": round(before_cpu, 2),
        "chamfer_150k_s": round(chamfer_s, 2) if args.samples == 150_000 else None,
        "chamfer_s": round(chamfer_s, 2),
        "fscore_1mm": fscores[0],
        "trimesh_naive_s2m_ms": round(peer_all_ms, 1),
        "max_diff_from_trimesh_m": diff,
        "swap_s": round(swap_s, 3),
        "swap_vs_dense_solve_m": swap_diff,
    }
    print(json.dumps(out))
    return 0


def swap_timing(ref, head):
    """(seconds, largest difference from a dense solve, seam vertices, part vertices) of a nose swap."""
    import numpy as np

    from headtake.core import parts as P
    from headtake.sample_scenes import sample_take as S

    labels = S.facial_parts(head, S.control_points(head))["labels"]
    nose = labels == S.PART_NAMES.index("nose")
    tip = ref[nose][np.argmin(ref[nose][:, 1])]  # the face looks down -Y: the tip is the front-most
    bump = 0.004 * np.exp(-((np.linalg.norm(ref - tip, axis=1) / 0.008) ** 2))
    donor = ref + bump[:, None] * np.array([0.0, -1.0, 0.0])
    donor = P.apply_affine(
        donor, np.array([[1.03, 0.02, 0, 0.004], [-0.01, 0.97, 0.03, 0], [0, 0.01, 1.02, 0]])
    )
    t0 = time.perf_counter()
    result = P.swap_part(ref, donor, head.faces, nose, band=2)
    seconds = time.perf_counter() - t0
    # the same harmonic system solved densely: L_ff x = -L_fb x_b on the band
    edges, w = P.laplacian_weights(ref, head.faces)
    band = result.band
    fitted = P.apply_affine(donor, result.affine)
    correction = np.zeros_like(ref)
    correction[result.boundary] = ref[result.boundary] - fitted[result.boundary]
    where = {int(v): k for k, v in enumerate(band)}
    lap = np.zeros((len(band), len(band)))
    rhs = np.zeros((len(band), 3))
    for (i, j), wij in zip(edges, w):
        for a, b in ((i, j), (j, i)):
            if a in where:
                lap[where[a], where[a]] += wij
                if b in where:
                    lap[where[a], where[b]] -= wij
                else:
                    rhs[where[a]] += wij * correction[b]
    dense = fitted[band] + np.linalg.solve(lap, rhs)
    return seconds, float(np.abs(dense - result.vertices[band]).max()), len(band), int(nose.sum())


if __name__ == "__main__":
    sys.exit(main())
