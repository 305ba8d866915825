"""The insect's parameters, strictly loaded from YAML into frozen dataclasses.

One YAML file per insect (``config/bumblebee.yaml``) with the sections

- ``morphology`` -> :class:`Morphology` (thesis Table 2.1),
- ``body_aero`` -> :class:`BodyAero` (Table 2.5, body model eq. 2.24-2.27),
- ``planform`` -> :class:`PlanformParams` (parameters of :mod:`flap_ros.core.wing_geometry`),
- ``hover_kinematics`` -> :class:`HoverKinematicsParams` (parametric hover kinematics, degrees),
- ``cdam`` -> :class:`CdamSelection` (which CDAM variant and coefficient table),

read by :func:`load_insect`. Units: SI (kg, m, s, Hz) as the key names say; kinematic angles in
degrees (``*_deg``) because that is how they are read and tuned; the ``*_hat`` lengths are in units of
the wing length R. Every loading error is a :class:`~flap_ros.core.config.ConfigError` naming the file
and the dotted key (cross-field checks name the section and, in the message, the fields).

Frames: body frame B is FLU (x toward the head, y left, z dorsal), wing frame W has x chordwise
toward the leading edge, y spanwise from hinge to tip, z the normal (see :mod:`flap_ros.core.frames`).

Pure Python + numpy; no ROS import.
"""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any, Literal, Mapping

import numpy as np

from flap_ros.core.config import ConfigError, field_spec, load_config
from flap_ros.core.paths import config_file
from flap_ros.core.dynamics import DynamicsSettings
from flap_ros.core.kinematics import (
    MAX_ROTATION_FRACTION, HoverKinematics, rotation_fraction_from_sharpness,
    rotation_sharpness_from_fraction,
)

__all__ = [
    "Morphology", "BodyAero", "PlanformParams", "HoverKinematicsParams", "CdamSelection",
    "InsectParams", "load_insect", "default_insect_path", "DEFAULT_INSECT_FILE",
]

DEFAULT_INSECT_FILE = "bumblebee.yaml"

#: Relative tolerance of the triangle inequality of principal moments of inertia: Table 2.1 gives two
#: significant digits (rounding error up to about 1.2 %).
_INERTIA_TRIANGLE_RTOL = 2e-2


def _check_inertia(tensor: np.ndarray, what: str) -> None:
    eig = np.linalg.eigvalsh(tensor)
    if not np.all(eig > 0):
        raise ValueError(f"{what}: inertia tensor is not positive definite (principal moments {eig.tolist()})")
    a, b, c = np.sort(eig)
    if a + b < c * (1 - _INERTIA_TRIANGLE_RTOL):
        raise ValueError(f"{what}: principal moments {eig.tolist()} violate the triangle inequality "
                         f"I1 + I2 >= I3 (not a physical body)")


