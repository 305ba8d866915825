"""Each wing's loads in a recorded flight: per-stroke mean force and aerodynamic power of the left and right wing.

Inputs (``msg_docs/aero_wrench_wing.md``, ``stroke_power.md``, ``state.md``): ``/flap/aero_wrench/left`` and
``/right`` (WrenchStamped, body frame, about the CoM) at the state samples, ``/flap/state`` for the attitude at
the same stamps, ``/flap/stroke_power`` (``vector.x`` left, ``vector.y`` right stroke-mean aerodynamic power).

Stroke n spans ``(n T, (n+1) T]``; its mean of a sampled load is the mean over its regular samples
``t = n T + k T / N``, ``k = 1..N`` (the rectangle rule, exact to the sampling for a periodic load; the extra
one-nanosecond samples around a kick are left out). Forces are reported in the body frame and in the world
frame (``R_WB F_B`` at each sample); the wing's *lift* is the world z component (vertical force), its mean over
strokes the wing's share of the weight support.
"""
from __future__ import annotations

import numpy as np

from flap_ros.bags import reader as br
from flap_ros.core import frames

__all__ = ["wing_loads", "WING_TOPICS"]

WING_TOPICS = {"left": "/flap/aero_wrench/left", "right": "/flap/aero_wrench/right"}


def _stroke_means(t_s, rows, T: float):
    """``{stroke: mean row}`` over the regular samples of each complete stroke (module docstring)."""
    t = np.asarray(t_s, float)
    rows = np.asarray(rows, float)
    if t.size < 2:
        return {}
    dt = np.diff(np.unique(np.round(t, 12)))
    dt = dt[dt > 1e-6 * T]
    if dt.size == 0:
        return {}
    h = float(np.median(dt))
    N = int(round(T / h))
    k = np.round(t / T * N)
    # the post-kick sample, 1 ns after the pre-kick one, is not a regular sample
    order = np.argsort(t, kind="stable")
    later = np.zeros(t.size, bool)
    later[order[1:]] = np.diff(t[order]) < 5e-9
    regular = (np.abs(t / T * N - k) < 1e-4) & ~later
    n = np.ceil(k / N).astype(int) - 1
    out = {}
    for s in np.unique(n[regular & (k > 0)]):
        sel = regular & (n == s) & (k > 0)
        if sel.sum() == N:
            out[int(s)] = rows[sel].mean(axis=0)
    return out


def wing_loads(bag: br.Bag, period_s: float, power_by_stroke: dict | None = None) -> dict:
    """Per-wing per-stroke means and their means over the run.

    Returns
    -------
    dict
        ``{"left": {...}, "right": {...}, "per_stroke": [...], "strokes": M}`` with per side
        ``mean_force_B_N`` (3,), ``mean_force_W_N`` (3,), ``mean_lift_N`` (world z), ``mean_power_w`` (None when
        the bag has no stroke power); ``per_stroke`` rows ``{"stroke", "<side>_force_B_N", "<side>_force_W_N",
        "<side>_lift_N", "<side>_power_w"}``. Raises KeyError when a wing topic is missing.
    """
    T = float(period_s)
    for side, topic in WING_TOPICS.items():
        if topic not in bag.topics:
            raise KeyError(f"{topic} is not in the bag (recorded by flap_ros since the per-wing loads)")
    st = br.odometry(bag, "/flap/state")
    q_of = {int(s): q for s, q in zip(np.asarray(st.stamp_ns), np.asarray(st.quat_xyzw))}
    per: dict[int, dict] = {}
    means: dict[str, dict] = {}
    if power_by_stroke is None and "/flap/stroke_power" in bag.topics:
        sp = br.vector3_stamped(bag, "/flap/stroke_power")
        power_by_stroke = {int(round(t / T)): v for t, v in zip(np.asarray(sp.t_s), np.asarray(sp.vector))}
    for k, (side, topic) in enumerate(WING_TOPICS.items()):
        w = br.wrench_stamped(bag, topic)
        F_B = np.asarray(w.force_N, float)
        F_W = np.empty_like(F_B)
        for i, s in enumerate(np.asarray(w.stamp_ns)):
            q = q_of.get(int(s))
            x, y, z, ww = q if q is not None else (0.0, 0.0, 0.0, 1.0)
            F_W[i] = frames.quat_to_R(np.array([ww, x, y, z])) @ F_B[i] if q is not None else np.nan
        sm = _stroke_means(w.t_s, np.concatenate([F_B, F_W], axis=1), T)
        for n, row in sm.items():
            r = per.setdefault(n, {"stroke": n})
            r[f"{side}_force_B_N"] = row[:3].tolist()
            r[f"{side}_force_W_N"] = row[3:].tolist()
            r[f"{side}_lift_N"] = float(row[5])
            p = (power_by_stroke or {}).get(n)
            r[f"{side}_power_w"] = float(p[k]) if p is not None else None
        rows = np.array(list(sm.values())) if sm else np.full((0, 6), np.nan)
        pw = [per[n][f"{side}_power_w"] for n in sm if per[n][f"{side}_power_w"] is not None]
        means[side] = {"mean_force_B_N": rows[:, :3].mean(axis=0).tolist() if len(rows) else None,
                       "mean_force_W_N": rows[:, 3:].mean(axis=0).tolist() if len(rows) else None,
                       "mean_lift_N": float(rows[:, 5].mean()) if len(rows) else None,
                       "mean_power_w": float(np.mean(pw)) if pw else None}
    return dict(means, per_stroke=[per[n] for n in sorted(per)], strokes=len(per))
