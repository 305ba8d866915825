"""The thesis-style response figure (layout of the thesis' Fig. 5.8-5.9) of one run, or of several overlaid.

Top two rows: x, y, z [mm] and roll, pitch, yaw [deg] against strokes after the perturbation, ``(t - t_p) / T``:
the deviation from the pre-perturbation value (thin: samples; bold: one-stroke moving mean, the signal of the
restoring criterion), the band of +-5 % of the peak deviation (section 4.5.3; ``restore_fraction``) shaded and
the restoring time marked by a dashed vertical line. Bottom row: the four wing-kinematics commands of the 6-DoF
controller (eq. 5.29) per stroke, in degrees: amplitude, mean positional angle, right-left amplitude difference,
right-left mean feathering difference (the controller's change from the trimmed hover).

:func:`figure_data` computes (from a :class:`flap_ros.bags.metrics.Analysis`), :func:`draw_thesis_figure` draws
(matplotlib, Agg); PNG or SVG by the file's suffix or ``fmt``. Several runs share the axes (``flap-ros compare``).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

__all__ = ["figure_data", "draw_thesis_figure", "thesis_figure_path", "COMMANDS", "DOFS", "FORMATS"]

DOFS = ("x", "y", "z", "roll", "pitch", "yaw")
#: command name -> panel label
COMMANDS = {"amplitude": "amplitude change", "mean_positional": "mean positional angle change",
            "amplitude_rl": "amplitude difference (right - left)",
            "mean_feathering_rl": "mean feathering difference (right - left)"}
FORMATS = ("png", "svg")
_SCALE = {"x": (1e3, "mm"), "y": (1e3, "mm"), "z": (1e3, "mm"),
          "roll": (180 / math.pi, "deg"), "pitch": (180 / math.pi, "deg"), "yaw": (180 / math.pi, "deg")}


def thesis_figure_path(figure: str | Path, fmt: str | None = None) -> Path:
    """``FIG_thesis.<fmt>`` beside the analysis figure ``FIG`` (fmt default: FIG's suffix, else png)."""
    p = Path(figure)
    ext = (fmt or p.suffix.lstrip(".") or "png").lower()
    if ext not in FORMATS:
        raise ValueError(f"figure format must be one of {FORMATS}, got {ext!r}")
    return p.with_name(f"{p.stem}_thesis.{ext}")


def figure_data(result, restore_fraction: float = 0.05) -> dict:
    """What the figure shows, computed from an Analysis (module docstring); display units.

    Returns
    -------
    dict
        ``strokes`` (N,) strokes after the perturbation; per DoF ``dofs[k] = {"y", "y_mean", "band",
        "t_restore_strokes", "unit"}`` (y, y_mean: (N,) deviations; band: the half-width of the 5 % band);
        ``commands = {"strokes": (M,), name: (M,) deg}``; ``t_perturbation_s``, ``period_s``.
    """
    from flap_ros.bags.metrics import cycle_average

    rep, s = result.report, result.series
    T = s.get("stroke_period_s")
    if not T or "values" not in s:
        raise ValueError("the figure needs the state and the stroke period (a flap_ros bag)")
    t_p = float(s.get("t_perturbation_s") or 0.0)
    t = np.asarray(s["t_s"], float)
    out = {"strokes": (t - t_p) / T, "dofs": {}, "t_perturbation_s": t_p, "period_s": T}
    for k in DOFS:
        m = (rep.get("dofs") or {}).get(k, {})
        scale, unit = _SCALE[k]
        y = np.asarray(s["values"][k], float)
        before = m.get("value_before")
        if before is None:
            pre = y[t <= t_p]
            before = float(pre[-1]) if pre.size else float(y[0])
        ym = cycle_average(t, y, T) if t.size > 1 and t[-1] - t[0] > 2 * T else np.full_like(y, np.nan)
        peak = m.get("peak")
        out["dofs"][k] = {"y": (y - before) * scale, "y_mean": (ym - before) * scale, "unit": unit,
                          "band": abs(peak) * restore_fraction * scale if peak is not None else None,
                          "t_restore_strokes": m.get("t_restore_strokes")}
    rows = s.get("per_stroke") or []
    cmd = {"strokes": np.array([(r["t_start_s"] - t_p) / T for r in rows if "command_rad" in r])}
    for name in COMMANDS:
        cmd[name] = np.degrees([r["command_rad"].get(name, np.nan) for r in rows if "command_rad" in r])
    out["commands"] = cmd
    return out


def draw_thesis_figure(runs, path, labels=None, fmt: str | None = None, title: str | None = None,
                       window_strokes: tuple[float, float] | None = None) -> Path:
    """Draw :func:`figure_data` of one or more runs (a dict or a list of dicts) into ``path``.

    ``labels``: one per run (the legend); ``fmt``: ``png`` or ``svg`` (default: the suffix of ``path``);
    ``window_strokes``: the strokes shown, default from 5 before the perturbation to 100 after it (or the end of
    the longest run).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = [runs] if isinstance(runs, dict) else list(runs)
    labels = list(labels) if labels is not None else [None] * len(runs)
    out = Path(path)
    ext = (fmt or out.suffix.lstrip(".") or "png").lower()
    if ext not in FORMATS:
        raise ValueError(f"figure format must be one of {FORMATS}, got {ext!r}")
    if out.suffix.lstrip(".").lower() != ext:
        out = out.with_suffix("." + ext)
    lo = -5.0 if window_strokes is None else window_strokes[0]
    hi = min(100.0, max(float(np.nanmax(r["strokes"])) for r in runs)) if window_strokes is None else window_strokes[1]
    fig = plt.figure(figsize=(14, 10), layout="constrained")
    gs = fig.add_gridspec(3, 12)
    axes = [fig.add_subplot(gs[i // 3, 4 * (i % 3):4 * (i % 3) + 4]) for i in range(6)]
    caxes = [fig.add_subplot(gs[2, 3 * j:3 * j + 3]) for j in range(4)]
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ri, (r, lab) in enumerate(zip(runs, labels)):
        c = colors[ri % len(colors)]
        x = r["strokes"]
        sel = (x >= lo) & (x <= hi)
        for ax, k in zip(axes, DOFS):
            d = r["dofs"][k]
            ax.plot(x[sel], d["y"][sel], color=c, lw=0.5, alpha=0.3)
            ax.plot(x[sel], d["y_mean"][sel], color=c, lw=1.8, label=lab)
            if d["band"] is not None:
                ax.axhspan(-d["band"], d["band"], color=c, alpha=0.12, lw=0)
            if d["t_restore_strokes"] is not None:
                ax.axvline(d["t_restore_strokes"], color=c, ls="--", lw=1.0)
                ax.annotate(f"{d['t_restore_strokes']:.1f}", (d["t_restore_strokes"], 1.0),
                            xycoords=("data", "axes fraction"), ha="left", va="top", fontsize=8, color=c)
        cm = r["commands"]
        csel = (cm["strokes"] >= lo) & (cm["strokes"] <= hi)
        for ax, name in zip(caxes, COMMANDS):
            ax.step(cm["strokes"][csel], cm[name][csel], where="post", color=c, lw=1.3, label=lab)
    for ax, k in zip(axes, DOFS):
        unit = runs[0]["dofs"][k]["unit"]
        ax.axvline(0.0, color="0.3", lw=0.8)
        ax.axhline(0.0, color="0.6", lw=0.5)
        ax.set_xlim(lo, hi)
        ax.set_xlabel("strokes after the perturbation, (t - t_p)/T")
        ax.set_ylabel(f"{'Δ' + k} [{unit}]")
        ax.set_title(k, fontsize=10)
    for ax, (name, what) in zip(caxes, COMMANDS.items()):
        ax.axvline(0.0, color="0.3", lw=0.8)
        ax.set_xlim(lo, hi)
        ax.set_xlabel("strokes after the perturbation")
        ax.set_ylabel(f"{name} [deg]")
        ax.set_title(what, fontsize=9)
    if any(lab is not None for lab in labels):
        axes[2].legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, frameon=False)
    fig.suptitle(title or "response to the perturbation (thesis Fig. 5.8-5.9 layout): thin samples, bold one-stroke "
                 "mean, shaded +-5 % of the peak, dashed the restoring time", fontsize=11)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110, format=ext, bbox_inches="tight")
    plt.close(fig)
    return out