@dataclasses.dataclass(frozen=True)
class Morphology:
    """Morphology of the insect (thesis Table 2.1), SI units.

    Attributes
    ----------
    body_mass_kg : float
        Body mass m_b (without the wings), kg.
    wing_mass_kg : float
        Mass of one wing m_w, kg.
    wing_inertia_W_kg_m2 : tuple (Ixx, Iyy, Izz, Ixy)
        Inertia of one wing about its own centre of mass, in the wing frame W (x chordwise toward the
        leading edge, y spanwise, z normal), kg m^2. ``Ixy`` is the off-diagonal element of the tensor
        as tabled (see :attr:`wing_inertia_tensor_W`).
    body_inertia_B_kg_m2 : tuple (Ixx, Iyy, Izz)
        Principal inertia of the body about its centre of mass, body frame B (x head, y left, z dorsal).
    wing_length_m : float
        Wing length R (hinge to tip), m.
    body_length_m : float
        Body length L, m.
    hinge_B_m : tuple (x, y, z)
        Position of the LEFT wing hinge relative to the body centre of mass, frame B, m. The right
        hinge is its mirror image (y -> -y).
    wing_cg_W_m : tuple (x, y, z)
        Centre of mass of a wing in its own frame W (origin at the hinge), m; the same for both wings.
    mean_chord_m : float
        Mean chord c_m = wing area / R, m.
    flap_frequency_hz : float
        Wingbeat frequency f, Hz.
    reference_velocity_m_s : float
        Reference velocity U_ref of the thesis' nondimensionalisation, m/s.
    air_density_kg_m3 : float
        Air density rho, kg/m^3.
    gravity_m_s2 : float
        Gravitational acceleration g, m/s^2.
    """

    body_mass_kg: float = field_spec(positive=True, doc="m_b, Table 2.1")
    wing_mass_kg: float = field_spec(positive=True, doc="m_w (one wing), Table 2.1")
    wing_inertia_W_kg_m2: tuple[float, float, float, float] = field_spec(
        doc="(Ixx, Iyy, Izz, Ixy) of one wing about its centre of mass, wing frame, Table 2.1")
    body_inertia_B_kg_m2: tuple[float, float, float] = field_spec(
        positive=True, doc="(Ixx, Iyy, Izz) of the body, body frame, Table 2.1")
    wing_length_m: float = field_spec(positive=True, doc="R, Table 2.1")
    body_length_m: float = field_spec(positive=True, doc="L, Table 2.1")
    hinge_B_m: tuple[float, float, float] = field_spec(doc="left hinge relative to the CoM, body frame")
    wing_cg_W_m: tuple[float, float, float] = field_spec(doc="wing centre of mass, wing frame")
    mean_chord_m: float = field_spec(positive=True, doc="c_m, Table 2.1")
    flap_frequency_hz: float = field_spec(positive=True, doc="f, Table 2.1")
    reference_velocity_m_s: float = field_spec(positive=True, doc="U_ref, Table 2.1")
    air_density_kg_m3: float = field_spec(1.225, positive=True, doc="rho")
    gravity_m_s2: float = field_spec(9.81, positive=True, doc="g")

    def validate(self) -> None:
        ixx, iyy, izz, _ = self.wing_inertia_W_kg_m2
        if not (ixx > 0 and iyy > 0 and izz > 0):
            raise ValueError("wing_inertia_W_kg_m2: the diagonal moments (Ixx, Iyy, Izz) must be > 0, "
                             f"got {self.wing_inertia_W_kg_m2}")
        _check_inertia(self.wing_inertia_tensor_W, "wing_inertia_W_kg_m2")
        _check_inertia(self.body_inertia_tensor_B, "body_inertia_B_kg_m2")
        if self.hinge_B_m[1] < 0:
            raise ValueError(f"hinge_B_m is the LEFT hinge: its y (left) must be >= 0, got {self.hinge_B_m}")
        y_cg = self.wing_cg_W_m[1]
        if not (0 < y_cg < self.wing_length_m):
            raise ValueError(f"wing_cg_W_m: the spanwise position y = {y_cg} m must lie on the wing, "
                             f"in (0, wing_length_m = {self.wing_length_m})")

    # -- derived values -----------------------------------------------------------------------------
    @property
    def total_mass_kg(self) -> float:
        """m_b + 2 m_w, kg."""
        return self.body_mass_kg + 2.0 * self.wing_mass_kg

    @property
    def weight_N(self) -> float:
        """Weight of the whole insect (body and both wings), (m_b + 2 m_w) g, N."""
        return self.total_mass_kg * self.gravity_m_s2

    @property
    def period_s(self) -> float:
        """Wingbeat period 1/f, s."""
        return 1.0 / self.flap_frequency_hz

    @property
    def wing_area_m2(self) -> float:
        """Area of one wing, R c_m, m^2."""
        return self.wing_length_m * self.mean_chord_m

    @property
    def aspect_ratio(self) -> float:
        """Aspect ratio of one wing, R / c_m."""
        return self.wing_length_m / self.mean_chord_m

    @property
    def wing_inertia_tensor_W(self) -> np.ndarray:
        """Inertia tensor of one wing about its centre of mass, wing frame, shape (3, 3), kg m^2.

        ``[[Ixx, Ixy, 0], [Ixy, Iyy, 0], [0, 0, Izz]]`` (a flat wing has no xz/yz products).
        """
        ixx, iyy, izz, ixy = self.wing_inertia_W_kg_m2
        return np.array([[ixx, ixy, 0.0], [ixy, iyy, 0.0], [0.0, 0.0, izz]])

    @property
    def body_inertia_tensor_B(self) -> np.ndarray:
        """Body inertia tensor about the centre of mass, body frame, shape (3, 3), kg m^2."""
        return np.diag(np.asarray(self.body_inertia_B_kg_m2, dtype=float))

    def hinge_position_B_m(self, side: str) -> np.ndarray:
        """Hinge of the ``'left'`` or ``'right'`` wing relative to the CoM, body frame, shape (3,), m."""
        p = np.array(self.hinge_B_m, dtype=float)
        if side == "left":
            return p
        if side == "right":
            return p * np.array([1.0, -1.0, 1.0])
        raise ValueError(f"side must be 'left' or 'right', got {side!r}")

    @property
    def wing_cg_W(self) -> np.ndarray:
        """Wing centre of mass in the wing frame, shape (3,), m."""
        return np.array(self.wing_cg_W_m, dtype=float)

    def stroke_velocity_m_s(self, phi_amplitude_rad: float) -> float:
        """``2 Phi f R``: mean wingtip speed of a stroke of peak-to-peak amplitude Phi (rad), m/s.

        The thesis' usual definition of U_ref; compare with :attr:`reference_velocity_m_s` (not enforced).
        """
        return 2.0 * float(phi_amplitude_rad) * self.flap_frequency_hz * self.wing_length_m

    # -- the thesis' nondimensional units (length c_m, velocity U_ref) ------------------------------
    @property
    def time_unit_s(self) -> float:
        """c_m / U_ref, s."""
        return self.mean_chord_m / self.reference_velocity_m_s

    @property
    def force_unit_N(self) -> float:
        """rho c_m^2 U_ref^2, N."""
        return self.air_density_kg_m3 * self.mean_chord_m ** 2 * self.reference_velocity_m_s ** 2

    @property
    def torque_unit_N_m(self) -> float:
        """rho c_m^3 U_ref^2, N m."""
        return self.force_unit_N * self.mean_chord_m

    @property
    def power_unit_W(self) -> float:
        """rho c_m^2 U_ref^3, W."""
        return self.force_unit_N * self.reference_velocity_m_s

    @property
    def mass_unit_kg(self) -> float:
        """rho c_m^3, kg."""
        return self.air_density_kg_m3 * self.mean_chord_m ** 3

    @property
    def inertia_unit_kg_m2(self) -> float:
        """rho c_m^5, kg m^2."""
        return self.mass_unit_kg * self.mean_chord_m ** 2


