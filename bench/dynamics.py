"""Benchmark of the compiled wing-body dynamics (issue 3): free flight of the bumblebee.

Prescribed hover kinematics (the shipped config), CDAM aerodynamics (thesis variant, both wings and
the body), gravity, 100 strokes at 100 RK4 steps per stroke, in-process (no ROS). Prints one JSON
object:

- ``real_time_factor``: simulated seconds per wall-clock second of the integration;
- ``steps_per_second``: RK4 steps per wall-clock second;
- ``aero_fraction``: share of the integration time spent in aerodynamics, estimated as
  1 - t(vacuum) / t(CDAM) for the same run without aerodynamics;

plus context (compile/cache-load time, the reference numpy implementation's steps per second on a
short run, and the ratio). Timings are the best of ``--repeat`` runs.
"""
from __future__ import annotations

import argparse
import json
import time


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--strokes", type=int, default=100)
    ap.add_argument("--steps-per-stroke", type=int, default=100)
    ap.add_argument("--n-elements", type=int, default=20)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)

    from flap_ros.core.dynamics import initial_state
    from flap_ros.core.insect_model import params_from_insect
    from flap_ros.core.dynamics_fast import FastDynamics, warm_up
    from flap_ros.core.integrator import integrate

    t_compile = warm_up()
    par = params_from_insect(n_elements=args.n_elements, steps_per_stroke=args.steps_per_stroke)
    par_vac = params_from_insect(aerodynamics=False, steps_per_stroke=args.steps_per_stroke)
    n = args.strokes * args.steps_per_stroke
    x0 = initial_state(par)
    out = {}
    for name, p in (("cdam", par), ("vacuum", par_vac)):
        fd = FastDynamics(p)
        fd.integrate(x0, 0.0, 2)                # compile this specialization / load the cache
        best = float("inf")
        for _ in range(args.repeat):
            t = time.perf_counter()
            tr = fd.integrate(x0, 0.0, n)
            best = min(best, time.perf_counter() - t)
        out[name] = (best, tr)
    wall, tr = out["cdam"]
    wall_vac = out["vacuum"][0]
    sim_s = n * par.step_s
    n_ref = 2 * args.steps_per_stroke // 10
    t = time.perf_counter()
    integrate(par, x0, 0.0, n_ref)
    ref_sps = n_ref / (time.perf_counter() - t)
    result = {
        "real_time_factor": sim_s / wall,
        "steps_per_second": n / wall,
        "aero_fraction": max(0.0, 1.0 - wall_vac / wall),
        "strokes": args.strokes,
        "steps_per_stroke": args.steps_per_stroke,
        "n_blade_elements": args.n_elements,
        "simulated_s": sim_s,
        "wall_s": wall,
        "compile_or_cache_load_s": t_compile,
        "reference_numpy_steps_per_second": ref_sps,
        "speedup_vs_reference": (n / wall) / ref_sps,
        "final_height_m": float(tr.x[-1, 2]),
    }
    print(json.dumps(result))


if __name__ == "__main__":
    main()
