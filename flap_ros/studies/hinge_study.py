r"""Elastic wing hinges (thesis chapter 3): passive pitch and deviation in tethered hover, and the
power saved by elastic storage.

Two studies, both on the wing-body dynamics of :mod:`flap_ros.core.dynamics` (compiled RK4 of
:mod:`flap_ros.core.dynamics_fast`, hinge models of :mod:`flap_ros.core.hinges`):

1. :func:`hinge_point` — section 3.3, Fig. 3.5-3.6, as a pure point function for the sweep runner
   (:mod:`flap_ros.studies.sweep`). Tethered hover (body fixed at the hover attitude), the stroke
   prescribed (the trimmed hover kinematics of ``insect.hover()``: active stroke), elevation and
   feathering passive: one torsional spring each (eq. 2.47-2.48, ``k_theta`` and ``k_eta`` in units of
   ``k_0 = 2.61e-6 N m``, optional dampings). The motion is run until it is periodic, then analysed
   over whole strokes (see *Periodic state*, *Results*). Optionally on another wing: a digitized
   planform (``wing``, Fourier format, edges relative to the feathering axis) with its inertia computed
   from the planform (``wing_mass = 'planform'``, :mod:`flap_ros.core.wing_mass`; see :func:`_insect`).
2. :func:`ttswhm_power_comparison` — section 3.2, Fig. 3.4: the three-torsional-spring model
   (eq. 3.1-3.4, constants in ``config/hinges_ttswhm.yaml``, read by :func:`load_ttswhm`) as springs
   in parallel with the prescribed hover motion: the motion is unchanged, the springs take their part
   of the hinge torque, and the actuator's mean positive power is compared with the rigid hinge's.

Aerodynamics. The study uses the CDAM ``extended`` variant by default (fitted chordwise centre of
pressure with the rotational-damping and added-inertia moments about the feathering axis,
``config/cdam_coefficients.yaml``, checked against the CFD's pivot moments). The ``thesis`` variant applies the normal force on the
feathering axis: it has no aerodynamic feathering moment, so passive feathering is then driven by
the wing's inertia alone and is chaotic (``tests/core/test_dynamics_convergence.py``). ``medium =
'vacuum'`` switches the aerodynamics off (gravity stays).

Periodic state. After every stroke n the stroke-to-stroke change
``delta_n = max_t max(|theta_n(t) - theta_{n-1}(t)|, |eta_n(t) - eta_{n-1}(t)|)`` (degrees, left
wing, the N samples of the stroke; the right wing is its mirror image) is compared with ``tol_deg``.
Once ``delta_n < tol_deg`` (and at least ``min_strokes`` strokes ran) the motion is periodic and
``fft_strokes`` further strokes are integrated: they are the *periodic part* every result is computed
from. If the criterion is not met within ``max_strokes - fft_strokes`` strokes, the last
``fft_strokes`` strokes are used and ``periodic`` is False: an undamped hinge in vacuum never settles
(nothing dissipates; its free oscillation at the natural frequency persists, which is what Fig. 3.5a
measures). ``stroke_change_deg`` is the largest ``delta`` within the analysed strokes.

Feathering hinge and damping. By default (``k_eta_k0``, ``damping_eta``, ``eta_rest_deg`` None) the
feathering hinge is the thesis' whole eq. 3.2 (:func:`feathering_defaults`, from
``config/hinges_ttswhm.yaml``): ``k_eta = 5.27e-6 N m`` (2.02 k_0), ``C_eta = 8.51e-10 N m s``, rest at
``eta_0`` (88.3 deg ours). The single-spring model of section 3.3 (k_0 of Kolomenskiy et al. 2019,
fitted without damping, Fig. 3.3b) is ``k_eta_k0 = 1, damping_eta = 0, eta_rest_deg = 90``. The
elevation has no damping by default (eq. 3.4's dampings belong to the active steering). In air the
aerodynamic damping makes the motion periodic (``delta`` falls below the tolerance within a few tens
of strokes; docs/hinge_study.md). In vacuum only the feathering damper dissipates: the pitch settles,
the undamped deviation keeps its free oscillation (``damping_theta = 0``), which is what Fig. 3.5a
measures.

Frequencies. The natural frequency of the deviation is ``f_theta = (1/2 pi) sqrt(k_theta / I_theta)``
(Fig. 3.5a) with ``I_theta`` the wing's moment of inertia about the elevation axis through the hinge
at the perpendicular feathering position (eta = 90 deg: ``I_zz`` of the wing about its hinge, 9.1e-11
kg m^2 for Table 2.1's wing, 6.1e-11 for the CFD case's digitized wing with its planform inertia; the
thesis' ``k_theta* = 64 pi^2 f^2 I_zz`` at 190 k_0 implies it used 4.1e-11, the tabled central value). The stroke adds a centrifugal stiffness: for a wing turning about
the stroke-plane normal at ``phi'``, Lagrange's equation of the elevation at eta = 90 deg reads
``I_theta theta'' = -k_theta theta + phi'^2 ((I_yy - I_xx) sin theta cos theta + I_xy cos 2 theta)``
(hinge inertias, wing frame), so the stiffness seen by a small deviation is
``k_theta + (I_xx - I_yy) <phi'^2>`` (docs/hinge_study.md gives it for our hover) and
``f_theta,stiffened = (1/2 pi) sqrt((k_theta + (I_xx - I_yy) <phi'^2>) / I_theta)``; the ``I_xy phi'^2``
term forces the deviation at twice the flapping frequency. The feathering's natural frequency is
``(1/2 pi) sqrt(k_eta / I_yy)`` (Fig. 3.5b).

Results of :func:`hinge_point` (one flat dict; amplitudes peak-to-peak as the amplitudes of Table 2.6)
-----------------------------------------------------------------------------------------------------
Angles are the left wing's (the right wing is its mirror image in tethered symmetric hover); forces and
powers are of both wings. ``elevation_amplitude_deg``, ``feathering_amplitude_deg`` (peak-to-peak, deg); ``elevation_mean_deg``,
``feathering_min_deg``, ``feathering_max_deg``; ``vertical_force_N`` (mean world-vertical aerodynamic
force of both wings and the body, N) and ``vertical_force_per_weight``; ``horizontal_force_N``;
``power_W``: mean positive actuator power of both wings (W), ``sum_wings mean(max(P_act, 0))`` with
``P_act`` the power of the hinge torques not supplied by springs or dampers — here the stroke muscle's,
the passive hinges need none; ``power_efficiency_N_per_W`` = vertical force / ``power_W``;
``power_rigid_W``: the same motion through a rigid hinge (every angle's torque from the actuator, no
storage): ``sum_wings mean(max(P_inertial + P_aero + P_gravity, 0))``; ``power_saving`` =
``1 - power_W / power_rigid_W``; ``power_stroke_spring_W`` and ``power_saving_stroke_spring``: the same
with the stroke spring of eq. 3.1 (``K_phi``, ``phi_0`` of ``config/hinges_ttswhm.yaml``) in parallel
with the prescribed stroke (the three-spring hinge; the motion is unchanged, the actuator power becomes
``P_act + K_phi (phi - phi_0) phi'``); ``power_rigid_hover_W``, ``vertical_force_rigid_hover_N``: the
prescribed (rigid-hinge) hover kinematics themselves, for context; ``f_theta_dominant_hz``,
``f_eta_dominant_hz``: dominant frequency of the deviation and pitch (largest amplitude of the FFT of
the periodic part, mean removed, rectangular window over whole strokes), with
``fft_resolution_hz = f / fft_strokes``; ``f_theta_natural_hz``, ``f_theta_natural_stiffened_hz``,
``f_eta_natural_hz`` (formulas above); ``f_flap_hz``; ``theta_spectrum_deg``: single-sided amplitude
spectrum of the deviation (deg) from 0 to ``spectrum_harmonics`` times the flapping frequency in steps of
``fft_resolution_hz`` (Fig. 3.6e); convergence: ``periodic``, ``strokes_to_periodic`` (None when not
reached), ``strokes_run``, ``stroke_change_deg``, ``tol_deg``.

A stiffness <= 0 or non-finite, an unknown medium, or a simulation that diverges raises
:class:`HingeStudyError` with the reason; the sweep runner records the point as failed and goes on.
"""
from __future__ import annotations

