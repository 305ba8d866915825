"""``flap-ros sim``: run a scenario with every node as its own process, record a bag, summarise it.

::

    flap-ros sim [--scenario NAME|FILE] [--strokes N] [--bag DIR] [--seed S] [--gains FILE] [--insect FILE]
                 [--start periodic|rest] [--no-view] [--fused] [--json]

The run itself is :func:`flap_ros.ros.sim.run_simulation`; this module parses the arguments and prints
the summary (a table, or with ``--json`` one object with the keys ``dofs`` (as ``flap-ros analyze``),
``real_time_factor``, ``timeouts``, ``rejected``, ``bag`` and ``scenario``, ``strokes``, ``seed``,
``exit``, ``reason``, ``startup_s``, ``wall_s``, ``processes``). Exit codes
(:mod:`flap_ros.core.exit_codes`): 0 done; 3 the state diverged (the reason is printed, the bag is closed);
1 a process failed; 2 bad arguments or config.
"""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from flap_ros.cli.output import recording_line, table
from flap_ros.ros.sim import run_simulation


def _fmt(v, unit="", scale=1.0, digits=3, fixed=False) -> str:
    if v is None:
        return "-"
    return f"{v * scale:.{digits}{'f' if fixed else 'g'}}{unit}"


def human(r: dict) -> str:
    """The summary table."""
    lines = [f"scenario {r['scenario']}  ({r.get('strokes_done', '?')} of {r['strokes']} strokes, seed {r['seed']})"]
    dofs = r.get("dofs") or {}
    if dofs:
        rows = []
        for k in ("x", "y", "z", "roll", "pitch", "yaw"):
            m = dofs.get(k)
            if not m:
                continue
            unit, scale = (" mm", 1e3) if k in ("x", "y", "z") else (" deg", 180.0 / math.pi)
            if m.get("deviated") is False:              # never moved: nothing to measure
                rows.append([k, "-", "-", "-", "-"])
                continue
            tr = m.get("t_restore_strokes")
            rows.append([k, _fmt(m.get("peak"), unit, scale), _fmt(m.get("t_peak_strokes"), digits=1, fixed=True),
                         _fmt(tr, digits=1, fixed=True) if tr is not None else "not restored",
                         _fmt(m.get("overshoot"), " %", 100.0, digits=1, fixed=True)])
        lines += table([["dof", "peak", "t_peak [strokes]", "restored [strokes]", "overshoot"]], rows)
    elif r.get("dofs_error"):
        lines.append(f"per-DoF metrics unavailable: {r['dofs_error']}")
    lines.append(f"real-time factor {_fmt(r.get('real_time_factor'))} (after start-up {_fmt(r.get('startup_s'), ' s')})")
    lines.append(f"lockstep timeouts {r.get('timeouts')}, rejected perturbations {r.get('rejected')}")
    if "recording" in r:
        lines.append(recording_line(r["recording"]))
    lines.append(f"bag {r['bag']}   (logs {r['logs']})")
    for note in r.get("notes", []):
        lines.append(f"note: {note}")
    if r.get("reason"):
        lines.append(f"stopped: {r['reason']}")
    return "\n".join(lines)


