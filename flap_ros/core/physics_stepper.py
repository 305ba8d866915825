r"""One stroke at a time: the physics node's core (no ROS).

:class:`PhysicsStepper` owns the simulated state and advances it stroke by stroke with the compiled
integrator (:class:`flap_ros.core.dynamics_fast.FastDynamics`: the whole RK4 loop of a stroke in one
call), applying what the gust injector sent (``msg_docs/perturbation_*.md``):

- velocity / angular-velocity kicks at the first RK4 step boundary at or after their stamp (the
  stroke is integrated in segments between kicks; :func:`flap_ros.core.gusts.apply_kick`);
- the wind, a zero-order hold (:class:`flap_ros.core.lockstep.HeldSignal`) handed to the dynamics as a
  spatially uniform wind field (sampled at every RK4 stage time);
- the external wrench, a zero-order hold handed to the dynamics as its external body-frame wrench
  about the CoM (``DynamicsParams.external_wrench_B``, sampled at every RK4 stage time).

Each :meth:`PhysicsStepper.integrate_stroke` returns a :class:`StrokeResult`: ``samples_per_stroke``
decimated samples of the state, the wing angles/rates/hinge torques and the aerodynamic wrench, the
stroke-mean powers, and what was applied (kicks; wind and wrench changes). A state that leaves its
physical bounds (the integrator's, or the position/attitude deviation bounds here) raises
:class:`Divergence` with the samples up to the last valid one.

Pure numpy (+ the numba integrator); no ROS import.
"""
from __future__ import annotations

import math
import operator
from typing import NamedTuple

import numpy as np

from flap_ros.core import frames, gusts
from flap_ros.core.cdam_fast import _R_SW_trig, fast_njit, fma, wing_trig
from flap_ros.core.commands import N_COMMAND, apply_limits
from flap_ros.core.dynamics import SL, DynamicsParams, initial_state
from flap_ros.core.insect_model import params_from_insect
from flap_ros.core.integrator import IntegrationError, hover_amplitude, stroke_index
from flap_ros.core.lockstep import HeldSignal, stroke_start_s
from flap_ros.core.memo import LastValue
from flap_ros.core.sensor import quat_conj, quat_log, quat_mul

__all__ = ["StrokeResult", "AppliedKick", "Divergence", "PhysicsStepper", "kick_reason", "wind_reason",
           "wrench_reason", "initial_hover_state", "wing_wrenches_B", "stroke_wing_wrenches_B"]

#: kick stamps within this fraction of an RK4 step of a boundary snap to it (ns rounding of stamps)
_STEP_SNAP = 1e-4   # 7 ns at 100 steps per stroke: covers the 0.5 ns rounding of stamps


@fast_njit
def _first_maybe_out(X, x0, max_position_m, max_angle_rad):
    """Index of the first state row of ``X`` (M, 25) that may be beyond a deviation bound from ``x0``, or -1: a
    screen with a margin above round-off (|p - p0| > bound (1 - 1e-9); rotation angle 2 atan2(|v|, |w|) of
    ``conj(q0) q`` > ``max_angle_rad``), so that the exact check (:meth:`PhysicsStepper._check`) runs only from
    there."""
    a0, a1, a2, a3 = x0[3], -x0[4], -x0[5], -x0[6]
    lim_p = max_position_m * (1.0 - 1e-9)
    for k in range(X.shape[0]):
        d0, d1, d2 = X[k, 0] - x0[0], X[k, 1] - x0[1], X[k, 2] - x0[2]
        if math.sqrt(d0 * d0 + d1 * d1 + d2 * d2) > lim_p:
            return k
        b0, b1, b2, b3 = X[k, 3], X[k, 4], X[k, 5], X[k, 6]
        w = a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3
        v0 = a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2
        v1 = a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1
        v2 = a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0
        if 2.0 * math.atan2(math.sqrt(v0 * v0 + v1 * v1 + v2 * v2), abs(w)) > max_angle_rad:
            return k
    return -1


class AppliedKick(NamedTuple):
    """A kick as applied: at ``t_s`` (an RK4 step boundary), body-frame changes of ``v_B`` and ``w_WB_B``."""

    t_s: float
    delta_v_B_m_s: np.ndarray
    delta_w_B_rad_s: np.ndarray
    requested_t_s: float


#: time between the pre- and post-kick samples of a velocity kick (one nanosecond: one stamp tick)
_JUMP_S = 1e-9


