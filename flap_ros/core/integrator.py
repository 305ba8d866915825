r"""Fixed-step RK4 integration of the wing-body dynamics (reference, numpy).

``integrate(params, x0, t0, n_steps, commands)`` advances :func:`flap_ros.core.dynamics.f` with the
classical fourth-order Runge-Kutta scheme, step ``h = T / steps_per_stroke``; results are
bit-identical for identical inputs (no adaptive logic, no parallel reductions). After each step the
quaternion is renormalized and the prescribed hinge angles are set to their exact commanded values.
Every sample is checked: a non-finite state, or a body angular rate, a hinge-angle rate or a speed above
the bounds of :class:`~flap_ros.core.dynamics.DynamicsParams`, stops the integration with an
:class:`IntegrationError` naming the time and the quantity; the trajectory up to the last valid sample
is attached to the error, and nothing after it is reported.

Commands: one per stroke. Stroke ``m`` spans ``[m T, (m+1) T)``; ``commands[i]`` applies to stroke
``m0 + i`` with ``m0 = floor(t0 / T)``, and blends in from the previous stroke's command (``u_before``
for the first) over the first 0.1 T (section 5.2.2). Each command is first clipped to the limits of
section 5.3.3 (:func:`flap_ros.core.commands.apply_limits`); what saturated is returned per stroke.

The compiled equivalent is :func:`flap_ros.core.dynamics_fast.integrate_fast` (same arguments, same
results to round-off).
"""
from __future__ import annotations

import dataclasses
import math
import numpy as np

from flap_ros.core.commands import N_COMMAND, apply_limits
from flap_ros.core.dynamics import N_STATE, SL, STATE_NAMES, DynamicsParams, evaluate

__all__ = ["IntegrationError", "Trajectory", "integrate", "hover_amplitude", "prepare_commands", "check_sample",
           "power_summary", "stroke_index"]


class IntegrationError(RuntimeError):
    """The state left its physical bounds or became non-finite.

    Attributes
    ----------
    t : float
        Time of the offending sample, s.
    quantity : str
        Name of the offending state entry (e.g. ``w_WB_B[x]``) or quantity.
    value : float
    trajectory : Trajectory or None
        Samples up to the last valid one.
    raw : tuple or None
        The same samples as the compiled kernel's arrays ``(t, x, diagnostics)``
        (:meth:`flap_ros.core.dynamics_fast.FastDynamics.integrate_raw`); None from the reference integrator.
    """

    def __init__(self, t: float, quantity: str, value: float, reason: str, trajectory=None, raw=None):
        self.t = float(t)
        self.quantity = quantity
        self.value = float(value)
        self.reason = reason
        self.trajectory = trajectory
        self.raw = raw
        super().__init__(f"integration stopped at t = {self.t:.9g} s: {quantity} = {self.value:.6g} ({reason}); "
                         "no later sample is valid")


