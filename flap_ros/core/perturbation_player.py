r"""The gust injector's core: play a scenario timeline ahead of the physics, merge injected requests.

:class:`PerturbationPlayer` turns a :class:`flap_ros.core.gusts.PerturbationTimeline` (the scenario's
kicks, winds and wrench pulses) plus requests injected at run time into the message stream of
``/flap/perturbation/*`` (``msg_docs/perturbation_*.md``), one horizon at a time:
:meth:`PerturbationPlayer.advance` returns everything with an apply/hold time in
``[previous horizon, new horizon)``, in time order, and the caller publishes it and then the new
horizon (``/flap/perturbation/horizon``).

- Kicks: one :class:`Outgoing` ``velocity_kick`` per scenario kick (linear part in its frame, or the
  angular part in the body frame) and per accepted injected request.
- Wind (zero-order hold): the sum of the scenario's wind fields and the injected wind (itself held
  from each request's effective time) on the grid ``t_i = m T + i T / W`` (``W`` =
  ``wind_samples_per_stroke``), each hold interval split at the fields' breakpoints (step edges,
  gust start/end) and at injected changes, valued at the interval's **midpoint** (second-order
  accurate, no lag; exact for piecewise-constant winds). A sample goes out only when the value
  changes.
- External wrench (zero-order hold): the sum of the scenario's pulses and the injected wrench,
  piecewise constant, so exact: one sample at every change.

Injected requests take effect at ``max(stamp, horizon)``: the horizon already promised to the physics
cannot be changed. The stream depends only on the timeline and the requests, not on how the
horizons are chunked, so runs are deterministic.

Pure numpy; no ROS import.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from flap_ros.core import gusts
from flap_ros.core.lockstep import HeldSignal, ns_to_s, s_to_ns
from flap_ros.core.physics_stepper import kick_reason, wind_reason, wrench_reason

__all__ = ["Outgoing", "PerturbationPlayer"]


class Outgoing(NamedTuple):
    """One message for ``/flap/perturbation/<kind>``.

    Attributes
    ----------
    kind : {'velocity_kick', 'wind', 'wrench'}
    t_ns : int
        Stamp (apply-at or hold-from time), ns.
    frame : str
        ``world`` / ``body`` (kick), ``world`` (wind), ``body`` (wrench).
    a, b : ndarray (3,)
        Kick: delta_v, delta_w; wind: velocity, zeros; wrench: force, torque.
    source : str
        ``scenario`` or ``inject``.
    """

    kind: str
    t_ns: int
    frame: str
    a: np.ndarray
    b: np.ndarray
    source: str


_Z3 = np.zeros(3)


class PerturbationPlayer:
    """Scenario timeline + injected requests -> the ``/flap/perturbation/*`` stream (module docstring).

    Parameters
    ----------
    timeline : PerturbationTimeline
    period_s : float
        Stroke period T, s.
    wind_samples_per_stroke : int
        Wind grid W per stroke (>= 1).
    limits : PerturbationLimits
    """

    def __init__(self, timeline: gusts.PerturbationTimeline, period_s: float, wind_samples_per_stroke: int = 20,
                 limits: gusts.PerturbationLimits = gusts.PerturbationLimits()):
        if not (period_s > 0 and math.isfinite(period_s)):
            raise ValueError(f"period_s must be finite and > 0, got {period_s!r}")
        if int(wind_samples_per_stroke) < 1:
            raise ValueError(f"wind_samples_per_stroke must be >= 1, got {wind_samples_per_stroke!r}")
        self.timeline = timeline
        self.period_s = float(period_s)
        self.W = int(wind_samples_per_stroke)
        self.limits = limits
        self.horizon_ns = 0
        self._kicks: list[Outgoing] = []
        for k in timeline.kicks:
            if isinstance(k, gusts.VelocityKick):
                self._kicks.append(Outgoing("velocity_kick", s_to_ns(k.t_s), k.frame,
                                            np.asarray(k.delta_v_m_s, float), _Z3.copy(), "scenario"))
            else:
                self._kicks.append(Outgoing("velocity_kick", s_to_ns(k.t_s), "body", _Z3.copy(),
                                            np.asarray(k.delta_w_B_rad_s, float), "scenario"))
        self._wind_breaks = sorted({s_to_ns(b) for w in timeline.winds for b in w.breakpoints()})
        self._wrench_breaks = sorted({s_to_ns(b) for p in timeline.pulses for b in p.breakpoints()})
        self._user_wind = HeldSignal(3)
        self._user_wrench = HeldSignal(6)
        self._user_wind_breaks: list[int] = []
        self._user_wrench_breaks: list[int] = []
        self._last_wind = np.zeros(3)
        self._last_wrench = np.zeros(6)

    # ------------------------------------------------------------------ injected requests
    def _effective_ns(self, t_s: float) -> int:
        return max(s_to_ns(t_s), self.horizon_ns)

    def inject_kick(self, t_s: float, delta_v, delta_w, frame: str) -> str | None:
        """Validate and queue an injected kick; returns the rejection reason or None."""
        r = kick_reason(t_s, delta_v, delta_w, frame, self.limits)
        if r:
            return r
        self._kicks.append(Outgoing("velocity_kick", self._effective_ns(t_s), frame, np.array(delta_v, float),
                                    np.array(delta_w, float), "inject"))
        return None

    def inject_wind(self, t_s: float, v_W, frame: str = "world") -> str | None:
        """Validate an injected wind (held from its effective time, added to the scenario's)."""
        r = wind_reason(t_s, v_W, frame, self.limits)
        if r:
            return r
        t = self._effective_ns(t_s)
        self._user_wind.add(ns_to_s(t), v_W)
        self._user_wind_breaks.append(t)
        return None

    def inject_wrench(self, t_s: float, force_B, torque_B, frame: str = "body") -> str | None:
        """Validate an injected wrench (held from its effective time, added to the scenario's pulses)."""
        r = wrench_reason(t_s, force_B, torque_B, frame, self.limits)
        if r:
            return r
        t = self._effective_ns(t_s)
        self._user_wrench.add(ns_to_s(t), np.concatenate([np.asarray(force_B, float), np.asarray(torque_B, float)]))
        self._user_wrench_breaks.append(t)
        return None

    # ------------------------------------------------------------------ values
    def wind_W(self, t_s: float) -> np.ndarray:
        """Scenario wind + injected wind at ``t_s`` (world, m/s)."""
        return self.timeline.wind_W(t_s) + self._user_wind(t_s)

    def wrench_B(self, t_s: float) -> np.ndarray:
        """Scenario pulses + injected wrench at ``t_s`` (body, (F, M) in N and N m)."""
        return self.timeline.wrench_B(t_s) + self._user_wrench(t_s)

    # ------------------------------------------------------------------ the stream
    @staticmethod
    def _cells(h0: int, h1: int, grid_next, breaks, at_breaks_only: bool = False) -> list[tuple[int, int]]:
        """Hold intervals ``[a, b)`` (ns) starting in ``[h0, h1)``: cut at ``h0``, at grid points
        (``grid_next(a)`` = the first grid point after ``a``; None: no grid) and at ``breaks``; the
        last one ends at the next cut after it (possibly beyond ``h1``; 1 s if there is none).
        ``at_breaks_only``: only the cells that start at ``h0`` or at a break (where the value is the same from one
        break to the next, the grid cells between have the value of the cell before them)."""
        later = sorted({b for b in breaks if b > h0})
        cells = []
        a = h0
        while a < h1:
            nxt = [b for b in later if b > a][:1]
            cands = list(nxt)
            if grid_next is not None:
                cands.append(grid_next(a))
            b = min(cands) if cands else a + 1_000_000_000
            cells.append((a, b))
            if at_breaks_only:
                if not nxt:
                    break
                b = nxt[0]
            a = b
        return cells

    def advance(self, horizon_ns: int) -> list[Outgoing]:
        """Everything with a stamp in ``[current horizon, horizon_ns)``, time-ordered; moves the horizon."""
        h0, h1 = self.horizon_ns, int(horizon_ns)
        if h1 <= h0:
            return []
        out: list[Outgoing] = []
        keep = []
        for k in self._kicks:
            (out.append(k) if k.t_ns < h1 else keep.append(k))
        self._kicks = keep
        # wind: grid cells split at breakpoints, valued at their midpoints
        T, W = self.period_s, self.W
        grid_next = lambda a: s_to_ns((math.floor(ns_to_s(a) / T * W + 1e-4) + 1) * T / W)  # noqa: E731
        # (no scenario wind and none injected: every cell is zero, equal to the last value sent; skipped)
        # where no scenario wind varies but at its breakpoints (a 1-cos gust before and after itself, steady and step
        # winds always; the injected wind is held), every cell between two breaks has the value of the first: only
        # those are evaluated (the same messages: a cell equal to the last value sent sends nothing)
        cells = (self._cells(h0, h1, grid_next, self._wind_breaks + self._user_wind_breaks,
                             at_breaks_only=not self.timeline.wind_varies(ns_to_s(h0), ns_to_s(h1) + T))
                 if self.timeline.winds or self._user_wind_breaks or np.any(self._last_wind) else [])
        for a, b in cells:
            v = self.wind_W(0.5 * (ns_to_s(a) + ns_to_s(b)))
            if not np.array_equal(v, self._last_wind):
                out.append(Outgoing("wind", a, "world", v, _Z3.copy(), "scenario"))
                self._last_wind = v
        # wrench: piecewise constant between its breakpoints (exact), valued at the cell midpoints (no pulse and
        # none injected: zero, equal to the last value sent; skipped, as the wind)
        wcells = (self._cells(h0, h1, None, self._wrench_breaks + self._user_wrench_breaks)
                  if self.timeline.pulses or self._user_wrench_breaks or np.any(self._last_wrench) else [])
        for a, b in wcells:
            w = self.wrench_B(0.5 * (ns_to_s(a) + ns_to_s(b)))
            if not np.array_equal(w, self._last_wrench):
                out.append(Outgoing("wrench", a, "body", w[:3].copy(), w[3:].copy(), "scenario"))
                self._last_wrench = w
        self.horizon_ns = h1
        order = {"wind": 0, "wrench": 1, "velocity_kick": 2}
        out.sort(key=lambda o: (o.t_ns, order[o.kind]))
        return out
