"""``flap-ros design``: delayed-PD controller design (thesis chapters 4 and 5).

``flap-ros design siso``  single-axis delayed PD (eq. 4.4): closed-loop-time optimum, restoring-time
                          optima (constrained, unconstrained), P-only, and optionally given gains.
``flap-ros design modal`` modal design of chapter 5 from a damping matrix D and an effect matrix W.
``flap-ros design pd``    the whole pipeline to the controller gains file (``--law predictive``: the
                          delay-compensating law, control/predictive_design.py).
``flap-ros design bound`` the best restoring times found for any static feedback of the readings in
                          the loop the nodes run (what the loop timing allows, whatever the gains).
``flap-ros design cascade`` the best attitude restoring time of any delayed PD cascade (attitude PD
                          under a position PD) on the canonical double-integrator plant, per timing.

This module is imported at every ``flap-ros`` start: keep it light (numpy, scipy and matplotlib are
imported inside the handlers only).
"""
from __future__ import annotations

import math


def register(subparsers) -> None:
    """Add the ``design`` command group to the ``flap-ros`` parser."""
    p = subparsers.add_parser("design", help="delayed-PD controller design (thesis ch. 4-5)",
                              description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="design_command", metavar="SUBCOMMAND")
    sub.required = True

    s = sub.add_parser(
        "siso", help="single-axis delayed PD (eq. 4.4), stroke-period units",
        description="Optimise kp+ and lam+ of xi'' = -c+ xi' - kp+ [xi(t-dt+) + lam+ xi'(t-dt+)] "
                    "(time in stroke periods). Poles are [re, im] in 1/stroke period.")
    s.add_argument("--damping", type=float, required=True, metavar="C", help="aerodynamic damping c+")
    s.add_argument("--delay", type=float, required=True, metavar="D", help="feedback delay dt+ (strokes, > 0)")
    s.add_argument("--kp", type=float, help="evaluate this proportional gain kp+ (with --lam)")
    s.add_argument("--lam", type=float, help="evaluate this controller time constant lam+ (with --kp)")
    s.add_argument("--initial", choices=["rate", "angle"], default="rate",
                   help="initial condition for the restoring time: rate kick xi'(0)=1 (default; what "
                        "eq. 4.11 computes) or angle xi(0)=1")
    s.add_argument("--history", choices=["constant", "inactive"], default="constant",
                   help="state before t=0: held constant (default) or controller inactive for t<dt+")
    s.add_argument("--plot-root-locus", metavar="FILE.png", help="write the root locus (Fig. 4.2/4.4b)")
    s.add_argument("--plot-map", metavar="FILE.png", help="write the (t_RT, t_CL) map (Fig. 4.6c-d)")
    s.add_argument("--json", action="store_true", help="print one JSON object")
    s.set_defaults(func=_siso)

    m = sub.add_parser(
        "modal", help="chapter-5 modal PD design from D (and W)",
        description="Diagonalise D (P D P^-1 = Lambda), optimise each mode's delayed PD loop by the "
                    "closed-loop criterion, assemble the explicit controller (eq. 5.15 / 5.29) and the "
                    "indirect x/y loop (eq. 5.32). Units: time c_m/U_ref.")
    m.add_argument("--damping-matrix", required=True, metavar="FILE",
                   help="YAML/JSON with D (and optionally W, scale, indirect) as nested lists")
    m.add_argument("--effect-matrix", metavar="FILE", help="YAML/JSON with W (if not in the first file)")
    m.add_argument("--frequency", type=float, required=True, metavar="HZ", help="flapping frequency f (Hz)")
    m.add_argument("--chord", type=float, required=True, metavar="M", help="mean chord c_m (m)")
    m.add_argument("--uref", type=float, required=True, metavar="MPS", help="reference velocity U_ref (m/s)")
    _add_delays(m, float, 1.0, "feedback delay of the direct loop in strokes (default 1)", metavar="N")
    m.add_argument("--indirect-latency-strokes", type=float, default=2.0, metavar="N",
                   help="latency of the indirect x/y loop in strokes (default 2)")
    m.add_argument("--json", action="store_true", help="print one JSON object")
    m.set_defaults(func=_modal)

    d = sub.add_parser(
        "pd", help="the whole pipeline: hover trim, linearization, modal design -> controller gains",
        description="Trim the hover (section 5.2.3), linearize the cycle-averaged CDAM there (eq. 5.21-5.23), "
                    "design the direct (eq. 5.29) and indirect (eq. 5.32) delayed-PD loops, and write the gains "
                    "file the controller node loads.")
    d.add_argument("--out", metavar="FILE", help="gains file to write (default: none; the shipped "
                                                 "config/controller_gains.yaml is this with --loop sampled, "
                                                 "then `design tune`)")
    d.add_argument("--config", metavar="FILE", help="insect YAML (default config/bumblebee.yaml)")
    d.add_argument("--law", choices=("thesis_pd", "predictive"), default="thesis_pd",
                   help="thesis_pd (default): the hierarchical PD of section 5.3; predictive: efference copy + "
                        "the identified stroke map predicting the present state, any static feedback of it "
                        "(CMA-ES on the linear loop, --evaluations per run, --restarts runs per block, --seed; "
                        "--gains: the PD whose hover the map is identified at; core/predictive.py)")
    d.add_argument("--gains", metavar="FILE", help="--law predictive: thesis-PD gains holding the hover (default: shipped)")
    d.add_argument("--restarts", type=int, default=2, help="--law predictive: CMA-ES runs per block (default 2)")
    d.add_argument("--command-fraction", type=float, default=None,
                   help="--law predictive: fraction of each wing input's range (section 5.3.3) the small kicks may "
                        "use (default 0.5)")
    d.add_argument("--max-recursion-radius", type=float, default=None, metavar="RHO",
                   help="--law predictive: bound of the spectral radius of the law's efference-copy recursion with "
                        "the reading frozen, kept by the search (core/predictive.py; default 0.95; inf: unconstrained)")
    d.add_argument("--forward-model", choices=("identified", "physics"), default="identified",
                   help="--law predictive: what predicts the present state in the flown law: the identified stroke map "
                        "(default) or the insect's own physics run one stroke ahead (core/internal_model.py; the "
                        "feedback is designed on its linearisation, the identified map)")
    d.add_argument("--max-correction", type=float, default=None,
                   help="--law predictive: the prediction's correction bound, in small-kick state scales (default 3)")
    d.add_argument("--start-feedback", action="append", default=None, metavar="BLOCK=FILE",
                   help="--law predictive: start the search of a block (longitudinal, lateral, or all) from the feedback "
                        "G of a predictive gains FILE instead of the PD's (repeatable)")
    d.add_argument("--search-blocks", nargs="+", default=None, choices=("longitudinal", "lateral", "none"),
                   help="--law predictive: the blocks of G searched (default both; the others keep their start; none: "
                        "the start itself, e.g. two blocks of --start-feedback put together)")
    d.add_argument("--longitudinal-commands", nargs="+", default=None, metavar="NAME",
                   choices=("amplitude", "mean_positional", "mean_feathering"),
                   help="--law predictive: the commands the feedback of x, z and pitch uses (default all three: amplitude "
                        "mean_positional mean_feathering; the thesis' six-DoF law has the first two, x then only through "
                        "pitch; control/predictive_design.py)")
    _add_delays(d, float, 1.0, "sensor delay of the direct loop (strokes)",
                "delay of the position channel (strokes); the indirect loop is designed for 2 + this")
    d.add_argument("--criterion", choices=("restoring", "closed_loop"), default="restoring",
                   help="per-mode optimum: restoring time (section 4.5.3, default) or closed-loop time (4.3)")
    d.add_argument("--samples", type=int, default=256, help="time samples per wingbeat (default 256)")
    d.add_argument("--loop", choices=("continuous", "sampled"), default="continuous",
                   help="design for the thesis' time-continuous delayed loop (eq. 5.27, default) or re-design the "
                        "modal gains for the sampled loop the nodes run (per-stroke command, readings one sensor "
                        "delay old; control/sampled_loop/; whole-stroke delays only)")
    d.add_argument("--objective", choices=("all", "kicked"), default="all",
                   help="--loop sampled: minimise the worst restoring time of z/roll/pitch/yaw over every DoF of "
                        "the six small kicks (all) or of the DoF each kick perturbs (kicked); x/y <= 100 strokes")
    d.add_argument("--plant", choices=("identified", "averaged", "both"), default="averaged",
                   help="--loop sampled: linear plant: the cycle-averaged model with a zero-order hold (default), the "
                        "per-stroke map identified from the nodes' own physics, or both (worst of the two)")
    d.add_argument("--structure", choices=("modal", "block"), default="modal",
                   help="--loop sampled: search the four modal (k, tau) of the thesis' structure (default) or every "
                        "entry of the longitudinal and lateral 2 x 2 blocks of K_position and K_rate")
    d.add_argument("--design-band", type=float, default=None,
                   help="--loop sampled: restoring band the search minimises (fraction; default 0.05, the "
                        "criterion; tighter = a margin against tails that sit on the band)")
    d.add_argument("--evaluations", type=int, default=3000, help="--loop sampled: CMA-ES evaluations (default 3000)")
    d.add_argument("--seed", type=int, default=1, help="--loop sampled: CMA-ES seed (default 1)")
    d.add_argument("--desired-attitude-max-deg", type=float, default=15.0,
                   help="bound of the indirect loop's desired pitch/roll change written to the file (deg; "
                        "default 15; 0 = unbounded)")
    d.add_argument("--json", action="store_true", help="print one JSON object")
    d.set_defaults(func=_pd)

    t = sub.add_parser(
        "tune", help="tune the modal and indirect gains on the nodes' nonlinear loop itself (CMA-ES)",
        description="Keep the thesis' structure (the four modal (k, tau) of eq. 5.29 and the indirect gains of "
                    "eq. 5.32) and choose its twelve numbers by seeded CMA-ES on the restoring times flown in "
                    "the nodes' loop (run_closed_loop, bit-identical to the ROS runs): each small kick against "
                    "the unperturbed hover with the same gains (control/flown_tuning.py). The linear plants of "
                    "`design pd --loop sampled` miss the nonlinear couplings that set the worst flown times.")
    t.add_argument("--law", choices=("thesis_pd", "predictive"), default="thesis_pd",
                   help="thesis_pd (default): the twelve modal and indirect numbers of the PD; predictive: scale "
                        "factors of the predicted-state feedback G, one per command row and DoF it feeds back "
                        "(control/predictive_tuning.py)")
    t.add_argument("--gains", metavar="FILE", help="start gains, modal (default: the shipped ones of the law; "
                                                   "--law predictive: config/controller_gains_predictive_contractive.yaml, "
                                                   "a static feedback)")
    t.add_argument("--config", metavar="FILE", help="insect YAML (default config/bumblebee.yaml)")
    t.add_argument("--objective", choices=("all", "kicked"), default="all",
                   help="worst z/roll/pitch/yaw over every DoF of the six small kicks (default) or over the DoF "
                        "each kick hits; x/y <= 100 strokes")
    t.add_argument("--evaluations", type=int, default=400,
                   help="CMA-ES evaluations (default 400; each flies the six kicks and the hover)")
    t.add_argument("--kicks", nargs="+", metavar="KICK", default=None,
                   help="small-kick scenarios to tune on (default all six: kick_vx kick_vy kick_vz kick_wx kick_wy "
                        "kick_wz)")
    t.add_argument("--seed", type=int, default=1, help="CMA-ES seed (default 1)")
    t.add_argument("--dofs", nargs="+", metavar="DOF", default=None, choices=("x", "y", "z", "roll", "pitch", "yaw"),
                   help="--law predictive: search only the factors of G on these DoFs (e.g. x z pitch: the "
                        "longitudinal block; default all)")
    t.add_argument("--popsize", type=int, default=None,
                   help="CMA-ES population per generation (default cma's: 11 for twelve numbers)")
    t.add_argument("--position-target", type=float, default=None, metavar="STROKES",
                   help="--law predictive: x/y restoring time (strokes) above which the objective adds a penalty "
                        "(default 100, the issue-5 target; 60 for the predictive law's)")
    t.add_argument("--as-shipped", action="store_true",
                   help="--law predictive: each kick at its scenario's stroke (20) against the hover flown as long, as "
                        "the bags measure it (default: after 60 strokes of hover)")
    t.add_argument("--max-recursion-radius", type=float, default=None, metavar="RHO",
                   help="--law predictive: bound of the spectral radius of the law's efference-copy recursion with "
                        "the reading frozen (control/predictive_tuning.py; default 0.95; inf: unconstrained)")
    _add_delays(t, float, None, "haltere delay (strokes) in every run, recorded as the gains' "
                "direct.rate_delay_strokes (default: the scenarios' sensor, one stroke)",
                "vision (position) delay in strokes in every run (default: the scenarios', one stroke)")
    t.add_argument("--workers", type=int, default=2, help="processes flying the runs (default 2)")
    t.add_argument("--full-runs", action="store_true",
                   help="thesis_pd: fly every kick run its full length (default: a run on the periodic loop stops once "
                        "it has settled, core/settle.py, with the same restoring times; the predictive law's runs, "
                        "measured against a flown hover, are always flown in full)")
    t.add_argument("--out", metavar="FILE", help="gains file to write (default: none)")
    t.add_argument("--json", action="store_true", help="print one JSON object")
    t.set_defaults(func=_tune)

    sc = sub.add_parser(
        "schedule", help="one predictive gains file from a near-hover and a far-from-hover feedback",
        description="Write a predictive gains file with a scheduled feedback (core/predictive.py, \"Scheduled "
                    "feedback\"): the --near file's feedback G while the deviation (the larger of the reading's "
                    "and the prediction's) is below --from of the near file's state scales, the --far file's G "
                    "beyond --to, mixed linearly in between; the blend into the thesis PD is the far file's (its "
                    "thresholds, measured in its state scales). Both files must carry the same forward model and "
                    "hover (designed on the same insect and PD).")
    sc.add_argument("--near", metavar="FILE", required=True, help="predictive gains file near hover (its model, "
                                                                  "hover, limits and prediction bound are kept)")
    sc.add_argument("--far", metavar="FILE", required=True, help="predictive gains file away from hover (with a "
                                                                 "fallback: its PD and blend are kept)")
    sc.add_argument("--from", dest="blend_from", type=float, default=1.0,
                    help="deviation (near state scales) where the far feedback starts to come in (default 1.0)")
    sc.add_argument("--to", dest="blend_to", type=float, default=1.5,
                    help="deviation (near state scales) from which the far feedback alone acts (default 1.5)")
    sc.add_argument("--out", metavar="FILE", required=True, help="gains file to write")
    sc.add_argument("--json", action="store_true", help="print one JSON object")
    sc.set_defaults(func=_schedule)

    b = sub.add_parser(
        "bound", help="best restoring times of any static feedback in the sampled loop (search)",
        description="CMA-ES over every entry of the feedback of the delayed readings to the wing inputs, "
                    "per longitudinal/lateral block, on the sampled loop the nodes run "
                    "(control/sampled_loop/ static_feedback_bound): what this loop timing allows, whatever "
                    "the structure of the gains. A search: an upper bound on the best restoring time.")
    b.add_argument("--config", metavar="FILE", help="insect YAML (default config/bumblebee.yaml)")
    b.add_argument("--gains", metavar="FILE", help="start (and reference-hover) gains (default: the shipped ones)")
    b.add_argument("--plant", choices=("identified", "averaged"), default="identified",
                   help="per-stroke map of the nodes' physics (default) or the cycle-averaged model")
    b.add_argument("--objective", choices=("all", "kicked"), default="all",
                   help="worst z/roll/pitch/yaw over every DoF of the six small kicks, or over the DoF each kick hits")
    b.add_argument("--feedback", choices=("reading", "stroke_mean", "predicted"), default="reading",
                   help="what the feedback acts on: the delayed reading (the nodes' loop, default), the mean "
                        "state of the stroke before (the thesis' eq. 5.27 timing, a delay of exactly one stroke) "
                        "or the predicted present state (delay compensated); the last two from the reading and "
                        "the commands already sent, through the plant's own map; one-stroke delays only")
    _add_delays(b, int, 1, "haltere delay, whole strokes (default 1)", "vision delay, whole strokes (default 1)")
    b.add_argument("--evaluations", type=int, default=3000, help="CMA-ES evaluations per run (default 3000)")
    b.add_argument("--restarts", type=int, default=3, help="CMA-ES runs per block (default 3)")
    b.add_argument("--seed", type=int, default=1, help="CMA-ES seed (default 1)")
    b.add_argument("--json", action="store_true", help="print one JSON object")
    b.set_defaults(func=_bound)

    c = sub.add_parser(
        "cascade", help="best restoring times of a delayed PD cascade on the canonical plant (search)",
        description="theta'' = -c_a theta' + u, p'' = -c_p p' + theta; u = -k[(theta_r - theta_d) + tau theta_r'], "
                    "theta_d = -k_p (p_r + tau_p p_r') with delayed readings; time in strokes "
                    "(control/cascade_bound.py). Multi-start CMA-ES over (k, tau, k_p, tau_p) for the smallest worst "
                    "attitude restoring time after a rate kick and a position-velocity kick, the position back "
                    "within --slow-target: what a hierarchical PD can do in a loop timing, for any hovering flapper. "
                    "A search: an upper bound on the best restoring time.")
    c.add_argument("--timing", choices=("per_stroke", "continuous"), default="per_stroke",
                   help="per_stroke: the command of each stroke from the readings at its start, held over the "
                        "stroke (the nodes' loop, default); continuous: the command follows the delayed state at "
                        "every instant (the thesis' eq. 5.27-5.28 design loop)")
    _add_delays(c, float, 1, "attitude (haltere) delay in strokes, a multiple of 1/--substeps (default 1)",
                "position (vision) delay in strokes, a multiple of 1/--substeps (default 1)")
    c.add_argument("--attitude-damping", type=float, default=None, metavar="C",
                   help="c_a in 1/stroke (default 0; chapter 4's c+)")
    c.add_argument("--position-damping", type=float, default=None, metavar="C", help="c_p in 1/stroke (default 0)")
    c.add_argument("--axis", choices=("z", "roll", "pitch", "yaw"),
                   help="take c_a (and c_p for roll and pitch) from the insect's linearised hover (the diagonal of "
                        "D, eq. 5.23, and the x/y drag, eq. 5.21-5.22, per stroke); z and yaw have no position loop, "
                        "so --direct-only")
    c.add_argument("--config", metavar="FILE", help="insect YAML for --axis (default config/bumblebee.yaml)")
    c.add_argument("--direct-only", action="store_true",
                   help="the attitude loop alone (no position loop): the single-axis optimum in this timing")
    c.add_argument("--slow-target", type=float, default=100.0, metavar="STROKES",
                   help="the position must be restored within this (default 100)")
    c.add_argument("--substeps", type=int, default=10, help="samples (continuous: command updates) per stroke")
    c.add_argument("--evaluations", type=int, default=1500, help="CMA-ES evaluations per start (default 1500)")
    c.add_argument("--restarts", type=int, default=12,
                   help="starts: the best grid points, no two neighbours (default 12)")
    c.add_argument("--seed", type=int, default=1, help="CMA-ES seed (default 1)")
    c.add_argument("--json", action="store_true", help="print one JSON object")
    c.set_defaults(func=_cascade)