import dataclasses
import functools
import math
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from flap_ros.core.config import field_spec, finite_number, load_config
from flap_ros.core.hinges import K0_N_M, HingeJoint, WingHinges

__all__ = [
    "MEDIA", "K0_N_M", "HingeStudyError", "hinge_point", "simulate_hinge", "HingeRun", "analyse_run",
    "wing_hinge_inertia", "natural_frequencies", "rigid_hover", "TtswhmConfig", "load_ttswhm",
    "default_ttswhm_path", "ttswhm_power_comparison", "study_points",
    "POINT_FUNCTION", "resonance_stiffness_k0", "feathering_defaults", "WING_MASS_SOURCES",
]

MEDIA = ("air", "vacuum")
#: the point function of the hinge study, for :func:`flap_ros.studies.sweep.run_sweep`
POINT_FUNCTION = "flap_ros.studies.hinge_study:hinge_point"

_THETA_L = 14   # state indices (flap_ros.core.dynamics.STATE_NAMES)
_ETA_L = 15


class HingeStudyError(ValueError):
    """A hinge-study point cannot be evaluated (bad input, or the simulation diverged)."""


# ---------------------------------------------------------------------------------------------
# configuration: config/hinges_ttswhm.yaml


@dataclasses.dataclass(frozen=True)
class TtswhmThesisValues:
    """Constants of eq. 3.1-3.4 and section 3.3 as printed (thesis conventions; SI, angles in deg)."""

    K_phi_N_m_per_rad: float = field_spec(positive=True, doc="K_phi of eq. 3.1")
    phi_0_deg: float = field_spec(minimum=-180.0, maximum=180.0, doc="phi_0 of eq. 3.1")
    d_N_m: float = field_spec(nonnegative=True, doc="d of eq. 3.1")
    k_eta_N_m_per_rad: float = field_spec(positive=True, doc="k_eta of eq. 3.2")
    eta_0_deg: float = field_spec(minimum=-180.0, maximum=180.0, doc="eta_0 of eq. 3.2")
    C_eta_N_m_s_per_rad: float = field_spec(nonnegative=True, doc="C_eta of eq. 3.2")
    k_theta_N_m_per_rad: float = field_spec(positive=True, doc="k_theta of eq. 3.3-3.4")
    c_1_N_m_s_per_rad: float = field_spec(doc="c_1 of eq. 3.4")
    c_2_N_m_s_per_rad: float = field_spec(doc="c_2 of eq. 3.4")
    torque_outside_N_m: float = field_spec(doc="T_b + T_a of eq. 3.4 outside [t_s, t_p]")
    torque_inside_N_m: float = field_spec(doc="T_b + T_a of eq. 3.4 inside [t_s, t_p]")
    t_s_fraction: float = field_spec(minimum=0.0, maximum=1.0, doc="t_s / T")
    t_p_fraction: float = field_spec(minimum=0.0, maximum=1.0, doc="t_p / T")
    k_0_N_m_per_rad: float = field_spec(positive=True, doc="k_0 of section 3.3")


@dataclasses.dataclass(frozen=True)
class TtswhmMapping:
    """Thesis angles to ours: ``angle_ours = offset_deg + sign * angle_thesis`` (signs +-1)."""

    phi_sign: float = field_spec(choices=(-1.0, 1.0))
    phi_offset_deg: float = field_spec(minimum=-180.0, maximum=180.0)
    theta_sign: float = field_spec(choices=(-1.0, 1.0))
    theta_offset_deg: float = field_spec(minimum=-180.0, maximum=180.0)
    eta_sign: float = field_spec(choices=(-1.0, 1.0))
    eta_offset_deg: float = field_spec(minimum=-180.0, maximum=180.0)