class StrokeResult(NamedTuple):
    """What one stroke produced (arrays over the ``N`` decimated samples ``k = 1..N``, plus the
    post-kick sample at ``t_k + 1 ns`` (and the pre-kick one at ``t_k`` when that is not a regular
    sample) of every velocity kick in the stroke; see :meth:`PhysicsStepper._result`).

    Attributes
    ----------
    stroke : int
        Index n of the stroke ``[n T, (n+1) T)``.
    t_s : (N,) sample times, s (the last one is the boundary ``(n+1) T``).
    x : (N, 25) state (layout of :mod:`flap_ros.core.dynamics`).
    tau_N_m : (N, 6) generalized hinge torques, left (phi, theta, eta) then right, N m.
    aero_wrench_B : (N, 6) total aerodynamic force (N) and moment about the CoM (N m), body frame.
    power_aero_mean_W : (2,) stroke-mean aerodynamic power of the (left, right) wing, W.
    power_positive_mean_W : float
        Stroke-mean of ``max(P_act,L, 0) + max(P_act,R, 0)``, W.
    command : (5,) applied command of the stroke (after the integrator's limits).
    kicks : list of AppliedKick
    wind_changes, wrench_changes : list of (t_s, value)
        Changes of the held wind (world, m/s) / external wrench (body, N and N m) within the stroke.
    wing_wrench_B : (N, 2, 6) the (left, right) wing's share of ``aero_wrench_B`` (:func:`wing_wrenches_B`);
        ``aero_wrench_B`` minus both is the body's own aerodynamic load (eq. 2.24-2.27). None unless the stepper's
        ``wing_wrenches``: :func:`stroke_wing_wrenches_B` computes it from ``wing_loads_W`` when it is wanted.
    wing_loads_W : (N, 12) each wing's aerodynamic force (N) and moment about its hinge (N m) in its own wing frame,
        the kernel's per-wing loads (added mass included): the left and right forces, then the left and right
        moments (``DIAG_LAYOUT``'s ``F_aero_W``, ``M_aero_W``).
    """

    stroke: int
    t_s: np.ndarray
    x: np.ndarray
    tau_N_m: np.ndarray
    aero_wrench_B: np.ndarray
    power_aero_mean_W: np.ndarray
    power_positive_mean_W: float
    command: np.ndarray
    kicks: list
    wind_changes: list
    wrench_changes: list
    wing_wrench_B: np.ndarray | None = None
    wing_loads_W: np.ndarray | None = None


def stroke_wing_wrenches_B(morph, res: StrokeResult) -> np.ndarray | None:
    """Each wing's body-frame wrench of a stroke's samples (N, 2, 6): ``res.wing_wrench_B`` when the stepper
    computed it, else :func:`wing_wrenches_B` of ``res.wing_loads_W`` (the same numbers); None without either."""
    if res.wing_wrench_B is not None:
        return res.wing_wrench_B
    return None if res.wing_loads_W is None else _wing_wrenches_of_loads(morph, res.x, res.wing_loads_W)


def _wing_wrenches_of_loads(morph, x, loads_W) -> np.ndarray:
    """:func:`wing_wrenches_B` of the (N, 12) per-wing loads as the kernel lays them out (``StrokeResult.wing_loads_W``:
    both forces, then both moments)."""
    return wing_wrenches_B(morph, x, loads_W[:, :6].reshape(-1, 2, 3), loads_W[:, 6:].reshape(-1, 2, 3))


class Divergence(RuntimeError):
    """The state left its physical bounds: the run must stop.

    Attributes
    ----------
    t_s : float
    quantity : str
    value : float
    reason : str
    partial : StrokeResult or None
        The samples of the stroke up to the last valid one (None if there are none).
    """

    def __init__(self, t_s: float, quantity: str, value: float, reason: str, partial=None):
        self.t_s, self.quantity, self.value, self.reason, self.partial = float(t_s), quantity, float(value), reason, partial
        super().__init__(f"diverged at t = {self.t_s:.6g} s: {quantity} = {self.value:.6g} ({reason})")

    def __reduce__(self):           # picklable (a batch returns it from its worker processes)
        return (Divergence, (self.t_s, self.quantity, self.value, self.reason, self.partial))