def _add_delays(p, type_, default, rate_help: str, position_help: str | None = None, metavar: str | None = None):
    """The sensor delays of a design command: ``--rate-delay-strokes`` (haltere) and, with ``position_help``,
    ``--position-delay-strokes`` (vision); the names before the delays had one name stay as deprecated
    aliases (``--delay-strokes``, ``--vision-delay-strokes``)."""
    p.add_argument("--rate-delay-strokes", "--delay-strokes", dest="rate_delay_strokes", type=type_, default=default,
                   metavar=metavar, help=rate_help + "; --delay-strokes: deprecated alias")
    if position_help is not None:
        p.add_argument("--position-delay-strokes", "--vision-delay-strokes", dest="position_delay_strokes",
                       type=type_, default=default, metavar=metavar,
                       help=position_help + "; --vision-delay-strokes: deprecated alias")


def _finite_args(args, names) -> str | None:
    for n in names:
        v = getattr(args, n, None)
        if v is not None and not math.isfinite(v):
            return f"--{n.replace('_', '-')} must be finite, got {v}"
    return None


def _fmt_poles(poles) -> str:
    return ", ".join(f"{re:.4g}{im:+.4g}j" for re, im in poles)


def _human_siso(r: dict) -> str:
    lines = [f"delayed PD, c+ = {r['input']['damping']:g}, dt+ = {r['input']['delay']:g} strokes "
             f"(initial: {r['input']['initial']}); times in stroke periods"]
    rows = [("closed-loop optimum (4.3)", r["closed_loop"]),
            ("restoring optimum, 3 equal Re (4.5.3)", r["restoring"]),
            ("restoring optimum, unconstrained", r["restoring_unconstrained"]),
            ("P-only optimum (4.25)", r["p_only"])]
    if "evaluated" in r:
        rows.append(("evaluated gains", dict(r["evaluated"], **r["input"]["evaluated_gains"])))
    lines.append(f"{'':40s} {'kp+':>10s} {'lam+':>9s} {'t_CL+':>8s} {'t_RT+':>8s}")
    for label, d in rows:
        def f(key):
            v = d.get(key)
            return "-" if v is None else f"{v:.4g}"
        lines.append(f"{label:40s} {f('kp'):>10s} {f('lam'):>9s} {f('t_cl'):>8s} {f('t_rt'):>8s}")
    lines.append(f"closed-loop optimum poles: {_fmt_poles(r['closed_loop']['poles'])}")
    for k in ("restoring", "restoring_unconstrained"):
        if k in r.get("check", {}):
            lines.append(f"exact-DDE restoring time at the {k.replace('_', ' ')} gains: "
                         f"{r['check'][k]:.4g} (method of steps; the optimum sits where an overshoot "
                         f"lobe touches the 5 % band, so it is sensitive to the Pade approximation)")
    for f in r.get("figures", []):
        lines.append(f"wrote {f}")
    return "\n".join(lines)


