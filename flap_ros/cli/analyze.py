"""``flap-ros analyze BAG`` and ``flap-ros compare BAG BAG``: metrics, figures and CSV of recorded runs.

``analyze`` prints the per-DoF response to the perturbation (restoring time of section 4.5.3 in
seconds and strokes, peak, overshoot, fitted time constant), per-stroke power, saturation, lockstep
timeouts and rejected perturbations (:func:`flap_ros.bags.metrics.analyze_bag`); ``--plot``
draws a multi-panel figure in the style of the thesis' Fig. 5.8, ``--csv`` writes tidy per-topic
CSV files. ``compare`` puts two runs side by side and overlays their time courses, aligned on the
perturbation.

A damaged bag (cut, killed recorder, corrupted chunk) is analysed from what is readable; the command
says on stderr how much was recovered and from where, and the JSON carries ``recovery``. The exit
code is non-zero only when nothing is readable (or the arguments are wrong).

The computing lives in :mod:`flap_ros.bags` (:mod:`~flap_ros.bags.metrics` the report,
:mod:`~flap_ros.bags.plots` the figures, :mod:`~flap_ros.bags.export` the CSV files,
:mod:`~flap_ros.bags.compare` the side-by-side metrics); this module parses the arguments and prints.
numpy, matplotlib and the bag reader are imported when a command runs. No rclpy.
"""
from __future__ import annotations

import math
import os
import sys
from pathlib import Path

from flap_ros.bags.compare import compare_reports
from flap_ros.bags.export import write_csv
from flap_ros.bags.plots import DOF_DISPLAY, format_value, plot_analysis, plot_compare
from flap_ros.cli.output import recording_line, table
from flap_ros.core.exit_codes import EXIT_FAILED

#: ``--plot`` without a file name: a name made from the bag (:func:`_plot_path`)
_DEFAULT_PLOT = ""


def _plot_path(requested: str, *bags: str) -> Path:
    """The figure's path: as requested, else ``BAG.png`` (one bag) or ``BAG_A_vs_BAG_B.png`` beside the first."""
    if requested:
        return Path(requested)
    first = Path(bags[0].rstrip("/"))
    stem = "_vs_".join(Path(b.rstrip("/")).name.removesuffix(".mcap") for b in bags)
    return first.parent / f"{stem}.png"


def register(subparsers) -> None:
    """Add ``analyze`` and ``compare`` to the ``flap-ros`` parser."""
    a = subparsers.add_parser(
        "analyze", help="metrics, figure and CSV of a recorded run (bag directory or .mcap)",
        description="Per-DoF response to the perturbation (restoring time, 5 % criterion of section 4.5.3, "
                    "in seconds and strokes; peak; overshoot; fitted closed-loop time constant), per-stroke "
                    "aerodynamic power, wing commands and saturation, lockstep timeouts and rejected "
                    "perturbations. A damaged bag is read up to its last intact record.")
    a.add_argument("bag", metavar="BAG", help="rosbag2 bag directory (metadata.yaml + .mcap) or a .mcap file")
    a.add_argument("--json", action="store_true", help="print one JSON object")
    a.add_argument("--plot", metavar="FILE.png", nargs="?", const=_DEFAULT_PLOT,
                   help="write the multi-panel figure (thesis Fig. 5.8 style); without FILE: BAG.png beside the bag")
    a.add_argument("--csv", metavar="DIR", help="write tidy per-topic CSV files (and strokes.csv, dofs.csv) to DIR")
    a.add_argument("--event", type=int, metavar="N",
                   help="with several perturbations in the bag, measure only event N (0 = the first), in its own "
                        "window up to the next one (default: every event, one table each)")
    _common(a)
    a.set_defaults(func=cmd_analyze)

    c = subparsers.add_parser(
        "compare", help="two runs side by side: metrics and overlaid time courses",
        description="Analyse two bags like `flap-ros analyze` and put their metrics side by side (with "
                    "B - A differences); --plot overlays their time courses aligned on the perturbation.")
    c.add_argument("bag_a", metavar="BAG_A", help="first bag (directory or .mcap)")
    c.add_argument("bag_b", metavar="BAG_B", help="second bag")
    c.add_argument("more", metavar="BAG", nargs="*",
                   help="more bags: overlaid in the thesis-style figure (the table compares A and B)")
    c.add_argument("--json", action="store_true", help="print one JSON object")
    c.add_argument("--plot", metavar="FILE.png", nargs="?", const=_DEFAULT_PLOT,
                   help="write the overlay figure; without FILE: BAG_A_vs_BAG_B.png beside BAG_A")
    c.add_argument("--labels", nargs="+", metavar="NAME", help="names of the runs in the table and figure, one "
                                                                "per bag (default: the bag names)")
    _common(c)
    c.set_defaults(func=cmd_compare)


