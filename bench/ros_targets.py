"""Issue 5's control targets, measured from recorded bags of the full ROS pipeline.

For each shipped perturbation scenario (``kick_v*``, ``kick_w*``, their ``_large`` versions,
``gust_1cos``, ``torque_pulse_roll``) it runs ``flap-ros sim`` (five node processes, a bag), reads the
bag back and reports per DoF the peak deviation and the restoring time in strokes
(:func:`flap_ros.bags.metrics.dof_metrics`: 5 % criterion of thesis section 4.5.3 on the
one-stroke moving mean, from the applied perturbation), whether the run diverged, and how many of the
last 50 strokes had a command limit active. Then it checks the targets of issue 5:

- small kicks: z, roll, pitch, yaw restored within 10 strokes; x and y within 100;
- large kicks (10x): every DoF returns (a restoring time exists), no divergence, not saturated at
  the end.

A DoF that the perturbation does not excite (peak below 1e-9 m or rad, e.g. y after a forward kick)
counts as restored. Each scenario is measured twice: from the value before the perturbation
(``dofs``, what ``flap-ros analyze BAG`` reports) and against the unperturbed ``hover`` run of the same
length and seed (``dofs_vs_hover``, ``flap-ros analyze BAG --baseline HOVER_BAG``), which removes what
the hover does anyway (the flapping ripple; the scenarios perturb after 150 strokes, when the start-up
from rest is over) from DoFs the perturbation moves only a little. Prints one JSON object ``{"scenarios": {...}, "targets": {...},
"targets_vs_hover": {...}}``; the figures are measurements, not assertions (no test fails on them).

Usage: ``python bench/ros_targets.py [--scenarios kick_vx kick_wx ...] [--keep DIR]``
"""
from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
from pathlib import Path

SMALL = ["kick_vx", "kick_vy", "kick_vz", "kick_wx", "kick_wy", "kick_wz"]
LARGE = [s + "_large" for s in SMALL]
OTHER = ["gust_1cos", "torque_pulse_roll"]
FAST_DOFS = ("z", "roll", "pitch", "yaw")
SLOW_DOFS = ("x", "y")
NEGLIGIBLE = 1e-9


def _table(metrics: dict) -> dict:
    dofs = {}
    for k, m in (metrics or {}).items():
        peak = m.get("peak")
        excited = peak is not None and abs(peak) > NEGLIGIBLE
        dofs[k] = {"peak": peak, "t_peak_strokes": m.get("t_peak_strokes"),
                   "t_restore_strokes": m.get("t_restore_strokes") if excited else 0.0,
                   "excited": excited, "overshoot": m.get("overshoot")}
    return dofs


def measure(name: str, work: Path, baseline: Path | None = None, strokes: int | None = None) -> dict:
    import numpy as np

    from flap_ros.bags import metrics as bm
    from flap_ros.bags import reader as br
    from flap_ros.ros.sim import run_simulation

    res = run_simulation(name, bag=work / name, strokes=strokes)
    rep = res.report
    dofs = _table(rep.get("dofs"))
    vs_hover = _table(bm.dof_metrics(res.bag, baseline=baseline)) if baseline is not None else None
    sat_end = None
    with br.open_bag(res.bag) as bag:
        if "/flap/wing_command" in bag.topics:
            js = br.joint_state(bag, "/flap/wing_command")
            flags = np.nan_to_num(np.asarray(js.effort, float)) > 0.5
            sat_end = int(flags[-50:].any(axis=1).sum())
    return {"dofs": dofs, "dofs_vs_hover": vs_hover, "diverged": rep.get("exit") == 3, "reason": rep.get("reason"),
            "strokes_done": rep.get("strokes_done"), "timeouts": rep.get("timeouts"),
            "saturated_strokes_of_last_50": sat_end, "real_time_factor": rep.get("real_time_factor")}


def check(results: dict, key: str = "dofs") -> dict:
    out = {}
    for s in SMALL:
        r = results.get(s)
        if r is None or r.get(key) is None:
            continue
        fails = []
        for k in FAST_DOFS + SLOW_DOFS:
            lim = 10 if k in FAST_DOFS else 100
            t = r[key].get(k, {}).get("t_restore_strokes")
            if t is None or t > lim:
                fails.append(f"{k}: {'not restored' if t is None else f'{t:.1f} strokes'} (target {lim})")
        out[s] = {"met": not fails and not r["diverged"], "misses": fails}
    for s in LARGE:
        r = results.get(s)
        if r is None or r.get(key) is None:
            continue
        fails = [f"{k}: does not return" for k, m in r[key].items() if m["t_restore_strokes"] is None]
        if r["diverged"]:
            fails.insert(0, f"diverged: {r['reason']}")
        if r["saturated_strokes_of_last_50"]:
            fails.append(f"saturated in {r['saturated_strokes_of_last_50']} of the last 50 strokes")
        out[s] = {"met": not fails, "misses": fails}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", nargs="*", default=SMALL + LARGE + OTHER)
    ap.add_argument("--keep", default=None, help="keep the bags in this directory")
    args = ap.parse_args(argv)
    work = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="flap_ros_targets_"))
    work.mkdir(parents=True, exist_ok=True)
    try:
        from flap_ros.core.scenario import load_scenario

        longest = max(load_scenario(s).strokes for s in args.scenarios)
        hover = measure("hover", work, strokes=longest)        # the baseline spans every run
        hover_bag = work / "hover"
        results = {s: measure(s, work, hover_bag) for s in args.scenarios if s != "hover"}
    finally:
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)
    sys.stdout.write(json.dumps({"hover": hover, "scenarios": results, "targets": check(results),
                                 "targets_vs_hover": check(results, "dofs_vs_hover")}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
