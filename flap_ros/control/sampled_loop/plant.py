"""The hovering insect as a linear per-stroke plant: the cycle-averaged linearisation (:class:`LinearHover`) and
the per-stroke map identified from the nonlinear simulation (:class:`StrokeMap`), with the exact zero-order hold.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import scipy.linalg

from flap_ros.core import frames as F
from flap_ros.core.dynamics import SL


STATES = ("x", "y", "z", "theta_x", "theta_y", "theta_z", "v_x", "v_y", "v_z", "w_x", "w_y", "w_z")
DOFS = ("x", "y", "z", "roll", "pitch", "yaw")
FAST_DOFS = ("z", "roll", "pitch", "yaw")
#: what the gains of :class:`SampledLoop` act on: the reading (the nodes' loop), the mean state of
#: the stroke before (the thesis' eq. 5.27 timing), the predicted present state (delay compensated)
FEEDBACKS = ("reading", "stroke_mean", "predicted")
SLOW_DOFS = ("x", "y")

#: the thesis' small perturbations (section 5.3.2): 0.03 m/s along W x, y, z; 5 rad/s about B x, y, z.
#: name -> (state index of the kicked velocity or rate, SI magnitude)
KICKS = {"kick_vx": (6, 0.03), "kick_vy": (7, 0.03), "kick_vz": (8, 0.03),
         "kick_wx": (9, 5.0), "kick_wy": (10, 5.0), "kick_wz": (11, 5.0)}


# ------------------------------------------------------------------------------------------------
# linear model


def zoh(A, B, t: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order hold of ``s' = A s + B u`` over ``t``: ``(Phi, Gam)`` with ``s(t) = Phi s(0) +
    Gam u`` for ``u`` held (``A`` (n, n), ``B`` (n, m); the exponential of the augmented matrix)."""
    A, B = np.asarray(A, float), np.asarray(B, float)
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A * t, B * t
    E = scipy.linalg.expm(M)
    return E[:n, :n], E[:n, n:]


@dataclasses.dataclass(frozen=True)
class LinearHover:
    """Continuous linear model ``s' = A s + B u`` of the cycle-averaged hover (module docstring).

    Attributes
    ----------
    A : (12, 12), B : (12, 5)
        Nondimensional (time ``c_m/U_ref``), states :data:`STATES`, inputs of flap_ros.core.commands.
    t_stroke : float
        Stroke period in ``c_m/U_ref``.
    length_m, velocity_m_s : float
        ``c_m`` and ``U_ref``.
    R_WB0 : (3, 3)
        Hover attitude.
    rel_change : float
        Relative change of the Jacobians when the steps are halved (finite-difference check).
    """

    A: np.ndarray
    B: np.ndarray
    t_stroke: float
    length_m: float
    velocity_m_s: float
    R_WB0: np.ndarray
    rel_change: float

    @property
    def time_s(self) -> float:
        return self.length_m / self.velocity_m_s

    def kick_state(self, name: str, magnitude_si: float | None = None) -> np.ndarray:
        """Nondimensional state increment of a kick of :data:`KICKS` (magnitude in m/s or rad/s)."""
        if name not in KICKS:
            raise ValueError(f"unknown kick {name!r}; expected one of {sorted(KICKS)}")
        i, mag = KICKS[name]
        mag = mag if magnitude_si is None else float(magnitude_si)
        s = np.zeros(len(STATES))
        s[i] = mag / self.velocity_m_s if i < 9 else mag * self.time_s
        return s

    def euler_jacobian(self) -> np.ndarray:
        """d(roll, pitch, yaw)/d theta_B (REP-103 ZYX angles of ``R_WB0 exp([theta]x)``), (3, 3)."""
        h = 1e-6
        J = np.zeros((3, 3))
        for j in range(3):
            e = np.zeros(3)
            e[j] = h
            p = F.quat_to_euler_rpy(F.R_to_quat(self.R_WB0 @ scipy.linalg.expm(F.skew(e))))
            m = F.quat_to_euler_rpy(F.R_to_quat(self.R_WB0 @ scipy.linalg.expm(F.skew(-e))))
            J[:, j] = (p - m) / (2 * h)
        return J


