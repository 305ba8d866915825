"""``flap-ros linearize``: D and W of eq. 5.6 / 5.23 and the x/y derivatives at the trimmed hover."""
from __future__ import annotations

import argparse


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "linearize", help="damping and effect matrices at the trimmed hover (eq. 5.6, 5.23)",
        description="Central finite differences of the cycle-averaged CDAM at the trimmed hover, in the "
                    "thesis' nondimensional units (c_m, U_ref), with a step-size study.")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--longitudinal", action="store_true", help="only eq. 5.6 (x, z, pitch)")
    g.add_argument("--six-dof", action="store_true", help="only eq. 5.23 (z, roll, pitch, yaw) and 5.21-5.22")
    p.add_argument("--samples", type=int, default=256, help="time samples per wingbeat (default 256)")
    p.add_argument("--config", metavar="FILE", help="insect YAML (default config/bumblebee.yaml)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_linearize)


def _matrix(lines, name, M, rows, cols, scale=1e4):
    lines.append(f"  {name} x 1e-4   " + " ".join(f"{c:>12s}" for c in cols))
    for r, row in zip(rows, M):
        lines.append(f"  {r:>18s} " + " ".join(f"{v * scale:12.4g}" for v in row))


def _human(res: dict) -> str:
    lines = [f"units: length {res['units']['length_m']:.4g} m, velocity {res['units']['velocity_m_s']:.4g} m/s, "
             f"time {res['units']['time_s']:.4g} s; step study converged: {res['step_study']['converged']}"]
    for name in ("longitudinal", "six_dof"):
        if name in res:
            b = res[name]
            lines.append(f"{name}: d/dt {b['outputs']} = D {b['states']} + W {b['inputs']}")
            _matrix(lines, "D", b["D"], b["outputs"], b["states"])
            _matrix(lines, "W", b["W"], b["outputs"], b["inputs"])
    if "xy" in res:
        lines.append("x/y derivatives x 1e-4: " + ", ".join(f"{k} {v * 1e4:.4g}" for k, v in res["xy"].items()))
    return "\n".join(lines)


def cmd_linearize(args: argparse.Namespace) -> int:
    from flap_ros.flight.cycle import CycleAverager
    from flap_ros.flight.linearize import linearize
    from flap_ros.cli.output import emit, fail
    from flap_ros.core.config import ConfigError
    from flap_ros.core.params import load_insect

    if args.samples < 16:
        return fail(f"--samples must be >= 16, got {args.samples}")
    try:
        av = CycleAverager.from_insect(load_insect(args.config), n_samples=args.samples)
        res = linearize(av)
    except (ConfigError, ValueError, OSError) as exc:
        return fail(str(exc))
    if args.longitudinal:
        for k in ("six_dof", "xy", "xy_note"):
            res.pop(k)
        res["thesis_signs"] = {"longitudinal": res["thesis_signs"]["longitudinal"]}
    elif args.six_dof:
        res.pop("longitudinal")
        res["thesis_signs"].pop("longitudinal")
    emit(res, args.json, _human)
    return 0