def register(subparsers) -> None:
    """Add ``flap-ros sim``."""
    p = subparsers.add_parser("sim", help="run a scenario: every node its own process, lockstep, bag + summary",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default="gust_1cos", help="shipped scenario name or YAML file (default gust_1cos)")
    p.add_argument("--strokes", type=int, default=None, help="run length in strokes (default: the scenario's)")
    p.add_argument("--bag", default=None, help="bag directory to create (default flap_ros_runs/<scenario>-<time>)")
    p.add_argument("--seed", type=int, default=None, help="seed of every random stream (default: the scenario's)")
    p.add_argument("--gains", default=None, metavar="FILE",
                   help="controller gains of either law (law: thesis_pd | predictive); default the scenario's "
                        "controller.gains_file, else config/controller_gains.yaml")
    p.add_argument("--insect", default=None, metavar="FILE",
                   help="insect YAML; default the scenario's insect:, else config/bumblebee.yaml")
    p.add_argument("--start", choices=("periodic", "rest"), default=None,
                   help="start on the periodic hover of the controlled insect, or at rest (default: the scenario's "
                        "start:, periodic unless it says otherwise)")
    p.add_argument("--samples-per-stroke", type=int, default=10, help="state samples per stroke (default 10)")
    p.add_argument("--timeout", type=float, default=2.0, help="lockstep timeout per stroke, wall s (default 2)")
    p.add_argument("--report", default=None, help="also write the JSON report to this file")
    p.add_argument("--domain-id", type=int, default=None,
                   help="ROS_DOMAIN_ID of the run (default: $ROS_DOMAIN_ID, else 47, or a free one when another "
                        "flap_ros run holds it; said on stderr)")
    p.add_argument("--keep-going", action="store_true",
                   help="when a node exits during the run, fly on (physics keeps the last command and reports "
                        "lockstep timeouts) instead of stopping the run")
    p.add_argument("--no-view", action="store_true",
                   help="leave the visualizer out (no flap/markers in the bag)")
    p.add_argument("--fused", action="store_true",
                   help="one flight process plays physics, haltere, controller and gust injector (the same topics "
                        "and messages, 1.3-2.1 times as fast; no node of your own can take one of their places; "
                        "--timeout and --keep-going act on the five processes only)")
    p.add_argument("--view-every", type=int, default=1, metavar="N",
                   help="the visualizer draws every N-th state sample (default 1: all; the markers are most of "
                        "the bag's size)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_main)


def _main(args) -> int:
    from flap_ros.cli.output import emit, fail
    from flap_ros.core.config import ConfigError

    if args.strokes is not None and args.strokes < 1:
        return fail("--strokes must be >= 1")
    if args.view_every < 1:
        return fail("--view-every must be >= 1")
    from flap_ros.core.dynamics_fast import kernels_cached

    if not kernels_cached():
        sys.stderr.write("flap-ros sim: first run here: compiling the physics kernels (numba; cached for later "
                         "runs), which takes a minute or so before the first stroke\n")
    from flap_ros.cli.progress import Progress

    bar = Progress("sim", "stroke", as_json=args.json)
    wall0 = [None]

    def on_stroke(done, total, sim_s):
        import time

        if wall0[0] is None:
            wall0[0] = (time.monotonic(), sim_s)
        w = time.monotonic() - wall0[0][0]
        rtf = (sim_s - wall0[0][1]) / w if w > 0 else 0.0
        bar.update(done, total, sim=f"{sim_s:.3f} s", rtf=f"{rtf:.2f}")

    try:
        res = run_simulation(args.scenario, strokes=args.strokes, bag=args.bag, seed=args.seed,
                             samples_per_stroke=args.samples_per_stroke, command_timeout_s=args.timeout,
                             domain_id=args.domain_id, keep_going=args.keep_going, gains_file=args.gains,
                             insect=args.insect, start=args.start, view=not args.no_view, fused=args.fused,
                             on_stroke=on_stroke if bar.enabled else None,
                             node_params={"visualizer": {"publish_every": int(args.view_every)}},
                             say=lambda m: sys.stderr.write(f"flap-ros sim: {m}\n"))
    except (ConfigError, FileExistsError, ValueError) as exc:
        return fail(str(exc))
    finally:
        bar.close()
    rep = res.report
    if args.report:
        Path(args.report).parent.mkdir(parents=True, exist_ok=True)
        from flap_ros.cli.output import _finite, _json_default
        Path(args.report).write_text(json.dumps(_finite(json.loads(json.dumps(rep, default=_json_default))),
                                                indent=2) + "\n")
    emit(rep, args.json, human)
    if res.exit_code:
        sys.stderr.write(f"flap-ros sim: {rep.get('reason') or 'failed'}\n")
    return res.exit_code
