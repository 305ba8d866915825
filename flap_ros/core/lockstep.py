r"""The lockstep loop's time base and policy: stroke stamps, held signals, the gate and the reading pairer.

The ROS nodes exchange one set of messages per wing stroke (``msg_docs/``). Stroke ``n`` spans
``[n T, (n+1) T)``; its boundary is stamped ``round(n T * 1e9)`` nanoseconds
(:func:`stroke_stamp_ns`), and every node matches lockstep messages by that integer. Times go
through messages as integer nanoseconds and come back as ``ns / 1e9`` seconds (:func:`ns_to_s`),
so the in-process reference loop (:mod:`flap_ros.core.closed_loop`) and the nodes see identical
floats.

:class:`HeldSignal` is the zero-order hold of ``/flap/perturbation/wind`` and ``/flap/perturbation/
wrench``: the value at ``t`` is that of the sample with the largest stamp ``<= t`` (for equal stamps
the one added last), zero before the first sample. It is a callable of time, so it can be handed to
the dynamics as a spatially uniform wind field or as an external wrench.

:class:`LockstepGate` is the physics' policy (readiness of a stroke, a timeout keeps the last command, late
and off-boundary commands refused, the run's statistics) and :class:`StrokePairer` the controller's (the
haltere and vision readings of one stroke boundary paired): the nodes only convert messages and call them,
and the in-process loop (:func:`flap_ros.core.closed_loop.run_closed_loop`) calls the same code.

Pure Python + numpy; no ROS import.
"""
from __future__ import annotations

import bisect
import math

import numpy as np

__all__ = ["stroke_stamp_ns", "stroke_of_stamp", "stroke_start_s", "s_to_ns", "ns_to_s", "HeldSignal", "LockstepGate",
           "StrokePairer"]


def s_to_ns(t_s: float) -> int:
    """Sim time in seconds -> integer nanoseconds (rounded to nearest)."""
    return int(round(float(t_s) * 1e9))


def ns_to_s(t_ns: int) -> float:
    """Integer nanoseconds -> seconds, ``ns / 1e9`` (the one conversion every node uses)."""
    return int(t_ns) / 1e9


def stroke_stamp_ns(n: int, period_s: float) -> int:
    """Stamp of the boundary of stroke ``n`` (its start ``n T``), integer ns."""
    return s_to_ns(int(n) * float(period_s))


def stroke_of_stamp(t_ns: int, period_s: float) -> int | None:
    """Stroke index ``n`` if ``t_ns`` is exactly the stamp of the boundary of stroke ``n``, else None."""
    n = int(round(int(t_ns) / 1e9 / float(period_s)))
    return n if n >= 0 and stroke_stamp_ns(n, period_s) == int(t_ns) else None


def stroke_start_s(n: int, period_s: float) -> float:
    """``n T`` as a float whose stroke index ``floor(t / T)`` is ``n`` (nudged up by ulps if needed)."""
    T = float(period_s)
    t = int(n) * T
    while math.floor(t / T) < n:
        t = math.nextafter(t, math.inf)
    return t


class HeldSignal:
    """Zero-order hold of vector samples keyed to sim time (module docstring).

    Parameters
    ----------
    dim : int
        Number of components (3 for a wind, 6 for a wrench ``(F, M)``).

    Attributes
    ----------
    spatially_uniform : bool
        True: as a wind field ``wind(t, p_W)`` it ignores the position (the compiled integrator
        samples it at every RK4 stage time).
    """

    spatially_uniform = True

    def __init__(self, dim: int):
        self.dim = int(dim)
        self._t: list[float] = []
        self._v: list[np.ndarray] = []
        self._zero = np.zeros(self.dim)

    def __len__(self) -> int:
        return len(self._t)

    def add(self, t_s: float, value) -> None:
        """Hold ``value`` (shape (dim,)) from sim time ``t_s`` (s) on; after equal stamps."""
        v = np.array(value, dtype=float).reshape(-1)
        if v.shape != (self.dim,) or not np.all(np.isfinite(v)):
            raise ValueError(f"held value must be {self.dim} finite numbers, got {value!r}")
        t = float(t_s)
        if not math.isfinite(t):
            raise ValueError(f"stamp must be finite, got {t_s!r}")
        i = bisect.bisect_right(self._t, t)
        self._t.insert(i, t)
        self._v.insert(i, v)

    def __call__(self, t_s: float, p_W_m=None) -> np.ndarray:
        """Held value at ``t_s`` (zeros before the first sample)."""
        i = bisect.bisect_right(self._t, float(t_s)) - 1
        return self._v[i] if i >= 0 else self._zero

    def table(self, t_s) -> np.ndarray:
        """Held values at many times ``t_s`` (any shape), shape ``t_s.shape + (dim,)``: the same values as
        calling the signal at each time (one ``searchsorted`` instead of a Python call per time)."""
        t = np.asarray(t_s, dtype=float)
        if not self._t:
            return np.zeros(t.shape + (self.dim,))
        idx = np.searchsorted(np.asarray(self._t), t, side="right")
        return np.vstack([self._zero[None, :]] + self._v)[idx]

    def value(self, t_s: float) -> np.ndarray:
        """Copy of the held value at ``t_s``."""
        return np.array(self(t_s))

    def changes(self, t0_s: float, t1_s: float) -> list[tuple[float, np.ndarray]]:
        """``(t, value)`` where the held value changes within ``[t0_s, t1_s)``, in time order.

        Each distinct stamp counts once (with the value that wins there); a sample that repeats
        the value held just before it is not a change.
        """
        out = []
        prev = np.array(self(math.nextafter(float(t0_s), -math.inf)))
        i = bisect.bisect_left(self._t, float(t0_s))
        while i < len(self._t) and self._t[i] < t1_s:
            t = self._t[i]
            j = bisect.bisect_right(self._t, t) - 1      # the last sample with this stamp wins
            v = self._v[j]
            if not np.array_equal(v, prev):
                out.append((t, v.copy()))
                prev = v
            i = j + 1
        return out

    def prune(self, before_s: float) -> None:
        """Forget samples no query at ``t >= before_s`` and no :meth:`changes` from ``before_s`` on can need:
        it keeps the sample held just before ``before_s`` (the value a change at ``before_s`` is compared
        with) and everything after."""
        i = bisect.bisect_left(self._t, float(before_s)) - 1
        if i > 0:
            del self._t[:i]
            del self._v[:i]


