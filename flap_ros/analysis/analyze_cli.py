"""``flap-ros analyze BAG`` and ``flap-ros compare BAG BAG``: metrics, figures and CSV of recorded runs.

``analyze`` prints the per-DoF response to the perturbation (restoring time of section 4.5.3 in
seconds and strokes, peak, overshoot, fitted time constant), per-stroke power, saturation, lockstep
timeouts and rejected perturbations (:func:`flap_ros.analysis.bag_metrics.analyze_bag`); ``--plot``
draws a multi-panel figure in the style of the thesis' Fig. 5.8, ``--csv`` writes tidy per-topic
CSV files. ``compare`` puts two runs side by side and overlays their time courses, aligned on the
perturbation.

A damaged bag (cut, killed recorder, corrupted chunk) is analysed from what is readable; the command
says on stderr how much was recovered and from where, and the JSON carries ``recovery``. The exit
code is non-zero only when nothing is readable (or the arguments are wrong).

This module is imported at every ``flap-ros`` start: numpy, matplotlib and the bag reader are
imported inside the handlers only. No rclpy.
"""
from __future__ import annotations

import math
import os
import sys
from pathlib import Path

#: DoF display: scale from SI and unit for the human table and the figures
_DISPLAY = {"x": (1e3, "mm"), "y": (1e3, "mm"), "z": (1e3, "mm"),
            "roll": (180 / math.pi, "deg"), "pitch": (180 / math.pi, "deg"), "yaw": (180 / math.pi, "deg")}
#: legends sit right of the axes, never over the curves
_LEGEND = dict(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False, borderaxespad=0.0)
_COLORS = {"x": "tab:blue", "y": "tab:orange", "z": "tab:green",
           "roll": "tab:red", "pitch": "tab:purple", "yaw": "tab:brown"}


def register(subparsers) -> None:
    """Add ``analyze`` and ``compare`` to the ``flap-ros`` parser."""
    a = subparsers.add_parser(
        "analyze", help="metrics, figure and CSV of a recorded run (bag directory or .mcap)",
        description="Per-DoF response to the perturbation (restoring time, 5 %% criterion of section 4.5.3, "
                    "in seconds and strokes; peak; overshoot; fitted closed-loop time constant), per-stroke "
                    "aerodynamic power, wing commands and saturation, lockstep timeouts and rejected "
                    "perturbations. A damaged bag is read up to its last intact record.")
    a.add_argument("bag", metavar="BAG", help="rosbag2 bag directory (metadata.yaml + .mcap) or a .mcap file")
    a.add_argument("--json", action="store_true", help="print one JSON object")
    a.add_argument("--plot", metavar="FILE.png", help="write the multi-panel figure (thesis Fig. 5.8 style)")
    a.add_argument("--csv", metavar="DIR", help="write tidy per-topic CSV files (and strokes.csv, dofs.csv) to DIR")
    _common(a)
    a.set_defaults(func=cmd_analyze)

    c = subparsers.add_parser(
        "compare", help="two runs side by side: metrics and overlaid time courses",
        description="Analyse two bags like `flap-ros analyze` and put their metrics side by side (with "
                    "B - A differences); --plot overlays their time courses aligned on the perturbation.")
    c.add_argument("bag_a", metavar="BAG_A", help="first bag (directory or .mcap)")
    c.add_argument("bag_b", metavar="BAG_B", help="second bag")
    c.add_argument("--json", action="store_true", help="print one JSON object")
    c.add_argument("--plot", metavar="FILE.png", help="write the overlay figure")
    c.add_argument("--labels", nargs=2, metavar=("A", "B"), help="names of the runs in the table and figure "
                                                                 "(default: the bag names)")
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
    from flap_ros.analysis import bag_metrics as bm
    from flap_ros.analysis import bag_reader as br

    bag = br.open_bag(path)
    try:
        result = bm.analyze_bag(bag, t_perturbation_s=args.perturbation_time, stroke_period_s=args.stroke_period,
                                scenario=args.scenario, cycle_average=not args.no_cycle_average,
                                restore_fraction=args.restore_fraction, baseline=args.baseline)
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


