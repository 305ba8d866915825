"""Benchmark: sweep throughput with 1 and 2 local workers (prints one JSON object).

Runs the same grid twice through flap_ros.studies.sweep.run_sweep (fresh output folders, so nothing
is resumed): with one worker process and with two. ``ratio`` = points_per_min_2 / points_per_min_1.

The representative point is the hinge study's (flap_ros.studies.hinge_study:hinge_point: tethered
hover with passive elevation and feathering run to a periodic state, then analysed; what
``flap-ros sweep hinge`` runs), over a grid of elevation and feathering stiffnesses in air with its
default settings. ``--function``/``--param`` run any other point function and grid. The load average
before and after is printed too: a ratio well below 2 on two cores means other processes held a core.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from flap_ros.studies import sweep  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--function", default="flap_ros.studies.hinge_study:hinge_point")
    ap.add_argument("--param", action="append", default=None, metavar="NAME=RANGE")
    a = ap.parse_args(argv)
    params = a.param or ["k_theta_k0=50:1000:16:log", "k_eta_k0=1,2,4"]
    axes = {p.split("=", 1)[0]: sweep.parse_range(p.split("=", 1)[1]) for p in params}
    points = sweep.grid(axes)
    # warm up in this process (imports, compiled kernels): forked workers inherit it, as does the
    # in-process single-worker run, so both measure steady-state throughput
    sweep.run_point(a.function, points[0])
    out = {"function": a.function, "points": len(points), "cpu_count": os.cpu_count(),
           "load_avg_1min_before": round(os.getloadavg()[0], 2)}
    for n in (1, 2):
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            res = sweep.run_sweep(a.function, points, d, workers=n, progress=False)
            wall = time.perf_counter() - t0
        out[f"points_per_min_{n}"] = round(60.0 * len(points) / wall, 2)
        out[f"failed_{n}"] = res.failed
    out["ratio"] = round(out["points_per_min_2"] / out["points_per_min_1"], 3)
    out["load_avg_1min_after"] = round(os.getloadavg()[0], 2)   # other processes share the cores
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
