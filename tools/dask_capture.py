"""Captures on a Dask cluster (tools/capture.py --dask): one task per take frame, run by any worker.

Each task starts its own Blender process (tools/capture.py on just that frame's (frame, camera)
jobs, no manifest), so a worker never imports bpy: bpy is not thread-safe and a crashed or killed
Blender takes only its own task down. The per-job seeds (core/capture.job_seed) make the files the
same bytes on any worker; files are written atomically, so a killed task leaves nothing half-written
that looks finished. A task that fails is retried (`retries`); a frame that fails on every try is
split into one task per camera, so only the jobs that truly fail are reported. The client writes the
calibrations and manifest afterwards, as a serial capture resumed over finished files would.

Dask (`dask[distributed]`) is a headless dependency: the extension never imports this module.
"""

from __future__ import annotations

import heapq
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CAPTURE_TOOL = ROOT / "tools" / "capture.py"


def _die_with_parent() -> None:
    """In the Blender child: get SIGKILL when the worker dies, so a killed worker leaves no orphan."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except OSError:
        pass  # not Linux: the orphan finishes its frame, writing the same bytes atomically


def run_jobs(tool_argv: list[str], jobs: list[list]) -> tuple[list[list], float]:
    """On a worker: render `jobs` [[frame, camera], ...] in one Blender process; returns them and
    the task's wall seconds (Blender's start included)."""
    started = time.perf_counter()
    cmd = [sys.executable, str(CAPTURE_TOOL), *tool_argv, "--jobs", json.dumps(jobs), "--no-finish"]
    proc = subprocess.run(
        cmd,
        capture_output=True,
        text=True,
        preexec_fn=_die_with_parent if os.name == "posix" else None,
    )
    if proc.returncode != 0:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-3:]
        raise RuntimeError(f"on {socket.gethostname()}: exit {proc.returncode}: {' | '.join(tail)}")
    return jobs, time.perf_counter() - started


def check_worker(readable: list[str], out: str) -> list[str]:
    """On a worker: what it cannot do (read each of `readable`, run the tool, write into `out`)."""
    problems = []
    for path in [str(CAPTURE_TOOL), *readable]:
        if not os.access(path, os.R_OK):
            problems.append(f"cannot read {path}")
    try:
        Path(out).mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=out, prefix=".headtake-farm-probe-")  # write access, no data
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        problems.append(f"cannot write into {out}: {exc.strerror or exc}")
    return problems


def connect(address: str | None, workers: int):
    """A distributed Client: to the scheduler at `address`, or to a new LocalCluster of `workers`
    process workers running one task each (nthreads=1)."""
    from distributed import Client, LocalCluster

    if address:
        return Client(address, timeout="30s")
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
    return Client(cluster)


def capture(
    client,
    tool_argv: list[str],
    jobs: list[tuple[int, str]],
    readable: list[Path],
    out: Path,
    retries: int = 2,
    progress=print,
) -> list[tuple[int, str, str]]:
    """Run `jobs` (frame, camera) on the cluster, one task per frame; returns the jobs that failed on
    every try as (frame, camera, error). Raises ValueError, before any job, if a worker cannot read
    the take or write the output."""
    import cloudpickle
    from distributed import as_completed

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # workers need not import tools/
    found = client.run(check_worker, [str(p) for p in readable], str(out))
    bad = [f"worker {w}: {'; '.join(p)}" for w, p in sorted(found.items()) if p]
    if not found:
        raise ValueError("the Dask cluster has no workers")
    if bad:
        raise ValueError("workers must see the take and the output folder: " + ". ".join(bad))
    by_frame: dict[int, list] = {}
    for frame, camera in jobs:
        by_frame.setdefault(frame, []).append([frame, camera])

    def submit(batch, key):
        return client.submit(run_jobs, tool_argv, batch, key=key, retries=retries, pure=False)

    futures = [submit(b, f"capture-frame-{f:05d}") for f, b in by_frame.items()]
    total, done, failed = len(jobs), 0, []
    pending = as_completed(futures)
    for future in pending:
        batch = (
            by_frame.get(int(future.key.rsplit("-", 1)[1]))
            if future.key.startswith("capture-frame-")
            else None
        )
        if future.status == "finished":
            finished, seconds = future.result()
            done += len(finished)
            progress(f"capture: {done}/{total} jobs ({future.key} done in {seconds:.2f} s)")
        elif batch is not None and len(batch) > 1:  # a frame failed: retry its cameras one by one
            progress(f"capture: {future.key} failed ({future.exception()}); its cameras one by one")
            for frame, camera in batch:
                pending.add(submit([[frame, camera]], f"capture-job-{frame:05d}-{camera}"))
        else:
            job = batch[0] if batch else None
            frame, camera = job if job else _job_of(future.key)
            failed.append((frame, camera, str(future.exception())))
            done += 1
            progress(f"capture: {done}/{total} jobs (frame {frame} camera {camera} FAILED)")
    return failed


def _job_of(key: str) -> tuple[int, str]:
    """'capture-job-00003-cam_04' -> (3, 'cam_04')."""
    _, _, frame, camera = key.split("-", 3)
    return int(frame), camera


def simulate_makespan(task_seconds: list[float], tasks: int, workers: int, dispatch_seconds: float) -> float:
    """Wall seconds for `tasks` tasks on `workers` workers, each task taking the measured durations
    in turn, the scheduler handing out one task per `dispatch_seconds` (its measured per-task cost,
    serial in one scheduler): list scheduling onto the earliest free worker."""
    free = [0.0] * workers  # when each worker is next free (a heap)
    end = 0.0
    for k in range(tasks):
        start = max(heapq.heappop(free), (k + 1) * dispatch_seconds)
        finish = start + task_seconds[k % len(task_seconds)]
        heapq.heappush(free, finish)
        end = max(end, finish)
    return end
