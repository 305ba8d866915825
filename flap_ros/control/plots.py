"""Figures of the control design: root locus (Fig. 4.2/4.4b) and the ``(t_RT, t_CL)`` map (Fig. 4.6c-d).

The data come from :mod:`flap_ros.control.delayed_pd`; these functions only draw them (matplotlib, Agg).
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Mapping

import numpy as np

from flap_ros.control.delayed_pd.optima import PerformanceMap
from flap_ros.control.delayed_pd.poles import RootLocus, poles

def plot_root_locus(locus: RootLocus, path: str | Path | None = None, ax=None,
                    marks: Mapping[str, float] | None = None):
    """Draw a :class:`RootLocus` like Fig. 4.2 / 4.4b (x: ``kp = 0``, o: ``kp -> inf``).

    Parameters
    ----------
    locus : RootLocus
    path : str or Path, optional
        Write a PNG there (matplotlib Agg backend).
    ax : matplotlib Axes, optional
        Draw into it instead of a new figure.
    marks : mapping label -> kp, optional
        Gains whose poles are marked with pluses (e.g. the optimum or the measured gain).

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib

    if ax is None:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = None
    if ax is None:
        fig, ax = plt.subplots(figsize=(6, 5))
    else:
        fig = ax.figure
    p = locus.poles
    ax.scatter(p.real.ravel(), p.imag.ravel(), s=2, c=np.repeat(np.log10(locus.kp + 1e-12), p.shape[1]),
               cmap="viridis")
    ax.plot(locus.open_loop_poles.real, locus.open_loop_poles.imag, "kx", ms=9, label="kp+ = 0")
    ax.plot(locus.zeros.real, locus.zeros.imag, "ko", mfc="none", ms=9, label="kp+ -> inf")
    for i, (label, k) in enumerate((marks or {}).items()):
        pk = poles(locus.c, locus.dt, k, locus.lam)
        ax.plot(pk.real, pk.imag, "+", ms=12, mew=2, color=f"C{i + 1}", label=f"{label} (kp+={k:.4g})")
    ax.axvline(0, color="0.6", lw=0.8)
    ax.axhline(0, color="0.6", lw=0.8)
    allp = np.concatenate([locus.open_loop_poles, locus.zeros])
    span = max(4.0 / locus.dt, 1.5 * float(np.max(np.abs(allp)))) if allp.size else 4.0 / locus.dt
    ax.set_xlim(-span, 0.4 * span)
    ax.set_ylim(-0.8 * span, 0.8 * span)
    ax.set_xlabel("Re(s+)  [1/stroke period]")
    ax.set_ylabel("Im(s+)  [1/stroke period]")
    ax.set_title(f"Root locus over kp+  (c+={locus.c:g}, dt+={locus.dt:g}, lam+={locus.lam:.4g})")
    ax.legend(loc="best", fontsize=8)
    if path is not None:
        fig.savefig(str(path), dpi=120, bbox_inches="tight")
    return fig




def plot_performance_map(pm: PerformanceMap, marks: Mapping[str, tuple[float, float]] | None = None,
                         path: str | Path | None = None, ax=None, t_cl_min: float | None = None,
                         t_rt_min: float | None = None):
    """Closed-loop time constant versus restoring time over the swept gains (Fig. 4.6c-d).

    Parameters
    ----------
    pm : PerformanceMap
    marks : mapping label -> (t_rt, t_cl), optional
        Points to mark (optima, measured gains).
    path : str or Path, optional
        PNG output.
    t_cl_min, t_rt_min : float, optional
        Minimal achievable values drawn as dashed lines (default: the minima over the grid).
    """
    import matplotlib

    if ax is None:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if ax is None:
        fig, ax = plt.subplots(figsize=(6, 5))
    else:
        fig = ax.figure
    ok = np.isfinite(pm.t_rt) & np.isfinite(pm.t_cl)
    ax.scatter(pm.t_rt[ok], pm.t_cl[ok], s=6, color="0.75", label="swept gains (achievable)")
    styles = ["o", "+", "x", "s", "^", "v"]
    for i, (label, (trt, tcl)) in enumerate((marks or {}).items()):
        ax.plot([trt], [tcl], styles[i % len(styles)], ms=10, mew=2, mfc="none", color=f"C{i}",
                label=f"{label} (t_RT+={trt:.3g}, t_CL+={tcl:.3g})")
    if ok.any():
        ycl = float(np.nanmin(pm.t_cl)) if t_cl_min is None else float(t_cl_min)
        xrt = float(np.nanmin(pm.t_rt)) if t_rt_min is None else float(t_rt_min)
        ax.axhline(ycl, color="k", ls="--", lw=0.8, label="minimal t_CL+")
        ax.axvline(xrt, color="k", ls=":", lw=0.8, label="minimal t_RT+")
        pts = [v for v in (marks or {}).values() if all(math.isfinite(u) for u in v)]
        xmax = max([6 * xrt] + [1.2 * v[0] for v in pts])
        ymax = max([6 * ycl] + [1.2 * v[1] for v in pts])
        ax.set_xlim(0, xmax)
        ax.set_ylim(0, ymax)
    ax.set_xlabel("restoring time t_RT+  [stroke periods]")
    ax.set_ylabel("closed-loop time constant t_CL+  [stroke periods]")
    ax.set_title(f"Closed-loop time constant vs restoring time (c+={pm.c:g}, dt+={pm.dt:g})", fontsize=10)
    ax.legend(loc="upper left", fontsize=7)
    if path is not None:
        fig.savefig(str(path), dpi=120, bbox_inches="tight")
    return fig