@dataclasses.dataclass
class Trajectory:
    """Samples of an integration, one per RK4 step plus the end point (``n + 1`` rows).

    Attributes
    ----------
    t : (n+1,) s.
    x : (n+1, 25) state (layout :data:`flap_ros.core.dynamics.STATE_NAMES`).
    nudot : (n+1, 12) ``[v_B', w', q_L'', q_R'']``.
    tau : (n+1, 6) hinge torques (N m); ``tau_elastic``, ``tau_damping``, ``tau_active`` likewise.
    aero_wrench_B : (n+1, 6) total aerodynamic force and moment about the body CoM, body frame.
    tether_wrench_B : (n+1, 6) tether wrench on the body (tethered mode).
    F_aero_W, M_aero_W : (n+1, 2, 3) per-wing aerodynamic force / hinge moment, wing frames.
    power : dict name -> (n+1, 2) per-wing powers (W), see :class:`~flap_ros.core.dynamics.Evaluation`.
    commands : (M, 5) applied (clipped) command per stroke; ``saturation``: list of M Saturation.
    first_stroke : int, index m0 of ``commands[0]``.
    steps_per_stroke : int.
    """

    t: np.ndarray
    x: np.ndarray
    nudot: np.ndarray
    tau: np.ndarray
    tau_elastic: np.ndarray
    tau_damping: np.ndarray
    tau_active: np.ndarray
    aero_wrench_B: np.ndarray
    tether_wrench_B: np.ndarray
    F_aero_W: np.ndarray
    M_aero_W: np.ndarray
    power: dict
    commands: np.ndarray
    saturation: list
    first_stroke: int
    steps_per_stroke: int

    def truncated(self, n: int) -> "Trajectory":
        """The first ``n`` samples."""
        cut = {k: (getattr(self, k)[:n]) for k in ("t", "x", "nudot", "tau", "tau_elastic", "tau_damping",
                                                  "tau_active", "aero_wrench_B", "tether_wrench_B",
                                                  "F_aero_W", "M_aero_W")}
        return dataclasses.replace(self, power={k: v[:n] for k, v in self.power.items()}, **cut)

    @property
    def final_state(self) -> np.ndarray:
        return self.x[-1].copy()


def stroke_index(t: float, period_s: float) -> int:
    """Index m of the stroke containing ``t`` (stroke m spans [m T, (m+1) T))."""
    return int(math.floor(t / period_s))


def hover_amplitude(params: DynamicsParams) -> float:
    """The hover's peak-to-peak positional amplitude (rad) the command limits of section 5.3.3 refer to;
    ValueError when the two wings' differ."""
    amp = params.hover[0].phi_amplitude
    if abs(params.hover[1].phi_amplitude - amp) > 1e-12 * abs(amp):
        raise ValueError("left and right hover amplitudes differ: the amplitude limits of section 5.3.3 "
                         "assume one hover amplitude")
    return amp


def prepare_commands(params: DynamicsParams, t0: float, n_steps: int, commands, u_before=None):
    """Clip the per-stroke commands and check they cover ``[t0, t0 + n h]``.

    Returns
    -------
    m0 : int
        Stroke index of ``commands[0]``.
    table : (M + 1, 5)
        Row 0 = the (clipped) command before stroke m0, rows 1.. = strokes m0, m0+1, ...
    saturation : list of Saturation (one per given stroke)
    """
    T = params.period_s
    h = params.step_s
    m0 = stroke_index(t0, T)
    m_last = stroke_index(t0 + n_steps * h, T)
    need = m_last - m0 + 1
    amp = hover_amplitude(params)
    if commands is None:
        cmds = np.zeros((need, N_COMMAND))
    else:
        cmds = np.asarray(commands, float)
        if cmds.shape == (N_COMMAND,):
            cmds = np.repeat(cmds[None, :], need, axis=0)
        if cmds.ndim != 2 or cmds.shape[1] != N_COMMAND:
            raise ValueError(f"commands must have shape ({N_COMMAND},) or (n_strokes, {N_COMMAND}), got {cmds.shape}")
        t_end = t0 + n_steps * h
        if cmds.shape[0] == need - 1 and need > 1 and t_end - m_last * T <= 1e-9 * T:
            # the end point sits on the boundary of stroke m_last, where its blend weight is 0: the
            # previous command fully defines the kinematics there
            cmds = np.vstack([cmds, cmds[-1:]])
        if cmds.shape[0] < need:
            raise ValueError(f"commands cover {cmds.shape[0]} strokes from stroke {m0}, the integration "
                             f"reaches stroke {m_last} ({need} strokes needed)")
    applied = []
    sats = []
    for i, c in enumerate(cmds):
        try:
            a, s = apply_limits(c, amp, params.limits)
        except ValueError as exc:
            raise ValueError(f"command for stroke {m0 + i}: {exc}") from None
        applied.append(a)
        sats.append(s)
    if u_before is None:
        ub = applied[0]
    else:
        ub = apply_limits(u_before, amp, params.limits)[0]
    table = np.vstack([ub[None, :], np.array(applied)])
    return m0, table, sats