@dataclasses.dataclass(frozen=True)
class TtswhmConfig:
    """``config/hinges_ttswhm.yaml``: the three-torsional-spring wing hinge model of chapter 3.

    Attributes
    ----------
    sources : mapping of str
        Where every constant comes from.
    thesis_values : TtswhmThesisValues
        As printed, thesis conventions.
    mapping : TtswhmMapping
        Thesis angles to ours (torques conjugate to a flipped angle flip too, so stiffness, damping
        and drive keep their sign; the resting angles map like the angles).
    """

    sources: Mapping[str, str]
    thesis_values: TtswhmThesisValues
    mapping: TtswhmMapping

    def validate(self) -> None:
        tv = self.thesis_values
        if tv.t_s_fraction > tv.t_p_fraction:
            raise ValueError("thesis_values: t_s_fraction must not exceed t_p_fraction")
        if not math.isclose(tv.k_0_N_m_per_rad, K0_N_M, rel_tol=1e-12):
            raise ValueError(f"thesis_values.k_0_N_m_per_rad = {tv.k_0_N_m_per_rad} differs from "
                             f"flap_ros.core.hinges.K0_N_M = {K0_N_M}")

    # thesis -> ours ----------------------------------------------------------------------------
    @property
    def phi_0_rad(self) -> float:
        """Resting positional angle of eq. 3.1 in our convention, rad."""
        m = self.mapping
        return math.radians(m.phi_offset_deg + m.phi_sign * self.thesis_values.phi_0_deg)

    @property
    def eta_0_rad(self) -> float:
        """Resting feathering angle of eq. 3.2 in our convention, rad."""
        m = self.mapping
        return math.radians(m.eta_offset_deg + m.eta_sign * self.thesis_values.eta_0_deg)

    @property
    def theta_0_rad(self) -> float:
        """Resting elevation of eq. 3.3 (0 in the thesis) in our convention, rad."""
        m = self.mapping
        return math.radians(m.theta_offset_deg + m.theta_sign * 0.0)

    def hinges(self) -> WingHinges:
        """The TTSWHM as a dynamic model (eq. 3.1 driven stroke, eq. 3.2 feathering spring, eq. 3.4
        minimal elevation), our conventions. Eq. 3.4's torques are the fitted ``T_b + T_a`` (see
        :mod:`flap_ros.core.hinges`); the elevation torque's sign is the thesis' (same sense)."""
        tv = self.thesis_values
        s = self.mapping.theta_sign
        return WingHinges(
            phi=HingeJoint.driven_spring(tv.K_phi_N_m_per_rad, tv.d_N_m, rest=self.phi_0_rad),
            theta=HingeJoint.minimal_elevation(tv.k_theta_N_m_per_rad, tv.c_1_N_m_s_per_rad, tv.c_2_N_m_s_per_rad,
                                               s * tv.torque_outside_N_m, s * tv.torque_inside_N_m,
                                               tv.t_s_fraction, tv.t_p_fraction, rest=self.theta_0_rad),
            eta=HingeJoint.spring(tv.k_eta_N_m_per_rad, tv.C_eta_N_m_s_per_rad, rest=self.eta_0_rad),
        )

    def parallel_hinges(self, stroke: bool = True, elevation: bool = True, feathering: bool = True,
                        eta_0_rad: float | None = None, feathering_damper: bool = True) -> WingHinges:
        """The springs of eq. 3.1-3.3 in parallel with prescribed angles (section 3.2 bookkeeping).

        Stroke: ``K_phi`` about ``phi_0`` (the drive ``d sgn(phi')`` is the muscle, i.e. part of the
        actuator). Feathering: ``k_eta`` about ``eta_0`` with the damper ``C_eta`` (a passive damper
        costs actuator power). Elevation: ``k_theta`` about 0 (eq. 3.3's damping and ``T_b`` belong to
        the steering muscle, part of the actuator).
        """
        tv = self.thesis_values
        e0 = self.eta_0_rad if eta_0_rad is None else float(eta_0_rad)
        return WingHinges(
            phi=HingeJoint("prescribed", stiffness=tv.K_phi_N_m_per_rad if stroke else 0.0, rest=self.phi_0_rad),
            theta=HingeJoint("prescribed", stiffness=tv.k_theta_N_m_per_rad if elevation else 0.0,
                             rest=self.theta_0_rad),
            eta=HingeJoint("prescribed", stiffness=tv.k_eta_N_m_per_rad if feathering else 0.0,
                           damping=tv.C_eta_N_m_s_per_rad if (feathering and feathering_damper) else 0.0,
                           rest=e0),
        )

    def mapped_values(self) -> dict:
        """The constants in our conventions (SI; angles in degrees), for reports."""
        tv = self.thesis_values
        return {"K_phi_N_m_per_rad": tv.K_phi_N_m_per_rad, "phi_0_deg": math.degrees(self.phi_0_rad),
                "d_N_m": tv.d_N_m, "k_eta_N_m_per_rad": tv.k_eta_N_m_per_rad,
                "eta_0_deg": math.degrees(self.eta_0_rad), "C_eta_N_m_s_per_rad": tv.C_eta_N_m_s_per_rad,
                "k_theta_N_m_per_rad": tv.k_theta_N_m_per_rad, "theta_0_deg": math.degrees(self.theta_0_rad),
                "c_1_N_m_s_per_rad": tv.c_1_N_m_s_per_rad, "c_2_N_m_s_per_rad": tv.c_2_N_m_s_per_rad,
                "torque_outside_N_m": self.mapping.theta_sign * tv.torque_outside_N_m,
                "torque_inside_N_m": self.mapping.theta_sign * tv.torque_inside_N_m,
                "t_s_fraction": tv.t_s_fraction, "t_p_fraction": tv.t_p_fraction}


def default_ttswhm_path() -> Path:
    """The shipped ``config/hinges_ttswhm.yaml`` (next to the default insect file)."""
    from flap_ros.core.params import default_insect_path
    return default_insect_path().parent / "hinges_ttswhm.yaml"


@functools.lru_cache(maxsize=8)
def _load_ttswhm_cached(path: str) -> TtswhmConfig:
    return load_config(TtswhmConfig, path)


def load_ttswhm(path: str | Path | None = None) -> TtswhmConfig:
    """Read the TTSWHM constants strictly (errors name the file and the key).

    Parameters
    ----------
    path : str or Path, optional
        Default :func:`default_ttswhm_path`.
    """
    return _load_ttswhm_cached(str(Path(path) if path is not None else default_ttswhm_path()))


# ---------------------------------------------------------------------------------------------
# the insect, inertias, natural frequencies


WING_MASS_SOURCES = ("table", "planform")


