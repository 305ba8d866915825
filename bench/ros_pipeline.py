"""Benchmark of the full ROS pipeline (issue 5): five node processes in lockstep over loopback DDS.

Runs ``flap-ros sim`` (:func:`flap_ros.ros.sim.run_simulation`: recorder, haltere, controller,
gust_injector, physics, each its own process, the localhost-only DDS profile, a recorded bag) on one
scenario and prints one JSON object:

- ``real_time_factor``: simulated time over wall time from the first state (t = 0, after discovery)
  to the end of the scenario, as the physics node measured it (start-up excluded);
- ``startup_s``: wall time from launching the processes to t = 0 (imports, compiled-kernel cache
  load, discovery, the start barrier's settle time);
- ``messages_per_s``: per topic, recorded messages over that same wall time;
- context: ``samples_per_stroke`` (state samples per stroke), ``strokes``, ``scenario``, the physics'
  split of its wall time (waiting for the lockstep / integrating / publishing), each process's CPU
  seconds, lockstep timeouts, and ``variants``: the same figures with other sample counts
  (``--also``, default 20);
- ``pipeline_over_core``: the pipeline's real-time factor over that of the compiled dynamics alone
  flying 100 strokes stroke by stroke in this process (``core_real_time_factor``, measured in the same
  run before and after the pipeline, the faster of the two); ``pipeline_over_node_integration``: the
  physics node's own integration time over the run's wall time (the same physics timed at the same
  moment, so it holds when the machine's load changes during the run); ``publish_fraction``: the
  physics node's publishing share of its integrate + publish time.
- ``without_visualizer``: the main run again without the visualizer node (``flap-ros sim --no-view``: the five
  processes of issue 18's target), with ``pipeline_over_core_without_visualizer`` (its real-time factor over the
  same ``core_real_time_factor``) and ``publish_fraction_without_visualizer``; and
  ``visualizer_rtf_ratio``: the real-time factor with the visualizer over that without it, the two runs
  alternated (``--view-pairs`` pairs, default 1) on the same machine, so the ratio survives a noisy one;
- ``fused``: the same scenario through the flight node (``flap-ros sim --fused --no-view``: physics, haltere,
  controller and gust injector in one process, the recorder in another) with ``pipeline_over_core_fused`` (its
  real-time factor over ``core_real_time_factor``), and ``fused_over_five_processes``: its real-time factor over that of
  the five processes run right after it (``--no-view``);
- ``pipeline_over_core_fused_same_moment`` and ``pipeline_over_core_without_visualizer_same_moment``: those two runs'
  real-time factors each over the mean of the core measured just before and just after it (``core_around_runs``):
  the machine's own speed moves by up to 2x from one minute to the next, and ``core_real_time_factor`` is the fastest
  core of the whole bench (every ratio keyed without ``_same_moment`` is over it: the conservative figure).

Usage: ``python bench/ros_pipeline.py [--scenario gust_1cos] [--strokes 220] [--samples 10] [--also 20]
[--view-pairs 1]``
"""
from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
from pathlib import Path


def one_run(scenario: str, strokes: int | None, samples: int, workdir: Path, view: bool = True, tag: str = "",
            fused: bool = False) -> dict:
    from flap_ros.bags import reader as br
    from flap_ros.ros.sim import run_simulation

    bag = workdir / f"bag_{samples}{'' if view else '_noview'}{'_fused' if fused else ''}{tag}"
    res = run_simulation(scenario, strokes=strokes, bag=bag, samples_per_stroke=samples, summarize=True, view=view,
                         fused=fused)
    rep = res.report
    wall = rep.get("sim_wall_s")
    with br.open_bag(bag) as b:
        diags = br.diagnostics(b, "/flap/diagnostics")
        counts = {t: i.message_count for t, i in sorted(b.topics.items())}
    fin = next((d for d in diags if d["name"] == "flap_ros/physics/run" and d["message"] != "started"), {})
    vals = fin.get("values", {})
    return {
        "real_time_factor": rep.get("real_time_factor"),
        "startup_s": rep.get("startup_s"),
        "messages_per_s": {t: (c / wall if wall else None) for t, c in counts.items()},
        "samples_per_stroke": samples,
        "strokes": rep.get("strokes_done"),
        "timeouts": rep.get("timeouts"),
        "physics_wall_s": {k: float(vals[f"wall_{k}_s"]) for k in ("wait", "integrate", "publish")
                           if f"wall_{k}_s" in vals},
        "run_wall_s": wall,
        "cpu_s": {k: v.get("cpu_s") for k, v in rep.get("processes", {}).items()},
        "exit": rep.get("exit"),
        "visualizer": view,
        "fused": fused,
        "recording_gaps": len((rep.get("recording") or {}).get("gaps") or []),
    }


def core_real_time_factor(strokes: int, repeat: int = 3) -> float:
    """Simulated over wall time of the compiled dynamics alone, hover commands, stroke by stroke
    (``bench/design_tune.py``'s ``core_stroke_s``)."""
    from design_tune import core_stroke_s      # bench/, the script's own directory

    from flap_ros.core.params import load_insect

    return load_insect().period_s / core_stroke_s(strokes, repeat)