def _u_at(t: float, table: np.ndarray, m0: int, period_s: float) -> np.ndarray:
    m = stroke_index(t, period_s)
    i = m - m0 + 1
    i = min(max(i, 1), table.shape[0] - 1)
    return np.concatenate([table[i - 1], table[i]])


def check_sample(t: float, x: np.ndarray, params: DynamicsParams) -> tuple[str, float, str] | None:
    """The first violated bound of a sample, as ``(quantity, value, reason)``, or None."""
    bad = np.nonzero(~np.isfinite(x))[0]
    if bad.size:
        i = int(bad[0])
        return STATE_NAMES[i], float(x[i]), "non-finite state"
    wn = float(np.linalg.norm(x[SL.w]))
    if wn > params.max_body_rate_rad_s:
        return "|w_WB_B|", wn, f"body angular rate above the limit max_body_rate_rad_s = {params.max_body_rate_rad_s:g} rad/s"
    rates = x[SL.rates]
    over = np.nonzero(np.abs(rates) > params.max_wing_rate_rad_s)[0]
    if over.size:
        i = int(over[0])          # the first in state order (left before right, phi, theta, eta)
        return STATE_NAMES[19 + i], float(rates[i]), (f"hinge-angle rate above the limit max_wing_rate_rad_s = "
                                                     f"{params.max_wing_rate_rad_s:g} rad/s")
    sp = float(np.linalg.norm(x[SL.v]))
    if sp > params.max_speed_m_s:
        return "|v_B|", sp, f"speed above the limit max_speed_m_s = {params.max_speed_m_s:g} m/s"
    return None


def _empty_traj(n: int, m0: int, table, sats, spst) -> Trajectory:
    z = lambda *s: np.full((n,) + s, np.nan)
    return Trajectory(t=np.full(n, np.nan), x=z(N_STATE), nudot=z(12), tau=z(6), tau_elastic=z(6), tau_damping=z(6),
                      tau_active=z(6), aero_wrench_B=z(6), tether_wrench_B=z(6), F_aero_W=z(2, 3), M_aero_W=z(2, 3),
                      power={k: z(2) for k in ("aero", "inertial", "gravity", "elastic", "damping", "actuator")},
                      commands=table[1:].copy(), saturation=sats, first_stroke=m0, steps_per_stroke=spst)


def _record(tr: Trajectory, i: int, t: float, x: np.ndarray, ev) -> None:
    tr.t[i] = t
    tr.x[i] = x
    tr.nudot[i] = ev.nudot
    tr.tau[i] = ev.tau
    tr.tau_elastic[i] = ev.tau_elastic
    tr.tau_damping[i] = ev.tau_damping
    tr.tau_active[i] = ev.tau_active
    tr.aero_wrench_B[i] = ev.aero_wrench_B
    tr.tether_wrench_B[i] = ev.tether_wrench_B
    tr.F_aero_W[i] = ev.F_aero_W
    tr.M_aero_W[i] = ev.M_aero_W
    for k, v in ev.power.items():
        tr.power[k][i] = v


def check_integration_args(params, x0, n_steps):
    """Validated ``(x0 as a (N_STATE,) float copy, n_steps as int)``; ``n_steps`` None = one stroke."""
    if n_steps is None:
        n_steps = params.steps_per_stroke
    n_steps = int(n_steps)
    if n_steps < 0:
        raise ValueError("n_steps must be >= 0")
    x = np.array(x0, float).reshape(-1)
    if x.shape != (N_STATE,):
        raise ValueError(f"x0 must have shape ({N_STATE},), got {x.shape}")
    return x, n_steps