def _common(p) -> None:
    p.add_argument("--perturbation-time", type=float, metavar="S",
                   help="perturbation instant in sim time, s (default: first applied perturbation in the bag, "
                        "else the scenario's first event, else the first sample)")
    p.add_argument("--scenario", metavar="NAME|FILE",
                   help="scenario to take the perturbation time from when the bag has no /flap/applied/* message")
    p.add_argument("--stroke-period", type=float, metavar="S",
                   help="stroke period T, s (default: the bag's custom_data, else the /flap/wing_command stamps)")
    p.add_argument("--no-cycle-average", action="store_true",
                   help="analyse the raw samples instead of the one-stroke moving mean")
    p.add_argument("--restore-fraction", type=float, default=0.05, metavar="F",
                   help="restoring-time band as a fraction of the peak deviation (default 0.05, section 4.5.3)")
    p.add_argument("--format", choices=("png", "svg"), default=None,
                   help="figure format of --plot (default: FILE's suffix, else png); --plot also writes the "
                        "thesis-style figure (Fig. 5.8-5.9 layout) as FILE_thesis.<format>")
    p.add_argument("--baseline", metavar="BAG",
                   help="reference flight (e.g. the unperturbed hover run, same seed): measure the deviation from "
                        "it instead of from the value before the perturbation")


def _check_args(args) -> str | None:
    for name in ("perturbation_time", "stroke_period", "restore_fraction"):
        v = getattr(args, name, None)
        if v is not None and not math.isfinite(v):
            return f"--{name.replace('_', '-')} must be finite, got {v}"
    if args.stroke_period is not None and args.stroke_period <= 0:
        return f"--stroke-period must be positive, got {args.stroke_period}"
    if not 0 < args.restore_fraction < 1:
        return f"--restore-fraction must be in (0, 1), got {args.restore_fraction}"
    return None


def _analyze(path: str, args):
    """(Analysis, bag) for one path, or raise BagReadError. The bag is returned open (for --csv)."""
    from flap_ros.bags import metrics as bm
    from flap_ros.bags import reader as br

    bag = br.open_bag(path)
    try:
        result = bm.analyze_bag(bag, t_perturbation_s=args.perturbation_time, stroke_period_s=args.stroke_period,
                                scenario=args.scenario, cycle_average=not args.no_cycle_average,
                                restore_fraction=args.restore_fraction, baseline=args.baseline,
                                event=getattr(args, "event", None))
    except BaseException:
        bag.close()
        raise
    return result, bag


def _say_recovery(report: dict) -> None:
    rec = report.get("recovery")
    if rec and rec.get("warning"):
        sys.stderr.write(f"flap-ros: warning: {report['bag']}: {rec['warning']}\n")
    if report.get("missing_topics"):
        sys.stderr.write(f"flap-ros: warning: {report['bag']}: topic(s) not in the bag: "
                         f"{', '.join(report['missing_topics'])}; metrics needing them are omitted "
                         f"({', '.join(report.get('omitted', {})) or 'none'})\n")


def _thesis_figure(results, labels, figure: Path, args) -> str:
    """The thesis-style figure (:mod:`flap_ros.bags.thesis_figure`) of ``results`` beside ``figure``."""
    from flap_ros.bags.thesis_figure import draw_thesis_figure, figure_data, thesis_figure_path

    data = [figure_data(r, args.restore_fraction) for r in results]
    return str(draw_thesis_figure(data, thesis_figure_path(figure, args.format), labels=labels))