def check_study_insect(insect: str | None = None, wing: str | None = None, wing_mass: str | None = None,
                       leading_edge_mass_bias: float | None = None) -> None:
    """Raise :class:`HingeStudyError` with the reason if the study's insect cannot be built (see :func:`_insect`)."""
    from flap_ros.core.config import ConfigError
    try:
        _insect(insect, wing, wing_mass, leading_edge_mass_bias)
    except (ConfigError, ValueError, OSError) as exc:
        if isinstance(exc, HingeStudyError):
            raise
        raise HingeStudyError(str(exc)) from None


@functools.lru_cache(maxsize=8)
def _insect(path: str | None, wing: str | None = None, wing_mass: str | None = None,
            leading_edge_mass_bias: float | None = None):
    """The study's insect: the YAML ``path`` (default the shipped bumblebee), optionally on another wing.

    ``wing``: a digitized planform in the Fourier radius format (WABBIT/FLUSI ``.ini``, edges relative to
    the feathering axis; e.g. ``shared/data/wing_shapes/b_ignitus.ini``), scaled to the morphology's wing
    length; None keeps the file's own planform (the shipped parametric one). ``wing_mass``: the source
    of the wing's centre of mass and inertia, ``'table'`` (Table 2.1 as in the YAML) or ``'planform'``
    (computed from the planform, :mod:`flap_ros.core.wing_mass`); default: ``'planform'`` with a
    ``wing``, else the YAML's ``planform.wing_mass``. ``leading_edge_mass_bias``: that distribution's
    ``b`` (default the YAML's).
    """
    import dataclasses as dc

    from flap_ros.core.config import ConfigError
    from flap_ros.core.params import load_insect, with_planform_mass

    ins = load_insect(path)
    if wing is None and wing_mass is None and leading_edge_mass_bias is None:
        return ins
    pf = ins.planform
    if wing is not None:
        wpath = Path(wing).expanduser()
        if not wpath.is_file():
            raise HingeStudyError(f"wing file not found: {wpath}")
        pf = dc.replace(pf, kind="fourier_file", path=str(wpath.resolve()), length_m=ins.morphology.wing_length_m,
                        wing_mass="planform")
    if wing_mass is not None:
        if wing_mass not in WING_MASS_SOURCES:
            raise HingeStudyError(f"wing_mass must be one of {WING_MASS_SOURCES}, got {wing_mass!r}")
        pf = dc.replace(pf, wing_mass=wing_mass)
    if leading_edge_mass_bias is not None:
        b = _check_finite("leading_edge_mass_bias", leading_edge_mass_bias)
        if not 0.0 <= b < 1.0:
            raise HingeStudyError(f"leading_edge_mass_bias must be in [0, 1), got {b!r}")
        pf = dc.replace(pf, leading_edge_mass_bias=b)
    ins = dc.replace(ins, planform=pf)
    if pf.wing_mass == "table":
        return ins
    try:
        from flap_ros.core.insect_model import wing_geometry
        wing_geometry(ins, 5)
        return with_planform_mass(ins)
    except (ValueError, OSError, ConfigError) as exc:
        raise HingeStudyError(f"cannot use the wing {pf.path}: {exc}") from None


def wing_hinge_inertia(source) -> dict:
    """Moments of inertia of the (left) wing about its hinge that enter the natural frequencies.

    Parameters
    ----------
    source : InsectParams or MassProperties
        An insect (:func:`flap_ros.core.params.load_insect`) or the dynamics' mass properties.

    Returns
    -------
    dict
        ``I_theta`` (about the elevation axis at eta = 90 deg, i.e. the wing-frame z axis), ``I_eta``
        (about the feathering axis, wing y), ``I_xx``, ``I_yy``, ``I_xy`` (hinge inertia tensor, wing
        frame), all kg m^2.
    """
    from flap_ros.core.dynamics import MassProperties
    morph = source if isinstance(source, MassProperties) else MassProperties.from_insect(source)
    I_H = morph.wing_inertia_hinge_W_kg_m2
    return {"I_theta": float(I_H[2, 2]), "I_eta": float(I_H[1, 1]), "I_xx": float(I_H[0, 0]),
            "I_yy": float(I_H[1, 1]), "I_xy": float(I_H[0, 1])}


def natural_frequencies(k_theta_N_m: float, k_eta_N_m: float, inertia: Mapping[str, float],
                        mean_phi_rate_sq: float = 0.0) -> dict:
    """Natural frequencies of the passive deviation and pitch (see the module docstring), Hz.

    Parameters
    ----------
    k_theta_N_m, k_eta_N_m : float
        Elevation and feathering spring stiffness, N m / rad.
    inertia : mapping
        :func:`wing_hinge_inertia`.
    mean_phi_rate_sq : float
        Cycle mean of the squared stroke rate ``<phi'^2>``, rad^2/s^2 (0: no centrifugal stiffening).

    Returns
    -------
    dict
        ``f_theta_natural_hz`` = (1/2 pi) sqrt(k_theta / I_theta), ``f_theta_natural_stiffened_hz``
        with the stroke's centrifugal stiffness ``(I_xx - I_yy) <phi'^2>``, ``f_eta_natural_hz`` =
        (1/2 pi) sqrt(k_eta / I_eta), ``k_centrifugal_N_m`` (N m / rad).
    """
    kc = (inertia["I_xx"] - inertia["I_yy"]) * float(mean_phi_rate_sq)
    two_pi = 2.0 * math.pi
    return {"f_theta_natural_hz": math.sqrt(k_theta_N_m / inertia["I_theta"]) / two_pi,
            "f_theta_natural_stiffened_hz": math.sqrt(max(k_theta_N_m + kc, 0.0) / inertia["I_theta"]) / two_pi,
            "f_eta_natural_hz": math.sqrt(k_eta_N_m / inertia["I_eta"]) / two_pi,
            "k_centrifugal_N_m": kc}


def resonance_stiffness_k0(n: int, f_flap_hz: float, inertia: Mapping[str, float],
                           mean_phi_rate_sq: float = 0.0) -> float:
    """Elevation stiffness (units of k_0) whose (stiffened) natural frequency is ``n`` times the
    flapping frequency: ``k = (2 pi n f)^2 I_theta - (I_xx - I_yy) <phi'^2>``."""
    kc = (inertia["I_xx"] - inertia["I_yy"]) * float(mean_phi_rate_sq)
    return ((2.0 * math.pi * n * f_flap_hz) ** 2 * inertia["I_theta"] - kc) / K0_N_M