def run_between_cores(args, work: Path, **kwargs) -> tuple[dict, tuple[float, float]]:
    """:func:`one_run` with ``kwargs``, and ``core_real_time_factor`` measured just before and just after it."""
    before = core_real_time_factor(100)
    r = one_run(args.scenario, args.strokes, args.samples, work, **kwargs)
    return r, (before, core_real_time_factor(100))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="gust_1cos")
    ap.add_argument("--strokes", type=int, default=None, help="default: the scenario's")
    ap.add_argument("--samples", type=int, default=10, help="state samples per stroke of the main figure")
    ap.add_argument("--also", type=int, nargs="*", default=[20], help="other samples per stroke to measure")
    ap.add_argument("--keep", default=None, help="keep the bags in this directory")
    ap.add_argument("--view-pairs", type=int, default=1, help="with/without-visualizer pairs for the ratio")
    args = ap.parse_args(argv)
    work = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="flap_ros_bench_"))
    work.mkdir(parents=True, exist_ok=True)
    try:
        core_before = core_real_time_factor(100)
        out = one_run(args.scenario, args.strokes, args.samples, work)
        out["scenario"] = args.scenario
        out["variants"] = [one_run(args.scenario, args.strokes, s, work) for s in args.also]
        core = max(core_before, core_real_time_factor(100))      # before and after: the faster (conservative)
        out["core_real_time_factor"] = core
        out["pipeline_over_core"] = (out["real_time_factor"] or 0.0) / core
        pw = out["physics_wall_s"]
        if pw.get("integrate") is not None and pw.get("publish") is not None:
            out["publish_fraction"] = pw["publish"] / (pw["integrate"] + pw["publish"])
        if pw.get("integrate") and out.get("run_wall_s"):
            # the same physics timed inside the pipeline, at the same moment: robust to a changing load
            out["pipeline_over_node_integration"] = pw["integrate"] / out["run_wall_s"]
        with_v, without = [out["real_time_factor"]], []
        for k in range(max(1, args.view_pairs)):
            nv = one_run(args.scenario, args.strokes, args.samples, work, view=False, tag=f"_{k}")
            without.append(nv["real_time_factor"])
            if k == 0:
                out["without_visualizer"] = nv
            if k + 1 < args.view_pairs:
                with_v.append(one_run(args.scenario, args.strokes, args.samples, work, tag=f"_{k}")["real_time_factor"])
        ok = [v for v in with_v + without if v]
        nv = out["without_visualizer"]
        # the five processes the issue names (recorder, haltere, controller, injector, physics): no visualizer
        out["pipeline_over_core_without_visualizer"] = (nv["real_time_factor"] or 0.0) / core
        npw = nv["physics_wall_s"]
        if npw.get("integrate") is not None and npw.get("publish") is not None:
            out["publish_fraction_without_visualizer"] = npw["publish"] / (npw["integrate"] + npw["publish"])
        out["visualizer_rtf_ratio"] = (sum(with_v) / len(with_v)) / (sum(without) / len(without)) \
            if len(ok) == len(with_v) + len(without) else None
        out["rtf_with_visualizer"], out["rtf_without_visualizer"] = with_v, without
        # the flight node (flap-ros sim --fused --no-view): the four lockstep roles in one process, the recorder in
        # another; and the five processes again right after it, so that the two are compared at the same moment
        # the core measured just before and just after each of these two runs: the machine's speed changes by up
        # to 2x from one minute to the next, so each run is also compared with the core of its own moment
        fu, fu_core = run_between_cores(args, work, view=False, fused=True)
        again, again_core = run_between_cores(args, work, view=False, tag="_again")
        core = max(core, *fu_core, *again_core)
        out["core_real_time_factor"] = core
        out["fused"] = fu
        out["pipeline_over_core_fused"] = (fu["real_time_factor"] or 0.0) / core
        out["fused_over_five_processes"] = ((fu["real_time_factor"] or 0.0) / again["real_time_factor"]
                                            if again["real_time_factor"] else None)
        out["pipeline_over_core"] = (out["real_time_factor"] or 0.0) / core
        out["pipeline_over_core_without_visualizer"] = (nv["real_time_factor"] or 0.0) / core
        # the same two runs each over the mean of the core just before and after it
        out["pipeline_over_core_fused_same_moment"] = (fu["real_time_factor"] or 0.0) / (sum(fu_core) / 2)
        out["pipeline_over_core_without_visualizer_same_moment"] = ((again["real_time_factor"] or 0.0)
                                                                    / (sum(again_core) / 2))
        out["core_around_runs"] = {"fused": fu_core, "five_processes": again_core}
    finally:
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)
    sys.stdout.write(json.dumps(out, indent=2) + "\n")
    return 0 if out["exit"] == 0 and out.get("fused", {}).get("exit", 0) == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
