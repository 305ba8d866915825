"""``flap-ros sweep``: parameter sweeps on local processes or a Dask cluster (flap_ros/studies/sweep.py).

``sweep hinge`` flies, by default, the wing of the public CFD case: ``$FLAP_ROS_WING_SHAPE`` when set, else
``../shared/data/wing_shapes/bumblebee.ini`` (from the working directory; WABBIT/FLUSI Fourier format,
edges relative to the feathering axis), scaled to the insect's wing length, with its inertia from the
planform (:mod:`flap_ros.core.wing_mass`). ``--wing config`` uses the insect YAML's own planform (the
shipped bumblebee's is the parametric one).
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path

#: the default wing of ``sweep hinge``, relative to the working directory (module docstring)
DEFAULT_WING = "../shared/data/wing_shapes/bumblebee.ini"
#: chordwise mass bias of the default wing (flap_ros/core/wing_mass.py; an assumption, docs/hinge_study.md)
DEFAULT_LEADING_EDGE_MASS_BIAS = 0.3


def default_wing() -> str:
    """The wing ``sweep hinge`` flies without ``--wing``."""
    return os.environ.get("FLAP_ROS_WING_SHAPE") or DEFAULT_WING


def _common(p) -> None:
    p.add_argument("--out", metavar="DIR", help="output folder (points.jsonl, results.csv, results.json); "
                                                "re-running with it resumes")
    p.add_argument("--workers", type=int, help="local worker processes (default: CPU count)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run on a Dask distributed scheduler (tcp://host:port)")
    p.add_argument("--no-resume", action="store_true", help="run every point again")
    p.add_argument("--no-progress", action="store_true", help="no progress line on stderr")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def register(subparsers) -> None:
    p = subparsers.add_parser("sweep", help="parameter sweeps (local processes or Dask)")
    sub = p.add_subparsers(dest="sweep_command", metavar="SUBCOMMAND")
    sub.required = True
    g = sub.add_parser("grid", help="any point function over a grid of parameters",
                       description="Run MODULE:FUNCTION(**point) over the Cartesian product of the --param "
                                   "ranges; each range START:STOP:N, START:STOP:N:log or a comma list.")
    g.add_argument("--function", required=True, metavar="MODULE:FUNCTION",
                   help="e.g. flap_ros.studies.sweep_points:delayed_pd_point")
    g.add_argument("--param", action="append", default=[], metavar="NAME=RANGE", help="a swept parameter")
    g.add_argument("--fixed", action="append", default=[], metavar="NAME=VALUE",
                   help="a fixed parameter (number, or string)")
    _common(g)
    g.set_defaults(func=cmd_grid)
    _register_hinge(sub)


def _kv(items, what):
    out = []
    for it in items:
        if "=" not in it:
            raise ValueError(f"--{what} expects NAME=VALUE, got {it!r}")
        k, v = it.split("=", 1)
        out.append((k.strip(), v.strip()))
    return out


def _value(text: str):
    try:
        return float(text) if any(c in text for c in ".eE") else int(text)
    except ValueError:
        return text


def human(res: dict) -> str:
    s = res["summary"]
    lines = [f"{s['points']} points ({s['ran']} run, {s['reused']} reused), {s['failed']} failed, "
             f"{s['wall_s']:.1f} s on {s['workers']} {s['backend']} worker(s)"]
    for r in res["rows"]:
        p = ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in r["point"].items())
        if r["status"] == "ok":
            vals = ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in r["results"].items())
            lines.append(f"  {p}: {vals}")
        else:
            lines.append(f"  {p}: FAILED ({r['reason']})")
    if s["files"]:
        lines.append(f"tables: {s['files']['csv']}, {s['files']['json']}")
    return "\n".join(lines)


def run_and_emit(args, function: str, points) -> int:
    from flap_ros.studies import sweep
    from flap_ros.cli.output import emit, fail

    if args.workers is not None and args.workers < 1:
        return fail(f"--workers must be >= 1, got {args.workers}")
    try:
        res = sweep.run_sweep(function, points, args.out, workers=args.workers, scheduler=args.scheduler,
                              progress=not (args.no_progress or args.json), resume=not args.no_resume)
    except (sweep.SweepError, OSError) as exc:
        return fail(str(exc))
    emit({"summary": res.summary(), "rows": res.rows}, args.json, human)
    return 0


def cmd_grid(args: argparse.Namespace) -> int:
    from flap_ros.studies import sweep
    from flap_ros.cli.output import fail

    try:
        axes = {k: sweep.parse_range(v, k) for k, v in _kv(args.param, "param")}
        fixed = {k: _value(v) for k, v in _kv(args.fixed, "fixed")}
        if not axes:
            raise sweep.SweepError("give at least one --param NAME=RANGE")
        points = sweep.grid(axes, fixed)
    except (sweep.SweepError, ValueError) as exc:
        return fail(str(exc))
    return run_and_emit(args, args.function, points)


# ---------------------------------------------------------------------------------------------
# flap-ros sweep hinge (thesis chapter 3, flap_ros/studies/hinge_study.py)


def _register_hinge(sub) -> None:
    h = sub.add_parser(
        "hinge", help="elastic wing hinges: passive pitch and deviation against spring stiffness (chapter 3)",
        description="Tethered hover with the stroke prescribed (trimmed hover kinematics) and passive elevation "
                    "and feathering springs (k_theta, k_eta in units of k0 = 2.61e-6 N m), run to a periodic state "
                    "per point: elevation and feathering amplitude, mean vertical force, mean positive actuator "
                    "power, power efficiency, power saving against a rigid hinge, dominant frequencies of "
                    "deviation and pitch (FFT), in air and/or vacuum (thesis Fig. 3.5-3.6). Ranges: "
                    "START:STOP:N, START:STOP:N:log or a comma list. A point with stiffness <= 0 or a diverging "
                    "simulation is recorded as failed with its reason.")
    h.add_argument("--k-theta", required=True, metavar="RANGE", help="elevation-spring stiffness / k0")
    h.add_argument("--k-eta", default=None, metavar="RANGE",
                   help="feathering-spring stiffness / k0 (default: eq. 3.2's k_eta = 5.27e-6 N m = 2.02 k0, "
                        "config/hinges_ttswhm.yaml; the single-spring model of section 3.3 is --k-eta 1 "
                        "--damping-eta 0 --eta-rest-deg 90)")
    h.add_argument("--medium", choices=("air", "vacuum", "both"), default="both", help="default: both")
    h.add_argument("--max-strokes", type=int, default=80, help="strokes at most per point (default 80)")
    h.add_argument("--fft-strokes", type=int, default=16,
                   help="strokes of the analysed periodic part (FFT resolution f/N; default 16)")
    h.add_argument("--tol-deg", type=float, default=1e-3,
                   help="periodic when the stroke-to-stroke change of pitch and deviation is below this (deg)")
    h.add_argument("--steps-per-stroke", type=int, default=100, help="RK4 steps per stroke (default 100)")
    h.add_argument("--n-elements", type=int, default=20, help="CDAM blade elements (default 20)")
    h.add_argument("--variant", choices=("extended", "thesis"), default="extended",
                   help="CDAM variant (default extended: the thesis form has no aerodynamic feathering moment)")
    h.add_argument("--damping-theta", type=float, default=0.0, help="elevation damping, N m s/rad (default 0)")
    h.add_argument("--damping-eta", type=float, default=None,
                   help="feathering damping, N m s/rad (default: eq. 3.2's C_eta = 8.51e-10)")
    h.add_argument("--eta-rest-deg", type=float, default=None,
                   help="feathering spring's rest angle, deg, ours (90 = perpendicular to the stroke plane; "
                        "default: eq. 3.2's eta_0, 88.3)")
    h.add_argument("--theta0-deg", type=float, default=2.0, help="initial elevation pluck, deg (default 2)")
    h.add_argument("--config", metavar="FILE", help="insect YAML (default config/bumblebee.yaml)")
    h.add_argument("--wing", metavar="FILE.ini|config", default=None,
                   help="wing planform: a digitized wing in the WABBIT/FLUSI Fourier format (edges relative to the "
                        f"feathering axis), scaled to the insect's wing length; default $FLAP_ROS_WING_SHAPE, else "
                        f"{DEFAULT_WING} (the public CFD case's wing); 'config': the insect YAML's planform "
                        "(the shipped one is parametric)")
    h.add_argument("--wing-mass", choices=("planform", "table"), default="planform",
                   help="wing centre of mass and inertia: from the planform with the insect's wing mass and a "
                        "uniform (or --leading-edge-mass-bias) areal density (default), or Table 2.1's as in the YAML")
    h.add_argument("--leading-edge-mass-bias", type=float, default=DEFAULT_LEADING_EDGE_MASS_BIAS, metavar="B",
                   help="areal density 1 + B (2 xi - 1) across the chord (xi: 0 trailing, 1 leading edge), "
                        f"0 <= B < 1 (default {DEFAULT_LEADING_EDGE_MASS_BIAS}: the leading-edge veins make the "
                        "membrane 1.86 times as dense there as at the trailing edge, an assumption, "
                        "docs/hinge_study.md; 0: uniform)")
    h.add_argument("--plot", metavar="FILE.png", help="write the figure (after the thesis' Fig. 3.5-3.6)")
    h.add_argument("--ttswhm", action="store_true",
                   help="add the rigid-vs-elastic power comparison of the three-spring hinge (section 3.2, "
                        "config/hinges_ttswhm.yaml) on the prescribed hover")
    _common(h)
    h.set_defaults(func=cmd_hinge)


HINGE_COLUMNS = (("elevation_amplitude_deg", "elev pp", "{:8.2f}"), ("feathering_amplitude_deg", "feath pp", "{:8.1f}"),
                 ("vertical_force_per_weight", "Fz/W", "{:7.3f}"), ("power_W", "P mW", "{:6.1f}"),
                 ("power_efficiency_N_per_W", "Fz/P", "{:8.4f}"), ("power_saving", "saving", "{:7.3f}"),
                 ("power_saving_stroke_spring", "+spring", "{:7.3f}"), ("f_theta_dominant_hz", "f_th Hz", "{:8.1f}"),
                 ("f_theta_natural_stiffened_hz", "f_nat Hz", "{:8.1f}"), ("f_eta_dominant_hz", "f_eta Hz", "{:8.1f}"))


def human_hinge(res: dict) -> str:
    s = res["summary"]
    lines = [f"hinge study: {s['points']} points ({s['ran']} run, {s['reused']} reused), {s['failed']} failed, "
             f"{s['wall_s']:.1f} s on {s['workers']} {s['backend']} worker(s); amplitudes peak-to-peak, "
             "P = mean positive actuator power (both wings), saving = 1 - P / P_rigid (same motion)"]
    head = f"{'medium':7s} {'k_th/k0':>8s} {'k_et/k0':>7s} {'periodic':>8s} " + " ".join(
        f"{h:>{len(fmt.format(0.0))}s}" for _, h, fmt in HINGE_COLUMNS)
    lines.append(head)
    for r in res["rows"]:
        p = r["point"]
        pre = f"{p['medium']:7s} {p['k_theta_k0']:8.4g} {p['k_eta_k0']:7.4g} "
        if r["status"] != "ok":
            lines.append(pre + f"FAILED: {r['reason']}")
            continue
        v = r["results"]
        per = "yes" if v["periodic"] else "no"
        lines.append(pre + f"{per:>8s} " + " ".join(
            fmt.format(v[k] * (1e3 if k == "power_W" else 1.0)) for k, _, fmt in HINGE_COLUMNS))
    t = res.get("elastic_vs_rigid")
    if t:
        lines.append(f"three-spring hinge on the prescribed hover (section 3.2): rigid {t['power_rigid_W'] * 1e3:.2f} mW, "
                     f"elastic {t['power_elastic_W'] * 1e3:.2f} mW (both wings): saving {100 * t['power_saving']:.1f} % "
                     f"(stroke spring alone {100 * t['saving_stroke_only']:.1f} %)")
    if res.get("plot"):
        lines.append(f"figure: {res['plot']}")
    if s["files"]:
        lines.append(f"tables: {s['files']['csv']}, {s['files']['json']}")
    return "\n".join(lines)


def cmd_hinge(args: argparse.Namespace) -> int:
    from flap_ros.studies import hinge_study as hs
    from flap_ros.studies.plots import plot_hinge_study
    from flap_ros.studies import sweep
    from flap_ros.cli.output import emit, fail

    if args.workers is not None and args.workers < 1:
        return fail(f"--workers must be >= 1, got {args.workers}")
    try:
        feather = hs.feathering_defaults()
    except (ValueError, OSError) as exc:
        return fail(f"config/hinges_ttswhm.yaml: {exc}")
    try:
        kt = sweep.parse_range(args.k_theta, "--k-theta")
        ke = sweep.parse_range(args.k_eta, "--k-eta") if args.k_eta is not None else [feather["k_eta_k0"]]
    except sweep.SweepError as exc:
        return fail(str(exc))
    media = ("air", "vacuum") if args.medium == "both" else (args.medium,)
    fixed = dict(max_strokes=args.max_strokes, fft_strokes=args.fft_strokes, tol_deg=args.tol_deg,
                 steps_per_stroke=args.steps_per_stroke, n_elements=args.n_elements, variant=args.variant,
                 damping_theta=args.damping_theta,
                 damping_eta=feather["damping_eta"] if args.damping_eta is None else args.damping_eta,
                 eta_rest_deg=feather["eta_rest_deg"] if args.eta_rest_deg is None else args.eta_rest_deg,
                 theta0_deg=args.theta0_deg, wing_mass=args.wing_mass,
                 leading_edge_mass_bias=args.leading_edge_mass_bias)
    if args.config:
        fixed["insect"] = str(args.config)
    wing = default_wing() if args.wing is None else args.wing
    if wing != "config":
        if not Path(wing).is_file():
            return fail(f"no wing file at {wing}" + (" (the default, or $FLAP_ROS_WING_SHAPE)" if args.wing is None else "")
                        + ": give --wing FILE.ini (shared/data/wing_shapes/bumblebee.ini or b_ignitus.ini) or "
                          "--wing config for the insect YAML's planform")
        fixed["wing"] = str(Path(wing).resolve())
    try:      # reject a bad wing or mass setting once, before any point runs
        hs.check_study_insect(fixed.get("insect"), fixed.get("wing"), args.wing_mass, args.leading_edge_mass_bias)
    except hs.HingeStudyError as exc:
        return fail(str(exc))
    points = hs.study_points(kt, ke, media, **fixed)
    try:
        res = sweep.run_sweep(hs.POINT_FUNCTION, points, args.out, workers=args.workers, scheduler=args.scheduler,
                              progress=not (args.no_progress or args.json), resume=not args.no_resume)
    except (sweep.SweepError, OSError) as exc:
        return fail(str(exc))
    out = {"summary": res.summary(), "rows": res.rows}
    if args.ttswhm:
        try:
            out["elastic_vs_rigid"] = hs.ttswhm_power_comparison(insect=fixed.get("insect"), variant=args.variant,
                                                                 n_elements=args.n_elements,
                                                                 steps_per_stroke=args.steps_per_stroke,
                                                                 wing=fixed.get("wing"), wing_mass=args.wing_mass,
                                                                 leading_edge_mass_bias=args.leading_edge_mass_bias)
        except (ValueError, OSError) as exc:
            return fail(f"three-spring comparison: {exc}")
    if args.plot:
        try:
            out["plot"] = plot_hinge_study(res.rows, args.plot)
        except (hs.HingeStudyError, OSError) as exc:
            return fail(f"--plot: {exc}")
    emit(out, args.json, human_hinge)
    return 0