# ----------------------------------------------------------------------------- analyze
def cmd_analyze(args) -> int:
    """Handler of ``flap-ros analyze``."""
    from flap_ros.bags import reader as br
    from flap_ros.cli.output import emit, fail

    problem = _check_args(args)
    if problem:
        return fail(problem)
    if args.baseline is not None and not os.path.exists(args.baseline):
        return fail(f"--baseline {args.baseline}: no such bag")
    try:
        result, bag = _analyze(args.bag, args)
    except br.BagReadError as exc:
        return fail(f"nothing readable in {args.bag if args.baseline is None else args.bag + ' or ' + args.baseline}: {exc}", EXIT_FAILED)
    except ValueError as exc:
        return fail(f"--baseline {args.baseline}: {exc}" if args.baseline is not None and not str(exc).startswith("--event") else str(exc))
    try:
        report = result.report
        _say_recovery(report)
        if args.plot is not None:
            figure = _plot_path(args.plot, args.bag)
            figure = figure.with_suffix("." + args.format) if args.format else figure
            try:
                report["plot"] = str(plot_analysis(result, figure))
                report["thesis_figure"] = _thesis_figure([result], None, figure, args)
            except OSError as exc:
                return fail(f"cannot write the figure {figure}: {exc}")
        if args.csv:
            try:
                report["csv"] = [str(p) for p in write_csv(bag, result, args.csv)]
            except OSError as exc:
                return fail(f"cannot write CSV files to {args.csv}: {exc}")
    finally:
        bag.close()
    emit(report, args.json, format_analysis)
    return 0


def _scaled(v, k: float):
    """``v * k``, None for None (a missing value stays missing: never a 0 in the table)."""
    return None if v is None else v * k


def dof_table(dofs: dict) -> list[str]:
    """The per-DoF table. A DoF whose deviation is below the resolution (it never moved) prints ``-`` in every
    column but its value before; a missing value prints ``-``."""
    header = [["dof", "before", "peak", "t_peak", "t_restore", "t_restore", "overshoot", "tau"],
              ["", "", "", "strokes", "s", "strokes", "%", "strokes"]]
    rows = []
    for dof, m in dofs.items():
        k, u = DOF_DISPLAY[dof]
        before = format_value(_scaled(m["value_before"], k), "{:+.2f} " + u)
        if m.get("deviated") is False:
            rows.append([dof, before] + ["-"] * 6)
            continue
        restored = m["t_restore_s"] is not None or m.get("deviated") is None
        rows.append([dof, before, format_value(_scaled(m["peak"], k), "{:+.3g} " + u),
                     format_value(m["t_peak_strokes"], "{:.1f}"),
                     format_value(m["t_restore_s"], "{:.4f}", "-" if restored else "not restored"),
                     format_value(m["t_restore_strokes"], "{:.1f}"),
                     format_value(_scaled(m["overshoot"], 100.0), "{:.1f}"),
                     format_value(m["time_constant_strokes"], "{:.1f}")])
    return table(header, rows)


