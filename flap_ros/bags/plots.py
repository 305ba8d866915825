"""Figures of recorded runs: the analysis figure of one run (thesis Fig. 5.8 style) and the overlay of two.

Computing is :mod:`flap_ros.bags.metrics` (an :class:`~flap_ros.bags.metrics.Analysis` with its report and
series); these functions only draw it. matplotlib (Agg) is imported when a figure is drawn.
"""
from __future__ import annotations

import math
from pathlib import Path

#: DoF display: scale from SI and unit for the human tables and the figures
DOF_DISPLAY = {"x": (1e3, "mm"), "y": (1e3, "mm"), "z": (1e3, "mm"),
               "roll": (180 / math.pi, "deg"), "pitch": (180 / math.pi, "deg"), "yaw": (180 / math.pi, "deg")}
#: legends sit right of the axes, never over the curves
_LEGEND = dict(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False, borderaxespad=0.0)
_COLORS = {"x": "tab:blue", "y": "tab:orange", "z": "tab:green",
           "roll": "tab:red", "pitch": "tab:purple", "yaw": "tab:brown"}


def format_value(v, fmt: str = "{:.3g}", none: str = "-") -> str:
    """``fmt`` of a number, ``none`` for None and non-finite values."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return none
    return fmt.format(v)


def _save(fig, title: str, path) -> Path:
    """Title, lay out, write (PNG, folders made) and close a figure; its path."""
    import matplotlib.pyplot as plt

    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def _stroke_axis(series: dict):
    """(function t_s -> axis values, axis label)."""
    T = series.get("stroke_period_s")
    if T:
        return (lambda t: t / T), "time t/T [stroke cycles]"
    return (lambda t: t), "time [s]"


def _smoothed(series: dict, dof: str):
    import numpy as np

    from flap_ros.bags.metrics import cycle_average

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
                k, unit = DOF_DISPLAY[dof]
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
            what = "position" if panel == "pos" else "attitude"
            ref = "\nfrom baseline" if s.get("baseline") else ""
            ax.set_ylabel(f"{what} deviation{ref}\n[{'mm' if panel == 'pos' else 'deg'}]")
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
        for t_e in s.get("event_times_s", []):
            if t_e != t_p:
                ax.axvline(fx(t_e), color="crimson", ls="--", lw=0.7, alpha=0.5)
        ax.grid(alpha=0.3)
    events = s.get("event_times_s") or []
    if len(events) > 1:
        for k, t_e in enumerate(events):
            axes[0].annotate(f"event {k}", xy=(fx(t_e), 1.0), xycoords=("data", "axes fraction"),
                             xytext=(3, -12), textcoords="offset points", color="crimson", fontsize=9)
    elif t_p is not None:
        axes[0].annotate("perturbation", xy=(fx(t_p), 1.0), xycoords=("data", "axes fraction"),
                         xytext=(3, -12), textcoords="offset points", color="crimson", fontsize=9)
    axes[-1].set_xlabel(xlabel)
    T = rep.get("stroke_period_s")
    title = f"{Path(rep['bag']).name}: perturbation at t = {format_value(t_p, '{:.4f}')} s"
    if T:
        title += f" (stroke {t_p / T:.1f}), T = {T * 1e3:.3f} ms"
    if rep.get("recovery"):
        title += f"\nRECOVERED BAG: {rep['recovery']['messages']} messages readable"
    return _save(fig, title, path)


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
                    k, _u = DOF_DISPLAY[dof]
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
    return _save(fig, f"{labels[0]} (solid) vs {labels[1]} (dashed)", path)