def linear_hover_model(averager=None, h_state: float = 2e-3, h_input: float = 4e-3) -> LinearHover:
    """Jacobians of the cycle-mean accelerations at the trimmed hover (central differences).

    Parameters
    ----------
    averager : flap_ros.flight.cycle.CycleAverager, optional
        Default: the shipped insect, 256 samples per wingbeat.
    h_state, h_input : float
        Steps in nondimensional velocity/rate/angle and in rad of wing command; the Jacobians are
        also computed with half the steps and their relative change is reported.
    """
    from flap_ros.flight.cycle import CycleAverager
    from flap_ros.flight.linearize import HoverLinearizer, step_study
    from flap_ros.control.modal_design import stroke_time

    averager = averager or CycleAverager.from_insect(n_samples=256)
    lin = HoverLinearizer(averager)
    U, c = lin.U, lin.c_m
    R0 = F.R_WB_pitch(lin.chi0)

    def acc(d, u=None):
        """Nondimensional (a_W, alpha_B) for d = (theta_B, v_W+, w_B+) and the command u."""
        return np.concatenate(lin.accelerations(v_W=d[3:6] * U, w_B=d[6:9] * U / c, u=u, theta_B=d[0:3]))

    _, (_, Js2), (rs,) = step_study(acc, 9, h_state, halvings=1)
    _, (_, Ju2), (ru,) = step_study(lambda e: acc(np.zeros(9), e), 5, h_input, halvings=1)
    rel = max(rs, ru)
    A = np.zeros((12, 12))
    A[0:3, 6:9] = np.eye(3)          # x' = v_W
    A[3:6, 9:12] = np.eye(3)         # theta_B' = w_B (first order)
    A[6:12, 3:12] = Js2              # accelerations by attitude, velocity, rate
    B = np.zeros((12, 5))
    B[6:12, :] = Ju2
    hover = averager.insect.hover()
    m = averager.insect.morphology
    T = stroke_time(hover.frequency_hz, m.mean_chord_m, m.reference_velocity_m_s)
    return LinearHover(A=A, B=B, t_stroke=T, length_m=c, velocity_m_s=U, R_WB0=R0, rel_change=rel)


@dataclasses.dataclass(frozen=True)
class StrokeMap:
    """Per-stroke linear map of the *nonlinear* simulation at the controlled hover (identified).

    ``s_{n+1} = Ad s_n + B0 u_n + B1 u_{n-1}`` (the physics blends each stroke's command in from the
    previous one over the first 0.1 T) and, at the samples within the stroke,
    ``s(n T + j T / m) = Phi_j s_n + G0_j u_n + G1_j u_{n-1}``: ``sub[j] = (Phi_j, G0_j, G1_j)``,
    ``j = 0..m``. States and units as :class:`LinearHover` (nondimensional), inputs in rad.

    Attributes
    ----------
    sub : list of (Phi, G0, G1)
    t_stroke, length_m, velocity_m_s : float
    R_WB0 : (3, 3)
        Attitude at the linearisation point.
    reference_stroke : int
        Stroke of the controlled hover run the map is taken at.
    rel_change : float
        Relative change of the map when the finite-difference steps are halved.
    x_ref : (25,) or None
        The state the map is taken at (the linearisation point, SI, :mod:`flap_ros.core.dynamics` layout).
    u_ref, u_prev_ref : (5,) or None
        The command of that stroke and of the one before (rad).
    """

    sub: list
    t_stroke: float
    length_m: float
    velocity_m_s: float
    R_WB0: np.ndarray
    reference_stroke: int
    rel_change: float
    x_ref: np.ndarray | None = None
    u_ref: np.ndarray | None = None
    u_prev_ref: np.ndarray | None = None

    time_s = LinearHover.time_s
    kick_state = LinearHover.kick_state
    euler_jacobian = LinearHover.euler_jacobian


