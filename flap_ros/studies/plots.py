"""The hinge study's figure (after the thesis' Fig. 3.5 and 3.6): drawing only; the rows come from
:func:`flap_ros.studies.hinge_study.hinge_point` (through ``flap-ros sweep hinge``)."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from flap_ros.core.hinges import K0_N_M
from flap_ros.studies.hinge_study import HingeStudyError, MEDIA


def plot_hinge_study(rows: Sequence[Mapping[str, Any]], path: str | Path, title: str | None = None) -> str:
    """The study's figure after the thesis' Fig. 3.5 and 3.6 (PNG).

    The x axis of the panels is the elevation stiffness k_theta (or k_eta when a single k_theta was
    swept); one series per medium (vacuum circles, air squares, as the thesis) and per value of the other
    stiffness. Panels: (a) dominant deviation frequency with (1/2 pi) sqrt(k/I) and the centrifugally
    stiffened relation, integer multiples of the flapping frequency as grey lines (Fig. 3.5a); (b)
    dominant pitch frequency with (1/2 pi) sqrt(k_eta / I_yy) (Fig. 3.5b); (c) elevation and (d)
    feathering amplitude (peak-to-peak), (e) mean vertical force per wing with half the weight and the
    prescribed hover's, (f) power efficiency, (g) power saving against the rigid hinge (same motion;
    without and with the stroke spring of eq. 3.1) (Fig. 3.6a-d), with the stiffnesses where the
    stiffened natural frequency meets n f dashed; (h) the deviation's amplitude spectrum (Fig. 3.6e).

    Parameters
    ----------
    rows : sequence of sweep records
        :attr:`flap_ros.studies.sweep.SweepResult.rows` of a hinge sweep (failed points are skipped).
    path : str or Path
        PNG file to write.
    title : str, optional

    Returns
    -------
    str
        The path written.
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in rows if r.get("status") == "ok"]
    if not ok:
        raise HingeStudyError("no successful point to plot")
    res0 = ok[0]["results"]
    f_flap = res0["f_flap_hz"]
    I_theta = res0["k_theta_N_m"] / (2 * math.pi * res0["f_theta_natural_hz"]) ** 2
    I_eta = res0["k_eta_N_m"] / (2 * math.pi * res0["f_eta_natural_hz"]) ** 2
    kc = res0["k_centrifugal_N_m"]
    kts = sorted({r["point"]["k_theta_k0"] for r in ok})
    kes = sorted({r["point"]["k_eta_k0"] for r in ok})
    xkey, gkey = ("k_theta_k0", "k_eta_k0") if len(kts) > 1 or len(kes) == 1 else ("k_eta_k0", "k_theta_k0")
    xname = {"k_theta_k0": "k_theta / k0", "k_eta_k0": "k_eta / k0"}
    xs = np.array(kts if xkey == "k_theta_k0" else kes)
    groups = kts if gkey == "k_theta_k0" else kes
    media = [m for m in MEDIA if any(r["point"]["medium"] == m for r in ok)]
    mark = {"vacuum": ("o", "tab:blue"), "air": ("s", "tab:red")}
    shades = {m: plt.get_cmap("Blues" if m == "vacuum" else "Reds")(np.linspace(1.0, 0.45, max(len(groups), 1)))
              for m in media}
    xgrid = np.geomspace(xs.min(), xs.max(), 200) if xs.size > 1 and xs.min() > 0 else xs

    def series():
        for m in media:
            for j, g in enumerate(groups):
                rs = sorted((r for r in ok if r["point"]["medium"] == m and r["point"][gkey] == g),
                            key=lambda r: r["point"][xkey])
                if rs:
                    label = f"{m}, {xname[gkey].split(' ')[0]} = {g:g} k0"
                    if len(groups) > 4 and 0 < j < len(groups) - 1:
                        label = None
                    yield m, j, rs, label

    def natural(k_theta_k0):
        return np.sqrt((np.asarray(k_theta_k0) * K0_N_M + kc) / I_theta) / (2 * math.pi)

    fig, axs = plt.subplots(2, 4, figsize=(20, 9.5))
    ax = axs.ravel()
    # (a), (b): dominant frequencies
    for a, key, ttl in ((ax[0], "f_theta_dominant_hz", "(a) deviation (Fig. 3.5a)"),
                        (ax[1], "f_eta_dominant_hz", "(b) pitch (Fig. 3.5b)")):
        top = 0.0
        for m, j, rs, label in series():
            sym, _ = mark[m]
            y = [r["results"][key] for r in rs]
            top = max(top, max(y))
            a.plot([r["point"][xkey] for r in rs], y, sym, color=shades[m][j], mfc="none" if j else shades[m][j],
                   ms=5, label=label)
        if key == "f_theta_dominant_hz" and xkey == "k_theta_k0":
            a.plot(xgrid, np.sqrt(xgrid * K0_N_M / I_theta) / (2 * math.pi), "k--", lw=1, label="(1/2pi) sqrt(k_theta/I)")
            a.plot(xgrid, natural(xgrid), "k:", lw=1.2, label="with centrifugal stiffness")
            top = max(top, float(natural(xgrid).max()))
        elif key == "f_theta_dominant_hz":
            for g in groups:
                a.axhline(float(natural(g)), color="k", ls=":", lw=1)
        elif xkey == "k_eta_k0":
            line = np.sqrt(xgrid * K0_N_M / I_eta) / (2 * math.pi)
            a.plot(xgrid, line, "k--", lw=1, label="(1/2pi) sqrt(k_eta/I_yy)")
            top = max(top, float(line.max()))
        else:
            for g in groups:
                a.axhline(math.sqrt(g * K0_N_M / I_eta) / (2 * math.pi), color="k", ls="--", lw=1)
        top *= 1.1
        for n in range(1, int(top / f_flap) + 1):
            a.axhline(n * f_flap, color="0.85", lw=0.6, zorder=0)
        a.set_ylim(0, top)
        a.set(xlabel=xname[xkey], ylabel=("dominant deviation frequency (Hz)" if "theta" in key
                                          else "dominant pitch frequency (Hz)"), title=ttl)
        a.legend(fontsize=6)
    # (c)-(g)
    specs = [("elevation_amplitude_deg", "elevation amplitude, peak-to-peak (deg)", "(c) elevation (Fig. 3.6a)", 1.0),
             ("feathering_amplitude_deg", "feathering amplitude, peak-to-peak (deg)", "(d) feathering (Fig. 3.6b)", 1.0),
             ("vertical_force_N", "mean vertical force per wing (mN)", "(e) vertical force (Fig. 3.6c)", 0.5e3),
             ("power_efficiency_N_per_W", "vertical force / power (N/W)", "(f) power efficiency (Fig. 3.6d)", 1.0),
             ("power_saving", "power saving vs rigid hinge (%)", "(g) elastic storage (same motion)", 100.0)]
    for a, (key, ylabel, ttl, scale) in zip(ax[2:7], specs):
        for m, j, rs, label in series():
            if m == "vacuum" and key in ("vertical_force_N", "power_efficiency_N_per_W"):
                continue
            sym, _ = mark[m]
            x = [r["point"][xkey] for r in rs]
            a.plot(x, [r["results"][key] * scale for r in rs], sym + "-", color=shades[m][j],
                   mfc="none" if j else shades[m][j], ms=4, lw=0.8, label=label)
            if key == "power_saving":
                a.plot(x, [r["results"]["power_saving_stroke_spring"] * 100 for r in rs], sym + ":",
                       color=shades[m][j], mfc="none", ms=3, lw=0.8,
                       label=None if label is None else label + ", + stroke spring (3.1)")
        if key == "vertical_force_N":
            if res0.get("vertical_force_per_weight"):
                weight = res0["vertical_force_N"] / res0["vertical_force_per_weight"]
                a.axhline(0.5e3 * weight, color="tab:green", ls="--", lw=1, label="half weight")
            rh = [r for r in ok if r["point"]["medium"] == "air"]
            if rh:
                a.axhline(0.5e3 * rh[0]["results"]["vertical_force_rigid_hover_N"], color="0.4", ls="-.", lw=1,
                          label="prescribed hover")
        if key.endswith("amplitude_deg"):
            vals = [r["results"][key] for r in ok if r["results"][key] > 0]
            if vals and max(vals) / min(vals) > 50:
                a.set_yscale("log")
        a.set(xlabel=xname[xkey], ylabel=ylabel, title=ttl)
        if a.get_legend_handles_labels()[0]:
            a.legend(fontsize=6)
        else:
            a.text(0.5, 0.5, "no aerodynamic force in vacuum", transform=a.transAxes, ha="center", color="0.4")
    if xkey == "k_theta_k0":     # resonance markers: stiffened natural frequency = n f
        for a in ax[2:7]:
            for n in range(1, 30):
                k_n = ((2 * math.pi * n * f_flap) ** 2 * I_theta - kc) / K0_N_M
                if xs.min() <= k_n <= xs.max():
                    a.axvline(k_n, color="0.6", ls="--", lw=0.6, zorder=0)
                    a.text(k_n, 0.98, f"{n}f", transform=a.get_xaxis_transform(), fontsize=7, ha="center",
                           va="top", color="0.4")
    # (h) amplitude spectrum of the deviation (air if present, first group)
    a = ax[7]
    m = "air" if "air" in media else media[0]
    rs = sorted((r for r in ok if r["point"]["medium"] == m and r["point"][gkey] == groups[0]),
                key=lambda r: r["point"][xkey])
    if len(rs) >= 2:
        df = rs[0]["results"]["fft_resolution_hz"]
        n_spec = min(len(r["results"]["theta_spectrum_deg"]) for r in rs)
        S = np.array([r["results"]["theta_spectrum_deg"][:n_spec] for r in rs]).T
        x = np.array([r["point"][xkey] for r in rs])
        fq = np.arange(n_spec) * df / f_flap
        im = a.pcolormesh(x, fq, np.log10(np.maximum(S, 1e-4)), shading="nearest", cmap="viridis")
        fig.colorbar(im, ax=a, label="log10 amplitude (deg)")
        if xkey == "k_theta_k0":
            a.plot(xgrid, natural(xgrid) / f_flap, "w--", lw=1, label="natural frequency (stiffened)")
            a.legend(fontsize=7, loc="upper left")
        a.set_ylim(0, fq[-1])
    else:
        a.text(0.5, 0.5, "needs two or more points", transform=a.transAxes, ha="center")
    a.set(xlabel=xname[xkey], ylabel="frequency / f_flap",
          title=f"(h) deviation spectrum, {m}, {xname[gkey].split(' ')[0]} = {groups[0]:g} k0 (Fig. 3.6e)")
    if xs.size > 1 and xs.min() > 0 and xs.max() / xs.min() > 20:
        for a in ax:
            a.set_xscale("log")
    fig.suptitle(title or f"Passive pitch and deviation in tethered hover (f = {f_flap:g} Hz; "
                          f"k0 = {K0_N_M:g} N m; amplitudes peak-to-peak)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return str(path)
