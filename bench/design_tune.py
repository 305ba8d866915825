"""Benchmark of ``flap-ros design tune`` (issue 18): its wall time, and the same in strokes of the compiled core.

Runs :func:`flap_ros.control.flown_tuning.tune_flown` (what ``flap-ros design tune`` runs: CMA-ES, one
evaluation = the hover and the six small kicks flown as one :class:`flap_ros.core.batch.BatchTree`, a generation
one batch over ``--workers`` processes) with ``--evaluations`` (default 45: the start and four generations of 11), and
times the compiled dynamics alone stroke by stroke in this process before and after (the faster of the two), so
the figures carry over to a machine with another load:

- ``tune_wall_s``: wall time of the tuning (the worker pool started inside, as in the command);
- ``evaluation_s``: one evaluation (the shipped gains) flown in this process (its periodic hover solved
  before, as the warm-up leaves it), and ``strokes_per_evaluation`` (the strokes of physics it flies, counted:
  on the shipped loop, periodic from its start, the six kick runs of 2 + 150 strokes against their own first
  stroke, each stopped once settled, :mod:`flap_ros.core.settle`, unless ``--full-runs``; the other protocol's count
  is ``strokes_per_evaluation_full`` or ``_settled``); ``solve_strokes`` and
  ``solve_s``: the strokes and time of the periodic-hover solve every new candidate adds (the shipped gains'
  solved anew by the tuning's linearised solve, its physics' Jacobian known, as in a worker after its first);
- ``core_stroke_s``: one stroke of the compiled dynamics alone (hover commands);
- ``first_generation_s`` (the start, the first generation and the worker pool's start: spawned processes that
  import and load the compiled kernels) and ``steady_s_per_evaluation`` (wall per evaluation over the later
  generations);
- ``tune_600_estimate_s``: ``first_generation_s`` plus the other evaluations of 600 at the steady rate;
- ``tune_600_in_core_strokes``: that estimate over ``core_stroke_s``;
- the same in CPU time, which a machine shared with other jobs does not inflate by time-slicing:
  ``evaluation_cpu_s`` over ``core_stroke_cpu_s`` (``evaluation_in_core_strokes_cpu``: an evaluation's cost in
  strokes of the bare core), and ``tune_cpu_s`` (this process and its workers, pool start included) per evaluation
  in core strokes (``tune_cpu_in_core_strokes_per_evaluation``). Times a machine's own core stroke (T over its
  ``bench/dynamics.py`` real-time factor) and 600 / 2 workers, it gives the 600-evaluation wall time of an idle
  2-core machine.

Usage: ``python bench/design_tune.py [--evaluations 45] [--workers 2] [--full-runs]``
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time


def core_stroke_s(strokes: int = 60, repeat: int = 3, clock=time.perf_counter) -> float:
    """Time of one stroke of the compiled dynamics alone (hover commands, stroke by stroke), by ``clock``."""
    import numpy as np

    from flap_ros.core.lockstep import stroke_start_s
    from flap_ros.core.physics_stepper import PhysicsStepper

    st = PhysicsStepper.from_insect(None)
    fd, S, T = st.fd, st.steps_per_stroke, st.period_s
    u = np.zeros(5)
    fd.integrate(st.x0.copy(), 0.0, 2, [u, u])
    best = float("inf")
    for _ in range(repeat):
        x = st.x0.copy()
        t = clock()
        for n in range(strokes):
            x = fd.integrate(x, stroke_start_s(n, T) if n else 0.0, S, [u, u], u_before=u).x[-1]
        best = min(best, clock() - t)
    return best / strokes


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--evaluations", type=int, default=45)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--full-runs", action="store_true",
                    help="fly every kick run in full (design tune --full-runs), not stopped once settled")
    args = ap.parse_args(argv)
    settle = not args.full_runs

    import yaml

    from flap_ros.control import flown_tuning as ft
    from flap_ros.control.design_pd import design_pd, modal_structure
    from flap_ros.core.batch import shutdown
    from flap_ros.core.controller import default_gains_path
    from flap_ros.core.params import load_insect
    from flap_ros.flight.cycle import CycleAverager

    import resource

    from flap_ros.core import periodic_hover as ph
    from flap_ros.core.laws import gains_from_data
    from flap_ros.core.physics_stepper import PhysicsStepper

    load0 = os.getloadavg()
    core0, cpu0 = core_stroke_s(), core_stroke_s(clock=time.process_time)
    with open(default_gains_path()) as fh:
        start = yaml.safe_load(fh)
    ft.flown_restoring(start)                                     # warm: kernels, caches
    flown = [0]
    stroke = PhysicsStepper.integrate_stroke

    def counted(self, command):                                   # the strokes of physics, counted
        flown[0] += 1
        return stroke(self, command)

    PhysicsStepper.integrate_stroke = counted
    try:
        ft.flown_restoring(start, settle=not settle)
        strokes_other, flown[0] = flown[0], 0
        t, c = time.perf_counter(), time.process_time()
        ft.flown_restoring(start, settle=settle)
        evaluation_s, evaluation_cpu_s = time.perf_counter() - t, time.process_time() - c
        strokes, flown[0] = flown[0], 0
        ph._CACHE.clear()                   # the solve of a new candidate (the physics' Jacobian kept, as in a worker)
        t = time.perf_counter()
        ph.periodic_hover(load_insect(None), gains_from_data(start), solver="linearised")
        solve_s, solve_strokes = time.perf_counter() - t, flown[0]
    finally:
        PhysicsStepper.integrate_stroke = stroke
    ru0 = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    rep = design_pd(CycleAverager.from_insect(load_insect(None), n_samples=256), sampled_report=False)["report"]
    W, P = modal_structure(rep)
    marks = []                                              # (evaluations so far, wall s) after each generation
    t = time.perf_counter()
    res = ft.tune_flown(start, W, P, evaluations=args.evaluations, workers=args.workers, settle=settle,
                        progress=lambda n, total, best: marks.append((n, time.perf_counter() - t)))
    tune_wall_s = time.perf_counter() - t
    shutdown()                                              # the workers' CPU time counts once they exited
    ru1 = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    tune_cpu_s = sum((b.ru_utime + b.ru_stime) - (a.ru_utime + a.ru_stime) for a, b in zip(ru0, ru1))
    core = min(core0, core_stroke_s())
    core_cpu = min(cpu0, core_stroke_s(clock=time.process_time))
    # the first generation also starts the worker pool (spawned processes import and load the kernels):
    # the steady rate is that of the later generations
    later = [(n1 - n0, t1 - t0) for (n0, t0), (n1, t1) in zip(marks, marks[1:])]
    per_eval = sum(dt for _, dt in later) / sum(dn for dn, _ in later) if later else tune_wall_s / res.evaluations
    first = marks[0][1] if marks else tune_wall_s
    est = first + per_eval * max(0, 600 - (marks[0][0] if marks else 0))
    out = {"evaluations": res.evaluations, "workers": args.workers, "tune_wall_s": tune_wall_s,
           "evaluation_s": evaluation_s, "strokes_per_evaluation": strokes, "solve_strokes": solve_strokes,
           "settle": settle, "strokes_per_evaluation_full" if settle else "strokes_per_evaluation_settled": strokes_other,
           "solve_s": solve_s, "solve_in_core_strokes": solve_s / core, "core_stroke_s": core,
           "evaluation_in_core_strokes": evaluation_s / core, "evaluation_cpu_s": evaluation_cpu_s,
           "core_stroke_cpu_s": core_cpu, "evaluation_in_core_strokes_cpu": evaluation_cpu_s / core_cpu,
           "tune_cpu_s": tune_cpu_s, "tune_cpu_in_core_strokes_per_evaluation": tune_cpu_s / core_cpu / res.evaluations,
           "first_generation_s": first, "steady_s_per_evaluation": per_eval, "generations": len(marks),
           "tune_600_estimate_s": est, "tune_600_in_core_strokes": est / core,
           "objective": res.objective, "start_objective": res.start_objective,
           "load_average_1min": [load0[0], os.getloadavg()[0]]}
    sys.stdout.write(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