def _siso(args) -> int:
    from flap_ros.cli.output import emit, fail

    bad = _finite_args(args, ["damping", "delay", "kp", "lam"])
    if bad:
        return fail(bad)
    if (args.kp is None) != (args.lam is None):
        return fail("--kp and --lam must be given together")
    if args.delay < 0:
        return fail(f"--delay must be >= 0 (a negative delay is acausal), got {args.delay}")
    if args.delay == 0:
        return fail("--delay must be > 0: without delay the optimal gains are unbounded")

    from flap_ros.control import delayed_pd as dpd
    from flap_ros.control import plots
    from flap_ros.control.siso_design import design_siso

    c, dt = args.damping, args.delay
    kw = {"initial": args.initial, "history": args.history}
    try:
        result = design_siso(c, dt, kp=args.kp, lam=args.lam, **kw)
    except ValueError as exc:
        return fail(str(exc))
    cl, rc, ru = result["closed_loop"], result["restoring"], result["restoring_unconstrained"]
    ev = result.get("evaluated")

    figures = []
    try:
        if args.plot_root_locus:
            lam = args.lam if args.lam is not None else cl["lam"]
            marks = {"evaluated": args.kp} if args.kp is not None else {"closed-loop optimum": cl["kp"]}
            import matplotlib.pyplot as plt

            fig = plots.plot_root_locus(dpd.root_locus(c, dt, lam, kp_ref=cl["kp"]), args.plot_root_locus,
                                        marks=marks)
            plt.close(fig)
            figures.append(args.plot_root_locus)
        if args.plot_map:
            import matplotlib.pyplot as plt

            pm = dpd.performance_map(c, dt, **kw)
            marks = {"min t_CL": (dpd.evaluate(c, dt, cl["kp"], cl["lam"], **kw).t_rt, cl["t_cl"]),
                     "min t_RT (3 equal Re)": (rc["t_rt"], rc["t_cl"]),
                     "min t_RT (unconstrained)": (ru["t_rt"], ru["t_cl"])}
            if ev is not None and ev["stable"]:
                marks["evaluated"] = (ev["t_rt"], ev["t_cl"])
            fig = plots.plot_performance_map(pm, marks, args.plot_map, t_cl_min=cl["t_cl"],
                                             t_rt_min=min(rc["t_rt"], ru["t_rt"]))
            plt.close(fig)
            figures.append(args.plot_map)
    except OSError as exc:
        return fail(f"cannot write figure: {exc}")
    result["figures"] = figures
    emit(result, args.json, _human_siso)
    return 0