# ---------------------------------------------------------------------------------------------
# simulation


@dataclasses.dataclass
class HingeRun:
    """A tethered hover run to a periodic state (:func:`simulate_hinge`).

    Attributes
    ----------
    params : DynamicsParams
    strokes : list of Trajectory
        One per stroke (N + 1 samples each, the last sample is the next stroke's first).
    changes_deg : list of float
        ``delta_n`` for n = 1, 2, ... (deg), see the module docstring.
    strokes_to_periodic : int or None
        First stroke count n with ``delta_n < tol`` (None when not reached).
    window : slice
        The analysed strokes (indices into ``strokes``).
    """

    params: Any
    strokes: list
    changes_deg: list
    strokes_to_periodic: int | None
    window: slice

    @property
    def periodic(self) -> bool:
        return self.strokes_to_periodic is not None

    def samples(self, which: slice | None = None) -> dict:
        """Concatenated samples of the given strokes (default: the window), N per stroke.

        Returns
        -------
        dict of ndarray
            ``t`` (n,), ``x`` (n, 25), ``aero_wrench_B`` (n, 6), ``power`` (dict of (n, 2)).
        """
        trs = self.strokes[self.window if which is None else which]
        cat = lambda f: np.concatenate([f(tr)[:-1] for tr in trs])   # noqa: E731
        return {"t": cat(lambda tr: tr.t), "x": cat(lambda tr: tr.x),
                "aero_wrench_B": cat(lambda tr: tr.aero_wrench_B),
                "power": {k: cat(lambda tr, k=k: tr.power[k]) for k in trs[0].power}}


def _check_positive(name: str, value: float) -> float:
    v = finite_number(name, value, HingeStudyError)
    if v <= 0:
        raise HingeStudyError(f"{name} must be > 0 (a passive hinge needs a restoring spring), got {v!r}")
    return v


def _check_int(name: str, value, minimum: int) -> int:
    if isinstance(value, bool) or int(value) != value or int(value) < minimum:
        raise HingeStudyError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _check_finite(name: str, value) -> float:
    return finite_number(name, value, HingeStudyError)


def feathering_defaults(config: str | None = None) -> dict:
    """The feathering hinge of eq. 3.2 (``config/hinges_ttswhm.yaml``) in the study's parameters:
    ``k_eta_k0`` (k_eta / k_0), ``damping_eta`` (C_eta, N m s/rad), ``eta_rest_deg`` (eta_0, our angle)."""
    cfg = load_ttswhm(config)
    tv = cfg.thesis_values
    return {"k_eta_k0": tv.k_eta_N_m_per_rad / K0_N_M, "damping_eta": tv.C_eta_N_m_s_per_rad,
            "eta_rest_deg": math.degrees(cfg.eta_0_rad)}


def _feathering(k_eta_k0, damping_eta, eta_rest_deg):
    d = feathering_defaults()
    return (d["k_eta_k0"] if k_eta_k0 is None else k_eta_k0, d["damping_eta"] if damping_eta is None else damping_eta,
            d["eta_rest_deg"] if eta_rest_deg is None else eta_rest_deg)


