r"""The closed loop as the nodes run it, linearised: per-stroke commands, delayed readings, both PD loops.

Why this exists
---------------
The thesis designs its gains for the time-continuous loop ``p(t) = -k [xi(t - T) + tau xi'(t - T)]``
(eq. 5.13, 5.27) and notes that the real controller is time-discrete (section 5.2.2, 5.3.3). The
flap_ros loop is discrete by construction (``flap_ros.core.closed_loop``): at ``n T`` the haltere
reading carries the state of ``(n - 1) T`` (one-stroke sensor delay), the controller turns it into
the command of stroke ``n``, and that command is held over ``[n T, (n + 1) T)``. The command thus
acts on average 1.5 strokes after the state it came from, not 1. On the linearised hover, gains
designed for the continuous 1-stroke delay (``flap-ros design pd --loop continuous``) restore a rate
kick of the decoupled modes in 23-42 strokes in this sampled loop instead of the 8-10 they were
designed for, which is what the recorded bags show (issue 5). This module models the sampled loop
exactly (for the linearised cycle-averaged dynamics) and designs the gains for it.

Model (nondimensional: length ``c_m``, velocity ``U_ref``, time ``c_m/U_ref``; thesis eq. 5.1-5.3 /
5.17 with the cycle-averaged CDAM, wing inertia neglected, as :mod:`flap_ros.analysis.linearize`)
----------------------------------------------------------------------------------------------------
State ``s = (x, y, z, theta_x, theta_y, theta_z, v_x, v_y, v_z, w_x, w_y, w_z)``
(:data:`STATES`): CoM position and velocity in the world frame W (x forward, y left, z up),
attitude deviation ``theta_B`` as a body-axis rotation vector from the trimmed hover
(``R_WB = R_WB0 exp([theta_B]x)``, B: x head, y left, z dorsal; to first order ``theta_B' = w_B``,
which is also what the haltere's per-axis integral of the rate gives) and the body rate ``w_B``::

    s' = A s + B u,     u = (dPhi, dphi_mean, dPhi_RL, deta_RL, deta_mean)  (flap_ros.core.commands)

with ``A``, ``B`` the central-difference Jacobians of the cycle-mean accelerations at the trimmed
hover (:func:`linear_hover_model`). Unlike eq. 5.23 it keeps every coupling (longitudinal and
lateral blocks, the force tilt of all three attitude angles).

Sampled loop (:class:`SampledLoop`): zero-order hold over one stroke ``T``,
``s_{n+1} = Ad s_n + Bd u_n``; the reading of stroke ``n`` is the state ``d_rate`` strokes before for
the attitude and rate channels and ``d_pos`` strokes before for the vision-like position and velocity
(integers; the sensor defaults are one stroke each); the controller is the hierarchical PD of
:mod:`flap_ros.core.controller` (eq. 5.29 + 5.32, heading frame = W to first order)::

    u_n = -(G_pos s_{n - d_pos} + G_att s_{n - d_rate})

The plant can also be identified from the nonlinear simulation itself (:func:`identified_stroke_map`,
:class:`StrokeMap`): the per-stroke map ``s_{n+1} = Ad s_n + B0 u_n + B1 u_{n-1}`` of the nodes'
integrator at the controlled hover by central differences, with the wing inertia, the forces within
the stroke and the blending of each command from the previous one over 0.1 T, which the
cycle-averaged model leaves out. It predicts the kick responses of the recorded runs stroke by stroke
within 5-8 % of their peaks (the haltere reads the state at a kick's time as the kicked one, as
:class:`SampledLoop` does), where the averaged model is 5-10 strokes short on the lateral restoring
times; neither has the second-order couplings of the nonlinear loop (z and pitch after a lateral kick).

Closed loop on ``(s_n, s_{n-1}, ..., s_{n-d}, u_{n-1})``: its spectral radius ``rho`` (< 1 stable; the
equivalent closed-loop time constant is ``-1 / ln rho`` strokes) and the responses to the scenario
kicks (velocity kick in W, angular-velocity kick in B, applied at ``n = 0`` after a steady hover),
sampled within strokes (exact ZOH propagation) and mapped to the six DoF the bag analysis uses
(``x, y, z`` and the REP-103 roll, pitch, yaw, linearised at the hover attitude), with the restoring
times of :func:`flap_ros.analysis.bag_metrics.dof_metrics` (5 % of the peak, one-stroke moving mean).

Design (:func:`design_sampled`): the modal structure of the thesis is kept (``K_position =
W^-1 P^-1 diag(k) P``, ``K_rate = W^-1 P^-1 diag(k tau) P`` with the decoupling ``P`` of eq. 5.24 and
the effect matrix ``W`` of eq. 5.23) and so is the indirect law (eq. 5.32); the eight direct and four
indirect numbers ``(k_i, tau_i, k_x, tau_x, k_y, tau_y)`` are chosen by CMA-ES (``cma``) to minimise
the worst restoring time, over the six small kicks of the thesis (section 5.3.2), of z, roll, pitch
and yaw, plus the x and y restoring times against their own (softer) target, on this sampled loop,
optionally over a set of effect-matrix scalings (robustness to the nonlinear plant). The result is
then checked in the nonlinear simulation (``flap-ros sim``, ``bench/ros_targets.py``).

Pure numpy/scipy (and cma); no ROS import.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Mapping, NamedTuple, Sequence

import numpy as np
import scipy.linalg

from flap_ros.core import frames as F

__all__ = ["STATES", "DOFS", "KICKS", "LinearHover", "linear_hover_model", "loop_gains_matrices",
           "SampledLoop", "KickResponse", "restoring_times", "predict", "evaluate_gains", "design_sampled",
           "SampledDesign", "modal_matrices", "KICKED_DOF", "OBJECTIVES", "STRUCTURES", "BLOCKS", "StrokeMap",
           "identified_stroke_map", "static_feedback_bound", "BLOCK_STATES", "FEEDBACKS", "restoring_score", "zoh"]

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
    averager : flap_ros.analysis.cycle.CycleAverager, optional
        Default: the shipped insect, 256 samples per wingbeat.
    h_state, h_input : float
        Steps in nondimensional velocity/rate/angle and in rad of wing command; the Jacobians are
        also computed with half the steps and their relative change is reported.
    """
    from flap_ros.analysis.cycle import CycleAverager
    from flap_ros.analysis.linearize import HoverLinearizer, step_study
    from flap_ros.analysis.modal_design import stroke_time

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
    """

    sub: list
    t_stroke: float
    length_m: float
    velocity_m_s: float
    R_WB0: np.ndarray
    reference_stroke: int
    rel_change: float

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
    q0 = x_ref[3:7]
    R0 = Fr.quat_to_R(q0)

    def full(ds):
        x = x_ref.copy()
        x[0:3] += ds[0:3] * L
        q = quat_mul(q0, quat_exp(ds[3:6]))
        x[3:7] = q
        vW = R0 @ x_ref[7:10] + ds[6:9] * U
        x[7:10] = Fr.quat_to_R(q).T @ vW
        x[10:13] = x_ref[10:13] + ds[9:12] / Tu
        return x

    def reduced(xs, xb):
        out = np.zeros(12)
        out[0:3] = (xs[0:3] - xb[0:3]) / L
        out[3:6] = quat_log(quat_mul(quat_conj(xb[3:7]), xs[3:7]))
        out[6:9] = (Fr.quat_to_R(xs[3:7]) @ xs[7:10] - Fr.quat_to_R(xb[3:7]) @ xb[7:10]) / U
        out[9:12] = (xs[10:13] - xb[10:13]) * Tu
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
                     reference_stroke=int(reference_stroke), rel_change=rel)


# ------------------------------------------------------------------------------------------------
# controller as matrices


def loop_gains_matrices(K_position, K_rate, indirect=(0.0, 0.0, 0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """``(G_pos, G_att)`` (5 x 12) with ``u = -(G_pos s_pos + G_att s_att)`` for the six-DoF law of
    :class:`flap_ros.core.controller.HierarchicalPD` linearised at hover (heading frame = W).

    ``K_position``, ``K_rate``: (4, 4) on ``e = (z, theta_x - roll_des, theta_y + chi_des, theta_z)``
    and ``(z', w_x, w_y, w_z)``; ``indirect = (k_x, tau_x, k_y, tau_y)`` in our axes
    (``chi_des = -k_x (x + tau_x x')``, ``roll_des = -k_y (y + tau_y y')``). Position-channel terms
    (x, y, z and their rates) go into ``G_pos``, attitude and body-rate terms into ``G_att``.
    """
    Kp, Kd = np.asarray(K_position, float), np.asarray(K_rate, float)
    kx, tx, ky, ty = (float(v) for v in indirect)
    Ep = np.zeros((4, 12))   # position-channel part of e
    Ea = np.zeros((4, 12))   # attitude part of e
    Ep[0, 2] = 1.0
    Ea[1, 3] = 1.0
    Ep[1, 1], Ep[1, 7] = ky, ky * ty                   # - roll_des = k_y (y + tau_y v_y)
    Ea[2, 4] = 1.0
    Ep[2, 0], Ep[2, 6] = -kx, -kx * tx                 # + chi_des = -k_x (x + tau_x v_x)
    Ea[3, 5] = 1.0
    Qp = np.zeros((4, 12))
    Qa = np.zeros((4, 12))
    Qp[0, 8] = 1.0
    Qa[1, 9] = Qa[2, 10] = Qa[3, 11] = 1.0
    G_pos = np.zeros((5, 12))
    G_att = np.zeros((5, 12))
    G_pos[:4] = Kp @ Ep + Kd @ Qp
    G_att[:4] = Kp @ Ea + Kd @ Qa
    return G_pos, G_att


# ------------------------------------------------------------------------------------------------
# sampled loop


class KickResponse(NamedTuple):
    """Response of the sampled loop to one kick.

    t_strokes : (M,) time after the kick in strokes (samples within strokes).
    dofs : dict DoF -> (M,) deviation (x, y, z in c_m; roll, pitch, yaw in rad).
    u : (N, 5) commands per stroke (rad).
    metrics : dict DoF -> restoring metrics of :func:`flap_ros.analysis.bag_metrics.dof_metrics`.
    """

    t_strokes: np.ndarray
    dofs: Mapping[str, np.ndarray]
    u: np.ndarray
    metrics: Mapping[str, dict]


class SampledLoop:
    """The linear sampled-data closed loop (module docstring).

    Parameters
    ----------
    model : LinearHover or StrokeMap
        The continuous linear model (discretised here with a zero-order hold; the command of a stroke
        acts from its start) or a per-stroke map identified from the nonlinear simulation
        (:func:`identified_stroke_map`: its command blends in from the previous one, so it has an
        input matrix for the previous command too).
    rate_delay_strokes, position_delay_strokes : int
        Sensor delays (whole strokes, >= 0).
    effect_scale : float
        Factor on the input matrices (robustness studies).
    substeps : int
        Samples per stroke of the responses (a StrokeMap fixes its own).
    feedback : {'reading', 'stroke_mean', 'predicted'}
        What the gains act on (:data:`FEEDBACKS`). ``'reading'`` (default) is the nodes' loop: the
        reading itself, ``u_n = -(G_pos s_{n-d_pos} + G_att s_{n-d_rate})``. The other two need both
        delays to be one stroke and act on ``G = G_pos + G_att`` times a state the model's own
        per-stroke map computes from the reading ``s_{n-1}`` and the two commands already sent,
        ``u_{n-1}`` and ``u_{n-2}`` (an efference copy; exact for this linear model):
        ``'stroke_mean'``, the mean state over the stroke before (trapezoid over the samples), which
        is the thesis' timing: eq. 5.27 ``p(t) = -k [xi(t - T) + tau xi'(t - T)]`` averaged over
        stroke ``n`` is the law acting on the mean of stroke ``n - 1``, a delay of exactly ``T``
        where the nodes' sampled reading is on average 1.5 ``T`` old; ``'predicted'``, the state
        ``s_n`` now (the delay compensated, as a Smith predictor does).
    """

    def __init__(self, model, rate_delay_strokes: int = 1, position_delay_strokes: int = 1,
                 effect_scale: float = 1.0, substeps: int = 10, feedback: str = "reading"):
        for name, d in (("rate_delay_strokes", rate_delay_strokes), ("position_delay_strokes", position_delay_strokes)):
            if int(d) != d or d < 0:
                raise ValueError(f"{name} must be a whole number of strokes >= 0 for the sampled model, got {d!r}")
        if not (int(substeps) == substeps and substeps >= 1):
            raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
        if feedback not in FEEDBACKS:
            raise ValueError(f"feedback must be one of {FEEDBACKS}, got {feedback!r}")
        if feedback != "reading" and not (rate_delay_strokes == 1 and position_delay_strokes == 1):
            raise ValueError(f"feedback {feedback!r} predicts over one stroke: it needs rate_delay_strokes = "
                             f"position_delay_strokes = 1, got {rate_delay_strokes!r} and {position_delay_strokes!r}")
        self.model = model
        self.feedback = feedback
        self.d_rate, self.d_pos = int(rate_delay_strokes), int(position_delay_strokes)
        e = float(effect_scale)
        if isinstance(model, StrokeMap):
            self.substeps = len(model.sub) - 1
            self._sub = [(P, e * G0, e * G1) for P, G0, G1 in model.sub]
        else:
            self.substeps = int(substeps)
            z = np.zeros_like(model.B)
            self._sub = [zoh(model.A, model.B * e, model.t_stroke * j / self.substeps) + (z,)
                         for j in range(self.substeps + 1)]
        self.Ad, self.Bd, self.Bd_prev = self._sub[-1]
        self.J_euler = model.euler_jacobian()
        # the state fed back: s_hat = Phi_f s_{n-1} + Gam_f u_{n-1} + Gam1_f u_{n-2} (not for 'reading')
        if feedback == "predicted":
            self._forward = self._sub[-1]
        elif feedback == "stroke_mean":
            m = len(self._sub) - 1
            w = np.full(m + 1, 1.0 / m)
            w[0] = w[-1] = 0.5 / m
            self._forward = tuple(sum(wj * sub[i] for wj, sub in zip(w, self._sub)) for i in range(3))
        else:
            self._forward = None

    def closed_loop_matrix(self, G_pos, G_att) -> np.ndarray:
        """One-stroke transition of ``(s_n, s_{n-1}, ..., s_{n-d}, u_{n-1})``, ``d = max(delays)``,
        with ``u_{n-2}`` appended for the ``feedback`` modes that use it."""
        d = max(self.d_rate, self.d_pos)
        n = self.Ad.shape[0]
        m = self.Bd.shape[1]
        N = n * (d + 1)
        extra = 0 if self._forward is None else m
        M = np.zeros((N + m + extra, N + m + extra))
        K = np.zeros((m, N + m + extra))           # u_n = K z
        if self._forward is None:
            K[:, self.d_pos * n:(self.d_pos + 1) * n] -= G_pos
            K[:, self.d_rate * n:(self.d_rate + 1) * n] -= G_att
        else:
            G = np.asarray(G_pos) + np.asarray(G_att)
            Phi, Gam, Gam1 = self._forward
            K[:, n:2 * n] = -G @ Phi
            K[:, N:N + m] = -G @ Gam
            K[:, N + m:] = -G @ Gam1
            M[N + m:, N:N + m] = np.eye(m)         # u_{n-1} becomes u_{n-2}
        M[:n] = self.Bd @ K
        M[:n, :n] += self.Ad
        M[:n, N:N + m] += self.Bd_prev
        for k in range(d):
            M[(k + 1) * n:(k + 2) * n, k * n:(k + 1) * n] = np.eye(n)
        M[N:N + m] = K
        return M

    def spectral_radius(self, G_pos, G_att) -> float:
        return float(np.max(np.abs(np.linalg.eigvals(self.closed_loop_matrix(G_pos, G_att)))))

    def simulate(self, G_pos, G_att, s0, strokes: int) -> tuple[np.ndarray, np.ndarray]:
        """States at the samples ``(strokes * substeps + 1, 12)`` and commands ``(strokes, 5)`` after
        ``s(0) = s0`` with a steady (zero) history before ``t = 0``."""
        d = max(self.d_rate, self.d_pos)
        hist = [np.zeros(12) for _ in range(d)]   # s_{-1}, s_{-2}, ...
        s = np.asarray(s0, float).copy()
        states = [s]
        us = []
        u_prev = np.zeros(self.Bd.shape[1])
        u_prev2 = np.zeros_like(u_prev)
        G = None if self._forward is None else np.asarray(G_pos) + np.asarray(G_att)
        for _ in range(int(strokes)):
            past = [s] + hist
            if G is None:
                u = -(G_pos @ past[self.d_pos] + G_att @ past[self.d_rate])
            else:
                Phi, Gam, Gam1 = self._forward
                u = -G @ (Phi @ past[1] + Gam @ u_prev + Gam1 @ u_prev2)
            us.append(u)
            hist = past[:d]
            s = self.Ad @ s + self.Bd @ u + self.Bd_prev @ u_prev
            u_prev2, u_prev = u_prev, u
            states.append(s)
        S = np.array(states)
        U = np.array(us).reshape(-1, self.Bd.shape[1])
        U_prev = np.vstack([np.zeros((1, U.shape[1])), U[:-1]])
        # within strokes: s(nT + jT/m) = Phi_j s_n + Gam_j u_n + Gam'_j u_{n-1}
        m = self.substeps
        out = np.zeros((int(strokes) * m + 1, 12))
        for j in range(m):
            Phi, Gam, Gam1 = self._sub[j]
            out[j:-1:m] = S[:-1] @ Phi.T + U @ Gam.T + U_prev @ Gam1.T
        out[-1] = S[-1]
        return out, U

    def response(self, G_pos, G_att, s0, strokes: int = 150, pre_strokes: int = 2,
                 restore_fraction: float | None = None) -> KickResponse:
        """Kick response as the bag analysis would measure it (module docstring); ``restore_fraction``
        replaces the 5 % band of the restoring times (a design margin)."""
        from flap_ros.analysis.bag_metrics import RESTORE_FRACTION, dof_metrics

        X, U = self.simulate(G_pos, G_att, s0, strokes)
        m = self.substeps
        t = np.arange(X.shape[0]) / m
        att = X[:, 3:6] @ self.J_euler.T
        dofs = {"x": X[:, 0], "y": X[:, 1], "z": X[:, 2], "roll": att[:, 0], "pitch": att[:, 1], "yaw": att[:, 2]}
        pre = pre_strokes * m
        t_all = np.concatenate([np.arange(-pre, 0) / m, t])
        arrays = {"t_s": t_all}
        for k, v in dofs.items():
            arrays[k] = np.concatenate([np.zeros(pre), v])
        scale = float(np.max(np.abs(X))) or 1.0
        # the metrics treat peaks below 1e-9 as "not deviated": scale so resolution is relative
        arrays = {k: (v if k == "t_s" else v * (1.0 / scale)) for k, v in arrays.items()}
        met = dof_metrics(arrays, t_perturbation_s=0.0, stroke_period_s=1.0,
                          restore_fraction=RESTORE_FRACTION if restore_fraction is None else float(restore_fraction))
        return KickResponse(t, dofs, U, met)


def restoring_times(metrics: Mapping[str, dict], rel_resolution: float = 1e-6) -> dict:
    """``{dof: t_restore_strokes}`` (0 for a DoF the kick does not excite, None if not restored)."""
    peaks = {k: abs(m.get("peak") or 0.0) for k, m in metrics.items()}
    big = max(peaks.values()) if peaks else 0.0
    out = {}
    for k, m in metrics.items():
        out[k] = 0.0 if peaks[k] <= rel_resolution * big else m.get("t_restore_strokes")
    return out


def _worst(table: Mapping[str, Mapping[str, float | None]], pick) -> float | None:
    """Largest restoring time of ``table[kick][dof]`` over the pairs ``pick(kick, dof)`` selects
    (None if any of them is not restored)."""
    vals = [t for kick, r in table.items() for dof, t in r.items() if pick(kick, dof)]
    return None if any(v is None for v in vals) else float(max(vals))


def predict(model: LinearHover, K_position, K_rate, indirect, rate_delay_strokes: int = 1,
            position_delay_strokes: int = 1, strokes: int = 150) -> dict:
    """JSON-ready prediction of gains in the sampled loop: spectral radius, per-kick restoring times
    (strokes; 0 = DoF not excited, None = not restored within ``strokes``) and the worst ones of the
    fast (z, roll, pitch, yaw) and slow (x, y) DoFs (None if any is not restored)."""
    loop = SampledLoop(model, rate_delay_strokes, position_delay_strokes)
    Gp, Ga = loop_gains_matrices(K_position, K_rate, indirect)
    rho = loop.spectral_radius(Gp, Ga)
    table = {name: restoring_times(loop.response(Gp, Ga, model.kick_state(name), strokes).metrics)
             for name in KICKS}
    return {"rate_delay_strokes": int(rate_delay_strokes), "position_delay_strokes": int(position_delay_strokes),
            "spectral_radius": rho, "time_constant_strokes": (-1.0 / math.log(rho) if 0 < rho < 1 else None),
            "strokes": int(strokes), "restoring_strokes": table,
            "worst_fast_strokes": _worst(table, lambda n, k: k in FAST_DOFS),
            "worst_slow_strokes": _worst(table, lambda n, k: k in SLOW_DOFS)}


# ------------------------------------------------------------------------------------------------
# design


#: the DoF each small kick perturbs directly (``objective="kicked"``)
KICKED_DOF = {"kick_vx": "x", "kick_vy": "y", "kick_vz": "z", "kick_wx": "roll", "kick_wy": "pitch", "kick_wz": "yaw"}
OBJECTIVES = ("all", "kicked")


def restoring_score(tables: Sequence[Mapping[str, Mapping[str, float | None]]], strokes: int,
                    fast_target: float = 10.0, slow_target: float = 100.0, objective: str = "all") -> float:
    """The objective of the gain searches from restoring times ``tables[i][kick][dof]`` (strokes).

    The largest ``t / fast_target`` over the kicks and the fast DoFs (z, roll, pitch, yaw; with
    ``objective="kicked"`` only the DoF a kick perturbs directly, :data:`KICKED_DOF`) and over the
    tables, plus ``0.1`` times the largest ``t / slow_target`` of x and y (a tie-breaker: the minimax
    of the fast DoFs is flat, and among its solutions the one that also returns x and y sooner is
    preferred); x and y above ``slow_target`` add ``10 + t / slow_target``. A DoF not restored
    (None) counts as restored at ``strokes + slow_target``.
    """
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
    worst = slow = penalty = 0.0
    for table in tables:
        for name, r in table.items():
            for dof, t in r.items():
                t = strokes + slow_target if t is None else t
                if dof in SLOW_DOFS:
                    slow = max(slow, t / slow_target)
                    if t > slow_target:
                        penalty = max(penalty, 10.0 + t / slow_target)
                elif objective == "all" or KICKED_DOF.get(name) == dof:
                    worst = max(worst, t / fast_target)
    return worst + 0.1 * slow + penalty


def evaluate_gains(loops: Sequence[SampledLoop], G_pos, G_att, kicks: Mapping[str, np.ndarray], strokes: int,
                   fast_target: float = 10.0, slow_target: float = 100.0, objective: str = "all",
                   restore_fraction: float | None = None) -> tuple[float, dict]:
    """Objective of :func:`design_sampled` and the restoring times on the first loop.

    :func:`restoring_score` of the kick responses on every loop; an unstable loop scores
    ``1000 + rho``, worse than any stable one.
    """
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
    tables = []
    for loop in loops:
        rho = loop.spectral_radius(G_pos, G_att)
        if not rho < 1.0:
            return 1000.0 + rho, (tables[0] if tables else {})
        tables.append({name: restoring_times(loop.response(G_pos, G_att, s0, strokes,
                                                           restore_fraction=restore_fraction).metrics)
                       for name, s0 in kicks.items()})
    return restoring_score(tables, strokes, fast_target, slow_target, objective), tables[0]


@dataclasses.dataclass(frozen=True)
class SampledDesign:
    """Result of :func:`design_sampled`.

    k, tau : (4,) modal gains (1/time^2, time), None for ``structure="block"``; indirect :
    (k_x, tau_x, k_y, tau_y) in our axes;
    K_position, K_rate : (4, 4) of eq. 5.29; prediction : :func:`predict` on the nominal loop;
    objective, start_objective : of :func:`evaluate_gains`; evaluations; settings.
    """

    k: np.ndarray | None
    tau: np.ndarray | None
    indirect: tuple
    K_position: np.ndarray
    K_rate: np.ndarray
    prediction: dict
    objective: float
    start_objective: float
    evaluations: int
    settings: dict


def modal_matrices(W, P, k, tau) -> tuple[np.ndarray, np.ndarray]:
    """``K_position = W^-1 P^-1 diag(k) P``, ``K_rate = W^-1 P^-1 diag(k tau) P`` (eq. 5.29)."""
    WiPi = np.linalg.solve(np.asarray(W, float), np.linalg.inv(np.asarray(P, float)))
    return WiPi @ np.diag(k) @ P, WiPi @ np.diag(np.asarray(k) * np.asarray(tau)) @ P


#: gain structures of :func:`design_sampled`
STRUCTURES = ("modal", "block")
#: (wing inputs, error channels) of the longitudinal and the lateral block of eq. 5.29's matrices:
#: (dPhi, dphi_mean) x (z, pitch) and (dPhi_RL, deta_RL) x (roll, yaw)
BLOCKS = (((0, 1), (0, 2)), ((2, 3), (1, 3)))


def design_sampled(model: LinearHover, W, P, *, k0, tau0, indirect0, rate_delay_strokes: int = 1,
                   position_delay_strokes: int = 1, objective: str = "all",
                   effect_scales: Sequence[float] = (1.0,), strokes: int = 150, seed: int = 1,
                   maxfevals: int = 3000, sigma0: float = 0.3, also_models: Sequence = (),
                   structure: str = "modal", restore_fraction: float | None = None) -> SampledDesign:
    """Gains of the direct loop and the indirect loop for the sampled loop (module docstring).

    CMA-ES (``cma``, seeded: the same arguments give the same gains), started from ``(k0, tau0,
    indirect0)`` (e.g. the continuous-time design), minimising :func:`evaluate_gains` over the six
    small kicks of :data:`KICKS` on the loops with the given scalings of the effect matrix, of
    ``model`` and of every model in ``also_models`` (the worst over all: gains robust to the
    difference between, e.g., the identified and the cycle-averaged plant). The prediction reported
    is on ``model`` (with the 5 % band).

    ``structure``: ``"modal"`` searches ``log k_i, log tau_i`` (the four modes of eq. 5.28, the
    thesis' structure ``K = W^-1 P^-1 diag(.) P``); ``"block"`` searches every entry of the
    longitudinal and lateral 2 x 2 blocks of ``K_position`` and ``K_rate`` (:data:`BLOCKS`; still the
    PD law of eq. 5.29, no longer diagonal in the modes; steps relative to the largest start entry of
    each column). Both search ``log |k_x|, log tau_x, log |k_y|, log tau_y`` (eq. 5.32, the signs of
    ``indirect0`` kept). ``restore_fraction`` (default 5 %) is the band of the restoring times the
    search minimises: a tighter one is a design margin, since the minimax puts slow tails right on
    the band, where a small model error moves the restoring time a lot.
    """
    import cma

    W, P = np.asarray(W, float), np.asarray(P, float)
    k0, tau0 = np.asarray(k0, float), np.asarray(tau0, float)
    ind0 = np.asarray(indirect0, float)
    if np.any(k0 <= 0) or np.any(tau0 <= 0) or ind0[1] <= 0 or ind0[3] <= 0 or ind0[0] == 0 or ind0[2] == 0:
        raise ValueError("starting gains must have k_i > 0, tau_i > 0, k_x, k_y != 0 and tau_x, tau_y > 0")
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
    if structure not in STRUCTURES:
        raise ValueError(f"structure must be one of {STRUCTURES}, got {structure!r}")
    if restore_fraction is not None and not 0.0 < float(restore_fraction) < 1.0:
        raise ValueError(f"restore_fraction must be in (0, 1), got {restore_fraction!r}")
    sx, sy = math.copysign(1.0, ind0[0]), math.copysign(1.0, ind0[2])
    loops = [SampledLoop(mod, rate_delay_strokes, position_delay_strokes, effect_scale=e, substeps=5)
             for mod in [model, *also_models] for e in effect_scales]
    kicks = {name: model.kick_state(name) for name in KICKS}
    Kp0, Kd0 = modal_matrices(W, P, k0, tau0)
    cells = [(r, c) for rows, cols in BLOCKS for r in rows for c in cols]
    scale_p = {(r, c): np.abs(Kp0[list(rows), c]).max() for rows, cols in BLOCKS for r in rows for c in cols}
    scale_d = {(r, c): np.abs(Kd0[list(rows), c]).max() for rows, cols in BLOCKS for r in rows for c in cols}
    n_dir = 8 if structure == "modal" else 2 * len(cells)

    def unpack(z):
        ind = (sx * math.exp(z[n_dir]), math.exp(z[n_dir + 1]), sy * math.exp(z[n_dir + 2]), math.exp(z[n_dir + 3]))
        if structure == "modal":
            k, tau = np.exp(z[0:4]), np.exp(z[4:8])
            return (k, tau) + modal_matrices(W, P, k, tau) + (ind,)
        Kp, Kd = np.zeros_like(Kp0), np.zeros_like(Kd0)
        for i, rc in enumerate(cells):
            Kp[rc] = Kp0[rc] + z[i] * scale_p[rc]
            Kd[rc] = Kd0[rc] + z[len(cells) + i] * scale_d[rc]
        return None, None, Kp, Kd, ind

    def f(z):
        Gp, Ga = loop_gains_matrices(*unpack(z)[2:])
        return evaluate_gains(loops, Gp, Ga, kicks, strokes, objective=objective, restore_fraction=restore_fraction)[0]

    z_ind = [math.log(abs(ind0[0])), math.log(ind0[1]), math.log(abs(ind0[2])), math.log(ind0[3])]
    z0 = np.concatenate([np.log(k0), np.log(tau0), z_ind] if structure == "modal" else [np.zeros(n_dir), z_ind])
    start = f(z0)
    es = cma.CMAEvolutionStrategy(z0, sigma0, {"seed": int(seed), "maxfevals": int(maxfevals), "verbose": -9})
    es.optimize(f)
    z, best = (es.result.xbest, float(es.result.fbest)) if es.result.fbest < start else (z0, start)
    k, tau, Kp, Kd, ind = unpack(z)
    pred = predict(model, Kp, Kd, ind, rate_delay_strokes, position_delay_strokes, strokes)
    settings = {"rate_delay_strokes": int(rate_delay_strokes), "position_delay_strokes": int(position_delay_strokes),
                "objective": objective, "effect_scales": [float(e) for e in effect_scales], "strokes": int(strokes),
                "seed": int(seed), "maxfevals": int(maxfevals), "sigma0": float(sigma0), "structure": structure,
                "restore_fraction": None if restore_fraction is None else float(restore_fraction)}
    return SampledDesign(k=k, tau=tau, indirect=tuple(float(v) for v in ind), K_position=Kp, K_rate=Kd,
                         prediction=pred, objective=best, start_objective=float(start),
                         evaluations=int(es.result.evaluations), settings=settings)


# ------------------------------------------------------------------------------------------------
# what any static feedback of the readings can do


#: (wing inputs, states, kicks) of the longitudinal and the lateral block of the loop
BLOCK_STATES = (((0, 1), (0, 2, 4, 6, 8, 10), ("kick_vx", "kick_vz", "kick_wy")),
                ((2, 3), (1, 3, 5, 7, 9, 11), ("kick_vy", "kick_wx", "kick_wz")))
_POSITION_STATES = (0, 1, 2, 6, 7, 8)


def static_feedback_bound(model, G_pos0, G_att0, *, objective: str = "all", rate_delay_strokes: int = 1,
                          position_delay_strokes: int = 1, strokes: int = 150, seed: int = 1,
                          maxfevals: int = 3000, sigma0: float = 0.3, restarts: int = 3,
                          feedback: str = "reading") -> dict:
    """Best restoring times found for *any* static feedback ``u_n = -(G_pos s_{n-d_pos} + G_att
    s_{n-d_rate})`` of the readings, the loop timing fixed.

    With ``feedback="stroke_mean"`` or ``"predicted"`` (:class:`SampledLoop`) the same search runs
    over the feedback of the state the model computes from the reading and the commands already sent:
    the best any feedback finds with the thesis' timing (a delay of exactly one stroke) or with the
    delay compensated, for comparison with the nodes' loop (``"reading"``, the default).

    A PD law of any structure (the thesis' modal one, full matrices, the indirect x/y loop through
    the desired attitude) is such a feedback, so is one that feeds x and v_x straight to the wings:
    this searches all of them, every entry of ``G`` that couples a block's two wing inputs to its
    six states (:data:`BLOCK_STATES`; at hover the longitudinal and lateral blocks decouple, so each
    block is searched alone with its three kicks, the other held at the start). CMA-ES (``cma``,
    seeded), ``restarts`` runs per block from the best so far (the first with ``sigma0``, then
    ``1.5 sigma0``), steps relative to the largest start entry of each column, objective
    :func:`evaluate_gains`. A search, not a proof: the result is an upper bound on the best restoring
    time this timing allows, and evidence about where it lies.

    Returns ``{"restoring_strokes", "worst_fast_strokes", "worst_slow_strokes",
    "worst_kicked_strokes", "spectral_radius", "start_objective", "objective", "G_pos", "G_att",
    "settings"}`` (restoring times on the 5 % band; G as nested lists).
    """
    import cma

    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
    if int(restarts) != restarts or restarts < 1:
        raise ValueError(f"restarts must be an integer >= 1, got {restarts!r}")
    loop = SampledLoop(model, rate_delay_strokes, position_delay_strokes, substeps=5, feedback=feedback)
    Gp, Ga = np.array(G_pos0, float), np.array(G_att0, float)
    if Gp.shape != (5, 12) or Ga.shape != (5, 12):
        raise ValueError(f"G_pos0 and G_att0 must be 5 x 12, got {Gp.shape} and {Ga.shape}")
    G = Gp + Ga
    start_all = evaluate_gains([loop], Gp, Ga, {n: model.kick_state(n) for n in KICKS}, strokes, objective=objective)[0]
    total = 0.0
    for rows, cols, names in BLOCK_STATES:
        kicks = {n: model.kick_state(n) for n in names}
        G0 = G[np.ix_(rows, cols)].copy()
        scale = np.maximum(np.abs(G0).max(axis=0), 1e-12)

        def place(z, G0=G0, rows=rows, cols=cols, scale=scale):
            Gb = G0 + np.asarray(z).reshape(G0.shape) * scale
            P, A = Gp.copy(), Ga.copy()
            for j, c in enumerate(cols):
                (P if c in _POSITION_STATES else A)[list(rows), c] = Gb[:, j]
                (A if c in _POSITION_STATES else P)[list(rows), c] = 0.0
            return P, A

        def f(z, place=place, kicks=kicks):
            return evaluate_gains([loop], *place(z), kicks, strokes, objective=objective)[0]

        best_z, best = np.zeros(G0.size), f(np.zeros(G0.size))
        for r in range(int(restarts)):
            es = cma.CMAEvolutionStrategy(best_z, sigma0 * (1.0 if r == 0 else 1.5),
                                          {"seed": int(seed) + r, "maxfevals": int(maxfevals), "verbose": -9})
            es.optimize(f)
            if es.result.fbest < best:
                best_z, best = np.array(es.result.xbest), float(es.result.fbest)
        Gp, Ga = place(best_z)
        G = Gp + Ga
        total = max(total, best)
    report = SampledLoop(model, rate_delay_strokes, position_delay_strokes, feedback=feedback)   # 10 samples/stroke
    table = {n: restoring_times(report.response(Gp, Ga, model.kick_state(n), strokes).metrics) for n in KICKS}

    return {"restoring_strokes": table,
            "worst_fast_strokes": _worst(table, lambda n, k: k in FAST_DOFS),
            "worst_slow_strokes": _worst(table, lambda n, k: k in SLOW_DOFS),
            "worst_kicked_strokes": _worst(table, lambda n, k: k in FAST_DOFS and KICKED_DOF[n] == k),
            "spectral_radius": loop.spectral_radius(Gp, Ga), "start_objective": float(start_all),
            "objective": float(total), "G_pos": Gp.tolist(), "G_att": Ga.tolist(),
            "settings": {"objective": objective, "feedback": feedback, "rate_delay_strokes": int(rate_delay_strokes),
                         "position_delay_strokes": int(position_delay_strokes), "strokes": int(strokes),
                         "seed": int(seed), "maxfevals": int(maxfevals), "sigma0": float(sigma0),
                         "restarts": int(restarts)}}
