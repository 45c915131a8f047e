"""Benchmark: captures on a local Dask cluster against the same jobs run serially and against a bare
Blender render loop, all in one run, and a makespan simulation for farms of 10, 100 and 1,000 workers.

    .venv/bin/python benchmarks/dask_capture.py [--frames 4] [--samples 16] [--workers 2]

The 10,000-vertex sample take from NeP's rig (512 x 374, 12 cameras) with every output. Serial: one
tools/capture.py process rendering with every core (Cycles' AUTO threads). Two Dask runs, each with the
same total threads: a cluster of one worker whose Blender renders with every core (the recipes' one
worker per machine: dask_overhead_fraction = its wall time / mean serial wall time - 1, target <= 0.05,
what the farm itself adds), and --workers process workers each with one render thread
(--deterministic; dask_overhead_fraction_one_thread_workers: that, plus what processes cost against
threads in Cycles). The serial run is made before and after the Dask ones (the machine may be shared:
its load changes); the same ratios in CPU seconds of all the processes of each run
(dask_cpu_overhead_fraction*: less swayed by other work on a shared machine than wall time). The bare loop:
one Blender rendering the same views as plain PNGs (no passes, no writers), every core. The Dask run's
own lines give where its time goes: the cluster's start, each worker's Blender start (once per worker:
it renders all its tasks), the tasks, the client's calibrations and manifest. The scheduler's per-task
cost is measured on the same cluster size with empty tasks; the simulation replays the measured task
times, with one Blender start per worker, for a 1,000-frame take. Prints a table, then one JSON line.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tools"))
TOOL = ROOT / "tools" / "capture.py"

# The bare loop: the same take, NeP's rig placed as tools/capture.py places it, plain PNG renders.
BARE = """
import sys, time
sys.path.insert(0, {tools!r})
import package
ext = package.load()
import bpy
bpy.ops.wm.read_factory_settings(use_empty=True)
ext.register()
from headtake.addon import rig_objects
from headtake.core import cameras
bpy.ops.headtake.import_take(filepath={take!r})
s = next(c for c in bpy.data.collections if c.headtake.is_take).headtake
rig, _head = rig_objects.place_around_head(bpy.context, s, cameras.PRESETS["NEP"](), 0)
scene = bpy.context.scene
coll = bpy.data.collections.new("bare")
scene.collection.children.link(coll)
cams = rig_objects.create_rig(rig, coll, scene)
scene.render.engine = "CYCLES"
scene.cycles.samples = {samples}
scene.cycles.use_denoising = False
scene.cycles.use_adaptive_sampling = False
scene.render.film_transparent = True
scene.render.image_settings.file_format = "PNG"
started = time.perf_counter()
for f in range({frames}):
    scene.frame_set(s.first_frame + f)
    for cam in cams:
        scene.camera = cam
        scene.render.filepath = {out!r} + f"/{{cam.name}}_{{f}}.png"
        bpy.ops.render.render(write_still=True)
print("bare-seconds", time.perf_counter() - started)
"""


def cpu_of_children() -> float:
    """CPU seconds (user + system) of every ended and reaped process below this one."""
    used = resource.getrusage(resource.RUSAGE_CHILDREN)
    return used.ru_utime + used.ru_stime


def timed(cmd: list[str]) -> tuple[float, str, float]:
    """Wall seconds, stdout and CPU seconds of `cmd` with all its processes (the Dask run's client,
    cluster, workers and their Blender processes are all reaped before it ends)."""
    started, cpu = time.perf_counter(), cpu_of_children()
    done = subprocess.run(cmd, capture_output=True, text=True)
    seconds = time.perf_counter() - started
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{done.stderr[-2000:]}")
    return seconds, done.stdout, cpu_of_children() - cpu


def dispatch_seconds(workers: int, tasks: int = 400) -> float:
    """The scheduler's wall seconds per empty task on a local cluster of `workers`."""
    import dask_capture

    client = dask_capture.connect(None, workers)
    try:
        client.gather(client.map(abs, range(-20, 0), pure=False))  # warm the workers
        started = time.perf_counter()
        client.gather(client.map(abs, range(-tasks, 0), pure=False))
        return (time.perf_counter() - started) / tasks
    finally:
        cluster = client.cluster
        client.close()
        cluster.close()