def _finite3(name: str, v) -> tuple[np.ndarray | None, str | None]:
    try:
        a = np.asarray(v, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        return None, f"{name} must be 3 numbers"
    if a.shape != (3,):
        return None, f"{name} must have 3 components"
    if not np.all(np.isfinite(a)):
        return None, f"{name} has non-finite components {a.tolist()}"
    return a, None


def _stamp_reason(t_s, limits: gusts.PerturbationLimits) -> str | None:
    t = float(t_s)
    if not math.isfinite(t):
        return f"stamp {t_s!r} is not finite"
    if t < 0:
        return f"stamp {t:g} s is negative"
    if t > limits.max_time_s:
        return f"stamp {t:g} s is out of range (> {limits.max_time_s:g} s)"
    return None


def _prefixed(kind: str, reason: str | None) -> str | None:
    return f"{kind}: {reason}" if reason else None


def kick_reason(t_s, delta_v, delta_w, frame: str,
                limits: gusts.PerturbationLimits = gusts.PerturbationLimits()) -> str | None:
    """Why a kick message is not acceptable (None if it is): frame, finiteness, range, not zero."""
    if frame not in ("world", "body"):
        return f"velocity_kick: frame_id must be 'world' or 'body', got {frame!r}"
    dv, r_v = _finite3("delta_v (twist.linear)", delta_v)
    dw, r_w = _finite3("delta_w (twist.angular)", delta_w)
    r = r_v or r_w or _stamp_reason(t_s, limits)
    if not r and not (np.any(dv) or np.any(dw)):
        r = "the kick is zero (twist.linear and twist.angular are both 0)"
    r = r or gusts.validate_perturbation(gusts.VelocityKick(float(t_s), tuple(dv), frame), limits)
    r = r or gusts.validate_perturbation(gusts.AngularVelocityKick(float(t_s), tuple(dw)), limits)
    return _prefixed("velocity_kick", r)


def wind_reason(t_s, v_W, frame: str = "world",
                limits: gusts.PerturbationLimits = gusts.PerturbationLimits()) -> str | None:
    """Why a wind sample is not acceptable (None if it is)."""
    if frame != "world":
        return f"wind: frame_id must be 'world', got {frame!r}"
    v, r = _finite3("wind (vector)", v_W)
    r = r or _stamp_reason(t_s, limits) or gusts.validate_perturbation(gusts.SteadyWind(tuple(v)), limits)
    return _prefixed("wind", r)


def wrench_reason(t_s, force_B, torque_B, frame: str = "body",
                  limits: gusts.PerturbationLimits = gusts.PerturbationLimits()) -> str | None:
    """Why an external-wrench sample is not acceptable (None if it is)."""
    if frame != "body":
        return f"wrench: frame_id must be 'body', got {frame!r}"
    f, r_f = _finite3("force", force_B)
    m, r_m = _finite3("torque", torque_B)
    r = r_f or r_m or _stamp_reason(t_s, limits)
    r = r or gusts.validate_perturbation(gusts.WrenchPulse(float(t_s), 1.0, tuple(f), tuple(m)), limits)
    return _prefixed("wrench", r)


def wing_wrenches_B(morph, x, F_aero_W, M_aero_W) -> np.ndarray:
    """Each wing's aerodynamic force (N) and moment about the body CoM (N m), body frame: (n, 2, 6).

    ``F_aero_W``, ``M_aero_W`` (n, 2, 3): the wing's force and moment about its hinge in its own frame (the
    integrator's per-wing loads, added-mass terms included); with ``R_BW = R_BS R_SW(side, angles)`` (eq.
    2.4-2.11) and the hinge ``h_B``: ``F_B = R_BW F_W``, ``M_B = h_B x F_B + R_BW M_W`` (the terms the dynamics
    sums into ``aero_wrench_B``, eq. 2.37-2.46). Compiled (:func:`_wing_wrenches_kernel`); the bits of the numpy
    formulation it replaced (``tests/core/test_bee_view.py``)."""
    x = np.asarray(x, float).reshape(-1, x.shape[-1])
    out = np.empty((x.shape[0], 2, 6))
    _wing_wrenches_kernel(morph.R_BS, np.asarray(morph.hinge_left_B_m, float), np.ascontiguousarray(x[:, SL.angles]),
                          np.ascontiguousarray(F_aero_W, float), np.ascontiguousarray(M_aero_W, float), np.empty((2, 3, 3)),
                          out)
    return out


@fast_njit
def _wing_wrenches_kernel(R_BS, hinge_left_B, angles, F_W, M_W, work, out):
    """:func:`wing_wrenches_B` into ``out`` (n, 2, 6) (``work`` (2, 3, 3): scratch, the kernel allocates nothing):
    ``angles`` (n, 6) the hinge angles (left phi, theta, eta, then right), ``R_SW`` as the
    dynamics kernel evaluates it (:func:`flap_ros.core.cdam_fast.wing_trig`, ``_R_SW_trig``: the bits of
    :func:`flap_ros.core.frames.R_SW`), the products in numpy's order, from +0.0 as numpy accumulates
    (``R_BS @ R_SW``: the fused multiply-adds of OpenBLAS's 3 x 3 kernel; ``einsum("nij,nj->ni")``: terms 0 + 2,
    then 1): the same bits, signed zeros included."""
    R, Q = work[0], work[1]
    for k in range(2):
        s = 1.0 if k == 0 else -1.0
        hx, hy, hz = hinge_left_B[0], hinge_left_B[1] * s, hinge_left_B[2]
        for i in range(angles.shape[0]):
            ca, sa, cb, sb, ceta, seta = wing_trig(s, angles[i, 3 * k], angles[i, 3 * k + 1], angles[i, 3 * k + 2])
            _R_SW_trig(s, ca, sa, cb, sb, ceta, seta, R)
            for r in range(3):
                for c in range(3):
                    Q[r, c] = fma(R_BS[r, 2], R[2, c], fma(R_BS[r, 1], R[1, c], fma(R_BS[r, 0], R[0, c], 0.0)))
            f0 = (Q[0, 0] * F_W[i, k, 0] + Q[0, 2] * F_W[i, k, 2]) + Q[0, 1] * F_W[i, k, 1] + 0.0
            f1 = (Q[1, 0] * F_W[i, k, 0] + Q[1, 2] * F_W[i, k, 2]) + Q[1, 1] * F_W[i, k, 1] + 0.0
            f2 = (Q[2, 0] * F_W[i, k, 0] + Q[2, 2] * F_W[i, k, 2]) + Q[2, 1] * F_W[i, k, 1] + 0.0
            m0 = (Q[0, 0] * M_W[i, k, 0] + Q[0, 2] * M_W[i, k, 2]) + Q[0, 1] * M_W[i, k, 1] + 0.0
            m1 = (Q[1, 0] * M_W[i, k, 0] + Q[1, 2] * M_W[i, k, 2]) + Q[1, 1] * M_W[i, k, 1] + 0.0
            m2 = (Q[2, 0] * M_W[i, k, 0] + Q[2, 2] * M_W[i, k, 2]) + Q[2, 1] * M_W[i, k, 1] + 0.0
            out[i, k, 0] = f0
            out[i, k, 1] = f1
            out[i, k, 2] = f2
            out[i, k, 3] = (hy * f2 - hz * f1) + m0
            out[i, k, 4] = (hz * f0 - hx * f2) + m1
            out[i, k, 5] = (hx * f1 - hy * f0) + m2


def initial_hover_state(params: DynamicsParams, insect) -> np.ndarray:
    """Hover attitude of the insect config (``hover_kinematics.body_pitch_deg``), at rest, at the origin."""
    return initial_state(params, body_pitch_rad=math.radians(insect.hover_kinematics.body_pitch_deg))


class PhysicsStepper:
    """Stroke-by-stroke integration with perturbations (module docstring).

    Parameters
    ----------
    params : DynamicsParams
        Its ``wind`` and ``external_wrench_B`` are replaced by the stepper's held signals.
    x0 : array_like (25,)
        Initial state at t = 0.
    samples_per_stroke : int
        Decimated samples per stroke (must divide ``params.steps_per_stroke``).
    max_position_deviation_m : float
        ``|p - p(0)|`` above this is a divergence (m).
    max_attitude_deviation_rad : float
        Rotation angle of ``q(0)^-1 q`` above this is a divergence (rad).
    limits : PerturbationLimits
    wing_wrenches : bool
        Compute each wing's body-frame wrench of the kept samples (``StrokeResult.wing_wrench_B``; the physics
        node publishes them); False leaves it None (the in-process loop, which has no consumer for it).
    """

    def __init__(self, params: DynamicsParams, x0, samples_per_stroke: int = 10,
                 max_position_deviation_m: float = 1.0, max_attitude_deviation_rad: float = 2.0,
                 limits: gusts.PerturbationLimits = gusts.PerturbationLimits(), wing_wrenches: bool = True):
        from flap_ros.core.dynamics_fast import DIAG_LAYOUT, FastDynamics

        S = params.steps_per_stroke
        N = int(samples_per_stroke)
        if N < 1 or S % N:
            raise ValueError(f"samples_per_stroke ({samples_per_stroke}) must divide steps_per_stroke ({S})")
        for name, v in (("max_position_deviation_m", max_position_deviation_m),
                        ("max_attitude_deviation_rad", max_attitude_deviation_rad)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {v!r}")
        self.wind = HeldSignal(3)
        self.wrench = HeldSignal(6)
        self.params = params.replace(wind=self.wind, external_wrench_B=self.wrench)
        self.fd = FastDynamics(self.params)
        self._diag = DIAG_LAYOUT
        self.period_s = self.params.period_s
        self.step_s = self.params.step_s
        self.steps_per_stroke = S
        self.samples_per_stroke = N
        self.limits = limits
        self.wing_wrenches = bool(wing_wrenches)
        self.max_position_deviation_m = float(max_position_deviation_m)
        self.max_attitude_deviation_rad = float(max_attitude_deviation_rad)
        self.x = np.array(x0, float).reshape(-1).copy()
        self.x0 = self.x.copy()
        self.stroke = 0
        self.u_prev = np.zeros(N_COMMAND)
        self._amplitude_rad = hover_amplitude(self.params)
        self._clipped = LastValue(operator.eq)      # the command's bytes -> the command clipped
        self._kicks: list[tuple[float, np.ndarray, np.ndarray, str]] = []

    @classmethod
    def from_insect(cls, insect=None, **kwargs) -> "PhysicsStepper":
        """Shipped (or given) insect config: CDAM aerodynamics, trimmed hover, its hover attitude."""
        from flap_ros.core.params import load_insect
        if insect is None or not hasattr(insect, "morphology"):
            insect = load_insect(insect)
        par = params_from_insect(insect)          # its wind and wrench: the stepper's held signals
        return cls(par, initial_hover_state(par, insect), **kwargs)

    def initial_loads(self) -> tuple[np.ndarray, np.ndarray]:
        """Hinge torques (N m) and aerodynamic wrench (body frame, N and N m) at t = 0: one evaluation of
        the compiled dynamics (which compiles or loads its kernels)."""
        from flap_ros.core.dynamics_fast import DIAG_LAYOUT

        _, d = self.fd.evaluate(0.0, self.x, np.zeros(N_COMMAND))
        return d[DIAG_LAYOUT["tau"]].copy(), d[DIAG_LAYOUT["aero_wrench_B"]].copy()

    def initial_wing_wrench_B(self) -> np.ndarray:
        """Each wing's aerodynamic wrench about the CoM at t = 0, body frame (2, 6) (:func:`wing_wrenches_B`)."""
        from flap_ros.core.dynamics_fast import DIAG_LAYOUT

        _, d = self.fd.evaluate(0.0, self.x, np.zeros(N_COMMAND))
        F = d[DIAG_LAYOUT["F_aero_W"]].reshape(1, 2, 3)
        M = d[DIAG_LAYOUT["M_aero_W"]].reshape(1, 2, 3)
        return wing_wrenches_B(self.params.morphology, self.x[None, :], F, M)[0]

    def warm_up(self) -> None:
        """Run the compiled integrator once on two steps (result unused, the state untouched), so that the
        first stroke of a run does not pay for compilation."""
        self.fd.integrate(self.x.copy(), 0.0, 2, [np.zeros(N_COMMAND), np.zeros(N_COMMAND)])

    # ------------------------------------------------------------------ inputs
    @property
    def t_s(self) -> float:
        """Sim time of the current state (start of the next stroke), s."""
        return stroke_start_s(self.stroke, self.period_s) if self.stroke else 0.0

    def add_kick(self, t_s: float, delta_v, delta_w, frame: str) -> tuple[str | None, bool]:
        """Queue a kick; returns ``(reason or None, late)`` (late: stamped before the current time,
        applied at the start of the next stroke)."""
        r = kick_reason(t_s, delta_v, delta_w, frame, self.limits)
        if r:
            return r, False
        late = float(t_s) < self.t_s - _STEP_SNAP * self.step_s
        self._kicks.append((max(float(t_s), self.t_s), np.array(delta_v, float), np.array(delta_w, float), frame))
        self._kicks.sort(key=lambda k: k[0])
        return None, late

    def set_wind(self, t_s: float, v_W) -> tuple[str | None, bool]:
        """Hold the wind ``v_W`` (world, m/s) from ``t_s`` on; returns ``(reason or None, late)``."""
        r = wind_reason(t_s, v_W, "world", self.limits)
        if r:
            return r, False
        late = float(t_s) < self.t_s
        self.wind.add(max(float(t_s), self.t_s), v_W)
        return None, late

    def set_wrench(self, t_s: float, force_B, torque_B) -> tuple[str | None, bool]:
        """Hold the external wrench from ``t_s`` on; returns ``(reason or None, late)``."""
        r = wrench_reason(t_s, force_B, torque_B, "body", self.limits)
        if r:
            return r, False
        late = float(t_s) < self.t_s
        self.wrench.add(max(float(t_s), self.t_s), np.concatenate([np.asarray(force_B, float),
                                                                   np.asarray(torque_B, float)]))
        return None, late

    # ------------------------------------------------------------------ integration
    def _apply_kick(self, x: np.ndarray, t: float, req_t: float, dv, dw, frame: str) -> AppliedKick:
        q = x[SL.q]
        v0, w0 = x[SL.v].copy(), x[SL.w].copy()
        v, w = v0, w0
        if np.any(dv):
            v, w = gusts.apply_kick(gusts.VelocityKick(t, tuple(dv), frame), v, w, q)
        if np.any(dw):
            dw_B = frames.quat_to_R(q).T @ dw if frame == "world" else np.asarray(dw, float)
            v, w = gusts.apply_kick(gusts.AngularVelocityKick(t, tuple(dw_B)), v, w, q)
        x[SL.v], x[SL.w] = v, w
        return AppliedKick(t, v - v0, w - w0, req_t)

    def _check(self, t: np.ndarray, x: np.ndarray) -> tuple[int, str, float, str] | None:
        # compiled screen (the rotation angle 2 atan2(|v|, |w|) of q0^-1 q and |p - p0|, with a margin above
        # round-off), then the exact per-sample check from the first sample that may be out of bounds
        k0 = _first_maybe_out(x, self.x0, self.max_position_deviation_m,
                              self.max_attitude_deviation_rad * (1.0 - 1e-6))
        if k0 < 0:
            return None
        q0c = quat_conj(self.x0[SL.q])
        dp = np.linalg.norm(x[k0:, SL.p] - self.x0[SL.p], axis=1)
        for k in range(k0, x.shape[0]):
            if dp[k - k0] > self.max_position_deviation_m:
                return k, "|p_WB_W - p_WB_W(0)|", float(dp[k - k0]), f"position deviation above {self.max_position_deviation_m:g} m"
            ang = float(np.linalg.norm(quat_log(quat_mul(q0c, x[k, SL.q]))))
            if ang > self.max_attitude_deviation_rad:
                return k, "attitude deviation angle", ang, f"attitude deviation above {self.max_attitude_deviation_rad:g} rad"
        return None

    def integrate_stroke(self, command) -> StrokeResult:
        """Integrate stroke ``self.stroke`` with ``command`` (5,) (blended in from the previous one).

        Raises
        ------
        Divergence
            With the samples up to the last valid one; the stepper is then unusable.
        ValueError
            On a non-finite command.
        """
        u = np.array(command, float).reshape(-1)
        if u.shape != (N_COMMAND,) or not np.all(np.isfinite(u)):
            raise ValueError(f"command must be {N_COMMAND} finite numbers, got {command!r}")
        n, S, h = self.stroke, self.steps_per_stroke, self.step_s
        t_n = stroke_start_s(n, self.period_s) if n else 0.0
        # kicks of this stroke, by step boundary index j in [0, S)
        due: dict[int, list] = {}
        rest = []
        for k in self._kicks:
            j = max(0, math.ceil((k[0] - t_n) / h - _STEP_SNAP))
            if j < S:
                due.setdefault(j, []).append(k)
            else:
                rest.append(k)
        self._kicks = rest
        # the command table of integrator.prepare_commands for [u, u] after u_prev, each clipped once
        u_before = self._clip(self.u_prev)          # (the previous stroke's command: kept from its clip)
        u_applied = self._clip(u)
        table = np.stack([u_before, u_applied, u_applied])
        applied: list[AppliedKick] = []
        if not due:                                 # no kick: the kernel's own arrays are the stroke's
            res = self._stroke_without_kicks(n, t_n, table, u)
        else:
            res = self._stroke_with_kicks(n, t_n, table, u, sorted(set([0, S] + list(due))), due, applied)
        bad = self._check(res.t_s, res.x)
        if bad is not None:
            k, qty, val, why = bad
            cut = res._replace(t_s=res.t_s[:k], x=res.x[:k], tau_N_m=res.tau_N_m[:k],
                               aero_wrench_B=res.aero_wrench_B[:k], wing_wrench_B=None if res.wing_wrench_B is None else res.wing_wrench_B[:k],
                               wing_loads_W=res.wing_loads_W[:k]) if k else None
            raise Divergence(float(res.t_s[k]), qty, val, why, cut)
        t_next = float(res.t_s[-1])                 # the boundary (n + 1) T
        res = res._replace(wind_changes=self.wind.changes(t_n if n else -math.inf, t_next),
                           wrench_changes=self.wrench.changes(t_n if n else -math.inf, t_next))
        self.wind.prune(t_next)
        self.wrench.prune(t_next)
        self.x = res.x[-1].copy()
        self.u_prev = u
        self.stroke = n + 1
        return res

    @staticmethod
    def _powers(p_aero, p_act) -> tuple[np.ndarray, float]:
        """Stroke-mean aerodynamic power per wing and positive actuator power, trapezoid over the S steps of the
        (S + 1) samples ``p_aero``, ``p_act`` (W)."""
        S = p_aero.shape[0] - 1         # (np.add.reduce(a) / S is what ndarray.mean computes, without its wrapper)
        pa = 0.5 * (np.add.reduce(p_aero[1:] + p_aero[:-1], axis=0) / S)
        pp_inst = np.add.reduce(np.maximum(p_act, 0.0), axis=1)
        return pa, float(0.5 * (np.add.reduce(pp_inst[1:] + pp_inst[:-1]) / S))

    def _stroke_without_kicks(self, n: int, t_n: float, table, u) -> StrokeResult:
        """A stroke in one kernel call: its samples taken from the kernel's arrays by index."""
        S, every = self.steps_per_stroke, self.steps_per_stroke // self.samples_per_stroke
        try:
            Ts, Xs, Ds = self.fd.integrate_raw(self.x.copy(), t_n, S, stroke_index(t_n, self.period_s), table)
        except IntegrationError as exc:
            raise self._divergence(exc, n, t_n, u, 0, [], []) from None
        d = self._diag
        idx = np.arange(every, S + 1, every)
        t_rows = Ts[idx]
        t_rows[-1] = stroke_start_s(n + 1, self.period_s)
        x_rows = Xs[idx]
        Dk = Ds[idx]
        # total (6), then each wing's force and moment in its own frame (2 x 3, 2 x 3), as _fill lays them out
        aero_all = np.concatenate((Dk[:, d["aero_wrench_B"]], Dk[:, d["F_aero_W"]], Dk[:, d["M_aero_W"]]), axis=1)
        pa, pp = self._powers(Ds[:, d["p_aero"]], Ds[:, d["p_actuator"]])
        wing = _wing_wrenches_of_loads(self.params.morphology, x_rows, aero_all[:, 6:18]) if self.wing_wrenches else None
        return StrokeResult(n, t_rows, x_rows, np.ascontiguousarray(Dk[:, d["tau"]]), aero_all[:, :6], pa, pp,
                            u.copy(), [], [], [], wing, aero_all[:, 6:18])

    def _stroke_with_kicks(self, n: int, t_n: float, table, u, bounds, due, applied) -> StrokeResult:
        """A stroke integrated in segments between the step boundaries ``bounds`` at which kicks (``due``) apply."""
        S, h = self.steps_per_stroke, self.step_s
        T_all = np.empty(S + 1)
        X_all = np.empty((S + 1, self.x.size))
        tau = np.empty((S + 1, 6))
        aero = np.empty((S + 1, 18))     # total (6), then each wing's force and moment in its own frame (2 x 3, 2 x 3)
        p_aero = np.empty((S + 1, 2))
        p_act = np.empty((S + 1, 2))
        x = self.x.copy()
        jumps: list[tuple] = []          # (step index, pre-kick row) of every step with a kick
        for a, b in zip(bounds[:-1], bounds[1:]):
            t_a = t_n if a == 0 else t_n + a * h
            if due.get(a):
                pre = None if a == 0 else (T_all[a], X_all[a].copy(), tau[a].copy(), aero[a].copy())
                jumps.append((a, pre))
            for kk in due.get(a, []):
                applied.append(self._apply_kick(x, t_a, kk[0], kk[1], kk[2], kk[3]))
            try:
                Ts, Xs, Ds = self.fd.integrate_raw(x, t_a, b - a, stroke_index(t_a, self.period_s), table)
            except IntegrationError as exc:
                raise self._divergence(exc, n, t_n, u, a, applied, jumps,
                                       (T_all, X_all, tau, aero, p_aero, p_act)) from None
            self._fill(T_all, X_all, tau, aero, p_aero, p_act, a, Ts, Xs, Ds, b - a + 1)
            x = Xs[-1].copy()
        T_all[S] = stroke_start_s(n + 1, self.period_s)
        pa, pp = self._powers(p_aero, p_act)
        return self._result(n, T_all, X_all, tau, aero, pa, pp, u, applied, t_n, jumps=jumps)

    def _divergence(self, exc, n, t_n, u, a, applied, jumps, arrays=None) -> "Divergence":
        """The :class:`Divergence` of an integrator error in the segment from step ``a``, with the valid samples
        of the stroke so far (``arrays``: the stroke's arrays filled up to step ``a``; None for a stroke
        integrated in one segment)."""
        S = self.steps_per_stroke
        Ts, Xs, Ds = exc.raw
        m = Ts.size
        partial = None
        if m:
            if arrays is None:
                arrays = (np.empty(S + 1), np.empty((S + 1, self.x.size)), np.empty((S + 1, 6)),
                          np.empty((S + 1, 18)), np.empty((S + 1, 2)), np.empty((S + 1, 2)))
            T_all, X_all, tau, aero, p_aero, p_act = arrays
            self._fill(T_all, X_all, tau, aero, p_aero, p_act, a, Ts, Xs, Ds, m)
            partial = self._result(n, T_all[: a + m], X_all[: a + m], tau[: a + m], aero[: a + m],
                                   None, None, u, applied, t_n, decimate_upto=a + m - 1, jumps=jumps)
        return Divergence(exc.t, exc.quantity, exc.value, exc.reason, partial)

    def _fill(self, T_all, X_all, tau, aero, p_aero, p_act, a, Ts, Xs, Ds, m):
        """Rows ``a .. a + m`` of the stroke's arrays from the kernel's (``FastDynamics.integrate_raw``)."""
        sl = slice(a, a + m)
        T_all[sl] = Ts[:m]
        X_all[sl] = Xs[:m]
        tau[sl] = Ds[:m, self._diag["tau"]]
        aero[sl, :6] = Ds[:m, self._diag["aero_wrench_B"]]
        # each wing's load in its own frame; turned into body-frame wrenches for the kept samples only (_result)
        aero[sl, 6:12] = Ds[:m, self._diag["F_aero_W"]]
        aero[sl, 12:18] = Ds[:m, self._diag["M_aero_W"]]
        p_aero[sl] = Ds[:m, self._diag["p_aero"]]
        p_act[sl] = Ds[:m, self._diag["p_actuator"]]

    def _clip(self, u: np.ndarray) -> np.ndarray:
        """The command as the wings apply it (commands.apply_limits); the last one clipped is kept, since a
        stroke's command is the next stroke's previous one."""
        u = np.asarray(u, dtype=float).reshape(-1)
        return self._clipped.get(u.tobytes(), lambda _key: apply_limits(u, self._amplitude_rad, self.params.limits)[0])

    def _result(self, n, T_all, X_all, tau, aero, pa, pp, u, applied, t_n, decimate_upto=None,
                jumps=()) -> StrokeResult:
        """The decimated samples, plus the two one-sided states of every velocity kick.

        A kick makes the velocity jump at a step time ``t_k``. Besides the regular samples, the
        result carries the state just before (stamp ``t_k``; for a kick at the stroke start that
        sample is the previous stroke's last one) and just after it (stamp ``t_k`` + 1 ns), so a
        consumer interpolating or integrating the samples (the haltere's attitude integral) sees the
        jump where it happened instead of a ramp over a whole sample interval (an integration error
        of ``dw dt / 2`` that the attitude estimate would keep for good).
        """
        S, N = self.steps_per_stroke, self.samples_per_stroke
        every = S // N
        last = S if decimate_upto is None else decimate_upto
        idx = np.arange(every, last + 1, every)
        if not any(a <= last for a, _ in jumps):         # no kick in this stroke: the regular samples
            t_rows, x_rows, tau_rows, aero_all = T_all[idx], X_all[idx], tau[idx], aero[idx]
        else:
            rows = {int(i): (float(T_all[i]), X_all[i], tau[i], aero[i]) for i in idx}
            extra = []
            for a, pre in jumps:
                if a > last:
                    continue
                if pre is not None:
                    rows[int(a)] = (float(pre[0]), pre[1], pre[2], pre[3])
                extra.append((float(T_all[a]) + _JUMP_S, X_all[a], tau[a], aero[a]))
            out = sorted(list(rows.values()) + extra, key=lambda r: r[0])
            col = lambda k, width: np.array([r[k] for r in out], float).reshape(-1, width)     # noqa: E731
            t_rows, x_rows, tau_rows, aero_all = col(0, 1)[:, 0], col(1, X_all.shape[1]), col(2, 6), col(3, 18)
        wing = _wing_wrenches_of_loads(self.params.morphology, x_rows, aero_all[:, 6:18]) if self.wing_wrenches else None
        return StrokeResult(n, t_rows, x_rows, tau_rows, aero_all[:, :6],
                            pa if pa is not None else np.full(2, np.nan),
                            pp if pp is not None else float("nan"), u.copy(), applied, [], [], wing,
                            aero_all[:, 6:18])