def format_analysis(r: dict) -> str:
    """Human table of an analysis report."""
    lines = [f"bag: {r['bag']} ({r['messages']} messages)"]
    T = r.get("stroke_period_s")
    lines.append(f"stroke period: {format_value(_scaled(T, 1e3), '{:.4f}')} ms"
                 + (f" ({r.get('stroke_period_source')})" if T else " (unknown: stroke values omitted)"))
    p = r.get("perturbation", {})
    lines.append(f"perturbation at {format_value(p.get('t_s'), '{:.4f}')} s"
                 + (f" (stroke {p['stroke']:.2f})" if p.get("stroke") is not None else "")
                 + f" from {p.get('source')}")
    for e in r.get("events") or []:
        lines.append("")
        end = e.get("t_window_end_s")
        lines.append(f"event {e['index']}: t = {e['t_s']:.4f} s"
                     + (f" (stroke {e['stroke']:.2f})" if e.get("stroke") is not None else "")
                     + f", {', '.join(e['topics'])}; measured up to "
                     + (f"the next event at {end:.4f} s" if end is not None else "the end of the record"))
        lines += dof_table(e["dofs"])
    if "dofs" in r and not r.get("events"):
        lines.append("")
        lines += dof_table(r["dofs"])
        lines.append(("(deviations from the baseline flight " + r["baseline"]["bag"] + "; "
                      if r.get("baseline") else "(deviations from the pre-perturbation value; ")
                     + ("one-stroke moving mean" if any(m.get("cycle_averaged") for m in r["dofs"].values())
                        else "raw samples") + "; restoring time: 5 % criterion, section 4.5.3)")
    lines.append("")
    if "power" in r:
        pw = r["power"]
        lines.append(f"aerodynamic power: mean {format_value(_scaled(pw['mean_w'], 1e3), '{:.4g}')} mW over "
                     f"{pw['strokes']} strokes (before the perturbation "
                     f"{format_value(_scaled(pw.get('mean_w_before_perturbation'), 1e3), '{:.4g}')}"
                     f" mW; max {format_value(_scaled(pw['max_w'], 1e3), '{:.4g}')} mW)"
                     + (f"; positive actuator power {pw['mean_actuator_positive_w'] * 1e3:.4g} mW"
                        if pw.get("mean_actuator_positive_w") is not None else ""))
    if "saturation" in r:
        s = r["saturation"]
        per = ", ".join(f"{k} {v * 100:.1f} %" for k, v in s["per_command_fraction"].items() if v > 0)
        lines.append(f"saturation: {s['fraction'] * 100:.1f} % of the time ({s['saturated_strokes']} strokes, "
                     f"longest run {s['longest_saturated_run_strokes']})" + (f": {per}" if per else ""))
    if "timeouts" in r:
        lines.append(f"lockstep timeouts: {len(r['timeouts'])}"
                     + "".join(f"\n  t={e['t_s']:.4f} s: {e['message'] or e['name']}" for e in r["timeouts"][:10])
                     + ("\n  ..." if len(r["timeouts"]) > 10 else ""))
        lines.append(f"rejected perturbations: {len(r['rejected'])}"
                     + "".join(f"\n  t={e['t_s']:.4f} s: {e['message'] or e['name']}" for e in r["rejected"][:10])
                     + ("\n  ..." if len(r["rejected"]) > 10 else ""))
    for side in ("left", "right") if r.get("wing_loads") else ():
        wl = r["wing_loads"][side]
        lines.append(f"{side} wing (mean of {r['wing_loads']['strokes']} strokes): lift "
                     f"{format_value(wl['mean_lift_N'] and wl['mean_lift_N'] * 1e3, '{:.4g}')} mN, force (body x, y, z) "
                     + ", ".join(format_value(v * 1e3, '{:+.4g}') for v in (wl["mean_force_B_N"] or []))
                     + f" mN, aerodynamic power {format_value(wl['mean_power_w'] and wl['mean_power_w'] * 1e3, '{:.4g}')} mW")
    if r.get("sensor_delays"):
        d = r["sensor_delays"]
        lines.append(f"sensor delays (declared by the haltere): rate {format_value(d.get('rate_delay_strokes'), '{:.4g}')}"
                     f" strokes, position {format_value(d.get('position_delay_strokes'), '{:.4g}')} strokes")
    for key, what in (("late_commands", "late wing commands"), ("late_perturbations", "perturbations applied late"),
                      ("config_warnings", "design mismatches"), ("divergence", "DIVERGENCE")):
        if r.get(key):
            lines.append(f"{what}: {len(r[key])}" + "".join(f"\n  t={e['t_s']:.4f} s: {e['message'] or e['name']}"
                                                         for e in r[key][:5]))
    if r.get("missing_topics"):
        lines.append(f"missing topics: {', '.join(r['missing_topics'])}")
    for key, why in r.get("omitted", {}).items():
        lines.append(f"omitted {key}: {why}")
    for n in r.get("notes", []):
        lines.append(f"note: {n}")
    lines.append(recording_line(r.get("recording")))
    if r.get("recovery"):
        lines.append(f"RECOVERED: {r['recovery']['warning']}")
    if r.get("plot"):
        lines.append(f"figure: {r['plot']}")
    if r.get("thesis_figure"):
        lines.append(f"figure: {r['thesis_figure']} (thesis Fig. 5.8-5.9 layout)")
    if r.get("csv"):
        lines.append(f"csv: {len(r['csv'])} files in {Path(r['csv'][0]).parent}")
    return "\n".join(lines)