def where_the_time_goes(out: str) -> dict:
    """The Dask run's lines: cluster start, Blender starts, task seconds (starts left out), finish."""
    tasks = re.findall(r"done in ([0-9.]+) s(?:, Blender started in ([0-9.]+) s)?", out)
    starts = [float(b) for _, b in tasks if b]
    return {
        "connect": float(re.search(r"connected in ([0-9.]+) s", out)[1]),
        "blender_starts": starts,
        "task_seconds": [float(a) - float(b or 0) for a, b in tasks],
        "finish": float(re.search(r"calibrations and manifest in ([0-9.]+) s", out)[1]),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=4)
    parser.add_argument("--samples", type=int, default=16)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()

    import package

    package.load()
    import dask_capture
    from import_take import machine

    from headtake.core.take import write_take
    from headtake.sample_scenes.sample_take import build_sample_take

    root = Path(tempfile.mkdtemp(prefix="headtake-dask-bench-"))
    take, _texture, _truth = build_sample_take(vertex_count=10000, frame_count=max(args.frames, 2))
    write_take(take, root / "take")
    load_before = os.getloadavg()
    common = [sys.executable, str(TOOL), str(root / "take")]
    options = ["--preset", "NEP", "--frames", f"0:{args.frames}", "--samples", str(args.samples)]
    (root / "bare").mkdir()
    bare_script = BARE.format(
        tools=str(ROOT / "tools"),
        take=str(root / "take" / "take.json"),
        samples=args.samples,
        frames=args.frames,
        out=str(root / "bare"),
    )
    _bare_wall, bare_out, _bare_cpu = timed([sys.executable, "-c", bare_script])
    bare_s = float(re.search(r"bare-seconds ([0-9.]+)", bare_out)[1])
    # Serial: one Blender, Cycles' AUTO threads (every core: the same total as --workers = cores).
    serial_before, _, cpu_before = timed([*common, str(root / "serial-1"), *options])
    # One worker per machine, Cycles' AUTO threads (every core): what the farm adds to the same
    # Blender doing the same jobs (the recipes' one worker per machine).
    whole_s, _whole_out, whole_cpu = timed(
        [*common, str(root / "dask-1"), *options, "--dask", "--workers", "1"]
    )
    dask_s, out, dask_cpu = timed(
        [*common, str(root / "dask"), *options, "--deterministic", "--dask", "--workers", str(args.workers)]
    )
    serial_after, _, cpu_after = timed([*common, str(root / "serial-2"), *options])
    load_after = os.getloadavg()
    serial_s = (serial_before + serial_after) / 2
    parts = where_the_time_goes(out)
    fixed = parts["connect"] + max(parts["blender_starts"], default=0.0) + parts["finish"]
    images = args.frames * 12
    dispatch = dispatch_seconds(args.workers)
    start = sum(parts["blender_starts"]) / max(len(parts["blender_starts"]), 1)
    frames_1000 = 1000
    task_s = parts["task_seconds"]
    serial_total = start + sum(task_s[k % len(task_s)] for k in range(frames_1000))
    sim = {
        w: serial_total / dask_capture.simulate_makespan(task_s, frames_1000, w, dispatch, start)
        for w in (10, 100, 1000)
    }
    result = {
        "dask_images_per_min_512x374": images / dask_s * 60,
        "dask_one_worker_images_per_min_512x374": images / whole_s * 60,
        "serial_images_per_min_512x374": images / serial_s * 60,
        "bare_images_per_min_512x374": images / bare_s * 60,
        "dask_overhead_fraction": whole_s / serial_s - 1,
        "dask_cpu_overhead_fraction": whole_cpu / ((cpu_before + cpu_after) / 2) - 1,
        "dask_one_worker_seconds": whole_s,
        "dask_overhead_fraction_one_thread_workers": dask_s / serial_s - 1,
        "dask_overhead_fraction_one_thread_workers_beyond_fixed": (dask_s - fixed) / serial_s - 1,
        "dask_cpu_overhead_fraction_one_thread_workers": dask_cpu / ((cpu_before + cpu_after) / 2) - 1,
        "cpu_seconds_serial_one_worker_one_thread_workers_serial": [
            cpu_before,
            whole_cpu,
            dask_cpu,
            cpu_after,
        ],
        "dask_vs_bare": dask_s / bare_s,
        "serial_vs_bare": serial_s / bare_s,
        "serial_seconds_before_after": [serial_before, serial_after],
        "dask_seconds": dask_s,
        "dask_cluster_start_seconds": parts["connect"],
        "dask_blender_start_seconds": parts["blender_starts"],
        "dask_finish_seconds": parts["finish"],
        "dask_fixed_seconds": fixed,
        "dask_task_seconds": task_s,
        "dask_dispatch_ms_per_task": dispatch * 1000,
        "dask_sim_speedup_10": sim[10],
        "dask_sim_speedup_100": sim[100],
        "dask_sim_speedup_1000": sim[1000],
        "workers": args.workers,
        "frames": args.frames,
        "samples": args.samples,
        "load_average_before_after": [round(load_before[0], 2), round(load_after[0], 2)],
        "machine": machine(),
    }
    for key, value in result.items():
        shown = [round(v, 2) for v in value] if isinstance(value, list) else value
        print(f"{key:38s} {round(shown, 3) if isinstance(shown, float) else shown}")
    print(json.dumps(result))


if __name__ == "__main__":
    main()