class LockstepGate:
    """The physics side of the lockstep: which wing command each stroke is flown with.

    Stroke ``n`` is ready when the command stamped ``n T`` has arrived and, with ``wait_for_injector``,
    the injector has promised its perturbations up to ``(n + 2) T`` (its horizon). A command stamped
    off a stroke boundary, or for a stroke already flown (late), is refused with the reason. When the
    wait for a stroke times out, :meth:`take` keeps the last command (the command of that stroke if it
    came without the horizon) and counts a timeout. The physics node and the in-process loop
    (:func:`flap_ros.core.closed_loop.run_closed_loop`) both go through this gate, so their policy
    cannot drift apart.

    Parameters
    ----------
    period_s : float
        Stroke period T, s.
    n_command : int
        Entries of a command.
    wait_for_injector : bool
        Whether a stroke also waits for the injector's horizon.
    """

    def __init__(self, period_s: float, n_command: int, wait_for_injector: bool = True):
        self.period_s = float(period_s)
        self.wait_for_injector = bool(wait_for_injector)
        self.commands: dict[int, np.ndarray] = {}
        self.horizon_ns = 0
        self.u = np.zeros(int(n_command))
        self.next_stroke = 0
        self.timeouts = 0
        self.late_commands = 0
        self.divergence = None

    def offer_command(self, t_ns: int, u) -> str | None:
        """A command stamped ``t_ns``: None when accepted, else why it is ignored."""
        n = stroke_of_stamp(t_ns, self.period_s)
        if n is None:
            return f"wing_command stamp {int(t_ns)} ns is not a stroke boundary"
        if n < self.next_stroke:
            self.late_commands += 1
            return f"late command for stroke {n} ignored (stroke {self.next_stroke} is next)"
        self.commands[n] = np.asarray(u, float)
        return None

    def offer_horizon(self, t_ns: int) -> None:
        """The injector promised every perturbation stamped before ``t_ns``."""
        self.horizon_ns = max(self.horizon_ns, int(t_ns))

    def missing(self, n: int) -> list[str]:
        """What stroke ``n`` still waits for (``wing_command``, ``horizon``); empty when ready."""
        out = [] if n in self.commands else ["wing_command"]
        if self.wait_for_injector and self.horizon_ns < stroke_stamp_ns(n + 2, self.period_s):
            out.append("horizon")
        return out

    def ready(self, n: int) -> bool:
        return not self.missing(n)

    def take(self, n: int) -> tuple[np.ndarray, list[str]]:
        """The command stroke ``n`` is flown with, and what was missing (a timeout when not empty)."""
        missing = self.missing(n)
        if n in self.commands:
            self.u = self.commands.pop(n)
        if missing:
            self.timeouts += 1
        for k in [k for k in self.commands if k <= n]:
            del self.commands[k]
        self.next_stroke = n + 1
        return self.u, missing

    def stop(self, divergence) -> None:
        """The run ended early (a :class:`flap_ros.core.physics_stepper.Divergence`)."""
        self.divergence = divergence

    def statistics(self) -> dict:
        """``strokes`` flown, ``timeouts``, ``late_commands``, ``diverged``."""
        return {"strokes": self.next_stroke, "timeouts": self.timeouts, "late_commands": self.late_commands,
                "diverged": self.divergence is not None}


class StrokePairer:
    """The controller side: pair the readings of several channels (haltere, vision) by stroke boundary.

    A reading stamped off a stroke boundary, or for a stroke already paired, is dropped; when every
    channel has a reading with the same boundary stamp, :meth:`offer` returns the stroke, the stamp and
    the readings, and everything older is forgotten.
    """

    def __init__(self, period_s: float, channels=("haltere", "vision")):
        self.period_s = float(period_s)
        self.channels = tuple(channels)
        self.pending: dict[str, dict[int, object]] = {c: {} for c in self.channels}
        self.last_stroke = -1

    def offer(self, channel: str, t_ns: int, reading):
        """``(stroke, t_ns, {channel: reading})`` once the stroke is complete, else None."""
        n = stroke_of_stamp(t_ns, self.period_s)
        if n is None or n <= self.last_stroke:
            return None
        t_ns = int(t_ns)
        self.pending[channel][t_ns] = reading
        if not all(t_ns in self.pending[c] for c in self.channels):
            return None
        got = {c: self.pending[c].pop(t_ns) for c in self.channels}
        for d in self.pending.values():
            for k in [k for k in d if k <= t_ns]:
                del d[k]
        self.last_stroke = n
        return n, t_ns, got