def integrate(params: DynamicsParams, x0, t0: float = 0.0, n_steps: int | None = None, commands=None,
              u_before=None) -> Trajectory:
    """Integrate with fixed-step RK4 (reference implementation).

    Parameters
    ----------
    params : DynamicsParams
    x0 : array_like, shape (25,)
        Initial state (prescribed angles are overwritten by the kinematics at ``t0``).
    t0 : float
        Start time, s.
    n_steps : int
        Number of steps of ``h = T / steps_per_stroke`` (default: one stroke).
    commands : None, (5,) or (M, 5)
        Command per stroke (see the module docstring).
    u_before : (5,), optional
        Command of the stroke before ``t0`` (default: ``commands[0]``, no blend at the first boundary).

    Returns
    -------
    Trajectory

    Raises
    ------
    IntegrationError
        When a sample is non-finite or out of bounds (the partial trajectory is attached).
    """
    x, n_steps = check_integration_args(params, x0, n_steps)
    h = params.step_s
    T = params.period_s
    m0, table, sats = prepare_commands(params, t0, n_steps, commands, u_before)
    tr = _empty_traj(n_steps + 1, m0, table, sats, params.steps_per_stroke)
    mask = params.prescribed_mask
    x[SL.q] /= np.linalg.norm(x[SL.q]) if np.all(np.isfinite(x[SL.q])) else 1.0
    for n in range(n_steps + 1):
        t = t0 + n * h
        u = _u_at(t, table, m0, T)
        bad = check_sample(t, x, params)
        if bad is None:
            ev = evaluate(t, x, u, params)
            x[SL.angles][mask] = ev.q[mask]
            x[SL.rates][mask] = ev.qd[mask]
            bad = check_sample(t, x, params) or (None if np.all(np.isfinite(ev.xdot)) else
                                                 ("dx/dt", float("nan"), "non-finite derivative"))
        if bad is not None:
            raise IntegrationError(t, *bad, trajectory=tr.truncated(n))
        _record(tr, n, t, x, ev)
        if n == n_steps:
            break
        k1 = ev.xdot
        th = t + 0.5 * h
        uh = _u_at(th, table, m0, T)
        k2 = evaluate(th, x + 0.5 * h * k1, uh, params).xdot
        k3 = evaluate(th, x + 0.5 * h * k2, uh, params).xdot
        t1 = t + h
        k4 = evaluate(t1, x + h * k3, _u_at(t1, table, m0, T), params).xdot
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        nq = np.linalg.norm(x[SL.q])
        if np.isfinite(nq) and nq > 0:
            x[SL.q] /= nq
    return tr


def power_summary(tr: Trajectory, full_strokes_only: bool = True) -> dict:
    """Cycle-averaged powers per wing over the whole strokes of a trajectory.

    Means over samples ``t_n`` of complete strokes (rectangle rule on the uniform periodic grid; the
    end point of the trajectory is excluded so each stroke has ``steps_per_stroke`` samples).

    Returns
    -------
    dict
        ``mean_<name>`` (2,) for each power component (W), ``mean_positive_power`` (2,) = mean of
        ``max(actuator, 0)`` (the muscle's positive work rate, elastic storage included) and
        ``mean_positive_power_rigid`` (2,) = mean of ``max(inertial + aero + gravity, 0)`` (the same
        motion without elastic storage), and ``n_strokes``.
    """
    N = tr.steps_per_stroke
    n = tr.t.size - 1
    k = n // N if full_strokes_only else n / N
    n_use = int(k) * N if full_strokes_only else n
    if n_use <= 0:
        raise ValueError("the trajectory holds no complete stroke")
    out = {f"mean_{name}": np.mean(v[:n_use], axis=0) for name, v in tr.power.items()}
    out["mean_positive_power"] = np.mean(np.maximum(tr.power["actuator"][:n_use], 0.0), axis=0)
    rigid = tr.power["inertial"] + tr.power["aero"] + tr.power["gravity"]
    out["mean_positive_power_rigid"] = np.mean(np.maximum(rigid[:n_use], 0.0), axis=0)
    out["n_strokes"] = n_use / N
    return out