def _human_modal(r: dict) -> str:
    lines = [f"modal PD design: stroke = {r['t_stroke']:.5g} c_m/U_ref, delay = {r['rate_delay_strokes']:g} "
             f"stroke(s); times in c_m/U_ref"]
    lines.append(f"{'mode':>4s} {'lambda':>12s} {'k':>12s} {'tau':>10s} {'t_CL':>9s}  poles")
    for i, m in enumerate(r["modes"]):
        lines.append(f"{i:4d} {m['lambda']:12.5g} {m['k']:12.5g} {m['tau']:10.5g} {m['t_cl']:9.5g}  "
                     f"{_fmt_poles(m['poles'])}")
    ctl = r.get("controller")
    if ctl:
        lines.append(f"controller eq. {ctl['equation']}: {ctl['law']}")
        lines.append(f"  state {ctl['state']}, inputs {ctl['inputs']}")
        for name in ("K_position", "K_rate"):
            lines.append(f"  {name}:")
            for row in ctl[name]:
                lines.append("    " + " ".join(f"{v:12.5g}" for v in row))
    else:
        lines.append("no effect matrix W: explicit controller not assembled")
    for axis, d in (r.get("indirect") or {}).items():
        lines.append(f"indirect {axis}: k = {d['k']:.5g}, tau = {d['tau']:.5g}, t_CL = {d['t_cl']:.5g} "
                     f"(latency {d['latency_strokes']:g} strokes)")
    return "\n".join(lines)


def _modal(args) -> int:
    from flap_ros.cli.output import emit, fail

    bad = _finite_args(args, ["frequency", "chord", "uref", "rate_delay_strokes", "indirect_latency_strokes"])
    if bad:
        return fail(bad)
    for name in ("rate_delay_strokes", "indirect_latency_strokes"):
        if getattr(args, name) <= 0:
            return fail(f"--{name.replace('_', '-')} must be > 0, got {getattr(args, name)}")

    from flap_ros.control import modal_design as md
    from flap_ros.core.config import ConfigError

    try:
        D, W, indirect = md.load_modal_inputs(args.damping_matrix, args.effect_matrix)
        res = md.modal_design(D, W, frequency_hz=args.frequency, chord_m=args.chord, u_ref_m_s=args.uref,
                              rate_delay_strokes=args.rate_delay_strokes, indirect=indirect,
                              indirect_latency_strokes=args.indirect_latency_strokes)
    except ConfigError as exc:
        return fail(str(exc))
    except ValueError as exc:
        return fail(f"{args.damping_matrix}: {exc}")
    emit(res.to_dict(), args.json, _human_modal)
    return 0


def _kick_rows(table: dict) -> list[str]:
    """One report line per kick: each DoF's restoring time ('-' for a DoF the kick does not move)."""
    from flap_ros.control.design_pd import format_strokes

    return [f"    {kick}: " + "  ".join(f"{k} {'-' if v == 0 else format_strokes(v)}" for k, v in r.items())
            for kick, r in table.items()]


def _human_pd(r: dict) -> str:
    from flap_ros.control.design_pd import format_strokes

    rep = r["report"]
    lines = [f"stroke period T+ = {rep['t_stroke']:.4g} c_m/U_ref; eigenvalues of D: "
             + ", ".join(f"{v:.4g}" for v in rep["eigenvalues"])]
    for i, mo in enumerate(rep["modes"]):
        lines.append(f"  mode {i}: lambda {mo['lambda']:.4g}  k {mo['k']:.4g}  tau {mo['tau']:.4g}  "
                     f"t_CL {mo['t_cl']:.4g} ({mo['t_cl_strokes']:.2f} strokes)")
    for a, d in rep["indirect"].items():
        lines.append(f"  indirect {a}: k {d['k']:.4g}  tau {d['tau']:.4g}  t_CL {d['t_cl']:.4g} "
                     f"({d['t_cl_strokes']:.2f} strokes)")
    sm = rep.get("sampled")
    if sm:
        c = rep["continuous"]
        lines.append(f"  continuous-time design in the sampled loop: worst z/roll/pitch/yaw "
                     f"{format_strokes(c['worst_fast_strokes'])}, x/y {format_strokes(c['worst_slow_strokes'])}")
        modal = (f"k {', '.join(f'{v:.4g}' for v in sm['k'])}; tau {', '.join(f'{v:.4g}' for v in sm['tau'])}; "
                 if sm["k"] is not None else "block matrices; ")
        lines.append(f"  re-designed for the sampled loop ({sm['evaluations']} CMA-ES evaluations, objective "
                     f"'{sm['settings']['objective']}', structure '{sm['settings']['structure']}'): {modal}indirect "
                     f"{', '.join(f'{v:.4g}' for v in sm['indirect'])}")
        lines.append(f"  predicted: spectral radius {sm['spectral_radius']:.4f}; worst z/roll/pitch/yaw "
                     f"{format_strokes(sm['worst_fast_strokes'])}, x/y {format_strokes(sm['worst_slow_strokes'])}")
        lines += _kick_rows(sm["restoring_strokes"])
    sp = rep.get("sampled_loop")
    if sp:
        lines.append(f"  in the sampled loop (per-stroke command, readings {sp['rate_delay_strokes']} stroke(s) old): "
                     f"spectral radius {sp['spectral_radius']:.4f}; worst restoring time of z/roll/pitch/yaw "
                     f"{format_strokes(sp['worst_fast_strokes'])}, of x/y {format_strokes(sp['worst_slow_strokes'])}")
    if r.get("out"):
        lines.append(f"wrote {r['out']}")
    return "\n".join(lines)


def _write_gains(out, header: list[str], gains: dict) -> str | None:
    """Write a gains file (comment ``header``, then the YAML) atomically, after checking that the
    controller accepts it; returns the error or None."""
    import os
    import tempfile
    from pathlib import Path

    import yaml

    from flap_ros.core.config import ConfigError
    from flap_ros.core.laws import load_gains

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=out.name, dir=out.parent)
    with os.fdopen(fd, "w") as fh:
        fh.write("\n".join(header) + "\n")
        yaml.safe_dump(gains, fh, sort_keys=False, width=110, default_flow_style=None)
    try:
        load_gains(tmp)                     # the file must be one the controller accepts
    except ConfigError as exc:
        os.unlink(tmp)
        return f"generated gains rejected by the controller schema: {exc}"
    mask = os.umask(0)
    os.umask(mask)
    os.chmod(tmp, 0o666 & ~mask)            # a file's usual mode (mkstemp makes it private)
    os.replace(tmp, out)
    return None


def _human_predictive(r: dict) -> str:
    from flap_ros.control.design_pd import format_strokes

    b = r["search"]
    lines = ["predictive law: feedback of the present state predicted by the identified stroke map "
             "(efference copy of the commands sent)",
             f"linear loop, six small kicks: worst restoring time z/roll/pitch/yaw "
             f"{format_strokes(b['worst_fast_strokes'])}, x/y {format_strokes(b['worst_slow_strokes'])}; "
             f"spectral radius {b['spectral_radius']:.4f}; peak small-kick commands (deg) "
             + ", ".join(f"{math.degrees(v):.1f}" for v in b["peak_command_rad"])]
    lines += _kick_rows(b["restoring_strokes"])
    if r.get("out"):
        lines.append(f"wrote {r['out']}")
    return "\n".join(lines)


