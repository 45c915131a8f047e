"""Benchmark: unwrapping the head and projecting views into its texture.

    .venv/bin/python benchmarks/unwrap.py [--runs 3]

- unwrap: core/uv.py (xatlas) on the sample head at 10,000 and 36,942 vertices, against Blender's
  own Smart UV Project on the same mesh in the same run (time and layout quality);
- projection: 12 flat Cycles views (NeP's rig: 120 degrees, 512 x 374) of the 10,000-vertex sample
  take's known albedo, projected into a 1024 x 1024 texture (time, and PSNR on seen texels).
Medians of `--runs`. Prints a table, then one JSON line.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tools"))
sys.path.insert(0, str(ROOT / "benchmarks"))
os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="headtake-bench-"))
MODULE = "bl_ext.user_default.headtake"


def timed(fn, runs):
    times, result = [], None
    for _ in range(runs):
        t = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), result


def smart_project(bpy, vertices, faces):
    """Blender's Smart UV Project on a mesh of these vertices and faces; per-corner UVs."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    mesh = bpy.data.meshes.new("smart")
    mesh.vertices.add(len(vertices))
    mesh.vertices.foreach_set("co", vertices.astype(np.float32).ravel())
    mesh.loops.add(faces.size)
    mesh.loops.foreach_set("vertex_index", faces.ravel())
    mesh.polygons.add(len(faces))
    mesh.polygons.foreach_set("loop_start", np.arange(0, faces.size, 3))
    mesh.update()
    obj = bpy.data.objects.new("smart", mesh)
    bpy.context.scene.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.select_all(action="SELECT")
    bpy.ops.uv.smart_project(angle_limit=1.15192, island_margin=0.004)
    bpy.ops.object.mode_set(mode="OBJECT")
    uv = np.empty(len(mesh.loops) * 2, np.float32)
    mesh.uv_layers.active.data.foreach_get("uv", uv)
    return uv.reshape(-1, 3, 2)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    args = parser.parse_args()

    import package

    package.load()
    import bpy
    import build_extension
    import cv2
    from import_take import machine

    from headtake.core import uv
    from headtake.core.cameras import arc_rig
    from headtake.core.project import project_views, psnr, surface_map
    from headtake.core.take import write_take
    from headtake.core.texture_io import read_texture
    from headtake.sample_scenes.head import build_head
    from headtake.sample_scenes.sample_take import build_sample_take

    figures, rows = {}, []
    for n in (10000, 36942):
        head = build_head(n)
        tag = "10k" if n == 10000 else str(n)
        seconds, (uvs, info) = timed(lambda head=head: uv.unwrap(head.vertices, head.faces), args.runs)
        q = uv.uv_quality(head.vertices, head.faces, uvs)
        smart_s, smart_uvs = timed(lambda head=head: smart_project(bpy, head.vertices, head.faces), args.runs)
        sq = uv.uv_quality(head.vertices, head.faces, smart_uvs)
        figures[f"unwrap_{tag}_s"] = round(seconds, 3)
        figures[f"smart_project_{tag}_s"] = round(smart_s, 3)
        for name, sec, qq, charts in (
            ("xatlas (Head Take)", seconds, q, info["charts"]),
            ("Smart UV Project", smart_s, sq, None),
        ):
            rows.append(
                (
                    n,
                    name,
                    sec,
                    qq["angle_mean"],
                    qq["area_distortion_mean"],
                    qq["texel_use"],
                    qq["overlap_texels"],
                    charts,
                )
            )
        if n == 10000:
            figures.update(
                angle_10k=round(q["angle_mean"], 5),
                area_distortion_10k=round(q["area_distortion_mean"], 4),
                texel_use_10k=round(q["texel_use"], 4),
                overlap_texels_10k=q["overlap_texels"],
                charts_10k=info["charts"],
            )

    # Projection: 12 flat Cycles views of the sample take's albedo, into 1024 x 1024.
    work = Path(tempfile.mkdtemp(prefix="headtake-unwrap-"))
    take, texture, _ = build_sample_take(vertex_count=10000, frame_count=2, texture_size=1024)
    folder = work / "take"
    write_take(take, folder, texture_bytes=cv2.imencode(".png", texture[..., ::-1])[1].tobytes())
    build_extension.build_and_install(work)
    rig_objects = importlib.import_module(f"{MODULE}.addon.rig_objects")
    bpy.ops.headtake.import_take(filepath=str(folder / "take.json"))
    s = next(c for c in bpy.data.collections if c.headtake.is_take).headtake
    nose = take.vertices[0][[cp.vertex for cp in take.control_points if cp.name == "nose_tip"]][0]
    rig = arc_rig(
        count=12,
        arc_degrees=120,
        distance=0.75,
        width=512,
        height=374,
        fov_degrees=26,
        facing=tuple(nose - take.vertices[0].mean(0)),
    )
    coll = bpy.data.collections.new("rig")
    bpy.context.scene.collection.children.link(coll)
    cams = rig_objects.create_rig(rig, coll, bpy.context.scene)
    t0 = time.perf_counter()
    paths = rig_objects.render_flat_views(bpy.context.scene, s.head, cams, work / "views")
    render_s = time.perf_counter() - t0
    images = [read_texture(p)[..., :3] for p in paths]
    verts = np.asarray(take.vertices[0], np.float64)
    surface = surface_map(verts, take.faces, take.uvs, 1024)
    project_s, (got, weight, _) = timed(
        lambda: project_views(verts, take.faces, take.uvs, rig["cameras"], images, 1024, surface=surface),
        args.runs,
    )
    truth = texture.astype(np.float32) / 255.0
    value = psnr(got, truth, weight > 0)
    figures.update(
        project_12views_s=round(project_s, 3),
        projection_psnr_db=round(value, 2),
        render_12views_s=round(render_s, 2),
        seen_texels=round(float((weight > 0)[surface.inside].mean()), 3),
    )

    print(f"\nmachine: {machine()}")
    print(
        f"{'vertices':>8}  {'unwrap':<20} {'median s':>8} {'angle':>8} {'area':>7} {'texel use':>9} {'overlaps':>8} {'charts':>6}"
    )
    for n, name, sec, ang, area, use, ov, charts in rows:
        print(
            f"{n:>8}  {name:<20} {sec:>8.3f} {ang:>8.4f} {area:>7.3f} {use:>9.1%} {ov:>8} {charts if charts else '':>6}"
        )
    print(
        f"projection: 12 views 512x374 -> 1024x1024 in {project_s:.3f} s (median of {args.runs}), "
        f"PSNR {value:.2f} dB on seen texels ({figures['seen_texels']:.0%} of the layout); the 12 flat "
        f"Cycles renders took {render_s:.1f} s"
    )
    figures["machine"] = machine()
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