@dataclasses.dataclass(frozen=True)
class BodyAero:
    """Coefficients of the simplified body aerodynamic model (eq. 2.24-2.27, thesis Table 2.5).

    ``F_L = rho R^2 C_L sin(2 lambda) |u|^2 (u_hat x (u_hat x x_B))`` (2.24),
    ``F_D = -rho R^2 [C_D(0) cos^2 lambda + C_D(pi/2) sin^2 lambda] |u|^2 u_hat`` (2.25),
    ``T = (x_p, 0, z_p) x (F_L + F_D)`` (2.27), with the body angle of attack lambda of eq. 2.26.

    Attributes
    ----------
    c_lift : float
        C_bd,L, dimensionless (reference area R^2).
    c_drag_0, c_drag_90 : float
        C_bd,D(0), C_bd,D(pi/2), dimensionless (reference area R^2).
    x_p_hat, z_p_hat : float
        Centre of pressure (x_p, 0, z_p) relative to the body centre of mass, body frame, in units of
        the wing length R (the length scale of eq. 2.24-2.25).
    """

    c_lift: float = field_spec(doc="C_bd,L, Table 2.5")
    c_drag_0: float = field_spec(nonnegative=True, doc="C_bd,D(0), Table 2.5")
    c_drag_90: float = field_spec(nonnegative=True, doc="C_bd,D(pi/2), Table 2.5")
    x_p_hat: float = field_spec(doc="x_p / R in our body frame (x head), Table 2.5 with x flipped")
    z_p_hat: float = field_spec(doc="z_p / R, Table 2.5")

    def center_of_pressure_B_m(self, wing_length_m: float) -> np.ndarray:
        """``(x_p, 0, z_p)`` in the body frame, shape (3,), m, for wing length R (m)."""
        return np.array([self.x_p_hat, 0.0, self.z_p_hat]) * float(wing_length_m)