def simulate_hinge(k_theta_k0: float, k_eta_k0: float | None = None, medium: str = "air", *, max_strokes: int = 80,
                   min_strokes: int = 6, fft_strokes: int = 16, tol_deg: float = 1e-3, steps_per_stroke: int = 100,
                   n_elements: int = 20, variant: str = "extended", damping_theta: float = 0.0,
                   damping_eta: float | None = None, theta0_deg: float = 2.0, eta_rest_deg: float | None = None,
                   insect: str | None = None, wing: str | None = None, wing_mass: str | None = None,
                   leading_edge_mass_bias: float | None = None) -> HingeRun:
    """Run the tethered hover with passive elevation and feathering to a periodic state.

    Parameters
    ----------
    k_theta_k0, k_eta_k0 : float
        Elevation and feathering spring stiffness in units of k_0 = 2.61e-6 N m / rad (> 0).
    medium : {'air', 'vacuum'}
        CDAM aerodynamics (``variant``) or none.
    max_strokes : int
        Strokes at most, analysis window included.
    min_strokes : int
        Strokes before the periodicity test may succeed.
    fft_strokes : int
        Strokes of the analysed periodic part (FFT resolution ``f / fft_strokes``).
    tol_deg : float
        Periodicity tolerance on the stroke-to-stroke change of the passive angles, deg.
    steps_per_stroke : int
        RK4 steps per stroke.
    n_elements : int
        Blade elements of the CDAM.
    variant : {'extended', 'thesis'}
        CDAM variant (see the module docstring).
    damping_theta, damping_eta : float
        Hinge dampings, N m s / rad (>= 0).
    theta0_deg : float
        Initial elevation of both wings, deg (a small pluck: it excites the deviation's free
        oscillation, which persists in undamped vacuum and decays in air).
    eta_rest_deg : float
        Resting feathering angle, deg (90 = perpendicular to the stroke plane, the thesis' 0).
    insect : str, optional
        Insect YAML (default: the shipped bumblebee).
    wing, wing_mass, leading_edge_mass_bias : optional
        Another (digitized) planform and the source of the wing's inertia (see :func:`_insect`).

    Returns
    -------
    HingeRun

    Raises
    ------
    HingeStudyError
        Bad input, or the integration diverged (the reason names the stroke, time and quantity).
    """
    from flap_ros.core.dynamics import initial_state
    from flap_ros.core.insect_model import params_from_insect
    from flap_ros.core.dynamics_fast import FastDynamics
    from flap_ros.core.integrator import IntegrationError

    k_eta_k0, damping_eta, eta_rest_deg = _feathering(k_eta_k0, damping_eta, eta_rest_deg)
    k_th = _check_positive("elevation-spring stiffness k_theta", k_theta_k0) * K0_N_M
    k_et = _check_positive("feathering-spring stiffness k_eta", k_eta_k0) * K0_N_M
    if medium not in MEDIA:
        raise HingeStudyError(f"medium must be one of {MEDIA}, got {medium!r}")
    max_strokes = _check_int("max_strokes", max_strokes, 2)
    min_strokes = _check_int("min_strokes", min_strokes, 1)
    fft_strokes = _check_int("fft_strokes", fft_strokes, 1)
    steps_per_stroke = _check_int("steps_per_stroke", steps_per_stroke, 8)
    n_elements = _check_int("n_elements", n_elements, 1)
    if fft_strokes >= max_strokes:
        raise HingeStudyError(f"fft_strokes ({fft_strokes}) must be smaller than max_strokes ({max_strokes})")
    tol = _check_positive("tol_deg", tol_deg)
    for name, c in (("damping_theta", damping_theta), ("damping_eta", damping_eta)):
        if not (math.isfinite(float(c)) and float(c) >= 0):
            raise HingeStudyError(f"{name} must be finite and >= 0, got {c!r}")
    th0 = math.radians(_check_finite("theta0_deg", theta0_deg))
    eta_rest = math.radians(_check_finite("eta_rest_deg", eta_rest_deg))
    ins = _insect(insect, wing, wing_mass, leading_edge_mass_bias)
    hinges = WingHinges(theta=HingeJoint.spring(k_th, float(damping_theta), 0.0),
                        eta=HingeJoint.spring(k_et, float(damping_eta), eta_rest))
    try:
        par = params_from_insect(ins, hinges=hinges, aerodynamics=(medium == "air"), variant=variant, tethered=True,
                                 steps_per_stroke=steps_per_stroke, n_elements=n_elements)
    except (ValueError, KeyError) as exc:
        raise HingeStudyError(f"cannot set up the dynamics: {exc}") from None
    x = initial_state(par, angles=[0.0, th0, eta_rest] * 2)
    fd = FastDynamics(par)
    T, N = par.period_s, par.steps_per_stroke
    strokes, changes = [], []
    converged = None
    search_limit = max_strokes - fft_strokes     # the periodic state must be reached by then
    target = max_strokes
    while len(strokes) < target:
        n = len(strokes)
        try:
            tr = fd.integrate(x, n * T, N)
        except IntegrationError as exc:
            raise HingeStudyError(
                f"the simulation diverged in stroke {n + 1} (k_theta = {k_theta_k0:g} k0, k_eta = {k_eta_k0:g} k0, "
                f"{medium}): {exc}") from None
        strokes.append(tr)
        x = tr.final_state
        n += 1
        if n >= 2:
            a, b = strokes[-1].x[:-1], strokes[-2].x[:-1]
            d = float(np.degrees(np.abs(a[:, [_THETA_L, _ETA_L]] - b[:, [_THETA_L, _ETA_L]]).max()))
            changes.append(d)
            if converged is None and min_strokes <= n <= search_limit and d < tol:
                converged = n
                target = n + fft_strokes          # the periodic part
    window = slice(len(strokes) - fft_strokes, len(strokes))
    return HingeRun(par, strokes, changes, converged, window)


@functools.lru_cache(maxsize=16)
def rigid_hover(medium: str = "air", variant: str = "extended", n_elements: int = 20, steps_per_stroke: int = 100,
                insect: str | None = None, strokes: int = 3, wing: str | None = None, wing_mass: str | None = None,
                leading_edge_mass_bias: float | None = None) -> dict:
    """The prescribed (rigid-hinge) trimmed hover in the same setting: its mean vertical force (N) and
    mean positive power of both wings (W), over the last of ``strokes`` strokes (cached per process)."""
    from flap_ros.core.dynamics import initial_state
    from flap_ros.core.insect_model import params_from_insect
    from flap_ros.core.dynamics_fast import FastDynamics

    par = params_from_insect(_insect(insect, wing, wing_mass, leading_edge_mass_bias), aerodynamics=(medium == "air"),
                             variant=variant, tethered=True,
                             steps_per_stroke=steps_per_stroke, n_elements=n_elements)
    N = par.steps_per_stroke
    tr = FastDynamics(par).integrate(initial_state(par), 0.0, strokes * N)
    sl = slice((strokes - 1) * N, strokes * N)
    Fz = _vertical(tr.x[sl], tr.aero_wrench_B[sl])
    P = float(np.maximum(tr.power["actuator"][sl], 0.0).mean(axis=0).sum())
    return {"vertical_force_N": float(Fz.mean()), "power_W": P}


def _vertical(x, wrench_B):
    """World-vertical component (n,) of the aerodynamic force, N, from body-frame wrenches (n, 6) and the
    attitude quaternion of each sample (states (n, 25))."""
    from flap_ros.core import frames
    from flap_ros.core.dynamics import SL
    R = frames.quat_to_R(x[:, SL.q] / np.linalg.norm(x[:, SL.q], axis=1, keepdims=True))
    return np.einsum("nij,nj->ni", R, wrench_B[:, :3])[:, 2]


def _spectrum(y, dt):
    y = np.asarray(y, float) - np.mean(y)
    amp = 2.0 * np.abs(np.fft.rfft(y)) / y.size
    return np.fft.rfftfreq(y.size, dt), amp


