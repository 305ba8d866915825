r"""Fully nonlinear wing-body dynamics (thesis section 2.6, eq. 2.37-2.49): readable numpy reference.

One signature for simulation, trim and linearization::

    xdot = f(t, x, u, params)            # (25,) <- float, (25,), (5,) or (10,), DynamicsParams

and :func:`evaluate` returning everything behind it (accelerations, hinge torques, loads, powers).
The compiled integrator of :mod:`flap_ros.core.dynamics_fast` implements the same arithmetic and is
tested against this module. Typical use::

    par = insect_model.params_from_insect()        # shipped bumblebee, CDAM, all angles prescribed
    x0 = initial_state(par)                        # hover attitude (45 deg), at rest
    tr = integrator.integrate(par, x0, 0.0, n_steps, commands)          # numpy reference RK4
    tr = dynamics_fast.FastDynamics(par).integrate(x0, 0.0, n_steps, commands)   # compiled, same result

State ``x`` (shape (25,), :data:`STATE_NAMES`)
------------------------------------------------
====== ============ =============================================================================
slice  name         meaning
====== ============ =============================================================================
0:3    ``p_WB_W``   position of the body centre of mass, world frame, m (eq. 2.39)
3:7    ``q_WB``     attitude quaternion (w, x, y, z), ``R_WB = R(q)`` (eq. 2.40)
7:10   ``v_B``      inertial velocity of the body centre of mass, body-frame components, m/s
10:13  ``w_WB_B``   body angular velocity, body frame, rad/s
13:16  ``q_L``      left wing (phi, theta, eta), rad (conventions of :mod:`flap_ros.core.frames`)
16:19  ``q_R``      right wing (phi, theta, eta), rad
19:22  ``qd_L``     their rates, rad/s
22:25  ``qd_R``     rad/s
====== ============ =============================================================================

Entries of *prescribed* hinge angles are slaved to the commanded kinematics: ``f`` ignores them and
returns the kinematic rate and acceleration as their derivatives; the integrators overwrite them with
the exact kinematic values at every sample.

Command ``u``: shape (5,) (:mod:`flap_ros.core.commands`: amplitude, mean positional, right-left
amplitude, right-left mean feathering, mean feathering; rad), or (10,) ``[u_prev, u_new]`` blended over
the first 0.1 T of each stroke (section 5.2.2). ``None`` = hover.

Formulation (equivalent to the Appendix form, see below)
--------------------------------------------------------
Generalized speeds ``nu = [v_B, w_WB_B, qd_L, qd_R]`` (12). For each wing the hinge point H (body
frame ``h``) moves with the body and the wing turns with ``Omega = w + R_BW omega_rel``, where
``omega_rel_W = G(q) qd`` (eq. 2.41-2.42, :func:`flap_ros.core.frames.wing_angular_velocity_W`). The
hinge acceleration and the wing's angular acceleration (inertial, body-frame components) are
affine in ``nu'``:

    [a_H; Omega'] = J nu' + b,   J = [[I, -[h]x, 0], [0, I, R_BW G]],
    b = [w x v + w x (w x h);  R_BW G' qd + w x (R_BW omega_rel)].

The wing's Newton-Euler equations about its hinge, with mass m, centre of mass c (from H) and inertia
I_H about H, ``W_req = M6 [a_H; Omega'] + g6``, ``M6 = [[m I, -m [c]x], [m [c]x, I_H]]``,
``g6 = [m Omega x (Omega x c); Omega x (I_H Omega)]``, and the body's
``[m_b (v' + w x v); I_b w' + w x I_b w]`` are projected on the generalized speeds (Kane's method /
projected Newton-Euler; the joint reactions drop out):

    M nu' = Q + S tau,   M = blockdiag(m_b I, I_b) + sum_j J_j^T (M6_j - A_j) J_j,
    Q = [F_b + m_b g - m_b w x v;  M_b - w x I_b w] + sum_j J_j^T (W0_j + [m g; m c x g] + A_j b_j - g6_j - M6_j b_j),

where ``W0_j`` and ``A_j`` are the wing's aerodynamic wrench at zero acceleration and its added-mass
matrix (:func:`flap_ros.core.loads.affine_wing_loads`: added mass moved into the mass matrix), and
``tau`` the generalized hinge torques. Prescribed angles (eq. 2.45-2.46) fix their entries of
``nu'``; their torques are unknowns, found from their rows after the others are solved. Tethered
mode (eq. 2.43-2.44) fixes ``v_B' = w' = 0`` (the body keeps its body-frame velocity, zero rotation
by default) and returns the tether wrench from the body rows.

Equivalence with the Appendix (eq. 2.37-2.38, coefficients (1)-(22)): the body rows of ``M nu' = Q``
are eq. 2.37 with ``omega_R0b' = R_BW (G qd' + G' qd)`` (eq. 2.45-2.46), and the joint rows are eq.
2.38 projected on the joint axes. ``tests/core/test_dynamics_appendix.py`` implements the Appendix
coefficients independently and checks that both give the same accelerations and hinge torques on
random states (its docstring lists two typos of the printed Appendix: B_2w is not printed, and
(A_2v + C_v) should read (A_2v - C_v)). Total momentum and energy conservation are tested in vacuum.

Mass properties. ``I_H`` is the wing's inertia about the hinge point in its wing frame. Table 2.1
lists I_w,xx = 4.1e-11 kg m^2 with the centre of mass 8.0 mm out along the span and m_w = 0.76 mg;
about the hinge I_xx >= m_w y_c^2 = 4.9e-11 kg m^2 would be required, so those values are taken as
central (centre-of-mass) inertia, shifted to the hinge by the parallel-axis theorem
(:meth:`MassProperties.from_table`). An inertia that is not positive definite about the centre of mass is
rejected.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import numpy as np

from flap_ros.core import frames
from flap_ros.core.commands import CommandLimits, as_command_pair, commanded_angles, hover_reference
from flap_ros.core.config import field_spec, load_config
from flap_ros.core.hinges import HingesConfig, WingHinges, hinge_torque
from flap_ros.core.loads import Vacuum, affine_wing_loads, check_aero_model, check_wind

__all__ = [
    "N_STATE", "STATE_NAMES", "SL", "MassProperties", "DynamicsParams", "Evaluation", "evaluate", "f",
    "initial_state", "wing_mass_properties", "joint_jacobian", "GRAVITY_M_S2",
    "DynamicsSettings", "load_dynamics_settings", "check_external_wrench",
]

GRAVITY_M_S2 = 9.81
N_STATE = 25


class _Slices:
    p = slice(0, 3)
    q = slice(3, 7)
    v = slice(7, 10)
    w = slice(10, 13)
    ang_L = slice(13, 16)
    ang_R = slice(16, 19)
    rate_L = slice(19, 22)
    rate_R = slice(22, 25)
    angles = slice(13, 19)
    rates = slice(19, 25)
    body = slice(0, 13)          # p, q, v, w: what /flap/state carries
    joints = slice(13, 25)       # angles, rates: what /flap/wing_joints carries


SL = _Slices()

STATE_NAMES = (
    "p_WB_W[x]", "p_WB_W[y]", "p_WB_W[z]", "q_WB[w]", "q_WB[x]", "q_WB[y]", "q_WB[z]",
    "v_B[x]", "v_B[y]", "v_B[z]", "w_WB_B[x]", "w_WB_B[y]", "w_WB_B[z]",
    "phi_L", "theta_L", "eta_L", "phi_R", "theta_R", "eta_R",
    "phi_L_dot", "theta_L_dot", "eta_L_dot", "phi_R_dot", "theta_R_dot", "eta_R_dot",
)

_MIRROR_Z = np.diag([1.0, 1.0, -1.0])


def _sym3(I) -> np.ndarray:
    I = np.asarray(I, float)
    if I.shape == (3,):
        return np.diag(I)
    if I.shape == (4,):   # (Ixx, Iyy, Izz, Ixy)
        xx, yy, zz, xy = I
        return np.array([[xx, xy, 0.0], [xy, yy, 0.0], [0.0, 0.0, zz]])
    if I.shape == (6,):   # (Ixx, Iyy, Izz, Ixy, Ixz, Iyz)
        xx, yy, zz, xy, xz, yz = I
        return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    if I.shape == (3, 3):
        if not np.allclose(I, I.T, rtol=0, atol=1e-12 * np.abs(I).max()):
            raise ValueError("inertia tensor must be symmetric")
        return 0.5 * (I + I.T)
    raise ValueError(f"inertia must be (3,), (4,) (Ixx, Iyy, Izz, Ixy), (6,) or (3, 3); got shape {I.shape}")


@dataclasses.dataclass(frozen=True, eq=False)
class MassProperties:
    """Mass properties and hinge geometry (Table 2.1), SI.

    Parameters
    ----------
    body_mass_kg : float
        m_b (the body alone; the wings are added).
    body_inertia_B_kg_m2 : array_like
        Body inertia about its centre of mass, body frame: (3,) diagonal or (3, 3).
    wing_mass_kg : float
        m_w of one wing.
    wing_inertia_hinge_W_kg_m2 : array_like
        Left wing's inertia about its HINGE point, left-wing frame: (3,), (4,) (Ixx, Iyy, Izz, Ixy),
        (6,) or (3, 3). The right wing is the mirror image.
    wing_cg_W_m : array_like, shape (3,)
        Left wing's centre of mass from the hinge, left-wing frame, m.
    hinge_left_B_m : array_like, shape (3,)
        Left hinge position from the body centre of mass, body frame, m (right: y mirrored).
    stroke_plane_B_rad : float
        Angle ``beta`` of ``R_BS = Ry(beta)`` between body x and the stroke plane (= body pitch +
        stroke-plane angle of the reference posture, :func:`flap_ros.core.frames.R_BS`); pi/4 in hover.
    """

    body_mass_kg: float
    body_inertia_B_kg_m2: Any
    wing_mass_kg: float
    wing_inertia_hinge_W_kg_m2: Any
    wing_cg_W_m: Any
    hinge_left_B_m: Any
    stroke_plane_B_rad: float = math.pi / 4

    def __post_init__(self):
        Ib = _sym3(self.body_inertia_B_kg_m2)
        Iw = _sym3(self.wing_inertia_hinge_W_kg_m2)
        c = np.array(self.wing_cg_W_m, float).reshape(3)
        h = np.array(self.hinge_left_B_m, float).reshape(3)
        for name, v in (("body_mass_kg", self.body_mass_kg), ("wing_mass_kg", self.wing_mass_kg)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {v!r}")
        if not math.isfinite(self.stroke_plane_B_rad):
            raise ValueError("stroke_plane_B_rad must be finite")
        if np.any(np.linalg.eigvalsh(Ib) <= 0):
            raise ValueError("body inertia must be positive definite")
        m = float(self.wing_mass_kg)
        I_G = Iw - m * (np.dot(c, c) * np.eye(3) - np.outer(c, c))
        ev = np.linalg.eigvalsh(I_G)
        if np.any(ev <= 0):
            raise ValueError(
                "wing inertia about the hinge minus m c^2 (parallel axis) is not positive definite "
                f"(eigenvalues of the central inertia {ev.tolist()} kg m^2): the inertia, mass and centre "
                "of mass are inconsistent (was a central inertia given as the hinge inertia?)")
        for arr in (Ib, Iw, c, h):
            arr.setflags(write=False)
        object.__setattr__(self, "body_inertia_B_kg_m2", Ib)
        object.__setattr__(self, "wing_inertia_hinge_W_kg_m2", Iw)
        object.__setattr__(self, "wing_cg_W_m", c)
        object.__setattr__(self, "hinge_left_B_m", h)
        object.__setattr__(self, "body_mass_kg", float(self.body_mass_kg))
        object.__setattr__(self, "wing_mass_kg", m)
        object.__setattr__(self, "stroke_plane_B_rad", float(self.stroke_plane_B_rad))

    @classmethod
    def from_table(cls, body_mass_kg, body_inertia_B_kg_m2, wing_mass_kg, wing_inertia_W_kg_m2, wing_cg_W_m,
                   hinge_left_B_m, stroke_plane_B_rad=math.pi / 4, inertia_about: str = "cg") -> "MassProperties":
        """Build from tabulated values; ``inertia_about='cg'`` shifts a central wing inertia to the hinge
        (``I_H = I_G + m (|c|^2 I - c c^T)``), ``'hinge'`` takes it as given."""
        Iw = _sym3(wing_inertia_W_kg_m2)
        c = np.asarray(wing_cg_W_m, float).reshape(3)
        if inertia_about == "cg":
            Iw = Iw + float(wing_mass_kg) * (np.dot(c, c) * np.eye(3) - np.outer(c, c))
        elif inertia_about != "hinge":
            raise ValueError("inertia_about must be 'cg' or 'hinge'")
        return cls(body_mass_kg, body_inertia_B_kg_m2, wing_mass_kg, Iw, c, hinge_left_B_m, stroke_plane_B_rad)

    @classmethod
    def bumblebee(cls, stroke_plane_B_rad: float = math.pi / 4) -> "MassProperties":
        """Table 2.1 (B. ignitus): m_b = 390.99 mg, m_w = 0.76 mg, I_w (central, see module docstring),
        I_b = diag(2.2, 7.5, 7.7) 1e-9 kg m^2, hinge (6.8, 2.6, 2.6) mm (our body x points to the head; the
        thesis' x points to the tail, its (-6.8, 2.6, 2.6) mm), wing centre of mass (0.9, 8.0, 0) mm."""
        return cls.from_table(390.99e-6, [2.2e-9, 7.5e-9, 7.7e-9], 0.76e-6, [4.1e-11, 1.3e-12, 4.2e-11, -2.0e-12],
                              [0.9e-3, 8.0e-3, 0.0], [6.8e-3, 2.6e-3, 2.6e-3], stroke_plane_B_rad, "cg")

    @classmethod
    def from_insect(cls, insect, stroke_plane_B_rad: float | None = None, inertia_about: str = "cg") -> "MassProperties":
        """From :func:`flap_ros.core.params.load_insect` (its ``morphology`` section).

        Reads ``body_mass_kg, body_inertia_B_kg_m2, wing_mass_kg, wing_inertia_W_kg_m2, wing_cg_W_m,
        hinge_B_m`` (and ``wing_inertia_about`` if present); ``stroke_plane_B_rad`` defaults to body pitch
        + stroke-plane angle of the hover kinematics when those fields exist, else pi/4.
        """
        m = getattr(insect, "morphology", insect)
        about = getattr(m, "wing_inertia_about", inertia_about)
        if stroke_plane_B_rad is None:
            hk = getattr(insect, "hover_kinematics", None)
            pitch = getattr(hk, "body_pitch_deg", getattr(m, "body_pitch_deg", 45.0))
            spa = getattr(hk, "stroke_plane_deg", getattr(m, "stroke_plane_deg", 0.0))
            stroke_plane_B_rad = math.radians(float(pitch) + float(spa))
        return cls.from_table(m.body_mass_kg, m.body_inertia_B_kg_m2, m.wing_mass_kg, m.wing_inertia_W_kg_m2,
                              m.wing_cg_W_m, m.hinge_B_m, stroke_plane_B_rad, about)

    @property
    def total_mass_kg(self) -> float:
        return self.body_mass_kg + 2.0 * self.wing_mass_kg

    @property
    def R_BS(self) -> np.ndarray:
        return frames.rot_y(self.stroke_plane_B_rad)


def wing_mass_properties(morph: MassProperties, side: str):
    """``(m, c_W, I_H_W, h_B)`` of one wing: mass, centre of mass and hinge inertia in its own wing
    frame, hinge position in the body frame. The right wing is the mirror image of the left one; in
    its (mirrored) wing frame the mirror flips z, so ``c -> D c``, ``I -> D I D``, ``D = diag(1, 1, -1)``."""
    c = morph.wing_cg_W_m
    I = morph.wing_inertia_hinge_W_kg_m2
    if side == frames.RIGHT:
        c = _MIRROR_Z @ c
        I = _MIRROR_Z @ I @ _MIRROR_Z
    return morph.wing_mass_kg, c, I, frames.hinge_B(side, morph.hinge_left_B_m)


def joint_jacobian(side: str, q, qd):
    """``G`` with ``omega_rel_W = G qd`` and the bias ``G' qd`` (eq. 2.41-2.42 and the first term of
    eq. 2.45-2.46), from :func:`flap_ros.core.frames.wing_angular_velocity_W`.

    Returns
    -------
    G : ndarray, shape (3, 3)
    bias_W : ndarray, shape (3,)
        rad/s^2, wing frame.
    """
    eye = np.eye(3)
    G = np.stack([frames.wing_angular_velocity_W(side, q, eye[i]) for i in range(3)], axis=1)
    bias = frames.wing_angular_velocity_W(side, q, qd, np.zeros(3))[1]
    return G, bias


def _skew(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _external_at(ext, t) -> np.ndarray:
    if ext is None:
        return np.zeros(6)
    if isinstance(ext, np.ndarray):
        return ext
    return np.asarray(ext(t), float).reshape(6)


def check_external_wrench(ext) -> None:
    """Contract of an external wrench: None, a finite (6,) vector, or ``wrench(t) -> (6,)`` (checked once)."""
    if ext is None:
        return
    if isinstance(ext, np.ndarray):
        if ext.shape != (6,) or not np.all(np.isfinite(ext)):
            raise ValueError(f"a constant external wrench must be a finite (6,) vector (N, N m), got {ext!r}")
        return
    if not callable(ext):
        raise TypeError("external_wrench_B must be None, a (6,) vector or a callable wrench(t) -> (6,)")
    for t in (0.0, 0.0123):
        w = np.asarray(ext(t), float)
        if w.shape != (6,) or not np.all(np.isfinite(w)):
            raise ValueError(f"external_wrench_B(t={t}) must return a finite (6,) vector "
                             f"(F_B in N, M_B in N m), got {w!r}")


def _wind_at(wind, t, p_W):
    if wind is None:
        return np.zeros(3)
    if isinstance(wind, np.ndarray):
        return wind
    return np.asarray(wind(t, p_W), float)


@dataclasses.dataclass(frozen=True, eq=False)
class DynamicsParams:
    """Everything ``f`` needs apart from ``(t, x, u)``.

    Parameters
    ----------
    morphology : MassProperties
    kinematics : pair of hover kinematics (left, right)
        Objects with ``evaluate(t) -> (angles, rates, accelerations)`` each (3,) for scalar ``t``
        (:class:`flap_ros.core.kinematics.WingKinematics`, :class:`HoverKinematics`); the commands are
        offsets to these.
    period_s : float
        Stroke period T (stroke n spans [n T, (n+1) T)); default from the kinematics' frequency.
    hinges : pair of WingHinges (left, right)
    aero : AeroModel
        :class:`flap_ros.core.loads.Vacuum` (default) or :class:`flap_ros.core.loads.CdamAero` ...
    external_wrench_B : None, (6,) or callable ``wrench(t) -> (6,)``
        External force (N) and moment about the body centre of mass (N m), body frame, e.g. the
        magnetic torque pulse of chapter 4 (:class:`flap_ros.core.gusts.WrenchPulse` ``.wrench_B``).
        Instantaneous kicks are state changes: apply them between ``integrate`` calls.
    wind : None, (3,) or callable ``wind(t, p_W) -> (3,)``
        Air velocity, world frame, m/s; evaluated at each hinge and at the body centre of mass.
    gravity_m_s2 : float
        0 for the vacuum/momentum tests.
    tethered : bool
        Eq. 2.43-2.44: the body's velocity and angular velocity (body frame) stay constant.
    steps_per_stroke : int
        RK4 steps per stroke (>= 1; default 100).
    max_body_rate_rad_s, max_wing_rate_rad_s, max_speed_m_s : float
        Physical bounds: the integration stops when exceeded.
    limits : CommandLimits
        Section 5.3.3 (applied by the integrators to each stroke's command; ``f`` takes ``u`` as given).
    check_contracts : bool
        Check the wind and aerodynamic-model contracts once here (default True).

    Attributes
    ----------
    hover : pair of HoverReference
        Mean and peak-to-peak hover positional angle of each wing (for the amplitude commands).
    step_s, prescribed_mask : see the properties.
    """

    morphology: MassProperties
    kinematics: Any
    period_s: float | None = None
    hinges: Any = (WingHinges(), WingHinges())
    aero: Any = dataclasses.field(default_factory=Vacuum)
    wind: Any = None
    external_wrench_B: Any = None
    gravity_m_s2: float = GRAVITY_M_S2
    tethered: bool = False
    steps_per_stroke: int = 100
    max_body_rate_rad_s: float = 5000.0
    max_wing_rate_rad_s: float = 2.0e5
    max_speed_m_s: float = 100.0
    limits: CommandLimits = CommandLimits()
    check_contracts: bool = True
    #: (:meth:`replace`) the aerodynamic model is the checked one of the params it replaces: not checked again
    _aero_checked: dataclasses.InitVar[bool] = False

    def __post_init__(self, _aero_checked: bool = False):
        kin = self.kinematics
        if not isinstance(kin, (tuple, list)):
            kin = (kin, kin)
        if len(kin) != 2:
            raise ValueError("kinematics must be one hover kinematics or a (left, right) pair")
        object.__setattr__(self, "kinematics", tuple(kin))
        hin = self.hinges
        if isinstance(hin, WingHinges):
            hin = (hin, hin)
        if len(hin) != 2 or not all(isinstance(h, WingHinges) for h in hin):
            raise ValueError("hinges must be one WingHinges or a (left, right) pair")
        object.__setattr__(self, "hinges", tuple(hin))
        T = self.period_s
        if T is None:
            fr = getattr(kin[0], "frequency_hz", None)
            if fr is None:
                raise ValueError("period_s is required when the kinematics have no frequency_hz")
            T = 1.0 / float(fr)
        T = float(T)
        if not (math.isfinite(T) and T > 0):
            raise ValueError(f"period_s must be finite and > 0, got {T!r}")
        object.__setattr__(self, "period_s", T)
        if int(self.steps_per_stroke) != self.steps_per_stroke or self.steps_per_stroke < 1:
            raise ValueError(f"steps_per_stroke must be a positive integer, got {self.steps_per_stroke!r}")
        object.__setattr__(self, "steps_per_stroke", int(self.steps_per_stroke))
        for name in ("gravity_m_s2", "max_body_rate_rad_s", "max_wing_rate_rad_s", "max_speed_m_s"):
            v = float(getattr(self, name))
            if not math.isfinite(v) or v < 0:
                raise ValueError(f"{name} must be finite and >= 0, got {v!r}")
            object.__setattr__(self, name, v)
        w = self.wind
        if isinstance(w, (list, tuple, np.ndarray)):
            w = np.array(w, float)
            w.setflags(write=False)
            object.__setattr__(self, "wind", w)
        e = self.external_wrench_B
        if isinstance(e, (list, tuple, np.ndarray)):
            e = np.array(e, float)
            e.setflags(write=False)
            object.__setattr__(self, "external_wrench_B", e)
        if self.check_contracts:
            check_wind(self.wind)
            check_external_wrench(self.external_wrench_B)
            if not _aero_checked:
                check_aero_model(self.aero)
        refs = tuple(hover_reference(k, T) for k in self.kinematics)
        object.__setattr__(self, "hover", refs)

    @property
    def step_s(self) -> float:
        """RK4 step h = T / steps_per_stroke, s."""
        return self.period_s / self.steps_per_stroke

    @property
    def prescribed_mask(self) -> np.ndarray:
        """(6,) bool, angles (phi, theta, eta)_L, (phi, theta, eta)_R that are prescribed."""
        return np.concatenate([h.prescribed_mask for h in self.hinges])

    def replace(self, **changes) -> "DynamicsParams":
        """A copy with ``changes`` (``dataclasses.replace``), checked as a new one is, except that the aerodynamic
        model, when it is this one's and was checked here, is not evaluated again (every stepper of a run replaces
        the wind and the wrench)."""
        same_aero = "aero" not in changes or changes["aero"] is self.aero
        return dataclasses.replace(self, **changes, _aero_checked=same_aero and self.check_contracts)


class Evaluation(NamedTuple):
    """Everything computed by one evaluation of the dynamics at ``(t, x, u)``.

    xdot : (25,) state derivative.
    nudot : (12,) ``[v_B', w_WB_B', q_L'', q_R'']`` (m/s^2, rad/s^2).
    q, qd, qdd : (6,) hinge angles, rates, accelerations used (prescribed ones from the kinematics).
    tau : (6,) generalized hinge torques applied by the body on the wings (N m); for prescribed
        angles solved from eq. 2.45-2.46, otherwise the hinge model's.
    tau_elastic, tau_damping, tau_active : (6,) decomposition ``tau = elastic + damping + active``
        (``active``: actuator torque; for prescribed angles everything not taken by a parallel spring).
    F_aero_W, M_aero_W : (2, 3) aerodynamic force and moment about the hinge of the (left, right)
        wing, wing frame (N, N m), including added mass at the solved accelerations.
    F_body_aero_B, M_body_aero_B : (3,) body aerodynamic force and moment about the CoM (body frame).
    aero_wrench_B : (6,) total aerodynamic force and moment about the body CoM, body frame.
    tether_wrench_B : (6,) wrench the tether applies on the body (tethered mode; zeros otherwise).
    power : dict of (2,) arrays per wing (W): ``aero``, ``inertial``, ``gravity``, ``elastic``,
        ``damping``, ``actuator`` with ``actuator = inertial + aero + gravity + elastic + damping``.
    """

    xdot: np.ndarray
    nudot: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    tau_elastic: np.ndarray
    tau_damping: np.ndarray
    tau_active: np.ndarray
    F_aero_W: np.ndarray
    M_aero_W: np.ndarray
    F_body_aero_B: np.ndarray
    M_body_aero_B: np.ndarray
    aero_wrench_B: np.ndarray
    tether_wrench_B: np.ndarray
    power: dict


def _joint_state(t, x, u, params: DynamicsParams):
    """Angles, rates and (for prescribed ones) accelerations of the six hinge angles."""
    q = np.array(x[SL.angles], float)
    qd = np.array(x[SL.rates], float)
    qdd = np.full(6, np.nan)
    mask = params.prescribed_mask
    if mask.any():
        for k, side in enumerate(frames.SIDES):
            sl = slice(3 * k, 3 * k + 3)
            if not mask[sl].any():
                continue
            hq, hqd, hqdd = (np.asarray(a, float).reshape(3) for a in params.kinematics[k].evaluate(float(t)))
            sigma = frames.side_sign(side) * -1.0      # +1 right, -1 left
            cq, cqd, cqdd = commanded_angles(hq, hqd, hqdd, u, sigma, params.hover[k], t, params.period_s)
            m = mask[sl]
            q[sl][m] = cq[m]
            qd[sl][m] = cqd[m]
            qdd[sl][m] = cqdd[m]
    return q, qd, qdd


def evaluate(t: float, x, u, params: DynamicsParams) -> Evaluation:
    """Evaluate the dynamics (see the module docstring) at time ``t`` (s), state ``x`` (25,),
    command ``u`` ((5,), (10,) or None)."""
    x = np.asarray(x, float)
    if x.shape != (N_STATE,):
        raise ValueError(f"state must have shape ({N_STATE},), got {x.shape}")
    u_pair = np.concatenate(as_command_pair(u))
    morph = params.morphology
    p = x[SL.p]
    quat = x[SL.q]
    R_WB = frames.quat_to_R(quat / np.linalg.norm(quat))
    v = x[SL.v]
    w = x[SL.w]
    g_B = R_WB.T @ np.array([0.0, 0.0, -params.gravity_m_s2])
    q, qd, qdd_presc = _joint_state(t, x, u_pair, params)

    M = np.zeros((12, 12))
    Q = np.zeros(12)
    M[0:3, 0:3] = morph.body_mass_kg * np.eye(3)
    M[3:6, 3:6] = morph.body_inertia_B_kg_m2
    Ib = morph.body_inertia_B_kg_m2
    # body aerodynamics (eq. 2.24-2.27), wind at the centre of mass
    v_air_B = v - R_WB.T @ _wind_at(params.wind, t, p)
    Fb, Mb = (np.asarray(a, float).reshape(3) for a in params.aero.body_loads(t, v_air_B[None, :]))
    ext = _external_at(params.external_wrench_B, t)
    Q[0:3] += Fb + morph.body_mass_kg * g_B - morph.body_mass_kg * np.cross(w, v) + ext[0:3]
    Q[3:6] += Mb - np.cross(w, Ib @ w) + ext[3:6]

    wings = []
    R_BS = morph.R_BS
    for k, side in enumerate(frames.SIDES):
        sl = slice(3 * k, 3 * k + 3)
        m, c_W, I_W, h = wing_mass_properties(morph, side)
        R = R_BS @ frames.R_SW(side, *q[sl])           # R_B,W: wing -> body
        G, bias_W = joint_jacobian(side, q[sl], qd[sl])
        w_rel_W = G @ qd[sl]
        w_rel = R @ w_rel_W
        Om = w + w_rel
        c = R @ c_W
        I_H = R @ I_W @ R.T
        J = np.zeros((6, 12))
        J[0:3, 0:3] = np.eye(3)
        J[0:3, 3:6] = -_skew(h)
        J[3:6, 3:6] = np.eye(3)
        J[3:6, 6 + 3 * k:9 + 3 * k] = R @ G
        b = np.concatenate([np.cross(w, v) + np.cross(w, np.cross(w, h)), R @ bias_W + np.cross(w, w_rel)])
        M6 = np.block([[m * np.eye(3), -m * _skew(c)], [m * _skew(c), I_H]])
        g6 = np.concatenate([m * np.cross(Om, np.cross(Om, c)), np.cross(Om, I_H @ Om)])
        # aerodynamic loads: affine in the accelerations (added mass into the mass matrix)
        p_H = p + R_WB @ h
        v_H = v + np.cross(w, h)
        v_air_W = R.T @ (v_H - R_WB.T @ _wind_at(params.wind, t, p_H))
        W0_W, A_W = affine_wing_loads(params.aero, side, t, v_air_W, R.T @ Om)
        R6 = np.zeros((6, 6))
        R6[0:3, 0:3] = R
        R6[3:6, 3:6] = R
        W0 = R6 @ W0_W
        A = R6 @ A_W @ R6.T
        W_grav = np.concatenate([m * g_B, m * np.cross(c, g_B)])
        M += J.T @ (M6 - A) @ J
        Q += J.T @ (W0 + W_grav + A @ b - g6 - M6 @ b)
        wings.append(dict(side=side, R=R, J=J, b=b, M6=M6, g6=g6, W0=W0, A=A, W_grav=W_grav, w_rel=w_rel,
                          h=h, R6=R6))

    # hinge torques of the passive joints
    mask = params.prescribed_mask
    tau_el = np.zeros(6)
    tau_dm = np.zeros(6)
    tau_ac = np.zeros(6)
    tau = np.zeros(6)
    joints = [j for hw in params.hinges for j in hw.joints]
    for i, jt in enumerate(joints):
        ht = hinge_torque(jt, t, q[i], qd[i], params.period_s)
        tau_el[i], tau_dm[i] = float(ht.elastic), float(ht.damping)
        if not mask[i]:
            tau_ac[i] = float(ht.active)
            tau[i] = float(ht.total)
            Q[6 + i] += tau[i]

    # known accelerations: prescribed angles (eq. 2.45-2.46), tethered body (eq. 2.43-2.44)
    known = np.zeros(12, bool)
    nudot = np.zeros(12)
    known[6:][mask] = True
    nudot[6:][mask] = qdd_presc[mask]
    if params.tethered:
        known[0:6] = True
    free = ~known
    if free.any():
        rhs = Q[free] - M[np.ix_(free, known)] @ nudot[known]
        nudot[free] = np.linalg.solve(M[np.ix_(free, free)], rhs)
    resid = M @ nudot - Q             # = S tau for the prescribed rows, tether wrench for the body rows
    tau[mask] = resid[6:][mask]
    tau_ac[mask] = tau[mask] - tau_el[mask] - tau_dm[mask]
    tether = resid[0:6] if params.tethered else np.zeros(6)

    # loads and powers at the solved accelerations
    F_aero_W = np.zeros((2, 3))
    M_aero_W = np.zeros((2, 3))
    aero_B = np.concatenate([Fb, Mb])
    P = {k: np.zeros(2) for k in ("aero", "inertial", "gravity", "elastic", "damping", "actuator")}
    for k, wd in enumerate(wings):
        acc = wd["J"] @ nudot + wd["b"]
        W_aero = wd["W0"] + wd["A"] @ acc
        W_req = wd["M6"] @ acc + wd["g6"]
        W_aero_W = wd["R6"].T @ W_aero
        F_aero_W[k], M_aero_W[k] = W_aero_W[:3], W_aero_W[3:]
        aero_B[0:3] += W_aero[:3]
        aero_B[3:6] += np.cross(wd["h"], W_aero[:3]) + W_aero[3:]
        wr = wd["w_rel"]
        sl = slice(3 * k, 3 * k + 3)
        P["aero"][k] = -W_aero[3:] @ wr
        P["inertial"][k] = W_req[3:] @ wr
        P["gravity"][k] = -wd["W_grav"][3:] @ wr
        P["elastic"][k] = -tau_el[sl] @ qd[sl]
        P["damping"][k] = -tau_dm[sl] @ qd[sl]
        P["actuator"][k] = tau_ac[sl] @ qd[sl]

    xdot = np.zeros(N_STATE)
    xdot[SL.p] = R_WB @ v
    xdot[SL.q] = frames.quat_rate(quat, w)
    xdot[SL.v] = nudot[0:3]
    xdot[SL.w] = nudot[3:6]
    xdot[SL.angles] = qd
    xdot[SL.rates] = nudot[6:12]
    return Evaluation(xdot, nudot, q, qd, nudot[6:12].copy(), tau, tau_el, tau_dm, tau_ac, F_aero_W, M_aero_W,
                      Fb, Mb, aero_B, tether, P)


def f(t: float, x, u, params: DynamicsParams) -> np.ndarray:
    """State derivative ``dx/dt`` (25,) at time ``t`` (s), state ``x`` (25,), command ``u``.

    The one dynamics signature of flap_ros (simulation, trim, linearization). See the module docstring
    for the state layout, the command and the formulation.
    """
    return evaluate(t, x, u, params).xdot


def initial_state(params: DynamicsParams, t0: float = 0.0, u=None, p_WB_W=(0.0, 0.0, 0.0),
                  q_WB=None, body_pitch_rad: float = math.pi / 4, v_B=(0.0, 0.0, 0.0),
                  w_WB_B=(0.0, 0.0, 0.0), angles=None, rates=None) -> np.ndarray:
    """A state vector (25,) at ``t0``: prescribed angles from the commanded kinematics, passive ones
    from ``angles``/``rates`` (default: their resting angles, at rest). Attitude ``q_WB`` or a nose-up
    pitch ``body_pitch_rad`` (``R_WB = Ry(-chi)``, 45 deg default)."""
    x = np.zeros(N_STATE)
    x[SL.p] = p_WB_W
    if q_WB is None:
        q_WB = frames.R_to_quat(frames.R_WB_pitch(body_pitch_rad))
    q_WB = np.asarray(q_WB, float)
    x[SL.q] = q_WB / np.linalg.norm(q_WB)
    x[SL.v] = v_B
    x[SL.w] = w_WB_B
    joints = [j for hw in params.hinges for j in hw.joints]
    x[SL.angles] = [j.rest for j in joints] if angles is None else np.asarray(angles, float)
    x[SL.rates] = 0.0 if rates is None else np.asarray(rates, float)
    q, qd, _ = _joint_state(t0, x, np.concatenate(as_command_pair(u)), params)
    x[SL.angles] = q
    x[SL.rates] = qd
    return x


@dataclasses.dataclass(frozen=True)
class DynamicsSettings:
    """The ``dynamics`` section of a config file (strict YAML, :func:`load_dynamics_settings`).

    Attributes
    ----------
    steps_per_stroke : int
        RK4 steps per stroke (>= 100 recommended; the default).
    max_body_rate_rad_s, max_wing_rate_rad_s, max_speed_m_s : float
        Physical bounds that stop the integration.
    tethered : bool
        Eq. 2.43-2.44.
    n_elements : int or None
        Blade elements of the dynamics' CDAM (None: the planform's).
    amplitude_min_ratio, amplitude_max_ratio, mean_positional_max_deg : float
        Command limits of section 5.3.3.
    hinges : HingesConfig
        Hinge model per wing and angle (default: all prescribed).
    """

    steps_per_stroke: int = field_spec(100, minimum=1)
    max_body_rate_rad_s: float = field_spec(5000.0, positive=True)
    max_wing_rate_rad_s: float = field_spec(2.0e5, positive=True)
    max_speed_m_s: float = field_spec(100.0, positive=True)
    tethered: bool = False
    n_elements: int | None = field_spec(None, minimum=1)
    amplitude_min_ratio: float = field_spec(0.1, nonnegative=True)
    amplitude_max_ratio: float = field_spec(1.2, positive=True)
    mean_positional_max_deg: float = field_spec(20.0, nonnegative=True)
    hinges: HingesConfig = HingesConfig()

    def validate(self) -> None:
        if self.amplitude_min_ratio > self.amplitude_max_ratio:
            raise ValueError("amplitude_min_ratio must not exceed amplitude_max_ratio")

    def params_kwargs(self) -> dict:
        """Keyword arguments of :class:`DynamicsParams` (and ``n_elements``) from these settings."""
        return dict(steps_per_stroke=self.steps_per_stroke, max_body_rate_rad_s=self.max_body_rate_rad_s,
                    max_wing_rate_rad_s=self.max_wing_rate_rad_s, max_speed_m_s=self.max_speed_m_s,
                    tethered=self.tethered, hinges=self.hinges.hinges(),
                    limits=CommandLimits(self.amplitude_min_ratio, self.amplitude_max_ratio,
                                         math.radians(self.mean_positional_max_deg)))


def load_dynamics_settings(path, section: str | None = "dynamics") -> DynamicsSettings:
    """Read :class:`DynamicsSettings` from a YAML file (its ``section``); errors name file and key."""
    return load_config(DynamicsSettings, path, section)
