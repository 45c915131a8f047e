"""Benchmark: Place NeP Control Points on a head of NeP's size (core only, no Blender).

    .venv/bin/python benchmarks/place_control_points.py [--vertices 36942]

The target is the sample head remeshed at --vertices with its eyes open, scaled anisotropically,
bent, turned 20 degrees and moved 1.6 m up; each template point's true place is known (carried by
the same reshaping). Cases: five landmarks given (the vertex nearest each true landmark), and
estimated. Prints a table (seconds, mean and max distance of the placed vertices from the true
places, the estimated landmarks' errors), then one JSON line with `place_control_points_s`.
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


def reshape(p):
    import numpy as np

    p = np.asarray(p, np.float64) * np.array([1.08, 0.94, 1.05])
    p[:, 0] += 0.8 * p[:, 2] ** 2
    p[:, 1] += 1.5 * p[:, 0] ** 2
    a = np.radians(20.0)
    r = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])
    return p @ r.T + np.array([0.02, -0.01, 1.6])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vertices", type=int, default=36942)
    args = parser.parse_args(argv)
    import package

    package.load()
    import numpy as np

    from headtake.core import placement as P
    from headtake.sample_scenes import head as H
    from headtake.sample_scenes import sample_take as S

    started = time.perf_counter()
    template = S.template_head(10000)
    template_s = time.perf_counter() - started
    head = H.build_head(args.vertices)
    target = reshape(S.Performance(head).eyes(head.vertices.copy(), 1.0))
    truth = reshape(template.vertices[[cp.vertex for cp in template.points]])
    names = [cp.name for cp in template.points]
    true_lm = np.array(
        [int(np.argmin(np.linalg.norm(target - truth[names.index(n)], axis=1))) for n in P.LANDMARKS]
    )
    rows, out = [], {"vertices": args.vertices, "template_s": round(template_s, 2)}
    for case, landmarks in (("landmarks", true_lm), ("estimated", None)):
        t0 = time.perf_counter()
        placed = P.place_control_points(template, target, head.faces, landmarks)
        seconds = time.perf_counter() - t0
        err = 1e3 * np.linalg.norm(target[placed.vertices] - truth, axis=1)
        lm_err = 1e3 * np.linalg.norm(target[placed.landmarks] - target[true_lm], axis=1)
        rows.append((case, seconds, err.mean(), err.max(), lm_err))
        out[f"{case}_s"] = round(seconds, 2)
        out[f"{case}_mean_mm"] = round(float(err.mean()), 3)
        out[f"{case}_max_mm"] = round(float(err.max()), 3)
        if case == "estimated":
            out["estimated_landmark_errors_mm"] = [round(float(e), 2) for e in lm_err]
    print(f"{platform.processor() or platform.machine()}, Python {platform.python_version()}")
    print("| case | seconds | mean error (mm) | max error (mm) | landmark errors (mm) |")
    print("|---|---|---|---|---|")
    for case, seconds, mean, worst, lm_err in rows:
        print(
            f"| {case} | {seconds:.1f} | {mean:.2f} | {worst:.2f} | {', '.join(f'{e:.1f}' for e in lm_err)} |"
        )
    out["place_control_points_s"] = round(
        template_s + out["landmarks_s"], 2
    )  # the template is built each time
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