def analyse_run(run: HingeRun, stroke_spring: Any = None, spectrum_harmonics: int = 10) -> dict:
    """The results of the module docstring for a :class:`HingeRun` (without the rigid-hover context).

    Parameters
    ----------
    run : HingeRun
    stroke_spring : (K_phi N m/rad, phi_0 rad), optional
        Parallel stroke spring for ``power_stroke_spring_W`` (default: eq. 3.1 of
        ``config/hinges_ttswhm.yaml``).
    spectrum_harmonics : int
        ``theta_spectrum_deg`` covers 0 .. this many flapping frequencies.
    """
    from flap_ros.core import frames
    from flap_ros.core.dynamics import SL

    par = run.params
    s = run.samples()
    x = s["x"]
    P = s["power"]
    n_fft = run.window.stop - run.window.start
    f_flap = 1.0 / par.period_s
    theta = np.degrees(x[:, _THETA_L])
    eta = np.degrees(x[:, _ETA_L])
    Fz = _vertical(x, s["aero_wrench_B"])
    R = frames.quat_to_R(x[0, 3:7] / np.linalg.norm(x[0, 3:7]))
    Fx = float((s["aero_wrench_B"][:, :3] @ R.T)[:, 0].mean())
    weight = par.morphology.total_mass_kg * (par.gravity_m_s2 if par.gravity_m_s2 > 0 else 9.81)
    p_act = P["actuator"]
    p_rigid = P["inertial"] + P["aero"] + P["gravity"]
    power = float(np.maximum(p_act, 0.0).mean(axis=0).sum())
    power_rigid = float(np.maximum(p_rigid, 0.0).mean(axis=0).sum())
    if stroke_spring is None:
        cfg = load_ttswhm()
        stroke_spring = (cfg.thesis_values.K_phi_N_m_per_rad, cfg.phi_0_rad)
    K_phi, phi0 = (float(v) for v in stroke_spring)
    phi = x[:, SL.angles][:, [0, 3]]
    phid = x[:, SL.rates][:, [0, 3]]
    p_spring = p_act + K_phi * (phi - phi0) * phid
    power_spring = float(np.maximum(p_spring, 0.0).mean(axis=0).sum())
    dt = par.step_s
    fr, a_th = _spectrum(theta, dt)
    _, a_et = _spectrum(eta, dt)
    i_th = 1 + int(np.argmax(a_th[1:]))
    i_et = 1 + int(np.argmax(a_et[1:]))
    inertia = wing_hinge_inertia(par.morphology)
    hz = par.hinges[0]
    nat = natural_frequencies(hz.theta.stiffness, hz.eta.stiffness, inertia, float(np.mean(phid[:, 0] ** 2)))
    n_spec = min(a_th.size, spectrum_harmonics * n_fft + 1)
    changes_in_window = run.changes_deg[max(run.window.start - 1, 0):]
    out = {
        "elevation_amplitude_deg": float(np.ptp(theta)),
        "feathering_amplitude_deg": float(np.ptp(eta)),
        "elevation_mean_deg": float(theta.mean()),
        "feathering_min_deg": float(eta.min()),
        "feathering_max_deg": float(eta.max()),
        "vertical_force_N": float(Fz.mean()),
        "vertical_force_per_weight": float(Fz.mean() / weight),
        "horizontal_force_N": Fx,
        "power_W": power,
        "power_efficiency_N_per_W": float(Fz.mean() / power) if power > 0 else 0.0,
        "power_rigid_W": power_rigid,
        "power_saving": 1.0 - power / power_rigid if power_rigid > 0 else 0.0,
        "power_stroke_spring_W": power_spring,
        "power_saving_stroke_spring": 1.0 - power_spring / power_rigid if power_rigid > 0 else 0.0,
        "mean_aero_power_W": float(P["aero"].mean(axis=0).sum()),
        "f_theta_dominant_hz": float(fr[i_th]),
        "f_eta_dominant_hz": float(fr[i_et]),
        "fft_resolution_hz": float(fr[1]),
        "f_flap_hz": f_flap,
        **{k: float(v) for k, v in nat.items()},
        "periodic": run.periodic,
        "strokes_to_periodic": run.strokes_to_periodic,
        "strokes_run": len(run.strokes),
        "stroke_change_deg": float(max(changes_in_window)) if changes_in_window else float("nan"),
        "theta_spectrum_deg": [float(v) for v in a_th[:n_spec]],
    }
    return out


def hinge_point(k_theta_k0: float, k_eta_k0: float | None = None, medium: str = "air", max_strokes: int = 80,
                min_strokes: int = 6, fft_strokes: int = 16, tol_deg: float = 1e-3, steps_per_stroke: int = 100,
                n_elements: int = 20, variant: str = "extended", damping_theta: float = 0.0,
                damping_eta: float | None = None, theta0_deg: float = 2.0, eta_rest_deg: float | None = None,
                insect: str | None = None, spectrum_harmonics: int = 10, wing: str | None = None,
                wing_mass: str | None = None, leading_edge_mass_bias: float | None = None) -> dict:
    """One point of the hinge study (section 3.3, Fig. 3.5-3.6): a pure function of its inputs.

    Parameters are those of :func:`simulate_hinge` (stiffnesses in units of k_0 = 2.61e-6 N m / rad)
    and ``spectrum_harmonics`` of :func:`analyse_run`.

    Returns
    -------
    dict
        The results listed in the module docstring (SI; angles in degrees; frequencies in Hz).

    Raises
    ------
    HingeStudyError
        Stiffness <= 0 or not finite, an unknown medium, bad numerical settings, or a diverging
        simulation (with the reason).
    """
    k_eta_k0, damping_eta, eta_rest_deg = _feathering(k_eta_k0, damping_eta, eta_rest_deg)
    run = simulate_hinge(k_theta_k0, k_eta_k0, medium, max_strokes=max_strokes, min_strokes=min_strokes,
                         fft_strokes=fft_strokes, tol_deg=tol_deg, steps_per_stroke=steps_per_stroke,
                         n_elements=n_elements, variant=variant, damping_theta=damping_theta,
                         damping_eta=damping_eta, theta0_deg=theta0_deg, eta_rest_deg=eta_rest_deg, insect=insect,
                         wing=wing, wing_mass=wing_mass, leading_edge_mass_bias=leading_edge_mass_bias)
    out = analyse_run(run, spectrum_harmonics=_check_int("spectrum_harmonics", spectrum_harmonics, 1))
    if not all(math.isfinite(v) for v in (out["elevation_amplitude_deg"], out["feathering_amplitude_deg"],
                                          out["vertical_force_N"], out["power_W"])):
        raise HingeStudyError("the periodic part holds non-finite values (the simulation diverged)")
    rig = rigid_hover(medium, variant, int(n_elements), int(steps_per_stroke), insect, wing=wing, wing_mass=wing_mass,
                      leading_edge_mass_bias=leading_edge_mass_bias)
    out["power_rigid_hover_W"] = rig["power_W"]
    out["vertical_force_rigid_hover_N"] = rig["vertical_force_N"]
    out["k_theta_N_m"] = float(k_theta_k0) * K0_N_M
    out["k_eta_N_m"] = float(k_eta_k0) * K0_N_M
    out["tol_deg"] = float(tol_deg)
    return out


# ---------------------------------------------------------------------------------------------
# section 3.2: the three-spring hinge in parallel with the prescribed hover (rigid vs elastic power)