@dataclasses.dataclass(frozen=True)
class PlanformParams:
    """Parameters of the wing planform (used by :mod:`flap_ros.core.wing_geometry`).

    ``kind = 'parametric'``: :func:`~flap_ros.core.wing_geometry.parametric_planform` from R and c_m of
    the morphology, with ``r2_hat``, ``le_fraction``, ``root_offset_hat`` (all required for this kind).
    ``kind = 'fourier_file'``: a digitized planform in the Fourier radius format,
    :func:`~flap_ros.core.wing_geometry.load_fourier_wing`, ``path`` required (a relative path is
    resolved against the YAML file's folder by :func:`load_insect`), scaled to ``length_m``
    (default: the morphology's wing length). Keys of the other kind may stay in the file, unused.

    Attributes
    ----------
    kind : {'parametric', 'fourier_file'}
    r2_hat : float or None
        Radius of the second moment of wing area about the hinge / R, in (0, 1).
    le_fraction : float or None
        Fraction of the local chord ahead of the feathering axis (leading edge at ``le_fraction c``).
    root_offset_hat : float or None
        Span position where the chord starts / R, in [0, r2_hat).
    n_elements : int
        Number of blade elements (>= 5).
    path : str or None
        Fourier wing file (absolute after :func:`load_insect`).
    length_m : float or None
        Wing length the nondimensional file is scaled to, m.
    wing_mass : {'table', 'planform'}
        Source of the wing's centre of mass and inertia: ``table`` (default) the morphology's
        ``wing_cg_W_m`` and ``wing_inertia_W_kg_m2`` (Table 2.1); ``planform`` computed from this
        planform with the morphology's ``wing_mass_kg`` and the areal mass distribution of
        :mod:`flap_ros.core.wing_mass` (:func:`with_planform_mass`), so that the inertia belongs to the
        wing whose edges lie where the aerodynamics puts them relative to the feathering axis.
    leading_edge_mass_bias : float
        ``b`` of that distribution, in [0, 1): 0 is a uniform membrane.
    """

    kind: Literal["parametric", "fourier_file"] = field_spec(doc="planform source")
    r2_hat: float | None = field_spec(None, positive=True, maximum=1.0)
    le_fraction: float | None = field_spec(None, minimum=0.0, maximum=1.0)
    root_offset_hat: float | None = field_spec(None, nonnegative=True, maximum=1.0)
    n_elements: int = field_spec(50, minimum=5)
    path: str | None = None
    length_m: float | None = field_spec(None, positive=True)
    wing_mass: Literal["table", "planform"] = field_spec("table", doc="source of the wing's CoM and inertia")
    leading_edge_mass_bias: float = field_spec(0.0, nonnegative=True, maximum=0.99)

    def validate(self) -> None:
        if self.kind == "parametric":
            missing = [k for k in ("r2_hat", "le_fraction", "root_offset_hat") if getattr(self, k) is None]
            if missing:
                raise ValueError(f"kind 'parametric' needs {', '.join(missing)} (missing: "
                                 + ", ".join(f"planform.{k}" for k in missing) + ")")
            if not self.r2_hat < 1.0:
                raise ValueError(f"r2_hat must be < 1, got {self.r2_hat}")
            if not self.root_offset_hat < self.r2_hat:
                raise ValueError(f"root_offset_hat ({self.root_offset_hat}) must be < r2_hat ({self.r2_hat})")
        elif not self.path:
            raise ValueError("kind 'fourier_file' needs a path (missing: planform.path)")