def _pd_predictive(args) -> int:
    import shlex
    import sys
    from pathlib import Path

    from flap_ros.cli.output import emit, fail
    from flap_ros.control.design_pd import format_strokes
    from flap_ros.control.predictive_design import (DEFAULT_COMMAND_FRACTION, DEFAULT_LONGITUDINAL_COMMANDS,
                                                    DEFAULT_MAX_CORRECTION, design_predictive, feedback_blocks)
    from flap_ros.core.config import ConfigError
    from flap_ros.core.controller import load_controller_gains
    from flap_ros.core.params import load_insect

    for name in ("evaluations", "restarts"):
        if getattr(args, name) < 1:
            return fail(f"--{name} must be >= 1, got {getattr(args, name)}")
    mc = DEFAULT_MAX_CORRECTION if args.max_correction is None else args.max_correction
    if not (math.isfinite(mc) and mc > 0):
        return fail(f"--max-correction must be finite and > 0, got {args.max_correction}")
    cf = DEFAULT_COMMAND_FRACTION if args.command_fraction is None else args.command_fraction
    if not (math.isfinite(cf) and 0 < cf <= 1):
        return fail(f"--command-fraction must be in (0, 1], got {args.command_fraction}")
    if (args.rate_delay_strokes, args.position_delay_strokes) != (1.0, 1.0):
        return fail("--law predictive predicts over the one-stroke sensor delay: --rate-delay-strokes and "
                    "--position-delay-strokes must be 1")
    lc = DEFAULT_LONGITUDINAL_COMMANDS if args.longitudinal_commands is None else tuple(args.longitudinal_commands)
    try:
        feedback_blocks(lc)
    except ValueError as exc:
        return fail(f"--longitudinal-commands: {exc}")
    cmd = "flap-ros design pd " + " ".join(shlex.quote(a) for a in sys.argv[3:] if a != "--json") \
        if len(sys.argv) > 2 and sys.argv[1] == "design" else \
        (f"flap-ros design pd --law predictive --evaluations {args.evaluations} --restarts {args.restarts} "
         f"--seed {args.seed} --command-fraction {cf:g}")
    fm = "physics_one_stroke" if args.forward_model == "physics" else "identified_stroke_map"
    from flap_ros.core.predictive import MAX_RECURSION_RADIUS

    rho_max = MAX_RECURSION_RADIUS if args.max_recursion_radius is None else args.max_recursion_radius
    if math.isnan(rho_max) or rho_max <= 0:
        return fail(f"--max-recursion-radius must be > 0 (inf: unconstrained), got {args.max_recursion_radius}")
    starts, notes = {}, []
    for item in args.start_feedback or []:
        block, sep, path = item.partition("=")
        if not sep or block not in ("longitudinal", "lateral", "all") or not path:
            return fail(f"--start-feedback takes BLOCK=FILE with BLOCK longitudinal, lateral or all, got {item!r}")
        try:
            from flap_ros.core.laws import load_gains

            sg = load_gains(path)
        except (ConfigError, OSError) as exc:
            return fail(f"--start-feedback {item}: {exc}")
        if getattr(sg, "law", None) != "predictive":
            return fail(f"--start-feedback {item}: not a predictive gains file (law: predictive)")
        starts[block] = sg.feedback.G
        notes.append(f"{block} from {path}")
    search = tuple(args.search_blocks) if args.search_blocks else ("longitudinal", "lateral")
    if "none" in search:
        if len(search) > 1:
            return fail("--search-blocks none stands alone")
        search = ()
    note = f", started with the {', '.join(notes)}" if notes else ""
    try:
        insect = load_insect(args.config)
        start = load_controller_gains(args.gains) if args.gains else None
        res = design_predictive(insect, start, starts=starts, search=search, start_note=note,
                                evaluations=args.evaluations, restarts=args.restarts, seed=args.seed,
                                objective=args.objective, max_correction=mc, command_fraction=cf, command=cmd,
                                forward_model=fm, model_insect=_relative_to_out(args.config, args.out),
                                max_recursion_radius=None if math.isinf(rho_max) else rho_max,
                                longitudinal_commands=lc)
    except (ConfigError, ValueError, OSError) as exc:
        return fail(str(exc))
    if args.out:
        b = res["search"]
        header = ["# Controller gains of the predictive law (flap_ros/core/predictive.py) written by `flap-ros design",
                  "# pd --law predictive`; loaded by the controller node. Regenerate, do not edit.",
                  f"# `{cmd}`",
                  ("# Forward model: the insect's physics one stroke ahead (designed on its linearisation); feedback of"
                   if fm == "physics_one_stroke" else
                   "# Forward model: the stroke map identified from the nodes' physics at the controlled hover; feedback of"),
                  "# the predicted present state. On that linear loop, six small kicks: worst restoring time of",
                  f"# z/roll/pitch/yaw {format_strokes(b['worst_fast_strokes'])}, x/y {format_strokes(b['worst_slow_strokes'])} "
                  "(flown: docs/validation.md)."]
        err = _write_gains(Path(args.out), header, res["gains"])
        if err:
            return fail(err)
        res["out"] = str(args.out)
    emit({"law": "predictive", "search": res["search"], "gains": res["gains"], **({"out": res["out"]} if "out" in res else {})},
         args.json, _human_predictive)
    return 0


def _schedule(args) -> int:
    """``design schedule``: the near file's mapping with ``feedback.structure: scheduled`` and the far feedback."""
    import copy
    import datetime as _dt

    import numpy as np
    import yaml

    from flap_ros.cli.output import emit, fail
    from flap_ros.core.config import ConfigError
    from flap_ros.core.laws import load_gains

    if not (math.isfinite(args.blend_from) and math.isfinite(args.blend_to) and 0 < args.blend_from < args.blend_to):
        return fail(f"--from and --to must be finite with 0 < --from < --to, got {args.blend_from}, {args.blend_to}")
    try:
        files = {}
        for role, path in (("near", args.near), ("far", args.far)):
            g = load_gains(path)
            if getattr(g, "law", None) != "predictive":
                return fail(f"--{role} {path}: not a predictive gains file (law: predictive)")
            if g.feedback.structure != "static":
                return fail(f"--{role} {path}: its feedback is already {g.feedback.structure!r}; give static files")
            with open(path) as fh:
                files[role] = (g, yaml.safe_load(fh))
    except (ConfigError, OSError) as exc:
        return fail(str(exc))
    (gn, near), (gf, far) = files["near"], files["far"]
    if gf.fallback is None:
        return fail(f"--far {args.far}: has no fallback (the thesis PD the far feedback blends into)")
    for key in ("A", "B0", "B1"):
        if not np.allclose(np.array(getattr(gn.model, key)), np.array(getattr(gf.model, key)), rtol=1e-9, atol=1e-12):
            return fail(f"model.{key} differs between --near and --far: they must share the forward model")
    for key in ("kind", "insect", "rate_delay_strokes"):
        if getattr(gn.model, key) != getattr(gf.model, key):
            return fail(f"model.{key} differs between --near and --far: they must share the forward model")
    if gn.hover != gf.hover:
        return fail("hover differs between --near and --far: they must be designed on the same hover")
    if gn.limits != gf.limits:
        return fail("limits differ between --near and --far: one file flies one set of wing-command limits")
    out = copy.deepcopy(near)
    rn, rf = gn.recursion_spectral_radius(), gf.recursion_spectral_radius()
    out["feedback"] = {"structure": "scheduled", "G": near["feedback"]["G"],
                       "far": {"G": far["feedback"]["G"], "blend_from": float(args.blend_from),
                               "blend_to": float(args.blend_to)}}
    out["fallback"] = dict(far["fallback"], state_scale=list(far["fallback"].get("state_scale")
                                                            or far["prediction"]["state_scale"]))
    if gn.model.insect:                     # (as loaded: absolute) relative to the written file's folder
        out["model"] = dict(out["model"], insect=_relative_to_out(gn.model.insect, args.out))
    stamp = _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat()
    cmd = (f"flap-ros design schedule --near {args.near} --far {args.far} --from {args.blend_from:g} "
           f"--to {args.blend_to:g} --out {args.out}")
    out["source"] = (f"{cmd} ({stamp}): near hover the feedback of [{near['source']}] (efference-copy recursion radius "
                     f"{rn:.3f}); beyond {args.blend_to:g} of its state scales that of [{far['source']}] (radius {rf:.3f}), "
                     f"mixed linearly from {args.blend_from:g}; the blend into the thesis PD the far file's")
    out["provenance"] = dict(near["provenance"], command=cmd, date=stamp)
    header = ["# Controller gains of the predictive law (flap_ros/core/predictive.py) written by `flap-ros design",
              "# schedule`; loaded by the controller node. Regenerate, do not edit.",
              f"# `{cmd}`:",
              f"# the near-hover feedback of {args.near} (efference-copy recursion radius {rn:.3f}), the far one of",
              f"# {args.far} ({rf:.3f}) beyond {args.blend_to:g} near state scales of deviation, the far file's blend into the PD."]
    err = _write_gains(args.out, header, out)
    if err:
        return fail(err)
    emit({"out": str(args.out), "near": str(args.near), "far": str(args.far), "blend_from": float(args.blend_from),
          "blend_to": float(args.blend_to), "recursion_spectral_radius": rn, "far_recursion_spectral_radius": rf},
         args.json, lambda r: f"wrote {r['out']}: near {r['near']} (recursion radius {rn:.3f}) up to "
                              f"{r['blend_from']:g}, far {r['far']} ({rf:.3f}) from {r['blend_to']:g} state scales")
    return 0