# ----------------------------------------------------------------------------- analyze
def cmd_analyze(args) -> int:
    """Handler of ``flap-ros analyze``."""
    from flap_ros.analysis import bag_reader as br
    from flap_ros.cli import emit, fail

    problem = _check_args(args)
    if problem:
        return fail(problem)
    if args.baseline is not None and not os.path.exists(args.baseline):
        return fail(f"--baseline {args.baseline}: no such bag")
    try:
        result, bag = _analyze(args.bag, args)
    except br.BagReadError as exc:
        return fail(f"nothing readable in {args.bag if args.baseline is None else args.bag + ' or ' + args.baseline}: {exc}", 1)
    except ValueError as exc:
        return fail(f"--baseline {args.baseline}: {exc}" if args.baseline is not None else str(exc))
    try:
        report = result.report
        _say_recovery(report)
        if args.plot:
            try:
                report["plot"] = str(plot_analysis(result, args.plot))
            except OSError as exc:
                return fail(f"cannot write the figure {args.plot}: {exc}")
        if args.csv:
            try:
                report["csv"] = [str(p) for p in write_csv(bag, result, args.csv)]
            except OSError as exc:
                return fail(f"cannot write CSV files to {args.csv}: {exc}")
    finally:
        bag.close()
    emit(report, args.json, format_analysis)
    return 0


def _num(v, fmt: str = "{:.3g}", none: str = "-") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return none
    return fmt.format(v)


