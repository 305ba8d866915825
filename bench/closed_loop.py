"""Benchmark of the in-process closed loop against the compiled dynamics alone (issue 18).

Same physics, same steps: ``run_closed_loop(scenario, strokes=S)`` (the nodes' cores in one process:
sensor, controller, gate, perturbations, stroke-by-stroke integration) against the compiled integrator
alone flying the same commands stroke by stroke (``FastDynamics.integrate`` per stroke, the commands the
loop applied, no sensor, no controller). Both are timed in this run (best of ``--repeat``), so the ratio
holds on a loaded machine. Then the batch (``flap_ros.core.batch.run_batch``): insect-strokes per second
with N = ``--batch`` insects over ``--workers`` processes against N = 1 in one process.

Prints one JSON object: ``closed_loop_over_core`` (wall of the dynamics alone / wall of the closed
loop), ``closed_loop_real_time_factor``, ``core_real_time_factor``, ``reference_over_core`` (the
per-sample Python sensor path, ``run_closed_loop(reference=True)``), ``batch_speedup_64`` and context.
"""
from __future__ import annotations

import argparse
import json
import os
import time


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="kick_wx")
    ap.add_argument("--strokes", type=int, default=300)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--batch", type=int, default=64, help="insects of the batch figure (0: skip it)")
    ap.add_argument("--batch-strokes", type=int, default=60)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = ap.parse_args(argv)

    import numpy as np

    from flap_ros.core.closed_loop import run_closed_loop
    from flap_ros.core.commands import N_COMMAND
    from flap_ros.core.controller import load_controller_gains
    from flap_ros.core.lockstep import stroke_start_s
    from flap_ros.core.params import load_insect
    from flap_ros.core.physics_stepper import PhysicsStepper
    from flap_ros.core.scenario import load_scenario

    sc = load_scenario(args.scenario)
    insect = load_insect(None)
    gains = load_controller_gains(sc.gains_path())
    kw = dict(strokes=args.strokes, insect=insect, gains=gains)
    res = run_closed_loop(sc, **kw)                       # compile / load caches
    run_closed_loop(sc, reference=True, strokes=2, insect=insect, gains=gains)

    def best(fn, repeat):
        b = float("inf")
        for _ in range(repeat):
            t = time.perf_counter()
            fn()
            b = min(b, time.perf_counter() - t)
        return b

    st = PhysicsStepper.from_insect(insect)
    fd, S, T = st.fd, st.steps_per_stroke, st.period_s
    cmds = res.commands
    K = cmds.shape[0]

    def core():
        x = st.x0.copy()
        u_prev = np.zeros(N_COMMAND)
        for n in range(K):
            u = cmds[n]
            tr = fd.integrate(x, stroke_start_s(n, T) if n else 0.0, S, [u, u], u_before=u_prev)
            x = tr.x[-1]
            u_prev = u

    wall_core = wall_loop = float("inf")
    for _ in range(args.repeat):          # interleaved, so that both see the same load
        wall_core = min(wall_core, best(core, 1))
        wall_loop = min(wall_loop, best(lambda: run_closed_loop(sc, **kw), 1))
    n_ref = max(10, args.strokes // 10)
    wall_ref = best(lambda: run_closed_loop(sc, reference=True, strokes=n_ref, insect=insect, gains=gains), 1)
    sim_s = K * T
    out = {
        "closed_loop_over_core": wall_core / wall_loop,
        "closed_loop_real_time_factor": sim_s / wall_loop,
        "core_real_time_factor": sim_s / wall_core,
        "reference_over_core": (wall_core / K * n_ref) / wall_ref,
        "scenario": args.scenario,
        "strokes": K,
        "steps_per_stroke": S,
        "wall_closed_loop_s": wall_loop,
        "wall_core_s": wall_core,
        "wall_reference_s_per_stroke": wall_ref / n_ref,
    }
    if args.batch:
        from flap_ros.core.batch import BatchMember, run_batch
        members = [BatchMember(args.scenario, seed=i, strokes=args.batch_strokes) for i in range(args.batch)]
        run_batch(members[:2 * args.workers], workers=args.workers)     # start the pool (spawned workers)
        n1 = min(4, args.batch)
        w1 = best(lambda: run_batch(members[:n1], workers=1), 1) / n1
        t = time.perf_counter()
        run_batch(members, workers=args.workers)
        wN = time.perf_counter() - t
        out.update({"batch_speedup_64" if args.batch == 64 else f"batch_speedup_{args.batch}": (args.batch / wN) / (1 / w1),
                    "batch_insect_strokes_per_s": args.batch * args.batch_strokes / wN,
                    "single_insect_strokes_per_s": args.batch_strokes / w1, "batch_workers": args.workers})
    print(json.dumps(out))


if __name__ == "__main__":
    main()