@dataclasses.dataclass(frozen=True)
class HoverKinematicsParams:
    """Parametric hover kinematics of one wing (both wings in symmetric hover), degrees.

    ``phi = phi_mean - (Phi/2) cos(2 pi f t)``; ``eta = eta_mean - (Delta_eta/2) tanh(C sin(2 pi f t))/tanh(C)``;
    ``theta = theta_mean + theta_amplitude cos(2 (2 pi f t) + theta_phase)`` (see
    :class:`flap_ros.core.kinematics.HoverKinematics`). The rotation is given by exactly one of
    ``rotation_fraction`` (rotation duration per stroke reversal / period, defined as
    ``Delta_eta / max|d eta/dt|``, see :func:`~flap_ros.core.kinematics.rotation_sharpness_from_fraction`)
    and ``rotation_sharpness`` (C). The trim adjusts ``phi_amplitude_deg``, ``phi_mean_deg`` and
    ``eta_mean_deg``.

    Attributes
    ----------
    frequency_hz : float
        Wingbeat frequency, Hz.
    phi_amplitude_deg : float
        Peak-to-peak positional amplitude Phi, deg.
    phi_mean_deg : float
        Mean positional angle, deg (positive toward the head).
    eta_mean_deg : float
        Mean feathering angle, deg (90 = symmetric half-strokes).
    eta_amplitude_deg : float
        Peak-to-peak feathering amplitude Delta_eta, deg (mid-stroke geometric angle of attack
        ``90 - Delta_eta/2`` when ``eta_mean = 90``).
    rotation_fraction : float or None
        Rotation duration per reversal / period, in (0, 1/pi).
    rotation_sharpness : float or None
        C of the plateau model, > 0.
    theta_mean_deg, theta_amplitude_deg, theta_phase_deg : float
        Elevation mean, semi-amplitude (coefficient of the cosine), phase; deg.
    body_pitch_deg : float
        Angle of the body x axis above the horizontal (chi), deg; 45 in hover.
    stroke_plane_deg : float
        Inclination of the stroke plane to the horizontal, deg; 0 in hover.
    """

    frequency_hz: float = field_spec(positive=True)
    phi_amplitude_deg: float = field_spec(positive=True, maximum=180.0)
    phi_mean_deg: float = field_spec(minimum=-90.0, maximum=90.0)
    eta_mean_deg: float = field_spec(minimum=0.0, maximum=180.0)
    eta_amplitude_deg: float = field_spec(nonnegative=True, maximum=180.0)
    rotation_fraction: float | None = field_spec(None, positive=True, maximum=MAX_ROTATION_FRACTION)
    rotation_sharpness: float | None = field_spec(None, positive=True)
    theta_mean_deg: float = field_spec(0.0, minimum=-90.0, maximum=90.0)
    theta_amplitude_deg: float = field_spec(0.0, nonnegative=True, maximum=90.0)
    theta_phase_deg: float = field_spec(0.0)
    body_pitch_deg: float = field_spec(45.0, minimum=-90.0, maximum=90.0)
    stroke_plane_deg: float = field_spec(0.0, minimum=-90.0, maximum=90.0)

    def validate(self) -> None:
        if (self.rotation_fraction is None) == (self.rotation_sharpness is None):
            raise ValueError("give exactly one of rotation_fraction and rotation_sharpness "
                             f"(got rotation_fraction={self.rotation_fraction}, "
                             f"rotation_sharpness={self.rotation_sharpness})")
        if self.rotation_fraction is not None and not self.rotation_fraction < MAX_ROTATION_FRACTION:
            raise ValueError(f"rotation_fraction must be < 1/pi = {MAX_ROTATION_FRACTION:.6f} "
                             f"(the sinusoidal limit), got {self.rotation_fraction}")
        if abs(self.phi_mean_deg) + 0.5 * self.phi_amplitude_deg > 180.0:
            raise ValueError(f"phi_mean_deg +- phi_amplitude_deg/2 leaves [-180, 180] deg "
                             f"({self.phi_mean_deg} +- {0.5 * self.phi_amplitude_deg})")

    @property
    def sharpness(self) -> float:
        """C of the feathering plateau model (from whichever of the two fields is given)."""
        if self.rotation_sharpness is not None:
            return float(self.rotation_sharpness)
        return rotation_sharpness_from_fraction(self.rotation_fraction)

    @property
    def rotation_duration_fraction(self) -> float:
        """Rotation duration per reversal / period (from whichever of the two fields is given)."""
        if self.rotation_fraction is not None:
            return float(self.rotation_fraction)
        return rotation_fraction_from_sharpness(self.rotation_sharpness)

    def kinematics(self) -> HoverKinematics:
        """The analytic model, :class:`flap_ros.core.kinematics.HoverKinematics` (SI, rad)."""
        return HoverKinematics.from_params(self)