def format_analysis(r: dict) -> str:
    """Human table of an analysis report."""
    lines = [f"bag: {r['bag']} ({r['messages']} messages)"]
    T = r.get("stroke_period_s")
    lines.append(f"stroke period: {_num(T and T * 1e3, '{:.4f}')} ms"
                 + (f" ({r.get('stroke_period_source')})" if T else " (unknown: stroke values omitted)"))
    p = r.get("perturbation", {})
    lines.append(f"perturbation at {_num(p.get('t_s'), '{:.4f}')} s"
                 + (f" (stroke {p['stroke']:.2f})" if p.get("stroke") is not None else "")
                 + f" from {p.get('source')}")
    if "dofs" in r:
        lines.append("")
        lines.append(f"{'dof':<6}{'before':>12}{'peak':>13}{'t_peak':>9}{'t_restore':>14}{'t_restore':>11}"
                     f"{'overshoot':>11}{'tau':>9}")
        lines.append(f"{'':<6}{'':>12}{'':>13}{'strokes':>9}{'s':>14}{'strokes':>11}{'%':>11}{'strokes':>9}")
        for dof, m in r["dofs"].items():
            k, u = _DISPLAY[dof]
            before = _num(m["value_before"] is not None and m["value_before"] * k, "{:+.2f}")
            peak = _num(m["peak"] is not None and m["peak"] * k, "{:+.3g}")
            t_rt = _num(m["t_restore_s"], "{:.4f}", "not restored")
            lines.append(f"{dof:<6}{before + ' ' + u:>12}{peak + ' ' + u:>13}"
                         f"{_num(m['t_peak_strokes'], '{:.1f}'):>9}{t_rt:>14}"
                         f"{_num(m['t_restore_strokes'], '{:.1f}'):>11}"
                         f"{_num(m['overshoot'] is not None and m['overshoot'] * 100, '{:.1f}'):>11}"
                         f"{_num(m['time_constant_strokes'], '{:.2f}'):>9}")
        lines.append(("(deviations from the baseline flight " + r["baseline"]["bag"] + "; "
                      if r.get("baseline") else "(deviations from the pre-perturbation value; ")
                     + ("one-stroke moving mean" if any(m.get("cycle_averaged") for m in r["dofs"].values())
                        else "raw samples") + "; restoring time: 5 % criterion, section 4.5.3)")
    lines.append("")
    if "power" in r:
        pw = r["power"]
        lines.append(f"aerodynamic power: mean {_num(pw['mean_w'] and pw['mean_w'] * 1e3, '{:.4g}')} mW over "
                     f"{pw['strokes']} strokes (before the perturbation "
                     f"{_num(pw.get('mean_w_before_perturbation') and pw['mean_w_before_perturbation'] * 1e3, '{:.4g}')}"
                     f" mW; max {_num(pw['max_w'] and pw['max_w'] * 1e3, '{:.4g}')} mW)"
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
    for key, what in (("late_commands", "late wing commands"), ("late_perturbations", "perturbations applied late"),
                      ("divergence", "DIVERGENCE")):
        if r.get(key):
            lines.append(f"{what}: {len(r[key])}" + "".join(f"\n  t={e['t_s']:.4f} s: {e['message'] or e['name']}"
                                                         for e in r[key][:5]))
    if r.get("missing_topics"):
        lines.append(f"missing topics: {', '.join(r['missing_topics'])}")
    for key, why in r.get("omitted", {}).items():
        lines.append(f"omitted {key}: {why}")
    for n in r.get("notes", []):
        lines.append(f"note: {n}")
    if r.get("recovery"):
        lines.append(f"RECOVERED: {r['recovery']['warning']}")
    if r.get("plot"):
        lines.append(f"figure: {r['plot']}")
    if r.get("csv"):
        lines.append(f"csv: {len(r['csv'])} files in {Path(r['csv'][0]).parent}")
    return "\n".join(lines)


# ----------------------------------------------------------------------------- figures
def _stroke_axis(series: dict):
    """(function t_s -> axis values, axis label)."""
    T = series.get("stroke_period_s")
    if T:
        return (lambda t: t / T), "time t/T [stroke cycles]"
    return (lambda t: t), "time [s]"


def _smoothed(series: dict, dof: str):
    import numpy as np

    from flap_ros.analysis.bag_metrics import cycle_average

    T = series.get("stroke_period_s")
    y = np.asarray(series["values"][dof], float)
    if T and series["t_s"].size > 1 and series["t_s"][-1] - series["t_s"][0] > 2 * T:
        return cycle_average(series["t_s"], y, T)
    return None


def plot_analysis(result, path) -> Path:
    """Draw the analysis figure of one run (thesis Fig. 5.8 style) into ``path`` (PNG).

    Panels over time in stroke cycles, the perturbation marked by a vertical line in each: position
    deviation [mm], attitude deviation [deg] (thin: raw samples, bold: one-stroke moving mean; ticks at
    the restoring times), wing angles [deg], per-stroke wing commands [deg] (saturated strokes shaded),
    and per-stroke mean aerodynamic power [mW]. Panels whose topics are missing are left out.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    rep, s = result.report, result.series
    fx, xlabel = _stroke_axis(s)
    panels = []
    if "values" in s:
        panels += ["pos", "att"]
    if "wing_joints" in s and len(s["wing_joints"]):
        panels.append("wing")
    if s.get("per_stroke") and s.get("command_names"):
        panels.append("cmd")
    if "power" in rep:
        panels.append("power")
    if not panels:
        panels = ["empty"]
    heights = {"pos": 1.0, "att": 1.0, "wing": 1.1, "cmd": 0.9, "power": 0.7, "empty": 1.0}
    fig, axes = plt.subplots(len(panels), 1, figsize=(12, 2.3 * sum(heights[p] for p in panels) + 1.0),
                             sharex=True, gridspec_kw={"height_ratios": [heights[p] for p in panels]},
                             squeeze=False)
    axes = axes[:, 0]
    t_p = s.get("t_perturbation_s")
    dofs = rep.get("dofs", {})
    for ax, panel in zip(axes, panels):
        if panel in ("pos", "att"):
            group = ("x", "y", "z") if panel == "pos" else ("roll", "pitch", "yaw")
            for dof in group:
                k, unit = _DISPLAY[dof]
                m = dofs.get(dof, {})
                before = m.get("value_before") or 0.0
                t = s["t_s"]
                raw = (np.asarray(s["values"][dof]) - before) * k
                avg = _smoothed(s, dof)
                c = _COLORS[dof]
                label = {"pitch": "pitch (REP-103, + nose down)"}.get(dof, dof)
                if m.get("t_restore_strokes") is not None:
                    label += f"  t_RT {m['t_restore_strokes']:.1f} T"
                elif m.get("t_restore_s") is not None:
                    label += f"  t_RT {m['t_restore_s'] * 1e3:.1f} ms"
                elif m:
                    label += "  not restored"
                if avg is not None:
                    ax.plot(fx(t), raw, color=c, lw=0.5, alpha=0.35)
                    ax.plot(fx(t), (avg - before) * k, color=c, lw=1.8, label=label)
                else:
                    ax.plot(fx(t), raw, color=c, lw=1.2, label=label)
                if m.get("t_restore_s") is not None and t_p is not None:
                    ax.axvline(fx(t_p + m["t_restore_s"]), color=c, ls=":", lw=1.2)
            if any(dofs.get(d, {}).get("t_restore_s") is not None for d in group):
                ax.plot([], [], color="0.4", ls=":", lw=1.2, label="restoring time (5 % band)")
            ax.axhline(0.0, color="0.6", lw=0.6)
            ax.set_ylabel(("position deviation\n[mm]" if panel == "pos" else "attitude deviation\n[deg]"))
            ax.legend(**_LEGEND)
        elif panel == "wing":
            js = s["wing_joints"]
            t = fx(np.asarray(js.t_s))
            styles = {"phi": "-", "theta": ":", "eta": "--"}
            for j, name in enumerate(js.names):
                base, side = _joint_parts(name)
                col = {"right": "tab:red", "left": "tab:blue"}.get(side, f"C{j}")
                ax.plot(t, np.degrees(js.position[:, j]), color=col, ls=styles.get(base, "-"),
                        lw=0.9 if side == "right" else 0.7, alpha=0.9, label=_wing_label(name))
            ax.set_ylabel("wing angles\n[deg]")
            ax.legend(ncol=2, **_LEGEND)
        elif panel == "cmd":
            rows, names = s["per_stroke"], s["command_names"]
            rows = [r for r in rows if "command_rad" in r]
            t0 = np.array([r["t_start_s"] for r in rows])
            t1 = t0 + np.array([r["duration_s"] for r in rows])
            edges = np.concatenate([t0, t1[-1:]])
            for name in names:
                v = np.array([np.nan if r["command_rad"][name] is None else r["command_rad"][name] for r in rows])
                if np.all(np.nan_to_num(v) == 0.0):
                    continue
                ax.stairs(np.degrees(v), fx(edges), baseline=None, lw=1.3, label=name)
            sat = [r for r in rows if r.get("saturated")]
            for r in sat:
                ax.axvspan(fx(r["t_start_s"]), fx(r["t_start_s"] + r["duration_s"]), color="0.3", alpha=0.15, lw=0)
            if sat:
                ax.plot([], [], color="0.3", alpha=0.3, lw=6, label=f"saturated ({len(sat)} strokes)")
            ax.axhline(0.0, color="0.6", lw=0.6)
            ax.set_ylabel("wing command\n[deg]")
            ax.legend(**_LEGEND)
        elif panel == "power":
            rows = [r for r in s["per_stroke"] if r.get("power_w") is not None]
            t0 = np.array([r["t_start_s"] for r in rows])
            d = np.array([r.get("duration_s", rep.get("stroke_period_s") or 0.0) for r in rows])
            edges = np.concatenate([t0, t0[-1:] + d[-1:]]) if rows else np.zeros(1)
            if rows:
                ax.stairs(np.array([r["power_w"] for r in rows]) * 1e3, fx(edges), baseline=None, color="k", lw=1.2,
                          label=f"aerodynamic, both wings\n(mean {rep['power']['mean_w'] * 1e3:.3g} mW)")
                act = [r.get("power_actuator_positive_w") for r in rows]
                if all(a is not None for a in act):
                    ax.stairs(np.array(act) * 1e3, fx(edges), baseline=None, color="0.45", ls="--", lw=1.0,
                              label="positive actuator power")
                ax.legend(**_LEGEND)
            ax.set_ylabel("stroke-mean power\n[mW]")
        else:
            ax.text(0.5, 0.5, "no plottable topic in the bag", ha="center", va="center", transform=ax.transAxes)
        if t_p is not None:
            ax.axvline(fx(t_p), color="crimson", ls="--", lw=1.2)
        ax.grid(alpha=0.3)
    if t_p is not None:
        axes[0].annotate("perturbation", xy=(fx(t_p), 1.0), xycoords=("data", "axes fraction"),
                         xytext=(3, -12), textcoords="offset points", color="crimson", fontsize=9)
    axes[-1].set_xlabel(xlabel)
    T = rep.get("stroke_period_s")
    title = f"{Path(rep['bag']).name}: perturbation at t = {_num(t_p, '{:.4f}')} s"
    if T:
        title += f" (stroke {t_p / T:.1f}), T = {T * 1e3:.3f} ms"
    if rep.get("recovery"):
        title += f"\nRECOVERED BAG: {rep['recovery']['messages']} messages readable"
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def _joint_parts(name: str) -> tuple[str, str]:
    """(angle, side) of a wing joint name: ``left_phi`` (msg_docs/wing_joints.md) or ``phi_L``."""
    low = name.lower()
    for side in ("left", "right"):
        if low.startswith(side + "_"):
            return low[len(side) + 1:], side
    base, _, suffix = low.rpartition("_")
    if suffix in ("l", "r") and base:
        return base, {"l": "left", "r": "right"}[suffix]
    return low, ""


def _wing_label(name: str) -> str:
    greek = {"phi": "\u03c6", "theta": "\u03b8", "eta": "\u03b7"}
    base, side = _joint_parts(name)
    return f"{greek.get(base, base)} {side}".strip() if base in greek else name


def plot_compare(results, labels, path) -> Path:
    """Overlay two runs: position and attitude deviations, wing commands and power over strokes after
    the perturbation (A solid, B dashed; same colour per quantity)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    panels = ["pos", "att"]
    if any(r.series.get("per_stroke") and r.series.get("command_names") for r in results):
        panels.append("cmd")
    if any("power" in r.report for r in results):
        panels.append("power")
    fig, axes = plt.subplots(len(panels), 1, figsize=(12.5, 2.4 * len(panels) + 1.0), sharex=True, squeeze=False)
    axes = axes[:, 0]
    styles = ("-", "--")
    unit_T = all(r.series.get("stroke_period_s") for r in results)

    def rel(r, t):
        t_p = r.series.get("t_perturbation_s") or 0.0
        T = r.series.get("stroke_period_s")
        return (np.asarray(t) - t_p) / T if unit_T else np.asarray(t) - t_p

    for ax, panel in zip(axes, panels):
        for r, lab, ls in zip(results, labels, styles):
            s, rep = r.series, r.report
            if panel in ("pos", "att") and "values" in s:
                for dof in (("x", "y", "z") if panel == "pos" else ("roll", "pitch", "yaw")):
                    k, _u = _DISPLAY[dof]
                    m = rep.get("dofs", {}).get(dof, {})
                    before = m.get("value_before") or 0.0
                    avg = _smoothed(s, dof)
                    y = avg if avg is not None else np.asarray(s["values"][dof])
                    rt = m.get("t_restore_strokes") if unit_T else m.get("t_restore_s")
                    ax.plot(rel(r, s["t_s"]), (y - before) * k, color=_COLORS[dof], ls=ls, lw=1.5,
                            label=f"{dof} {lab}" + (f" (t_RT {rt:.1f} {'T' if unit_T else 's'})" if rt is not None
                                                    else " (not restored)"))
            elif panel == "cmd" and s.get("per_stroke"):
                rows = [q for q in s["per_stroke"] if "command_rad" in q]
                if rows:
                    t0 = np.array([q["t_start_s"] for q in rows])
                    edges = np.concatenate([t0, t0[-1:] + rows[-1]["duration_s"]])
                    for j, name in enumerate(s["command_names"]):
                        v = np.array([np.nan if q["command_rad"][name] is None else q["command_rad"][name]
                                      for q in rows])
                        if np.all(np.nan_to_num(v) == 0.0):
                            continue
                        ax.stairs(np.degrees(v), rel(r, edges), baseline=None, color=f"C{j}", ls=ls, lw=1.3,
                                  label=f"{name} {lab}")
            elif panel == "power" and "power" in rep:
                rows = [q for q in s["per_stroke"] if q.get("power_w") is not None]
                if rows:
                    t0 = np.array([q["t_start_s"] for q in rows])
                    edges = np.concatenate([t0, t0[-1:] + (rows[-1].get("duration_s") or s["stroke_period_s"])])
                    ax.stairs(np.array([q["power_w"] for q in rows]) * 1e3, rel(r, edges), baseline=None, color="k", ls=ls,
                              lw=1.2, label=f"{lab}: mean {rep['power']['mean_w'] * 1e3:.3g} mW")
        ax.axvline(0.0, color="crimson", ls="--", lw=1.2)
        if panel != "power":
            ax.axhline(0.0, color="0.6", lw=0.6)
        ax.grid(alpha=0.3)
        ax.set_ylabel({"pos": "position deviation\n[mm]", "att": "attitude deviation\n[deg]",
                       "cmd": "wing command\n[deg]", "power": "stroke-mean aero power\n[mW]"}[panel])
        if ax.get_legend_handles_labels()[0]:
            ax.legend(**_LEGEND)
    axes[0].annotate("perturbation", xy=(0.0, 1.0), xycoords=("data", "axes fraction"), xytext=(3, -12),
                     textcoords="offset points", color="crimson", fontsize=9)
    axes[-1].set_xlabel("time after the perturbation " + ("[stroke cycles]" if unit_T else "[s]"))
    fig.suptitle(f"{labels[0]} (solid) vs {labels[1]} (dashed)", fontsize=11)
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


# ----------------------------------------------------------------------------- CSV
def _csv_name(topic: str) -> str:
    return (topic.strip("/").replace("/", "__") or "root") + ".csv"


def write_csv(bag, result, out_dir) -> list[Path]:
    """Tidy CSV files: one per topic (one row per message, or per joint / diagnostic value), plus
    ``strokes.csv`` (one row per stroke) and ``dofs.csv`` (one row per DoF). Returns the paths."""
    import csv

    import numpy as np

    from flap_ros.analysis import bag_reader as br
    from flap_ros.core.frames import quat_to_euler_rpy

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []

    def write(name: str, header: list, rows) -> None:
        p = out / name
        with open(p, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(header)
            for row in rows:
                w.writerow(row)
        written.append(p)

    tcols = ["t_s", "stamp_ns", "log_time_ns"]
    for topic, info in sorted(bag.topics.items()):
        if info.message_count == 0:
            continue
        t = info.type
        name = _csv_name(topic)
        if t == "nav_msgs/msg/Odometry":
            s = br.odometry(bag, topic)
            rpy = quat_to_euler_rpy(s.quat_xyzw[:, [3, 0, 1, 2]]) if len(s) else np.zeros((0, 3))
            write(name, tcols + ["x_m", "y_m", "z_m", "qx", "qy", "qz", "qw", "roll_rad", "pitch_rad", "yaw_rad",
                                 "vx_body_mps", "vy_body_mps", "vz_body_mps",
                                 "wx_body_radps", "wy_body_radps", "wz_body_radps"],
                  _rows(s, s.position_m, s.quat_xyzw, rpy, s.linear_mps, s.angular_radps))
        elif t == "sensor_msgs/msg/Imu":
            s = br.imu(bag, topic)
            write(name, tcols + ["qx", "qy", "qz", "qw", "wx_radps", "wy_radps", "wz_radps",
                                 "ax_mps2", "ay_mps2", "az_mps2"],
                  _rows(s, s.quat_xyzw, s.angular_velocity_radps, s.linear_acceleration_mps2))
        elif t == "sensor_msgs/msg/JointState":
            s = br.joint_state(bag, topic)
            rows = ([float(s.t_s[i]), int(s.stamp_ns[i]), int(s.log_time_ns[i]), n,
                     _c(s.position[i, j]), _c(s.velocity[i, j]), _c(s.effort[i, j])]
                    for i in range(len(s)) for j, n in enumerate(s.names))
            write(name, tcols + ["name", "position", "velocity", "effort"], rows)
        elif t == "geometry_msgs/msg/WrenchStamped":
            s = br.wrench_stamped(bag, topic)
            write(name, tcols + ["fx_n", "fy_n", "fz_n", "tx_nm", "ty_nm", "tz_nm"], _rows(s, s.force_n, s.torque_nm))
        elif t == "geometry_msgs/msg/Vector3Stamped":
            s = br.vector3_stamped(bag, topic)
            write(name, tcols + ["x", "y", "z"], _rows(s, s.vector))
        elif t == "geometry_msgs/msg/TwistStamped":
            s = br.twist_stamped(bag, topic)
            write(name, tcols + ["vx_mps", "vy_mps", "vz_mps", "wx_radps", "wy_radps", "wz_radps"],
                  _rows(s, s.linear_mps, s.angular_radps))
        elif t == "rosgraph_msgs/msg/Clock":
            s = br.clock(bag, topic)
            write(name, ["clock_s", "clock_ns", "log_time_ns"], _rows(s))
        elif t == "diagnostic_msgs/msg/DiagnosticArray":
            rows = []
            for d in br.diagnostics(bag, topic):
                base = [d["t_s"], d["stamp_ns"], d["log_time_ns"], d["name"], d["level"], d["message"],
                        d["hardware_id"]]
                rows += [base + [k, v] for k, v in d["values"].items()] or [base + ["", ""]]
            write(name, tcols + ["name", "level", "message", "hardware_id", "key", "value"], rows)
        else:
            header, rows = _generic_rows(bag, topic)
            write(name, header, rows)
    rep, s = result.report, result.series
    per = s.get("per_stroke") or []
    if per:
        names = s.get("command_names") or []
        parts = sorted({k for r in per for k in r if k.startswith("power_") and k != "power_w"})
        header = (["stroke", "t_start_s", "duration_s", "power_w"] + parts + [f"{n}_rad" for n in names]
                  + [f"{n}_unlimited_rad" for n in names] + [f"{n}_saturated" for n in names] + ["saturated_time_s"])
        rows = []
        for r in per:
            cmd, unl = r.get("command_rad", {}), r.get("command_unlimited_rad", {})
            rows.append([r["index"], r["t_start_s"], r.get("duration_s"), r.get("power_w")]
                        + [r.get(p) for p in parts] + [cmd.get(n) for n in names] + [unl.get(n) for n in names]
                        + [int(n in r.get("saturated", [])) if "saturated" in r else None for n in names]
                        + [r.get("saturated_time_s")])
        write("strokes.csv", header, rows)
    if rep.get("dofs"):
        keys = ["unit", "value_before", "peak", "t_peak", "t_peak_strokes", "t_restore_s", "t_restore_strokes",
                "restored", "overshoot", "overshoot_abs", "time_constant_s", "time_constant_strokes",
                "t_perturbation_s", "cycle_averaged"]
        write("dofs.csv", ["dof"] + keys, ([d] + [m.get(k) for k in keys] for d, m in rep["dofs"].items()))
    return written


def _c(v):
    import math as _m

    v = float(v)
    return "" if not _m.isfinite(v) else repr(v)


def _rows(series, *blocks):
    """Rows ``t_s, stamp_ns, log_time_ns, *values``: the times of a StampedSeries (integers kept
    exact) followed by the columns of the (N, k) float ``blocks``."""
    import numpy as np

    vals = np.column_stack([np.asarray(b, float).reshape(len(series), -1) for b in blocks]) if blocks \
        else np.zeros((len(series), 0))
    for t, st, lg, row in zip(series.t_s.tolist(), series.stamp_ns.tolist(), series.log_time_ns.tolist(),
                              vals.tolist()):
        yield [t, int(st), int(lg)] + row


def _generic_rows(bag, topic):
    """Flatten the scalar fields of any decoded message type (nested fields dotted, arrays indexed)."""
    header, rows = ["log_time_ns"], []
    for m in bag.messages(topic):
        flat = {}
        _flatten(m.message, "", flat)
        for k in flat:
            if k not in header:
                header.append(k)
        rows.append(dict(flat, log_time_ns=m.log_time_ns))
    return header, ([r.get(k, "") for k in header] for r in rows)


def _flatten(obj, prefix: str, out: dict) -> None:
    slots = getattr(type(obj), "__slots__", None)
    if slots:
        for name in slots:
            _flatten(getattr(obj, name), f"{prefix}{name}.", out)
        return
    key = prefix[:-1]
    if isinstance(obj, (bool, int, float, str)):
        out[key] = obj
    elif isinstance(obj, (bytes, bytearray)):
        out[key] = obj.hex()
    else:
        try:
            seq = list(obj)
        except TypeError:
            out[key] = str(obj)
            return
        for i, v in enumerate(seq):
            _flatten(v, f"{key}[{i}].", out)


# ----------------------------------------------------------------------------- compare
_COMPARED = ("peak", "t_peak", "t_restore_s", "t_restore_strokes", "overshoot", "time_constant_s",
             "time_constant_strokes", "value_before")


def compare_reports(a: dict, b: dict) -> dict:
    """Side-by-side metrics of two analysis reports: ``{dofs: {dof: {key: {a, b, diff}}}, power, ...}``
    (``diff`` = b - a; None where either side is missing)."""

    def triple(x, y):
        d = (y - x) if isinstance(x, (int, float)) and isinstance(y, (int, float)) and not isinstance(x, bool) else None
        return {"a": x, "b": y, "diff": d}

    out = {"dofs": {}}
    for dof in ("x", "y", "z", "roll", "pitch", "yaw"):
        ma, mb = a.get("dofs", {}).get(dof), b.get("dofs", {}).get(dof)
        if ma is None and mb is None:
            continue
        out["dofs"][dof] = {k: triple((ma or {}).get(k), (mb or {}).get(k)) for k in _COMPARED}
        out["dofs"][dof]["unit"] = (ma or mb)["unit"]
        out["dofs"][dof]["restored"] = {"a": (ma or {}).get("restored"), "b": (mb or {}).get("restored")}
    out["power"] = {"mean_w": triple(a.get("power", {}).get("mean_w"), b.get("power", {}).get("mean_w"))}
    out["saturation_fraction"] = triple(a.get("saturation_fraction"), b.get("saturation_fraction"))
    out["timeouts"] = triple(len(a["timeouts"]) if "timeouts" in a else None,
                             len(b["timeouts"]) if "timeouts" in b else None)
    out["rejected"] = triple(len(a["rejected"]) if "rejected" in a else None,
                             len(b["rejected"]) if "rejected" in b else None)
    out["stroke_period_s"] = triple(a.get("stroke_period_s"), b.get("stroke_period_s"))
    out["strokes"] = triple(a.get("strokes", {}).get("count"), b.get("strokes", {}).get("count"))
    return out


def cmd_compare(args) -> int:
    """Handler of ``flap-ros compare``."""
    from flap_ros.analysis import bag_reader as br
    from flap_ros.cli import emit, fail

    problem = _check_args(args)
    if problem:
        return fail(problem)
    results = []
    for path in (args.bag_a, args.bag_b):
        try:
            res, bag = _analyze(path, args)
        except br.BagReadError as exc:
            return fail(f"nothing readable in {path}: {exc}", 1)
        bag.close()
        _say_recovery(res.report)
        results.append(res)
    labels = list(args.labels) if args.labels else [Path(args.bag_a).name, Path(args.bag_b).name]
    if labels[0] == labels[1]:
        labels = [f"A:{labels[0]}", f"B:{labels[1]}"]
    out = compare_reports(results[0].report, results[1].report)
    out["labels"] = labels
    out["a"], out["b"] = results[0].report, results[1].report
    if args.plot:
        try:
            out["plot"] = str(plot_compare(results, labels, args.plot))
        except OSError as exc:
            return fail(f"cannot write the figure {args.plot}: {exc}")
    emit(out, args.json, format_compare)
    return 0


def format_compare(c: dict) -> str:
    """Human side-by-side table of :func:`compare_reports` output."""
    la, lb = c["labels"]
    lines = [f"A = {la}: {c['a']['bag']}", f"B = {lb}: {c['b']['bag']}", ""]
    w = 14
    lines.append(f"{'dof':<6}{'metric':<27}{'A':>{w}}{'B':>{w}}{'B - A':>{w}}")
    for dof, d in c["dofs"].items():
        k, u = _DISPLAY[dof]
        for key, scale, unit in (("peak", k, u), ("t_peak_strokes", 1, "T"), ("t_restore_strokes", 1, "T"),
                                 ("t_restore_s", 1e3, "ms"), ("overshoot", 100, "%"),
                                 ("time_constant_strokes", 1, "T")):
            if key not in d:
                continue
            v = d[key]
            def f(x):
                return _num(x if x is None else x * scale, "{:+.4g}" if key == "peak" else "{:.4g}")
            lines.append(f"{dof:<6}{key + ' [' + unit + ']':<27}{f(v['a']):>{w}}{f(v['b']):>{w}}"
                         f"{_num(v['diff'] if v['diff'] is None else v['diff'] * scale, '{:+.3g}'):>{w}}")
    lines.append("")
    for key, scale, unit in (("power", 1e3, "mW"), ("saturation_fraction", 100, "%"), ("timeouts", 1, ""),
                             ("rejected", 1, ""), ("strokes", 1, "")):
        v = c[key]["mean_w"] if key == "power" else c[key]
        def g(x):
            return _num(x if x is None else x * scale, "{:.4g}")
        lines.append(f"{'':<6}{key + (' [' + unit + ']' if unit else ''):<27}{g(v['a']):>{w}}{g(v['b']):>{w}}"
                     f"{_num(v['diff'] if v['diff'] is None else v['diff'] * scale, '{:+.3g}'):>{w}}")
    if c.get("plot"):
        lines.append(f"\nfigure: {c['plot']}")
    return "\n".join(lines)