def ttswhm_power_comparison(insect: str | None = None, variant: str = "extended", n_elements: int = 20,
                            steps_per_stroke: int = 100, strokes: int = 3, config: str | None = None,
                            eta_0_deg: float | None = None, wing: str | None = None, wing_mass: str | None = None,
                            leading_edge_mass_bias: float | None = None) -> dict:
    """Rigid against elastic hinge on the trimmed hover kinematics (section 3.2, Fig. 3.4).

    All three angles follow the prescribed (trimmed) hover kinematics, tethered, in air. The rigid hinge
    supplies every torque from the actuator; the elastic hinge has the springs of eq. 3.1-3.3
    (:meth:`TtswhmConfig.parallel_hinges`) in parallel, which take their part of the hinge torque, so
    the motion and the aerodynamics are identical and only the actuator's power changes (the
    ``prescribed`` hinge mode with a parallel element, :mod:`flap_ros.core.hinges`).

    Parameters
    ----------
    insect : str, optional
        Insect YAML (default: the shipped bumblebee).
    variant : {'extended', 'thesis'}
        CDAM variant.
    n_elements, steps_per_stroke : int
        Blade elements, RK4 steps per stroke.
    strokes : int
        Strokes simulated; the last one is evaluated (the prescribed motion is periodic from the start,
        the first strokes only let the added-mass history settle).
    config : str, optional
        TTSWHM file (default ``config/hinges_ttswhm.yaml``).
    eta_0_deg : float, optional
        Override the mapped feathering rest angle (deg), e.g. to test the sign of the thesis' offset.
    wing, wing_mass, leading_edge_mass_bias : optional
        Another planform and the source of the wing's inertia (:func:`_insect`).

    Returns
    -------
    dict
        ``power_rigid_W``, ``power_elastic_W`` (mean positive actuator power, both wings, W) and
        ``power_saving`` = 1 - elastic / rigid; per wing ``*_per_wing_W``; ``saving_stroke_only``,
        ``saving_feathering_only`` (spring and damper of eq. 3.2), ``saving_feathering_spring_only`` (without
        the damper), ``saving_elevation_only`` (one element at a time); the mean
        aerodynamic power ``mean_aero_power_W``, the mean actuator power ``mean_actuator_power_W``
        (unchanged by the springs: they return what they store), the mean vertical force
        ``vertical_force_N``; and the constants used, in our conventions (``constants``).
    """
    from flap_ros.core.dynamics import initial_state
    from flap_ros.core.insect_model import params_from_insect
    from flap_ros.core.dynamics_fast import FastDynamics

    cfg = load_ttswhm(config)
    ins = _insect(insect, wing, wing_mass, leading_edge_mass_bias)
    strokes = _check_int("strokes", strokes, 1)
    e0 = None if eta_0_deg is None else math.radians(_check_finite("eta_0_deg", eta_0_deg))

    def run(hinges):
        par = params_from_insect(ins, hinges=hinges, variant=variant, tethered=True,
                                 steps_per_stroke=steps_per_stroke, n_elements=n_elements)
        N = par.steps_per_stroke
        tr = FastDynamics(par).integrate(initial_state(par), 0.0, strokes * N)
        # the last stroke only
        sl = slice((strokes - 1) * N, strokes * N)
        pos = np.maximum(tr.power["actuator"][sl], 0.0).mean(axis=0)
        rig = np.maximum((tr.power["inertial"] + tr.power["aero"] + tr.power["gravity"])[sl], 0.0).mean(axis=0)
        return {"positive": pos, "rigid": rig, "aero": tr.power["aero"][sl].mean(axis=0),
                "actuator": tr.power["actuator"][sl].mean(axis=0), "x": tr.x[sl],
                "Fz": float(_vertical(tr.x[sl], tr.aero_wrench_B[sl]).mean())}

    rigid = run(WingHinges())
    full = run(cfg.parallel_hinges(eta_0_rad=e0))
    if not np.array_equal(rigid["x"], full["x"]):
        raise HingeStudyError("a parallel spring changed the prescribed motion (it must not)")
    P_r = float(rigid["positive"].sum())

    def saving(res):
        return 1.0 - float(res["positive"].sum()) / P_r

    out = {
        "power_rigid_W": P_r,
        "power_elastic_W": float(full["positive"].sum()),
        "power_rigid_per_wing_W": float(rigid["positive"][0]),
        "power_elastic_per_wing_W": float(full["positive"][0]),
        "power_saving": saving(full),
        "saving_stroke_only": saving(run(cfg.parallel_hinges(True, False, False))),
        "saving_feathering_only": saving(run(cfg.parallel_hinges(False, False, True, eta_0_rad=e0))),
        "saving_feathering_spring_only": saving(run(cfg.parallel_hinges(False, False, True, eta_0_rad=e0,
                                                                        feathering_damper=False))),
        "saving_elevation_only": saving(run(cfg.parallel_hinges(False, True, False))),
        "mean_aero_power_W": float(full["aero"].sum()),
        "mean_actuator_power_W": float(full["actuator"].sum()),
        "vertical_force_N": full["Fz"],
        "variant": variant,
        "constants": dict(cfg.mapped_values(), **({"eta_0_deg": float(eta_0_deg)} if e0 is not None else {})),
    }
    return out


# ---------------------------------------------------------------------------------------------
# sweeps and figures


def study_points(k_theta_k0: Sequence[float], k_eta_k0: Sequence[float] | None = None, media: Sequence[str] = ("air",),
                 **fixed) -> list[dict]:
    """Points of the hinge study for :func:`flap_ros.studies.sweep.run_sweep` with
    :data:`POINT_FUNCTION`: medium, then k_eta, then k_theta (fastest); ``fixed`` are further keyword
    arguments of :func:`hinge_point` given to every point (explicit values make a resumed sweep's
    identity independent of changed defaults)."""
    pts = []
    if k_eta_k0 is None:
        k_eta_k0 = (feathering_defaults()["k_eta_k0"],)
    for m in media:
        for ke in k_eta_k0:
            for kt in k_theta_k0:
                p = {"k_theta_k0": float(kt), "k_eta_k0": float(ke), "medium": m}
                p.update(fixed)
                pts.append(p)
    return pts
