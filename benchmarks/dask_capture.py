"""Benchmark: captures on a local Dask cluster against the same jobs run serially, and a makespan
simulation for farms of 10, 100 and 1,000 workers.

    .venv/bin/python benchmarks/dask_capture.py [--frames 2] [--samples 16] [--workers 2]

The 10,000-vertex sample take from NeP's rig (512 x 374, 12 cameras) with every output. Serial: one
tools/capture.py process rendering with every core (Cycles' AUTO threads); Dask: --workers process workers,
each Blender with one render thread (--deterministic), so both use the same total threads.
dask_overhead_fraction = Dask wall time / serial wall time - 1 (target <= 0.05). The scheduler's
per-task cost is measured on the same cluster size with empty tasks; the simulation replays the
measured per-frame task times (Blender's start included) for a 1,000-frame take. Prints a table,
then one JSON line.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tools"))
TOOL = ROOT / "tools" / "capture.py"


def timed(cmd: list[str]) -> tuple[float, str]:
    started = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True)
    seconds = time.perf_counter() - started
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{done.stderr[-2000:]}")
    return seconds, done.stdout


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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=2)
    parser.add_argument("--samples", type=int, default=16)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()

    import package

    package.load()
    import dask_capture

    from headtake.core.take import write_take
    from headtake.sample_scenes.sample_take import build_sample_take

    root = Path(tempfile.mkdtemp(prefix="headtake-dask-bench-"))
    take, _texture, _truth = build_sample_take(vertex_count=10000, frame_count=max(args.frames, 2))
    write_take(take, root / "take")
    common = [sys.executable, str(TOOL), str(root / "take")]
    options = ["--preset", "NEP", "--frames", f"0:{args.frames}", "--samples", str(args.samples)]
    # Serial: one Blender, Cycles' AUTO threads (every core: the same total as --workers = cores).
    serial_s, _ = timed([*common, str(root / "serial"), *options])
    dask_s, out = timed(
        [*common, str(root / "dask"), *options, "--deterministic", "--dask", "--workers", str(args.workers)]
    )
    task_s = [float(s) for s in re.findall(r"done in ([0-9.]+) s", out)]
    images = args.frames * 12
    dispatch = dispatch_seconds(args.workers)
    frames_1000 = 1000
    serial_total = sum(task_s[k % len(task_s)] for k in range(frames_1000))
    sim = {
        w: serial_total / dask_capture.simulate_makespan(task_s, frames_1000, w, dispatch)
        for w in (10, 100, 1000)
    }
    result = {
        "dask_images_per_min_512x374": images / dask_s * 60,
        "serial_images_per_min_512x374": images / serial_s * 60,
        "dask_overhead_fraction": dask_s / serial_s - 1,
        "dask_task_seconds": task_s,
        "dask_dispatch_ms_per_task": dispatch * 1000,
        "dask_sim_speedup_10": sim[10],
        "dask_sim_speedup_100": sim[100],
        "dask_sim_speedup_1000": sim[1000],
        "workers": args.workers,
        "frames": args.frames,
        "samples": args.samples,
    }
    for key, value in result.items():
        print(f"{key:34s} {value}")
    print(json.dumps(result))


if __name__ == "__main__":
    main()