@dataclasses.dataclass(frozen=True)
class CdamSelection:
    """Which CDAM the simulation uses.

    Attributes
    ----------
    variant : {'thesis', 'extended'}
        ``thesis``: the five-term normal-force model of eq. 2.12-2.23; ``extended``: with fitted
        chordwise centre of pressure and chordwise force term (docs/model.md "Aerodynamics").
    coefficients_file : str
        Coefficient table written by the fitting tool (``flap-ros cdam fit``); a relative path is
        resolved against the YAML file's folder by :func:`load_insect` (absolute afterwards). Its
        existence is checked by the code that reads it, not here.
    """

    variant: Literal["thesis", "extended"] = "thesis"
    coefficients_file: str = "cdam_coefficients.yaml"


@dataclasses.dataclass(frozen=True)
class HoverTrimOffsets:
    """Offsets found by the hover system identification (section 5.2.3), degrees."""

    amplitude_deg: float = field_spec(minimum=-60.0, maximum=60.0)
    mean_positional_deg: float = field_spec(minimum=-60.0, maximum=60.0)
    mean_feathering_deg: float = field_spec(minimum=-60.0, maximum=60.0)


@dataclasses.dataclass(frozen=True)
class HoverTrimBase:
    """The untrimmed hover kinematics a trim file was computed for (to detect a stale file)."""

    frequency_hz: float
    phi_amplitude_deg: float
    phi_mean_deg: float
    eta_mean_deg: float
    eta_amplitude_deg: float
    body_pitch_deg: float
    stroke_plane_deg: float
    cdam_variant: str
    cdam_coefficients_sha256: str


@dataclasses.dataclass(frozen=True)
class HoverTrimFile:
    """``config/hover_trim.yaml``, written by ``flap-ros trim --hover --write``."""

    base: HoverTrimBase
    offsets: HoverTrimOffsets
    residual: Mapping[str, float]
    provenance: Mapping[str, Any]


def file_sha256(path) -> str:
    """SHA-256 of a file's bytes (hex)."""
    import hashlib

    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


