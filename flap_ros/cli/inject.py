"""``flap-ros inject wind|kick|wrench ...``: one perturbation into a running flight, and the injector's verdict.

::

    flap-ros inject wind -0.5 0 0                      # a 0.5 m/s headwind (world frame), held from now on
    flap-ros inject kick --dw 0 0 5 --frame body       # a 5 rad/s yaw kick
    flap-ros inject wrench --torque 2e-6 0 0           # an external wrench (body frame), held

Exit 0 when the gust injector accepted it, 1 when it rejected it (the reason is printed) or no run is
listening (:mod:`flap_ros.ros.inject`), 2 for bad arguments.
"""
from __future__ import annotations

import argparse
import math


def _vec(text_values) -> list[float]:
    return [float(v) for v in text_values]


def register(subparsers) -> None:
    p = subparsers.add_parser("inject", help="inject one perturbation into a running flight (and say the verdict)",
                              description=__doc__.split("\n\n")[0].split(": ", 1)[1])
    sub = p.add_subparsers(dest="inject_kind", metavar="KIND")
    sub.required = True
    w = sub.add_parser("wind", help="hold a wind (world frame, m/s) from the stamp on")
    w.add_argument("velocity", nargs=3, type=float, metavar=("VX", "VY", "VZ"), help="air velocity, m/s (world)")
    k = sub.add_parser("kick", help="a body velocity and/or angular-velocity kick")
    k.add_argument("--dv", nargs=3, type=float, default=[0.0, 0.0, 0.0], metavar=("X", "Y", "Z"),
                   help="velocity change, m/s (in --frame)")
    k.add_argument("--dw", nargs=3, type=float, default=[0.0, 0.0, 0.0], metavar=("X", "Y", "Z"),
                   help="angular-velocity change, rad/s (body frame)")
    k.add_argument("--frame", choices=("world", "body"), default="body", help="frame of --dv (default body)")
    r = sub.add_parser("wrench", help="hold an external wrench (body frame) from the stamp on")
    r.add_argument("--force", nargs=3, type=float, default=[0.0, 0.0, 0.0], metavar=("X", "Y", "Z"), help="N")
    r.add_argument("--torque", nargs=3, type=float, default=[0.0, 0.0, 0.0], metavar=("X", "Y", "Z"), help="N m")
    for q in (w, k, r):
        q.add_argument("--at-s", type=float, default=None, metavar="T",
                       help="sim time of the request, s (default: the run's current time, from /clock)")
        q.add_argument("--namespace", default="", help="the run's ROS namespace (default none)")
        q.add_argument("--domain-id", type=int, default=None, help="the run's ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID)")
        q.add_argument("--timeout", type=float, default=10.0, metavar="S",
                       help="wall seconds to wait for a run and for the verdict (default 10)")
        q.add_argument("--json", action="store_true", help="print one JSON object")
        q.set_defaults(func=cmd_inject)


def _human(r: dict) -> str:
    return f"{'accepted' if r['accepted'] else 'REJECTED'} ({r['topic']} at {r['stamp_s']:.6g} s): {r['message']}" + (
        f" ({r['values']['reason']})" if not r["accepted"] and "reason" in r["values"] and r["values"]["reason"]
        not in r["message"] else "")


def cmd_inject(args: argparse.Namespace) -> int:
    import os

    from flap_ros.cli.output import emit, fail
    from flap_ros.core.exit_codes import EXIT_FAILED
    from flap_ros.ros.inject import InjectError, inject

    kind = args.inject_kind
    if kind == "wind":
        values, frame = {"velocity_W_m_s": args.velocity}, "world"
    elif kind == "kick":
        values, frame = {"delta_v_m_s": args.dv, "delta_w_rad_s": args.dw}, args.frame
    else:
        values, frame = {"force_B_N": args.force, "torque_B_N_m": args.torque}, "body"
    numbers = [x for v in values.values() for x in v] + ([args.at_s] if args.at_s is not None else [])
    if not all(math.isfinite(x) for x in numbers):
        return fail("every value must be finite (the injector would reject it)")
    if args.at_s is not None and args.at_s < 0:
        return fail(f"--at-s must be >= 0, got {args.at_s}")
    if not args.timeout > 0:
        return fail(f"--timeout must be > 0, got {args.timeout}")
    if args.domain_id is not None:
        os.environ["ROS_DOMAIN_ID"] = str(args.domain_id)
    try:
        r = inject(kind, values=values, frame=frame, at_s=args.at_s, namespace=args.namespace,
                   timeout_s=args.timeout)
    except InjectError as exc:
        return fail(str(exc), EXIT_FAILED)
    emit(r, args.json, _human)
    return 0 if r["accepted"] else EXIT_FAILED
