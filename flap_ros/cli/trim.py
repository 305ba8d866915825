"""``flap-ros trim``: forward-flight trim (section 2.5.2) and hover system identification (5.2.3)."""
from __future__ import annotations

import argparse
import datetime as _dt
import math
import os
import tempfile
from pathlib import Path


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "trim", help="trim the insect: forward flight by CMA-ES (eq. 2.36) or the hover offsets (section 5.2.3)",
        description="Forward flight: CMA-ES over frequency, minimal positional angle and maximal feathering "
                    "angle (section 2.5.2). --hover: offsets of amplitude, mean positional and mean feathering "
                    "angle that make the parametric hover kinematics hover (section 5.2.3).")
    mode = p.add_mutually_exclusive_group(required=True)
    mode.add_argument("--speed", type=float, metavar="U", help="forward speed, m/s")
    mode.add_argument("--hover", action="store_true", help="hover system identification")
    mode.add_argument("--table-2-6", action="store_true", dest="table",
                      help="trim the eleven body/stroke-plane angle pairs of Table 2.6 at 1.005 m/s")
    p.add_argument("--body-angle", type=float, metavar="DEG", help="body pitch chi, deg (default: hover config)")
    p.add_argument("--stroke-plane", type=float, metavar="DEG", help="stroke-plane angle, deg (default: hover config)")
    p.add_argument("--seed", type=int, default=1, help="CMA-ES seed (default 1)")
    p.add_argument("--frequency-bounds", type=float, nargs=2, metavar=("LO", "HI"), default=None,
                   help="frequency bounds in Hz (default the thesis' 120 175)")
    p.add_argument("--vary-feathering", choices=("downstroke", "upstroke"), default="downstroke",
                   help="which feathering extreme the forward trim varies (see flap_ros/flight/trim.py)")
    p.add_argument("--samples", type=int, default=128, help="time samples per wingbeat (default 128)")
    p.add_argument("--config", metavar="FILE", help="insect YAML (default config/bumblebee.yaml)")
    p.add_argument("--write", action="store_true",
                   help="with --hover: write the result to the insect's hover_trim_file (config/hover_trim.yaml)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_trim)


def _fmt_forward(d: dict) -> str:
    r = d["residual"]
    flag = "converged" if d["converged"] else "NOT converged" + (" (at a bound)" if any(d["at_bound"]) else "")
    return (f"body {d['body_pitch_deg']:5.1f} deg  stroke plane {d['stroke_plane_deg']:5.1f} deg  "
            f"f {d['frequency_hz']:6.1f} Hz  Phi {d['phi_amplitude_deg']:6.1f} deg  "
            f"Delta_eta {d['eta_amplitude_deg']:6.1f} deg  |F|/W {r['force_rel']:.1e}  "
            f"|M|/(W R) {r['moment_rel']:.1e}  {d['evaluations']} evals {d['wall_s']:.1f} s  {flag}")


def _human(res: dict) -> str:
    if "rows" in res:
        lines = ["Table 2.6 at 1.005 m/s: ours | thesis (f Hz, Phi deg, Delta_eta deg)"]
        for row in res["rows"]:
            th = row["thesis"]
            lines.append(_fmt_forward(row) + f"  | thesis {th['frequency_hz']:.0f} {th['phi_amplitude_deg']:.0f} "
                                              f"{th['eta_amplitude_deg']:.0f}")
        return "\n".join(lines)
    if "offsets" in res:
        o, k, r = res["offsets"], res["kinematics"], res["residual"]
        out = [f"hover offsets: amplitude {o['amplitude_deg']:+.3f} deg, mean positional "
               f"{o['mean_positional_deg']:+.3f} deg, mean feathering {o['mean_feathering_deg']:+.3f} deg",
               f"trimmed: Phi {k['phi_amplitude_deg']:.3f} deg, phi_mean {k['phi_mean_deg']:.3f} deg, "
               f"eta_mean {k['eta_mean_deg']:.3f} deg at {k['frequency_hz']:.1f} Hz",
               f"residual |F|/W {r['force_rel']:.2e}, |M_y|/(W R) {r['moment_rel']:.2e}; "
               f"{res['evaluations']} evaluations, {res['wall_s']:.2f} s, "
               + ("converged" if res["converged"] else "NOT converged")]
        if res.get("written"):
            out.append(f"wrote {res['written']}")
        return "\n".join(out)
    return _fmt_forward(res)


def _write_trim(insect, result: dict, n_samples: int) -> str:
    import yaml

    path = Path(insect.hover_trim_file)
    doc = {
        "provenance": {
            "written_by": "flap-ros trim --hover --write",
            "written_at": _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat(),
            "method": "section 5.2.3: CMA-ES (pycma) on the normalised cost of eq. 2.36, polished by "
                      "scipy least_squares; cycle-averaged CDAM (flap_ros/flight/cycle.py)",
            "samples_per_wingbeat": n_samples,
            "cdam_coefficients_file": Path(insect.cdam.coefficients_file).name,
        },
        "base": insect.trim_base(),
        "offsets": result["offsets"],
        "residual": {"force_rel": result["residual"]["force_rel"], "moment_rel": result["residual"]["moment_rel"]},
    }
    header = ("# Hover trim (thesis section 5.2.3), written by `flap-ros trim --hover --write`; applied by\n"
              "# flap_ros.core.params.InsectParams.hover() as the default hover state. Regenerate, do not edit.\n")
    fd, tmp = tempfile.mkstemp(prefix=path.name, dir=path.parent)
    with os.fdopen(fd, "w") as fh:
        fh.write(header)
        yaml.safe_dump(doc, fh, sort_keys=False, width=100)
    os.replace(tmp, path)
    return str(path)


def cmd_trim(args: argparse.Namespace) -> int:
    from flap_ros.flight import trim
    from flap_ros.flight.cycle import CycleAverager
    from flap_ros.cli.output import emit, fail
    from flap_ros.core.config import ConfigError
    from flap_ros.core.params import load_insect

    try:
        # --hover --write computes the trim anew: a stale one must not stop it
        insect = load_insect(args.config, stale_trim="ignore" if (args.hover and args.write) else "error")
        av = CycleAverager.from_insect(insect, n_samples=args.samples)
    except (ConfigError, ValueError, OSError) as exc:
        return fail(str(exc))
    hk = insect.hover_kinematics
    chi = hk.body_pitch_deg if args.body_angle is None else args.body_angle
    sp = hk.stroke_plane_deg if args.stroke_plane is None else args.stroke_plane
    if args.frequency_bounds:
        lo, hi = args.frequency_bounds
        if not (0 < lo < hi):
            return fail(f"--frequency-bounds must satisfy 0 < LO < HI, got {lo} {hi}")
        trim.FORWARD_BOUNDS_LOW = (lo,) + trim.FORWARD_BOUNDS_LOW[1:]
        trim.FORWARD_BOUNDS_HIGH = (hi,) + trim.FORWARD_BOUNDS_HIGH[1:]
    base = insect.hover(trimmed=False)
    try:
        if args.hover:
            if args.write and insect.hover_trim_file is None:
                return fail("the insect config names no hover_trim_file to write to")
            res = trim.trim_hover(av, base, chi, sp, seed=args.seed).as_dict()
            if args.write:
                if not res["converged"]:
                    return fail(f"hover trim did not converge (residual {res['residual']}); nothing written")
                res["written"] = _write_trim(insect, res, args.samples)
        elif args.table:
            rows = []
            for body, stroke, f, amp, eta in trim.TABLE_2_6:
                d = trim.trim_forward(av, 1.005, body, stroke, hover=base, seed=args.seed,
                                      vary_feathering=args.vary_feathering).as_dict()
                d["thesis"] = {"frequency_hz": f, "phi_amplitude_deg": amp, "eta_amplitude_deg": eta}
                rows.append(d)
            res = {"speed_m_s": 1.005, "rows": rows, "converged": sum(r["converged"] for r in rows),
                   "frequency_bounds_hz": [trim.FORWARD_BOUNDS_LOW[0], trim.FORWARD_BOUNDS_HIGH[0]]}
        else:
            if not math.isfinite(args.speed) or args.speed < 0:
                return fail(f"--speed must be a finite non-negative number, got {args.speed}")
            res = trim.trim_forward(av, args.speed, chi, sp, hover=base, seed=args.seed,
                                       vary_feathering=args.vary_feathering).as_dict()
    except ValueError as exc:
        return fail(str(exc))
    emit(res, args.json, _human)
    return 0