@dataclasses.dataclass(frozen=True)
class InsectParams:
    """All parameters of one insect; see the module docstring for the sections."""

    morphology: Morphology
    body_aero: BodyAero
    planform: PlanformParams
    hover_kinematics: HoverKinematicsParams
    cdam: CdamSelection = dataclasses.field(default_factory=CdamSelection)
    species: str = "Bombus ignitus"
    #: hover trim file (section 5.2.3) applied by :meth:`hover`; relative to the YAML folder, or null
    hover_trim_file: str | None = None
    #: the dynamics section (steps per stroke, bounds, hinge models), flap_ros.core.dynamics
    dynamics: DynamicsSettings = dataclasses.field(default_factory=DynamicsSettings)
    #: the loaded trim (set by :func:`load_insect`, not a YAML key)
    hover_trim: HoverTrimFile | None = dataclasses.field(default=None, init=False)

    def __post_init__(self):
        f_m, f_k = self.morphology.flap_frequency_hz, self.hover_kinematics.frequency_hz
        if f_k != f_m:
            raise ValueError(f"hover_kinematics.frequency_hz ({f_k!r} Hz) differs from morphology.flap_frequency_hz "
                             f"({f_m!r} Hz): the wingbeat has one frequency; set both to the same value")
        if self.planform.kind == "fourier_file" and self.planform.length_m is None:
            object.__setattr__(self, "planform",
                               dataclasses.replace(self.planform, length_m=self.morphology.wing_length_m))

    @property
    def period_s(self) -> float:
        """The wingbeat (stroke) period T = 1/f, s: the one period of every loop and tool."""
        return self.morphology.period_s

    @property
    def stroke_velocity_m_s(self) -> float:
        """``2 Phi f R`` of the hover kinematics (Phi in rad, f of the hover kinematics), m/s."""
        phi = math.radians(self.hover_kinematics.phi_amplitude_deg)
        return 2.0 * phi * self.hover_kinematics.frequency_hz * self.morphology.wing_length_m

    @property
    def u_ref_mismatch(self) -> float:
        """Relative difference ``2 Phi f R / U_ref - 1`` (the thesis' usual definition; informative only)."""
        return self.stroke_velocity_m_s / self.morphology.reference_velocity_m_s - 1.0

    def hover(self, trimmed: bool = True) -> HoverKinematics:
        """The hover kinematics as an analytic model (SI, rad).

        With ``trimmed`` (default) and a hover trim file, the offsets of the system identification
        (section 5.2.3) are applied: this is the default hover state of every simulation.
        """
        base = self.hover_kinematics.kinematics()
        if not trimmed or self.hover_trim is None:
            return base
        o = self.hover_trim.offsets
        return base.replace(phi_amplitude=base.phi_amplitude + math.radians(o.amplitude_deg),
                            phi_mean=base.phi_mean + math.radians(o.mean_positional_deg),
                            eta_mean=base.eta_mean + math.radians(o.mean_feathering_deg))

    def trim_base(self) -> dict:
        """The fields a hover trim depends on (written into and checked against the trim file)."""
        h = self.hover_kinematics
        return {"frequency_hz": h.frequency_hz, "phi_amplitude_deg": h.phi_amplitude_deg,
                "phi_mean_deg": h.phi_mean_deg, "eta_mean_deg": h.eta_mean_deg,
                "eta_amplitude_deg": h.eta_amplitude_deg, "body_pitch_deg": h.body_pitch_deg,
                "stroke_plane_deg": h.stroke_plane_deg, "cdam_variant": self.cdam.variant,
                "cdam_coefficients_sha256": (file_sha256(self.cdam.coefficients_file)
                                             if Path(self.cdam.coefficients_file).is_file() else "")}


def default_insect_path() -> Path:
    """The shipped ``bumblebee.yaml`` (:func:`flap_ros.core.paths.config_file`).

    Raises
    ------
    ConfigError
        If no config folder has it (the message lists the places looked in).
    """
    try:
        return config_file(DEFAULT_INSECT_FILE)
    except FileNotFoundError as exc:
        raise ConfigError(DEFAULT_INSECT_FILE, "", str(exc)) from None


def _resolve(base: Path, p: str) -> Path:
    q = Path(p).expanduser()
    return q if q.is_absolute() else (base / q)