def cmd_compare(args) -> int:
    """Handler of ``flap-ros compare``."""
    from flap_ros.bags import reader as br
    from flap_ros.cli.output import emit, fail

    problem = _check_args(args)
    if problem:
        return fail(problem)
    results = []
    paths = [args.bag_a, args.bag_b] + list(args.more or [])
    if args.labels and len(args.labels) != len(paths):
        return fail(f"--labels: {len(args.labels)} names for {len(paths)} bags")
    for path in paths:
        try:
            res, bag = _analyze(path, args)
        except br.BagReadError as exc:
            return fail(f"nothing readable in {path}: {exc}", EXIT_FAILED)
        bag.close()
        _say_recovery(res.report)
        results.append(res)
    labels = list(args.labels) if args.labels else [Path(p.rstrip("/")).name for p in paths]
    if len(set(labels)) < len(labels):
        labels = [f"{chr(65 + i)}:{lab}" if i < 26 else f"{i}:{lab}" for i, lab in enumerate(labels)]
    out = compare_reports(results[0].report, results[1].report)
    out["labels"] = labels[:2]
    out["more"] = [{"label": lab, "bag": r.report["bag"]} for lab, r in zip(labels[2:], results[2:])]
    out["a"], out["b"] = results[0].report, results[1].report
    if args.plot is not None:
        figure = _plot_path(args.plot, *paths)
        figure = figure.with_suffix("." + args.format) if args.format else figure
        try:
            out["plot"] = str(plot_compare(results[:2], labels[:2], figure))
            out["thesis_figure"] = _thesis_figure(results, labels, figure, args)
        except OSError as exc:
            return fail(f"cannot write the figure {figure}: {exc}")
    emit(out, args.json, format_compare)
    return 0


def format_compare(c: dict) -> str:
    """Human side-by-side table of :func:`compare_reports` output (aligned columns, ``-`` for a missing value)."""
    la, lb = c["labels"]
    lines = [f"A = {la}: {c['a']['bag']}", f"B = {lb}: {c['b']['bag']}", ""]
    fixed = {"peak": "{:+.4g}", "overshoot": "{:.1f}", "t_restore_s": "{:.2f}"}
    rows = []
    for dof, d in c["dofs"].items():
        k, u = DOF_DISPLAY[dof]
        for key, scale, unit in (("peak", k, u), ("t_peak_strokes", 1, "T"), ("t_restore_strokes", 1, "T"),
                                 ("t_restore_s", 1e3, "ms"), ("overshoot", 100, "%"),
                                 ("time_constant_strokes", 1, "T")):
            if key not in d:
                continue
            v = dict(d[key])
            still = d.get("deviated", {})
            for side in ("a", "b"):
                if still.get(side) is False:          # that run never moved in this DoF: nothing to measure
                    v[side] = v["diff"] = None
            fmt = fixed.get(key, "{:.1f}")
            rows.append([dof, f"{key} [{unit}]", format_value(_scaled(v["a"], scale), fmt),
                         format_value(_scaled(v["b"], scale), fmt),
                         format_value(_scaled(v["diff"], scale), "{:+" + fmt.lstrip("{:+"))])
    for key, scale, unit in (("power", 1e3, "mW"), ("saturation_fraction", 100, "%"), ("timeouts", 1, ""),
                             ("rejected", 1, ""), ("strokes", 1, "")):
        v = c[key]["mean_w"] if key == "power" else c[key]
        fmt = "{:.4g}" if key in ("power", "saturation_fraction") else "{:.0f}"
        rows.append(["", key + (f" [{unit}]" if unit else ""), format_value(_scaled(v["a"], scale), fmt),
                     format_value(_scaled(v["b"], scale), fmt),
                     format_value(_scaled(v["diff"], scale), "{:+" + fmt.lstrip("{:+"))])
    lines += table([["dof", "metric", "A", "B", "B - A"]], rows, left=2)
    if c.get("plot"):
        lines.append(f"\nfigure: {c['plot']}")
    if c.get("thesis_figure"):
        lines.append(f"figure: {c['thesis_figure']} (thesis Fig. 5.8-5.9 layout, every run)")
    return "\n".join(lines)