def identified_stroke_map(insect=None, reference_stroke: int = 60, samples_per_stroke: int = 10,
                          h_state: float = 1e-4, h_input: float = 1e-3, gains=None) -> StrokeMap:
    """Central-difference per-stroke map of the nodes' physics (:class:`StrokeMap`).

    The linearisation point is the state at the start of stroke ``reference_stroke`` of the
    controlled ``hover`` scenario (:func:`flap_ros.core.closed_loop.run_closed_loop` with ``gains``,
    default the shipped ones) and its last command; each of the 12 states (nondimensional step
    ``h_state``) and each command of this and of the previous stroke (``h_input`` rad) is perturbed
    both ways and one stroke integrated by :class:`flap_ros.core.physics_stepper.PhysicsStepper`,
    the same integrator the physics node runs (wing inertia, the within-stroke forces, the command
    blending: everything the cycle-averaged :func:`linear_hover_model` leaves out). The steps are
    halved once to report the finite-difference change.
    """
    from flap_ros.core import frames as Fr
    from flap_ros.core.closed_loop import run_closed_loop
    from flap_ros.core.params import load_insect
    from flap_ros.core.physics_stepper import PhysicsStepper
    from flap_ros.core.sensor import quat_conj, quat_exp, quat_log, quat_mul

    if insect is None or not hasattr(insect, "morphology"):
        insect = load_insect(insect)
    if int(reference_stroke) < 1:
        raise ValueError(f"reference_stroke must be >= 1, got {reference_stroke!r}")
    ref = run_closed_loop("hover", strokes=int(reference_stroke), insect=insect, gains=gains,
                          samples_per_stroke=samples_per_stroke)
    if ref.divergence is not None:
        raise ValueError(f"the controlled hover diverged before stroke {reference_stroke}: {ref.divergence}")
    x_ref = ref.x[-1].copy()
    u_ref = ref.commands[-1].copy()
    u_prev_ref = ref.commands[-2].copy() if len(ref.commands) > 1 else np.zeros(5)
    m = insect.morphology
    L, U = float(m.mean_chord_m), float(m.reference_velocity_m_s)
    Tu = L / U
    q0 = x_ref[SL.q]
    R0 = Fr.quat_to_R(q0)

    def full(ds):
        x = x_ref.copy()
        x[SL.p] += ds[0:3] * L
        q = quat_mul(q0, quat_exp(ds[3:6]))
        x[SL.q] = q
        vW = R0 @ x_ref[SL.v] + ds[6:9] * U
        x[SL.v] = Fr.quat_to_R(q).T @ vW
        x[SL.w] = x_ref[SL.w] + ds[9:12] / Tu
        return x

    def reduced(xs, xb):
        out = np.zeros(12)
        out[0:3] = (xs[0:3] - xb[0:3]) / L
        out[3:6] = quat_log(quat_mul(quat_conj(xb[SL.q]), xs[SL.q]))
        out[6:9] = (Fr.quat_to_R(xs[SL.q]) @ xs[SL.v] - Fr.quat_to_R(xb[SL.q]) @ xb[SL.v]) / U
        out[9:12] = (xs[SL.w] - xb[SL.w]) * Tu
        return out

    def one_stroke(x0, u, u_prev):
        st = PhysicsStepper.from_insect(insect, samples_per_stroke=samples_per_stroke,
                                        max_attitude_deviation_rad=3.0)
        st.x = np.array(x0, float)
        st.stroke = int(reference_stroke)
        st.u_prev = np.array(u_prev, float)
        res = st.integrate_stroke(u)
        return np.vstack([x0[None, :], res.x])          # samples j = 0..m

    base = one_stroke(x_ref, u_ref, u_prev_ref)

    def columns(hs, hi):
        msub = base.shape[0]
        Phi = np.zeros((msub, 12, 12))
        G0 = np.zeros((msub, 12, 5))
        G1 = np.zeros((msub, 12, 5))
        for j in range(12):
            e = np.zeros(12)
            e[j] = hs
            p, mm = one_stroke(full(e), u_ref, u_prev_ref), one_stroke(full(-e), u_ref, u_prev_ref)
            for k in range(msub):
                Phi[k, :, j] = (reduced(p[k], base[k]) - reduced(mm[k], base[k])) / (2 * hs)
        for j in range(5):
            e = np.zeros(5)
            e[j] = hi
            for G, args in ((G0, lambda d: (u_ref + d, u_prev_ref)), (G1, lambda d: (u_ref, u_prev_ref + d))):
                p, mm = one_stroke(x_ref, *args(e)), one_stroke(x_ref, *args(-e))
                for k in range(msub):
                    G[k, :, j] = (reduced(p[k], base[k]) - reduced(mm[k], base[k])) / (2 * hi)
        return Phi, G0, G1

    Phi, G0, G1 = columns(h_state, h_input)
    Phi2, G02, G12 = columns(h_state / 2, h_input / 2)
    rel = max(float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))
              for a, b in ((Phi[-1], Phi2[-1]), (G0[-1], G02[-1])))
    sub = [(Phi2[k], G02[k], G12[k]) for k in range(Phi.shape[0])]
    hover = insect.hover()
    T = 1.0 / hover.frequency_hz / Tu
    return StrokeMap(sub=sub, t_stroke=T, length_m=L, velocity_m_s=U, R_WB0=R0,
                     reference_stroke=int(reference_stroke), rel_change=rel, x_ref=x_ref, u_ref=u_ref,
                     u_prev_ref=u_prev_ref)