def with_planform_mass(params: InsectParams, n_strips: int = 200) -> InsectParams:
    """The insect with the wing's centre of mass and inertia computed from its planform when
    ``planform.wing_mass == 'planform'`` (:func:`flap_ros.core.wing_mass.planform_mass_properties` on
    ``n_strips`` strips, mass ``morphology.wing_mass_kg``); unchanged for ``'table'``."""
    if params.planform.wing_mass != "planform":
        return params
    from flap_ros.core import wing_geometry as wg
    from flap_ros.core.wing_mass import planform_mass_properties

    pf, m = params.planform, params.morphology
    if pf.kind == "parametric":       # as flap_ros.core.insect_model.wing_geometry builds it
        geom = wg.parametric_planform(m.wing_length_m, m.mean_chord_m, r2_hat=pf.r2_hat, le_fraction=pf.le_fraction,
                                      root_offset_hat=pf.root_offset_hat, n_elements=n_strips)
    else:
        geom = wg.blade_elements(wg.load_fourier_wing(pf.path), n_strips, length_m=pf.length_m or m.wing_length_m)
    mp = planform_mass_properties(geom, m.wing_mass_kg, pf.leading_edge_mass_bias)
    morph = dataclasses.replace(params.morphology, wing_cg_W_m=tuple(mp.cg_W_m),
                                wing_inertia_W_kg_m2=tuple(mp.inertia_cg_W_kg_m2))
    return dataclasses.replace(params, morphology=morph)


def load_insect(path: str | Path | None = None, *, stale_trim: str = "error") -> InsectParams:
    """Load an insect YAML file strictly (unknown, missing, mistyped or non-physical values rejected).

    Parameters
    ----------
    path : str or Path, optional
        YAML file; default :func:`default_insect_path` (the shipped bumblebee).
    stale_trim : {'error', 'ignore'}
        A hover trim file computed for other inputs (kinematics, CDAM coefficients) is an error, or (for
        ``flap-ros trim --hover --write``, which computes it anew) left unloaded.

    Returns
    -------
    InsectParams
        With ``planform.path`` (when ``kind = 'fourier_file'``) and ``cdam.coefficients_file`` made
        absolute, resolved against the YAML file's folder.

    Raises
    ------
    ConfigError
        Naming the file and the dotted key, e.g. ``morphology.body_mass_kg``; also when the planform
        file of ``kind: fourier_file`` does not exist (key ``planform.path``).
    """
    if stale_trim not in ("error", "ignore"):
        raise ValueError(f"stale_trim must be 'error' or 'ignore', got {stale_trim!r}")
    path = Path(path) if path is not None else default_insect_path()
    params = load_config(InsectParams, path)
    base = path.resolve().parent
    planform = params.planform
    if planform.kind == "fourier_file":
        wing_file = _resolve(base, planform.path)
        if not wing_file.is_file():
            raise ConfigError(str(path), "planform.path", f"wing file not found: {wing_file}")
        planform = dataclasses.replace(planform, path=str(wing_file))
    cdam = dataclasses.replace(params.cdam, coefficients_file=str(_resolve(base, params.cdam.coefficients_file)))
    params = dataclasses.replace(params, planform=planform, cdam=cdam)
    try:
        params = with_planform_mass(params)
    except ValueError as exc:
        raise ConfigError(str(path), "planform.wing_mass", str(exc)) from None
    if params.hover_trim_file is not None:
        trim_path = _resolve(base, params.hover_trim_file)
        params = dataclasses.replace(params, hover_trim_file=str(trim_path))
        if trim_path.is_file():
            trim = load_config(HoverTrimFile, trim_path)
            expected = params.trim_base()
            got = dataclasses.asdict(trim.base)
            stale = [k for k, v in expected.items()
                     if (got[k] != v if isinstance(v, str) else not math.isclose(got[k], v, rel_tol=1e-12, abs_tol=1e-12))]
            if stale and stale_trim == "ignore":
                return params
            if stale:
                raise ConfigError(str(trim_path), f"base.{stale[0]}",
                                  f"the hover trim was computed for {stale[0]} = {got[stale[0]]!r} but "
                                  f"{path} now gives {expected[stale[0]]!r}: re-run `flap-ros trim --hover --write`")
            object.__setattr__(params, "hover_trim", trim)
    return params