def _relative_to_out(path, out) -> str | None:
    """A file named in a written gains file: relative to the file's folder (None stays None)."""
    import os
    from pathlib import Path

    if path is None:
        return None
    p = Path(path).resolve()
    return os.path.relpath(p, Path(out).resolve().parent) if out else str(p)


def _pd(args) -> int:
    from pathlib import Path

    if args.law == "predictive":
        return _pd_predictive(args)
    if args.start_feedback or args.search_blocks:
        from flap_ros.cli.output import fail as _fail

        return _fail("--start-feedback and --search-blocks are options of --law predictive")

    from flap_ros.flight.cycle import CycleAverager
    from flap_ros.control.design_pd import design_pd, format_strokes
    from flap_ros.cli.output import emit, fail
    from flap_ros.core.config import ConfigError
    from flap_ros.core.params import load_insect

    bad = _finite_args(args, ["rate_delay_strokes", "position_delay_strokes", "desired_attitude_max_deg"])
    if bad:
        return fail(bad)
    if (args.position_delay_strokes < 0 or args.rate_delay_strokes < 0
            or (args.rate_delay_strokes == 0 and args.loop != "sampled")):
        return fail("--rate-delay-strokes must be > 0 (>= 0 with --loop sampled) and --position-delay-strokes >= 0")
    if not 0 <= args.desired_attitude_max_deg <= 90:
        return fail(f"--desired-attitude-max-deg must be in [0, 90] (0 = unbounded), got {args.desired_attitude_max_deg}")
    try:
        av = CycleAverager.from_insect(load_insect(args.config), n_samples=args.samples)
        if args.loop == "sampled":
            from flap_ros.control.design_pd import design_pd_sampled

            if not (float(args.rate_delay_strokes).is_integer() and float(args.position_delay_strokes).is_integer()):
                return fail("--loop sampled needs whole-stroke --rate-delay-strokes and --position-delay-strokes")
            if args.evaluations < 1:
                return fail(f"--evaluations must be >= 1, got {args.evaluations}")
            if args.design_band is not None and not 0 < args.design_band < 1:
                return fail(f"--design-band must be a fraction in (0, 1), got {args.design_band}")
            res = design_pd_sampled(av, int(args.rate_delay_strokes), int(args.position_delay_strokes),
                                    objective=args.objective, evaluations=args.evaluations, seed=args.seed,
                                    desired_attitude_max_deg=args.desired_attitude_max_deg or None,
                                    plant=args.plant, structure=args.structure, design_band=args.design_band)
        else:
            res = design_pd(av, rate_delay_strokes=args.rate_delay_strokes,
                            position_delay_strokes=args.position_delay_strokes,
                            criterion=args.criterion,
                            desired_attitude_max_deg=args.desired_attitude_max_deg or None)
    except (ConfigError, ValueError, OSError) as exc:
        return fail(str(exc))
    if args.out:
        out = Path(args.out)
        rep = res["report"]
        header = ["# Controller gains (thesis eq. 5.29, 5.32) written by `flap-ros design pd`; loaded by the",
                  "# controller node (flap_ros/core/controller.py). Regenerate, do not edit."]
        if "sampled" in rep:
            sm = rep["sampled"]
            band = sm["settings"]["restore_fraction"]
            header += [f"# `flap-ros design pd --loop sampled --plant {sm['settings']['plant']} --objective "
                       f"{sm['settings']['objective']} --structure {sm['settings']['structure']}"
                       + ("" if band is None else f" --design-band {band:g}")
                       + f" --evaluations {sm['settings']['maxfevals']} --seed "
                       f"{sm['settings']['seed']}`: gains for the loop the",
                       "# nodes run (control/sampled_loop/). Predicted there for the six small kicks: worst restoring time",
                       f"# of z/roll/pitch/yaw {format_strokes(sm['worst_fast_strokes'])}, of x/y "
                       f"{format_strokes(sm['worst_slow_strokes'])} (the continuous-time design: "
                       f"{format_strokes(rep['continuous']['worst_fast_strokes'])}, "
                       f"{format_strokes(rep['continuous']['worst_slow_strokes'])})."]
        else:
            header += ["# Modal closed-loop time constants (strokes): "
                       + ", ".join(f"{m['t_cl_strokes']:.2f}" for m in rep["modes"])
                       + "; indirect x, y: " + ", ".join(f"{d['t_cl_strokes']:.2f}" for d in rep["indirect"].values())]
        err = _write_gains(out, header, res["gains"])
        if err:
            return fail(err)
        res["out"] = str(out)
    emit(res, args.json, _human_pd)
    return 0


def _worst_flown(table: dict, fast: bool) -> float | None:
    """Worst restoring time of the fast (z, roll, pitch, yaw) or slow (x, y) DoFs of a table."""
    from flap_ros.control import sampled_loop as sl

    return sl.worst_restoring_time(table, lambda kick, dof: dof in (sl.FAST_DOFS if fast else sl.SLOW_DOFS))


def _flown_tuning_report(res, start_path: str) -> dict:
    """The keys every flown tuning reports (either law): the restoring tables of the result and the start, their
    worst fast and slow DoFs, the objectives, the evaluations and the settings."""
    return {"restoring_strokes": res.restoring, "start_restoring_strokes": res.start_restoring,
            "worst_fast_strokes": _worst_flown(res.restoring, True),
            "worst_slow_strokes": _worst_flown(res.restoring, False),
            "start_worst_fast_strokes": _worst_flown(res.start_restoring, True),
            "start_worst_slow_strokes": _worst_flown(res.start_restoring, False),
            "objective": res.objective, "start_objective": res.start_objective, "evaluations": res.evaluations,
            "settings": dict(res.settings, start=start_path)}


def _human_tune(r: dict) -> str:
    from flap_ros.control.design_pd import format_strokes

    st = r["settings"]
    lines = [f"tuned on the flown loop: objective '{st['objective']}', {r['evaluations']} CMA-ES evaluations "
             f"(seed {st['seed']}); objective {r['start_objective']:.3f} -> {r['objective']:.3f}",
             f"  worst z/roll/pitch/yaw {format_strokes(r['worst_fast_strokes'])} (start "
             f"{format_strokes(r['start_worst_fast_strokes'])}), x/y {format_strokes(r['worst_slow_strokes'])} "
             f"(start {format_strokes(r['start_worst_slow_strokes'])})"]
    if st.get("sensor"):
        lines.append("  every run with the sensor's " + ", ".join(f"{k} {v:g}" for k, v in st["sensor"].items()))
    if "recursion_spectral_radius" in r:
        bound = st.get("max_recursion_radius")
        lines.append(f"  efference-copy recursion (reading frozen): spectral radius "
                     f"{r['start_recursion_spectral_radius']:.3f} -> {r['recursion_spectral_radius']:.3f} "
                     f"({'bound ' + format(bound, 'g') if bound is not None else 'unconstrained'})")
    lines += _kick_rows(r["restoring_strokes"])
    if r.get("out"):
        lines.append(f"wrote {r['out']}")
    return "\n".join(lines)


def _tune_header(cmd: str, kicks, report: dict) -> list[str]:
    """The comment lines `design tune` writes above the gains (``report``: its JSON result)."""
    from flap_ros.control.design_pd import format_strokes

    what = "the six small kicks" if not kicks else ", ".join(kicks)
    return ["# Controller gains (thesis eq. 5.29, 5.32) written by `flap-ros design tune`; loaded by the",
            "# controller node (flap_ros/core/controller.py). Regenerate, do not edit.",
            f"# `{cmd}`:",
            "# the modal structure of the start gains kept (their provenance is in `source` below), their twelve",
            f"# numbers tuned on the nodes' loop (control/flown_tuning.py). Flown for {what}: worst restoring time",
            f"# of z/roll/pitch/yaw {format_strokes(report['worst_fast_strokes'])}, of x/y "
            f"{format_strokes(report['worst_slow_strokes'])} (the start: "
            f"{format_strokes(report['start_worst_fast_strokes'])}, {format_strokes(report['start_worst_slow_strokes'])})."]


