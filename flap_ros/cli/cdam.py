"""``flap-ros cdam ...``: fit the CDAM to CFD data and report its quality.

The default CFD case of ``cdam fit`` is ``$FLAP_ROS_CFD_CASE`` when set, else
``../shared/data/cfd_bumblebee_forward_wabbit`` (from the working directory): the public tethered-bumblebee
forward-flight case computed with the WABBIT solver, published in adaptive-cfd/QSM-insects
(``example_CFD_data/``), which the shipped coefficients were fitted to.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path


#: the default case, relative to the working directory (module docstring)
DEFAULT_CFD_CASE = "../shared/data/cfd_bumblebee_forward_wabbit"


def default_cfd_cases() -> list[str]:
    """The CFD case(s) ``cdam fit`` uses without ``--cfd``."""
    return [os.environ.get("FLAP_ROS_CFD_CASE") or DEFAULT_CFD_CASE]


def register(subparsers) -> None:
    p = subparsers.add_parser("cdam", help="CFD data-driven aerodynamic model tools")
    sub = p.add_subparsers(dest="cdam_command", metavar="SUBCOMMAND")
    sub.required = True
    f = sub.add_parser("fit", help="least-squares fit of the CDAM to CFD case(s) (eq. 2.33-2.34)",
                       description="Fit both CDAM variants (thesis, extended) to one or more WABBIT/FLUSI "
                                   "case directories and validate them on held-out wingbeats.")
    f.add_argument("--cfd", nargs="+", metavar="DIR", default=None,
                   help="CFD case director(y/ies) in the WABBIT/FLUSI layout (default: $FLAP_ROS_CFD_CASE, else "
                        f"{DEFAULT_CFD_CASE}: the public bumblebee case of adaptive-cfd/QSM-insects, "
                        "example_CFD_data/)")
    f.add_argument("--out", metavar="FILE", help="write the fitted coefficients (+ provenance) as YAML")
    f.add_argument("--train-wingbeat", type=int, nargs="+", default=[2], metavar="K")
    f.add_argument("--test-wingbeat", type=int, nargs="+", default=[3], metavar="K")
    f.add_argument("--startup-wingbeat", type=int, nargs="*", default=[1], metavar="K",
                   help="wingbeat(s) reported as the start-up transient (default 1)")
    f.add_argument("--elements", type=int, default=40, help="blade elements per wing (default 40)")
    f.add_argument("--json", action="store_true", help="print one JSON object")
    f.set_defaults(func=cmd_fit)


def _human(res: dict) -> str:
    lines = []
    for name, m in res["models"].items():
        lines.append(f"model {name}")
        lines.append("  coefficients: " + ", ".join(f"{k}={v:.4g}" for k, v in m["coefficients"].items()
                                                     if k != "variant"))
        fit = m["fit"]
        lines.append(f"  condition number {fit['condition_number']:.3g} (column-scaled "
                     f"{fit['condition_number_scaled']:.3g}); term shares: "
                     + ", ".join(f"{k} {v:.0%}" for k, v in fit["term_share"].items()))
        lines.append(f"  {'block':8s} {'wingbeat':>8s} {'r2 right':>9s} {'r2 left':>8s} {'r2 My R':>8s} {'r2 My L':>8s} "
                     f"{'mean F err':>10s} {'mean Fn err':>11s} {'power err':>9s}")
        for block in ("train", "test", "startup"):
            if block in m:
                b = m[block]
                lines.append(f"  {block:8s} {b['wingbeat']!s:>8s} {b['r2_normal_force']['right']:9.4f} "
                             f"{b['r2_normal_force']['left']:8.4f} {b['r2_feathering_moment']['right']:8.4f} "
                             f"{b['r2_feathering_moment']['left']:8.4f} {b['mean_force_rel_error']:10.1%} "
                             f"{b['mean_normal_force_rel_error']:11.1%} {b['mean_power_rel_error']:9.1%}")
    lines.append("  (r2 My: moment about the feathering axis against the CFD's pivot moments)")
    if res.get("out"):
        lines.append(f"wrote {res['out']}")
    return "\n".join(lines)


def cmd_fit(args: argparse.Namespace) -> int:
    import yaml

    from flap_ros.fit.cdam_fit import coefficient_file, fit_cases
    from flap_ros.fit.cfd_wabbit import CfdDataError
    from flap_ros.cli.output import emit, fail

    if args.elements < 5:
        return fail(f"--elements must be >= 5, got {args.elements}")
    if args.cfd is None:
        args.cfd = default_cfd_cases()
        if not Path(args.cfd[0]).is_dir():
            return fail(f"no CFD case at {args.cfd[0]} (the default, or $FLAP_ROS_CFD_CASE): give --cfd DIR; the "
                        "public bumblebee case is example_CFD_data/ of adaptive-cfd/QSM-insects")
    try:
        res = fit_cases(args.cfd, train_wingbeats=tuple(args.train_wingbeat),
                        test_wingbeats=tuple(args.test_wingbeat),
                        report_wingbeats=tuple(args.startup_wingbeat), n_elements=args.elements)
    except (CfdDataError, ValueError, OSError) as exc:
        return fail(str(exc))
    if args.out:
        out = Path(args.out)
        doc = coefficient_file(res, args.cfd, "flap-ros " + " ".join(sys.argv[1:]) if sys.argv else "flap-ros cdam fit")
        out.parent.mkdir(parents=True, exist_ok=True)
        header = ("# CDAM coefficients fitted by flap-ros cdam fit (flap_ros/fit/cdam_fit.py).\n"
                  "# Computed from the CFD case(s) named under provenance; regenerate rather than edit.\n")
        fd, tmp = tempfile.mkstemp(prefix=out.name, dir=out.parent)
        with os.fdopen(fd, "w") as fh:
            fh.write(header)
            yaml.safe_dump(doc, fh, sort_keys=False, default_flow_style=None, width=100)
        os.replace(tmp, out)
        res["out"] = str(out)
    emit(res, args.json, _human)
    return 0
