"""Soak test of the recording (issue 19): a long hover through the five node processes, every message counted.

Runs ``flap-ros sim`` (:func:`flap_ros.ros.sim.run_simulation`) on the ``hover`` scenario for ``--strokes``
strokes (default 20000, about 144 s of flight) and checks the bag against what was published
(:func:`flap_ros.bags.completeness.recording_check`: the physics' own counts, the recorder's received counts
and the stroke grid). Prints one JSON object:

- ``messages_expected``, ``messages_recorded``: per lockstep topic;
- ``gaps``: every topic with fewer messages than expected, with the stroke ranges (empty: nothing lost);
- ``complete``: no gap; ``real_time_factor``, ``run_wall_s``, ``timeouts``, ``exit``.

Not part of the test suite (minutes of wall time). ``--recorder-delay S`` makes the recorder sleep S after
each message (a slow disk or a loaded machine, on purpose): the gap must still be prevented.

Usage: ``python bench/soak.py [--strokes 20000] [--samples 10] [--recorder-delay 0] [--keep DIR]``
"""
from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--strokes", type=int, default=20000)
    ap.add_argument("--samples", type=int, default=10, help="state samples per stroke")
    ap.add_argument("--recorder-delay", type=float, default=0.0, metavar="S",
                    help="make the recorder sleep S seconds after each message (fault injection)")
    ap.add_argument("--keep", default=None, help="keep the bag in this directory")
    args = ap.parse_args(argv)
    from flap_ros.ros.sim import run_simulation

    work = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="flap_ros_soak_"))
    work.mkdir(parents=True, exist_ok=True)
    params = {"recorder": {"write_delay_s": args.recorder_delay}} if args.recorder_delay > 0 else None
    try:
        res = run_simulation("hover", strokes=args.strokes, bag=work / "soak", samples_per_stroke=args.samples,
                             node_params=params, timeout_s=max(600.0, 0.2 * args.strokes))
        rep = res.report
        rec = rep.get("recording") or {}
        topics = rec.get("topics", {})
        out = {
            "strokes": rep.get("strokes_done"),
            "samples_per_stroke": args.samples,
            "recorder_delay_s": args.recorder_delay,
            "messages_expected": {t: r["expected"] for t, r in topics.items()},
            "messages_recorded": {t: r["recorded"] for t, r in topics.items()},
            "messages_published": {t: r["published"] for t, r in topics.items() if "published" in r},
            "gaps": rec.get("gaps"),
            "complete": rec.get("complete"),
            "real_time_factor": rep.get("real_time_factor"),
            "run_wall_s": rep.get("sim_wall_s"),
            "timeouts": rep.get("timeouts"),
            "exit": rep.get("exit"),
            "reason": rep.get("reason"),
        }
    finally:
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)
    sys.stdout.write(json.dumps(out, indent=2) + "\n")
    return 0 if out["exit"] == 0 and out["complete"] else 1


if __name__ == "__main__":
    sys.exit(main())