def _tune_predictive(args) -> int:
    import yaml

    from flap_ros.cli.output import fail
    from flap_ros.control import predictive_tuning as pt
    from flap_ros.core.config import ConfigError
    from flap_ros.core.controller import default_gains_path
    from flap_ros.core.laws import load_gains
    from flap_ros.core.predictive import PredictiveGains

    if args.rate_delay_strokes is not None or args.position_delay_strokes is not None:
        return fail("--law predictive predicts over the one-stroke sensor delay: no --rate-delay-strokes or "
                    "--position-delay-strokes")
    if args.position_target is not None and not (math.isfinite(args.position_target) and args.position_target > 0):
        return fail(f"--position-target must be a positive number of strokes, got {args.position_target}")
    rho_max = pt.MAX_RECURSION_RADIUS if args.max_recursion_radius is None else args.max_recursion_radius
    if math.isnan(rho_max) or rho_max <= 0:
        return fail(f"--max-recursion-radius must be > 0 (inf: unconstrained), got {args.max_recursion_radius}")
    from flap_ros.cli.progress import Progress

    bar = Progress("design tune", "eval", as_json=args.json)
    start_path = args.gains or str(default_gains_path().with_name("controller_gains_predictive_contractive.yaml"))
    try:
        loaded = load_gains(start_path)
        if not isinstance(loaded, PredictiveGains):   # strict: a file the controller takes
            return fail(f"{start_path}: --law predictive tunes predictive gains (law: predictive)")
        if loaded.feedback.structure != "static":
            return fail(f"{start_path}: a scheduled feedback; tune its near or far file (e.g. "
                        f"config/controller_gains_predictive_near.yaml) and put them together with `design schedule`")
        with open(start_path) as fh:
            start = yaml.safe_load(fh)
        if loaded.model.insect:                 # as loaded (absolute): the batch's workers resolve nothing relative
            start["model"]["insect"] = loaded.model.insect
        res = pt.tune_predictive_flown(start, objective=args.objective, evaluations=args.evaluations, seed=args.seed,
                                       workers=args.workers, insect=args.config,
                                       kicks=tuple(args.kicks) if args.kicks else None, popsize=args.popsize,
                                       dofs=tuple(args.dofs) if args.dofs else None,
                                       max_recursion_radius=None if math.isinf(rho_max) else rho_max,
                                       position_target=100.0 if args.position_target is None else args.position_target,
                                       hover_strokes=None if args.as_shipped else 60,
                                       progress=lambda n, total, best: bar.update(n, total, best=f"{best:.4g}"))
    except (ConfigError, ValueError, OSError) as exc:
        return fail(str(exc))
    finally:
        bar.close()
    return _emit_predictive_tuning(args, start, start_path, res)


def _emit_predictive_tuning(args, start: dict, start_path: str, res) -> int:
    """Report (and with ``--out`` write) the result ``res`` of :func:`flap_ros.control.predictive_tuning.
    tune_predictive_flown` started from ``start`` (the mapping of ``start_path``)."""
    import datetime as _dt

    from flap_ros.cli.output import emit, fail
    from flap_ros.control import predictive_tuning as pt
    from flap_ros.control.design_pd import format_strokes
    from flap_ros.core.commands import COMMAND_NAMES

    out = {"law": "predictive", **_flown_tuning_report(res, start_path),
           "scale": {f"{COMMAND_NAMES[row]}.{dof}": float(math.exp(z)) for (row, dof), z in zip(pt.active_groups(start), res.log_scale)},
           "recursion_spectral_radius": res.recursion_radius,
           "start_recursion_spectral_radius": res.start_recursion_radius}
    gains = dict(res.gains)
    stamp = _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat()
    cmd = ("flap-ros design tune --law predictive" + (f" --gains {args.gains}" if args.gains else "")
           + f" --objective {args.objective} --evaluations {args.evaluations} --seed {args.seed}"
           + (f" --popsize {args.popsize}" if args.popsize is not None else "")
           + (f" --dofs {' '.join(args.dofs)}" if args.dofs else "")
           + (f" --max-recursion-radius {args.max_recursion_radius:g}" if args.max_recursion_radius is not None else "")
           + (f" --position-target {args.position_target:g}" if args.position_target is not None else "")
           + (" --as-shipped" if args.as_shipped else "")
           + (f" --kicks {' '.join(args.kicks)}" if args.kicks else ""))
    rho_max = res.settings.get("max_recursion_radius")
    bound = (f"the efference-copy recursion's spectral radius kept <= {rho_max:g}" if rho_max is not None
             else "the efference-copy recursion unconstrained")
    gains["source"] = (f"{cmd} ({stamp}): the predicted-state feedback G of [{start.get('source', start_path)}] "
                       f"with its row/DoF groups on {', '.join(args.dofs) if args.dofs else 'every DoF'} scaled by CMA-ES ({res.evaluations} evaluations) on the "
                       f"restoring times of the nodes' loop flown in one process (control/predictive_tuning.py); "
                       f"flown worst restoring time z/roll/pitch/yaw {format_strokes(out['worst_fast_strokes'])}, "
                       f"x/y {format_strokes(out['worst_slow_strokes'])}; {bound}: "
                       f"{res.recursion_radius:.3f} (start {res.start_recursion_radius:.3f})")
    gains["provenance"] = dict(start["provenance"], command=cmd, date=stamp)
    out["gains"] = gains
    if args.out:
        if (gains.get("model") or {}).get("insect"):
            gains["model"] = dict(gains["model"], insect=_relative_to_out(gains["model"]["insect"], args.out))
        what = "the six small kicks" if not args.kicks else ", ".join(args.kicks)
        header = ["# Controller gains of the predictive law (flap_ros/core/predictive.py) written by `flap-ros design",
                  "# tune --law predictive`; loaded by the controller node. Regenerate, do not edit.",
                  f"# `{cmd}`:",
                  "# the forward model, bound and blend of the start gains kept (their design is in `source`), the",
                  "# feedback G scaled per command row and DoF on the nodes' loop (control/predictive_tuning.py).",
                  f"# Flown for {what}: worst restoring time of z/roll/pitch/yaw "
                  f"{format_strokes(out['worst_fast_strokes'])}, of x/y {format_strokes(out['worst_slow_strokes'])} "
                  f"(the start: {format_strokes(out['start_worst_fast_strokes'])}, "
                  f"{format_strokes(out['start_worst_slow_strokes'])}).",
                  f"# Efference-copy recursion with the reading frozen: spectral radius {res.recursion_radius:.3f} "
                  f"(start {res.start_recursion_radius:.3f}; {bound.split(' kept ')[-1] if rho_max is not None else 'unconstrained'})."]
        err = _write_gains(args.out, header, gains)
        if err:
            return fail(err)
        out["out"] = str(args.out)
    emit(out, args.json, _human_tune)
    return 0


def _tune(args) -> int:
    import datetime as _dt

    import yaml

    from flap_ros.control import flown_tuning as ft
    from flap_ros.flight.cycle import CycleAverager
    from flap_ros.control.design_pd import design_pd, format_strokes, modal_structure
    from flap_ros.cli.output import emit, fail
    from flap_ros.core.config import ConfigError
    from flap_ros.core.controller import default_gains_path, load_controller_gains
    from flap_ros.core.params import load_insect

    for name in ("evaluations", "workers"):
        if getattr(args, name) < 1:
            return fail(f"--{name} must be >= 1, got {getattr(args, name)}")
    if args.law == "predictive":
        return _tune_predictive(args)
    if args.position_target is not None or args.as_shipped:
        return fail("--position-target and --as-shipped are options of --law predictive")
    bad = _finite_args(args, ["rate_delay_strokes", "position_delay_strokes"])
    if bad:
        return fail(bad)
    sensor = {k: v for k, v in (("rate_delay_strokes", args.rate_delay_strokes),
                                ("position_delay_strokes", args.position_delay_strokes)) if v is not None}
    start_path = args.gains or str(default_gains_path())
    from flap_ros.cli.progress import Progress

    bar = Progress("design tune", "eval", as_json=args.json)
    try:
        load_controller_gains(start_path)                    # strict: the file must be one the controller takes
        with open(start_path) as fh:
            start = yaml.safe_load(fh)
        insect = load_insect(args.config)
        rep = design_pd(CycleAverager.from_insect(insect, n_samples=256), sampled_report=False)["report"]
        W, P = modal_structure(rep)
        res = ft.tune_flown(start, W, P, objective=args.objective, evaluations=args.evaluations, seed=args.seed,
                            workers=args.workers, insect=args.config, kicks=tuple(args.kicks or ft.SMALL_KICKS),
                            sensor=sensor or None, popsize=args.popsize, settle=not args.full_runs,
                            progress=lambda n, total, best: bar.update(n, total, best=f"{best:.4g}"))
    except (ConfigError, ValueError, OSError) as exc:
        return fail(str(exc))
    finally:
        bar.close()
    out = {**_flown_tuning_report(res, start_path),
           "k": res.k.tolist(), "tau": res.tau.tolist(), "indirect": list(res.indirect)}
    gains = dict(res.gains)
    stamp = _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat()
    cmd = ("flap-ros design tune" + (f" --gains {args.gains}" if args.gains else "")
           + f" --objective {args.objective} --evaluations {args.evaluations} --seed {args.seed}"
           + (f" --popsize {args.popsize}" if args.popsize is not None else "")
           + (f" --kicks {' '.join(args.kicks)}" if args.kicks else "")
           + (" --full-runs" if args.full_runs else "")
           + (f" --rate-delay-strokes {args.rate_delay_strokes:g}" if args.rate_delay_strokes is not None else "")
           + (f" --position-delay-strokes {args.position_delay_strokes:g}"
              if args.position_delay_strokes is not None else ""))
    gains["source"] = (f"{cmd} ({stamp}): the modal (k, tau) and indirect gains of [{start.get('source', start_path)}] "
                       f"tuned by CMA-ES ({res.evaluations} evaluations) on the restoring times of the nodes' loop "
                       f"flown in one process (control/flown_tuning.py); flown worst restoring time z/roll/pitch/yaw "
                       f"{format_strokes(out['worst_fast_strokes'])}, x/y {format_strokes(out['worst_slow_strokes'])}")
    out["gains"] = gains
    if args.out:
        header = _tune_header(cmd, args.kicks, out)
        err = _write_gains(args.out, header, gains)
        if err:
            return fail(err)
        out["out"] = str(args.out)
    emit(out, args.json, _human_tune)
    return 0


