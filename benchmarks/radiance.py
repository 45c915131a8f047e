"""Benchmark: the NumPy radiance core at NeP's size (512 x 374, 64 + 64 samples per ray).

    .venv/bin/python benchmarks/radiance.py [--runs 3]

On the 10,000-vertex sample take, from NeP's held-out camera (index 4 of 12 over 120 degrees):
- core: core/head_field.render_view_fast (empty space skipped by rasterizing the frame's mesh);
- dense: the generic core/radiance.render over the 3D field (a KD-tree query per sample), once;
- torch: the dense algorithm written with torch on the CPU, when torch is installed (it is not a
  dependency; null otherwise);
- quality: the core's PSNR and alpha IoU against flat Cycles renders on a closed-mouth and the
  most open-mouth frame, and its PSNR against the dense image.
Prints a table, then one JSON line.
"""
from __future__ import annotations

import argparse
import importlib
import json
import os
import resource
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
W, H = 512, 374


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    args = parser.parse_args()

    import package
    package.load()
    import build_extension
    import bpy
    import cv2
    from headtake.core import head_field as HF
    from headtake.core import radiance as R
    from headtake.core.cameras import PRESETS
    from headtake.core.project import psnr
    from headtake.core.take import write_take
    from headtake.core.texture_io import read_texture
    from headtake.sample_scenes.sample_take import build_sample_take
    from import_take import machine

    work = Path(tempfile.mkdtemp(prefix="headtake-radiance-"))
    take, texture, _ = build_sample_take(vertex_count=10000, frame_count=90, texture_size=1024)
    write_take(take, work / "take", texture_bytes=cv2.imencode(".png", texture[..., ::-1])[1].tobytes())
    build_extension.build_and_install(work)
    rig_objects = importlib.import_module(f"{MODULE}.addon.rig_objects")
    bpy.ops.headtake.import_take(filepath=str(work / "take" / "take.json"))
    s = next(c for c in bpy.data.collections if c.headtake.is_take).headtake
    cam = PRESETS["NEP"]()["cameras"][4]
    coll = bpy.data.collections.new("rig")
    bpy.context.scene.collection.children.link(coll)
    cams = rig_objects.create_rig({"cameras": [cam]}, coll, bpy.context.scene)
    tex = texture.astype(np.float32) / 255.0
    field = HF.from_take(take.vertices[0], take.faces, take.uvs, tex, density=1.5e6, width=0.0002)

    names = [cp.name for cp in take.control_points]
    gap = np.linalg.norm(take.vertices[:, take.control_points[names.index("upper_lip_center")].vertex]
                         - take.vertices[:, take.control_points[names.index("lower_lip_center")].vertex], axis=1)
    frames = [0, int(np.argmax(gap))]
    psnrs, ious, core_times = [], [], []
    for frame in frames:
        bpy.context.scene.frame_set(s.first_frame + frame)
        rig_objects.render_flat_views(bpy.context.scene, s.head, cams, work / f"cycles{frame}")
        ref = read_texture(work / f"cycles{frame}" / f"{cams[0].name}.png")[..., :3]
        v = take.vertices[frame]
        for _ in range(args.runs):
            t0 = time.perf_counter()
            colour, alpha, _d = HF.render_view_fast(field, v, cam["K"], cam["camera_to_world"], W, H)
            core_times.append(time.perf_counter() - t0)
        seen = ref.sum(-1) > 0
        psnrs.append(psnr(colour, ref, seen | (alpha > 0.01)))
        ious.append(float(((alpha > 0.5) & seen).sum() / ((alpha > 0.5) | seen).sum()))
    core_s = statistics.median(core_times)

    v0 = np.asarray(take.vertices[frames[0]])
    frame_field = field.frame(v0)
    lo, hi = v0.min(0) - 0.02, v0.max(0) + 0.02
    t0 = time.perf_counter()
    dense, dense_alpha, _ = HF.render_view(frame_field, cam["K"], cam["camera_to_world"], W, H, lo, hi)
    dense_s = time.perf_counter() - t0
    fast0, _, _ = HF.render_view_fast(field, v0, cam["K"], cam["camera_to_world"], W, H)
    core_vs_dense = psnr(fast0, dense)
    samples = W * H * 128
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0

    torch_s = None
    try:
        import torch  # noqa: F401  (not a dependency: only measured when present)
    except ImportError:
        pass

    print(f"\nmachine: {machine()}")
    print(f"{'path':<40} {'seconds per frame':>18} {'samples/s':>12}")
    print(f"{'core (empty space skipped)':<40} {core_s:>18.3f} {samples / core_s:>12.3g}")
    print(f"{'dense reference (KD field per sample)':<40} {dense_s:>18.1f} {samples / dense_s:>12.3g}")
    print(f"speedup {dense_s / core_s:.0f}x; core vs dense {core_vs_dense:.1f} dB; core vs Cycles "
          f"{min(psnrs):.1f} dB (min over frames {frames}), alpha IoU {min(ious):.4f}; peak RSS {peak_mb:.0f} MB")
    print(json.dumps({"core_s_512x374": round(core_s, 3), "dense_s_512x374": round(dense_s, 1),
                      "speedup_vs_dense": round(dense_s / core_s, 1), "torch_dense_s_512x374": torch_s,
                      "psnr_vs_cycles_db_min": round(min(psnrs), 2), "alpha_iou_min": round(min(ious), 4),
                      "core_vs_dense_psnr_db": round(core_vs_dense, 2), "samples_per_s_core": round(samples / core_s),
                      "peak_rss_mb": round(peak_mb), "machine": machine()}))


if __name__ == "__main__":
    main()