def _human_bound(r: dict) -> str:
    from flap_ros.control.design_pd import format_strokes

    st = r["settings"]
    what = {"reading": "the readings",
            "stroke_mean": "the mean state of the stroke before, computed from the readings and the commands sent",
            "predicted": "the present state, predicted from the readings and the commands sent"}[st["feedback"]]
    lines = [f"static feedback of {what}; sensor delays {st['rate_delay_strokes']}/{st['position_delay_strokes']} "
             f"stroke(s), per-stroke command; plant '{r['plant']}', objective '{st['objective']}', "
             f"{st['restarts']} x {st['maxfevals']} CMA-ES evaluations per block (seed {st['seed']})",
             f"  best found: spectral radius {r['spectral_radius']:.4f}; worst z/roll/pitch/yaw "
             f"{format_strokes(r['worst_fast_strokes'])} (the DoF each kick hits: "
             f"{format_strokes(r['worst_kicked_strokes'])}), x/y {format_strokes(r['worst_slow_strokes'])}"]
    lines += _kick_rows(r["restoring_strokes"])
    return "\n".join(lines)


def _bound(args) -> int:
    from flap_ros.control import sampled_loop as sl
    from flap_ros.cli.output import emit, fail
    from flap_ros.core.config import ConfigError
    from flap_ros.core.controller import load_controller_gains
    from flap_ros.core.params import load_insect

    for name in ("rate_delay_strokes", "position_delay_strokes"):
        if getattr(args, name) < 0:
            return fail(f"--{name.replace('_', '-')} must be >= 0, got {getattr(args, name)}")
    for name in ("evaluations", "restarts"):
        if getattr(args, name) < 1:
            return fail(f"--{name} must be >= 1, got {getattr(args, name)}")
    if args.feedback != "reading" and (args.rate_delay_strokes, args.position_delay_strokes) != (1, 1):
        return fail(f"--feedback {args.feedback} predicts over one stroke: it needs --rate-delay-strokes 1 and "
                    f"--position-delay-strokes 1, got {args.rate_delay_strokes} and {args.position_delay_strokes}")
    try:
        insect = load_insect(args.config)
        g = load_controller_gains(args.gains)
        if g.layout != "six_dof":
            return fail(f"--gains must be a six_dof gains file, got layout {g.layout!r}")
        if args.plant == "identified":
            model = sl.identified_stroke_map(insect, gains=g)
        else:
            from flap_ros.flight.cycle import CycleAverager

            model = sl.linear_hover_model(CycleAverager.from_insect(insect, n_samples=256))
        Kp, Kd = g.matrices()
        Gp, Ga = sl.loop_gains_matrices(Kp, Kd, g.indirect_gains())
        res = sl.static_feedback_bound(model, Gp, Ga, objective=args.objective,
                                       rate_delay_strokes=args.rate_delay_strokes,
                                       position_delay_strokes=args.position_delay_strokes, seed=args.seed,
                                       maxfevals=args.evaluations, restarts=args.restarts,
                                       feedback=args.feedback)
    except (ConfigError, ValueError, OSError) as exc:
        return fail(str(exc))
    res["plant"] = args.plant
    emit(res, args.json, _human_bound)
    return 0


def _human_cascade(r: dict) -> str:
    from flap_ros.control.design_pd import format_strokes

    st, g = r["settings"], r["gains"]
    timing = {"per_stroke": "one command per stroke, held (the nodes' loop)",
              "continuous": "command follows the delayed state (the thesis' design loop)"}[st["timing"]]
    loops = "attitude PD alone" if st["direct_only"] else "attitude PD under a position PD"
    if "axis" in r:
        loops += f" with the damping of {r['axis']['species']}'s {r['axis']['axis']}"
    lines = [f"canonical {loops}; {timing}; delays {st['rate_delay_strokes']}/{st['position_delay_strokes']} "
             f"stroke(s); damping {st['attitude_damping']:.4g}/{st['position_damping']:.4g} per stroke; "
             f"{st['restarts']} x {st['evaluations']} CMA-ES evaluations (seed {st['seed']}), {r['evaluations']} in all",
             f"  best found: attitude restored in {format_strokes(r['worst_attitude_strokes'])}"
             + ("" if st["direct_only"] else
                f", position in {format_strokes(r['worst_position_strokes'])} (target {st['slow_target_strokes']:g})")
             + f"; spectral radius {r['spectral_radius']:.4f}",
             f"  gains: k {g['k']:.4g} /stroke^2, tau {g['tau']:.4g} strokes"
             + ("" if st["direct_only"] else f", k_p {g['k_p']:.4g}, tau_p {g['tau_p']:.4g} strokes")]
    lines += _kick_rows(r["restoring_strokes"])
    lines.append("  (a search: an upper bound on the best restoring time this timing allows)")
    return "\n".join(lines)


def _cascade(args) -> int:
    from flap_ros.cli.output import emit, fail

    bad = _finite_args(args, ["attitude_damping", "position_damping", "slow_target", "rate_delay_strokes",
                              "position_delay_strokes"])
    if bad:
        return fail(bad)
    for name, low in (("rate_delay_strokes", 0), ("position_delay_strokes", 0), ("substeps", 1), ("evaluations", 1),
                      ("restarts", 1)):
        if getattr(args, name) < low:
            return fail(f"--{name.replace('_', '-')} must be >= {low}, got {getattr(args, name)}")
    if not args.slow_target > 0:
        return fail(f"--slow-target must be > 0, got {args.slow_target}")
    if args.axis is not None and (args.attitude_damping is not None or args.position_damping is not None):
        return fail("--axis takes the damping from the insect: give it or --attitude-damping/--position-damping, "
                    "not both")
    if args.config is not None and args.axis is None:
        return fail("--config is the insect of --axis: give --axis too")
    from flap_ros.control.cascade_bound import CascadeLoop, cascade_bound, insect_axis
    from flap_ros.core.config import ConfigError

    c_a, c_p, direct_only, axis = args.attitude_damping or 0.0, args.position_damping or 0.0, args.direct_only, None
    try:
        if args.axis is not None:
            axis = insect_axis(args.axis, args.config)
            c_a, c_p = axis["attitude_damping"], axis["position_damping"] or 0.0
            direct_only = direct_only or axis["direct_only"]
        loop = CascadeLoop(args.timing, args.rate_delay_strokes, args.position_delay_strokes, c_a, c_p,
                           substeps=args.substeps)
        res = cascade_bound(loop, direct_only=direct_only, slow_target_strokes=args.slow_target,
                            evaluations=args.evaluations, restarts=args.restarts, seed=args.seed)
    except (ConfigError, ValueError, OSError) as exc:
        return fail(str(exc))
    if axis is not None:
        res["axis"] = axis
    emit(res, args.json, _human_cascade)
    return 0


__all__ = ["register"]
