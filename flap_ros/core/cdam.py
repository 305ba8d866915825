r"""CDAM: the CFD data-driven aerodynamic model (thesis section 2.2, eq. 2.12-2.27).

Wing model: a blade-element quasi-steady model, vectorised over time samples ``n`` and blade
elements ``N``. Body model: eq. 2.24-2.27. Pure numpy, SI units.

Wing frame (see :mod:`flap_ros.core.frames`): x chordwise toward the leading edge, y spanwise from
the hinge, z the wing normal. Blade-element points lie on the rotation axis at (0, r, 0). Only the
velocity normal to the span, ``v_n = (v_x, 0, v_z)``, counts (Dudley & Ellington 1990).

Inputs of one wing (all wing-frame components):

- ``v_hinge_air_W`` (n, 3): velocity of the hinge point relative to the local air (m/s),
  i.e. hinge inertial velocity minus wind;
- ``a_hinge_W`` (n, 3): inertial acceleration of the hinge point (m/s^2), for added mass;
- ``omega_W`` (n, 3): the wing's inertial angular velocity (rad/s);
- ``omegadot_W`` (n, 3): its time derivative (rad/s^2).

Element kinematics: ``v(r) = v_hinge + omega x (0, r, 0) = (v_hx - w_z r, v_hy, v_hz + w_x r)``;
normal acceleration of the axis point ``a_z(r) = a_hz + wdot_x r + w_y w_z r``.

The angle of attack (eq. 2.18) is the angle between the chord (toward the leading edge) and the
element's motion relative to the air, ``alpha = arccos(v_x / |v_n|)`` in [0, pi]: 0 moving
leading-edge first edgewise, pi/2 broadside, above pi/2 trailing-edge first. (Eq. 2.18 is printed
with ``-v_x``, i.e. for a chordwise axis pointing to the trailing edge; the translational terms
only depend on cos^2 and sin^2 and are unaffected.)

Normal force per element (eq. 2.13-2.17, linear in I = [C_T, C_R, C_D, C_rd, A_1, A_2], eq. 2.19-2.21),
with the feathering rate eta' taken as the wing's spanwise angular velocity ``w_y`` so that the model
holds for any body motion:

    dF_tc = -rho c C_T cos^2(alpha) |v_n| v_z dr                      (2.13)
    dF_rc = -1/2 rho C_R w_y c^2 v_x dr                               (2.14)
    dF_td = -1/2 rho c C_D sin^2(alpha) |v_n| v_z dr                  (2.15)
    dF_rd = +1/6 rho C_rd |w_y| w_y (f_l^3 + f_t^3) dr                (2.16)
    dF_am = -A_1 pi rho/4 c^2 a_z dr + A_2 pi rho/8 (f_l + f_t) c^2 wdot_y dr   (2.17)

f_l, f_t are the signed chordwise coordinates of the leading and trailing edge (f_t < 0 behind the
axis). The rotational-drag and second added-mass terms are written with the sign that follows from
integrating the drag / added mass of the chordwise strip with those signed coordinates (the point at
chord coordinate x moves normal to the wing at ``-w_y x``); with it a positive C_rd or A_2 means a
force opposing the rotation, whereas eq. 2.16-2.17 as printed carry the opposite overall sign for a
signed f_t. The fit (eq. 2.33-2.34) is unaffected; only the sign of those fitted coefficients is.

Variants (docs/model.md "Aerodynamics"):

- ``thesis``: exactly the above, force normal to the wing applied on the rotation axis; torque
  eq. 2.22 and power eq. 2.23.
- ``extended``: adds a fitted chordwise centre of pressure and a chordwise force term:
  ``x_cp = e + s c (d_0 + d_1 alpha~ / (pi/2))`` where e is the edge meeting the flow (leading edge
  for alpha <= pi/2, trailing edge otherwise), s = -1 / +1 points from it into the chord and
  ``alpha~ = min(alpha, pi - alpha)`` (Dickinson et al. 1999 form), and a chordwise force on the
  axis, ``dF_x = -1/2 rho c C_tan |v_n| v_x dr - rho C_tan_rot c^3 w_y^2 sgn(v_x) dr``: a
  translational drag-like term and a rotational one (the public CFD case shows a chordwise force
  toward the trailing edge peaking during the fast feathering rotation at stroke reversal).
  Two pitching moments about the feathering axis (wing y) complete it: the rotational damping of the
  chordwise strip and its added inertia,

      dM_y,rd = -C_m_rd rho/8 |w_y| w_y (f_l^4 + f_t^4) dr
      dM_y,am = -C_m_am pi rho/4 c^2 (c^2/32 + x_m^2) wdot_y dr,     x_m = (f_l + f_t)/2:

  the first integrates the drag ``1/2 rho C (w_y x)|w_y x|`` of the point at chord coordinate x (it
  moves normal to the wing at ``-w_y x``) times its lever ``-x`` over the chord; the second is the
  classical added moment of inertia of a flat plate pitching about an axis ``x_m`` from its mid-chord
  (``pi rho b^2 (b^2/8 + a^2)`` per unit span, b = c/2; e.g. Sedov, or Theodorsen's non-circulatory
  moment). With ``C_m_rd = C_m_am = 0`` the extended variant of earlier coefficient files is unchanged.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

WING_TERMS = ("C_T", "C_R", "C_D", "C_rd", "A_1", "A_2")
VARIANTS = ("thesis", "extended")
#: coefficients that act only in the ``extended`` variant
EXTENDED_TERMS = ("cp_d0", "cp_d1", "C_tan", "C_tan_rot", "C_m_rd", "C_m_am")


@dataclass(frozen=True)
class WingCoefficients:
    """Coefficients of the wing model (dimensionless).

    ``C_T, C_R, C_D, C_rd, A_1, A_2`` as in eq. 2.20; ``cp_d0, cp_d1`` (centre of pressure, fraction of
    the local chord from the edge meeting the flow) and ``C_tan`` (chordwise force) only act in the
    ``extended`` variant, as do ``C_tan_rot`` (rotational chordwise force) and ``C_m_rd, C_m_am``
    (rotational damping and added-inertia moments about the feathering axis; module docstring).
    """

    C_T: float = 0.0
    C_R: float = 0.0
    C_D: float = 0.0
    C_rd: float = 0.0
    A_1: float = 0.0
    A_2: float = 0.0
    variant: str = "thesis"
    cp_d0: float = 0.0
    cp_d1: float = 0.0
    C_tan: float = 0.0
    C_tan_rot: float = 0.0
    C_m_rd: float = 0.0
    C_m_am: float = 0.0

    def __post_init__(self):
        if self.variant not in VARIANTS:
            raise ValueError(f"CDAM variant must be one of {VARIANTS}, got {self.variant!r}")
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name != "variant" and not np.isfinite(v):
                raise ValueError(f"CDAM coefficient {f.name} must be finite, got {v!r}")

    @property
    def normal_vector(self) -> np.ndarray:
        """I = [C_T, C_R, C_D, C_rd, A_1, A_2] (eq. 2.20), shape (6,)."""
        return np.array([getattr(self, k) for k in WING_TERMS])

    @classmethod
    def from_vector(cls, I, variant="thesis", **extra) -> "WingCoefficients":
        return cls(**{k: float(v) for k, v in zip(WING_TERMS, I)}, variant=variant, **extra)

    def as_dict(self) -> dict:
        d = dataclasses.asdict(self)
        if self.variant == "thesis":
            for k in EXTENDED_TERMS:
                d.pop(k)
        return d


@dataclass(frozen=True)
class BodyCoefficients:
    """Body model coefficients (eq. 2.24-2.27, Table 2.5), body frame of flap_ros (x head, z dorsal).

    ``x_p_hat, z_p_hat``: centre of pressure in units of the wing length R.
    """

    c_lift: float
    c_drag_0: float
    c_drag_90: float
    x_p_hat: float
    z_p_hat: float


class ElementKinematics(NamedTuple):
    """Per-element kinematics of one wing, each (n, N) in wing-frame components."""

    v_x: np.ndarray
    v_z: np.ndarray
    speed: np.ndarray      # |v_n|
    a_z: np.ndarray
    w_y: np.ndarray        # (n, 1) broadcastable
    wdot_y: np.ndarray     # (n, 1)


class WingLoads(NamedTuple):
    """Aerodynamic loads on one wing.

    F_W : (n, 3) force on the wing, wing frame (N).
    M_hinge_W : (n, 3) moment about the hinge point, wing frame (N m).
    dF_N : (n, N) normal force per element (N).
    dF_x : (n, N) chordwise force per element (N).
    """

    F_W: np.ndarray
    M_hinge_W: np.ndarray
    dF_N: np.ndarray
    dF_x: np.ndarray


def _as2(a, name) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.ndim == 1:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"{name} must have shape (n, 3), got {a.shape}")
    return a


def element_kinematics(geom, v_hinge_air_W, a_hinge_W, omega_W, omegadot_W) -> ElementKinematics:
    """Blade-element velocities and accelerations on the rotation axis (see module docstring)."""
    v = _as2(v_hinge_air_W, "v_hinge_air_W")
    a = _as2(a_hinge_W, "a_hinge_W")
    w = _as2(omega_W, "omega_W")
    wd = _as2(omegadot_W, "omegadot_W")
    r = np.asarray(geom.r_m, float)[None, :]
    v_x = v[:, 0:1] - w[:, 2:3] * r
    v_z = v[:, 2:3] + w[:, 0:1] * r
    speed = np.sqrt(v_x * v_x + v_z * v_z)
    a_z = a[:, 2:3] + (wd[:, 0:1] + w[:, 1:2] * w[:, 2:3]) * r
    return ElementKinematics(v_x, v_z, speed, a_z, w[:, 1:2], wd[:, 1:2])


def normal_force_basis(geom, kin: ElementKinematics, rho: float) -> np.ndarray:
    """The six per-element basis forces F_j of eq. 2.21 (normal force = sum_j I_j F_j).

    Returns
    -------
    ndarray, shape (6, n, N), newtons per unit coefficient.
    """
    c = np.asarray(geom.chord_m, float)[None, :]
    dr = np.asarray(geom.dr_m, float)[None, :]
    fl = np.asarray(geom.x_le_m, float)[None, :]
    ft = np.asarray(geom.x_te_m, float)[None, :]
    safe = np.where(kin.speed > 0, kin.speed, 1.0)
    inv = np.where(kin.speed > 0, 1.0 / safe, 0.0)
    # cos^2(alpha)|v| v_z = v_x^2 v_z/|v| ; sin^2(alpha)|v| v_z = v_z^3/|v|
    b = np.empty((6,) + kin.v_x.shape)
    b[0] = -rho * c * dr * (kin.v_x * kin.v_x * kin.v_z * inv)
    b[1] = -0.5 * rho * (c * c * dr) * kin.w_y * kin.v_x
    b[2] = -0.5 * rho * c * dr * (kin.v_z * kin.v_z * kin.v_z * inv)
    b[3] = (rho / 6.0) * ((fl ** 3 + ft ** 3) * dr) * (np.abs(kin.w_y) * kin.w_y)
    b[4] = -(np.pi * rho / 4.0) * (c * c * dr) * kin.a_z
    b[5] = (np.pi * rho / 8.0) * ((fl + ft) * c * c * dr) * kin.wdot_y
    return b


def angle_of_attack(kin: ElementKinematics) -> np.ndarray:
    """Angle of attack alpha in [0, pi] (rad), shape (n, N) (eq. 2.18, sign as in module docstring)."""
    safe = np.where(kin.speed > 0, kin.speed, 1.0)
    return np.arccos(np.clip(np.where(kin.speed > 0, kin.v_x / safe, 1.0), -1.0, 1.0))


def centre_of_pressure_basis(geom, kin: ElementKinematics):
    """Chordwise centre of pressure ``x_cp = e + d_0 g0 + d_1 g1`` of the extended variant.

    Returns
    -------
    e, g0, g1 : ndarray, each (n, N), metres.
    """
    alpha = angle_of_attack(kin)
    le_first = alpha <= 0.5 * np.pi
    c = np.asarray(geom.chord_m, float)[None, :]
    fl = np.asarray(geom.x_le_m, float)[None, :]
    ft = np.asarray(geom.x_te_m, float)[None, :]
    e = np.where(le_first, fl, ft)
    s = np.where(le_first, -1.0, 1.0)
    at = np.minimum(alpha, np.pi - alpha) / (0.5 * np.pi)
    return e, s * c, s * c * at


def feathering_moment_basis(geom, kin: ElementKinematics, rho: float) -> np.ndarray:
    """Moments about the feathering axis per unit ``C_m_rd`` and per unit ``C_m_am``, shape (2, n) (N m).

    ``[-rho/8 |w_y| w_y sum (f_l^4 + f_t^4) dr, -pi rho/4 wdot_y sum c^2 (c^2/32 + x_m^2) dr]``
    (extended variant, module docstring).
    """
    k_rd, k_am = feathering_moment_factors(geom, rho)
    w = kin.w_y[:, 0]
    return np.stack([k_rd * np.abs(w) * w, k_am * kin.wdot_y[:, 0]])


def feathering_moment_factors(geom, rho: float) -> tuple[float, float]:
    """Geometric factors of the two feathering-axis moments (module docstring), both kg m^2 (N m s^2):
    ``-rho/8 sum (f_l^4 + f_t^4) dr`` (times ``|w_y| w_y``) and ``-pi rho/4 sum c^2 (c^2/32 + x_m^2) dr``
    (times ``wdot_y``: minus the flat plate's added moment of inertia about the axis)."""
    c = np.asarray(geom.chord_m, float)
    dr = np.asarray(geom.dr_m, float)
    fl = np.asarray(geom.x_le_m, float)
    ft = np.asarray(geom.x_te_m, float)
    xm = 0.5 * (fl + ft)
    return (-(rho / 8.0) * float(((fl ** 4 + ft ** 4) * dr).sum()),
            -(np.pi * rho / 4.0) * float((c * c * (c * c / 32.0 + xm * xm) * dr).sum()))


def chordwise_force_basis(geom, kin: ElementKinematics, rho: float) -> np.ndarray:
    """Per-element chordwise force per unit C_tan and per unit C_tan_rot, shape (2, n, N).

    ``[-1/2 rho c |v_n| v_x dr, -rho c^3 w_y^2 sgn(v_x) dr]`` (extended variant).
    """
    c = np.asarray(geom.chord_m, float)[None, :]
    dr = np.asarray(geom.dr_m, float)[None, :]
    return np.stack([-0.5 * rho * c * dr * kin.speed * kin.v_x,
                     -rho * (c ** 3 * dr) * (kin.w_y * kin.w_y) * np.sign(kin.v_x)])


def added_mass_factors(geom, rho: float) -> tuple[np.ndarray, np.ndarray]:
    """Per-element factors of the added-mass force (eq. 2.17) per unit ``A_1`` and per unit ``A_2``, (N,) each:
    ``dF_am = f_A A_1 a_z + f_B A_2 wdot_y`` with ``f_A = -pi rho/4 c^2 dr`` and ``f_B = pi rho/8 (f_l + f_t) c^2 dr``
    (the CDAM's loads and the compiled integrator's added-mass matrix both take them from here)."""
    c = np.asarray(geom.chord_m, float)
    dr = np.asarray(geom.dr_m, float)
    fl = np.asarray(geom.x_le_m, float)
    ft = np.asarray(geom.x_te_m, float)
    return -(np.pi * rho / 4.0) * c * c * dr, (np.pi * rho / 8.0) * (fl + ft) * c * c * dr


def _geometry_factors(geom, coeffs: WingCoefficients, rho: float):
    """Per-element factors k_j (1, N) with dF_N = sum_j k_j g_j(kinematics) (cached per geometry)."""
    key = (id(geom), coeffs, rho)
    cache = getattr(_geometry_factors, "_cache", None)
    if cache is not None and cache[0] == key:
        return cache[1]
    c = np.asarray(geom.chord_m, float)
    dr = np.asarray(geom.dr_m, float)
    fl = np.asarray(geom.x_le_m, float)
    ft = np.asarray(geom.x_te_m, float)
    f_A, f_B = added_mass_factors(geom, rho)
    k = np.stack([
        -rho * c * dr * coeffs.C_T,
        -0.5 * rho * c * c * dr * coeffs.C_R,
        -0.5 * rho * c * dr * coeffs.C_D,
        (rho / 6.0) * (fl ** 3 + ft ** 3) * dr * coeffs.C_rd,
        f_A * coeffs.A_1,
        f_B * coeffs.A_2,
    ])[:, None, :]
    r = np.asarray(geom.r_m, float)[None, :]
    _geometry_factors._cache = (key, (k, r, geom))
    return k, r, geom


def wing_loads(geom, coeffs: WingCoefficients, v_hinge_air_W, a_hinge_W, omega_W, omegadot_W,
               rho: float) -> WingLoads:
    """Aerodynamic force and hinge moment of one wing (eq. 2.12-2.22, variant per ``coeffs``).

    Parameters
    ----------
    geom : WingGeometry
        Blade elements: ``r_m, dr_m, chord_m, x_le_m, x_te_m`` (N,), metres.
    coeffs : WingCoefficients
    v_hinge_air_W, a_hinge_W, omega_W, omegadot_W : array_like, (n, 3)
        See module docstring (wing frame, SI).
    rho : float
        Air density (kg/m^3).

    Notes
    -----
    Evaluates ``sum_j I_j F_j`` (eq. 2.19) with the coefficients folded into per-element factors;
    ``tests/core/test_cdam.py`` checks it against :func:`normal_force_basis`.
    """
    kin = element_kinematics(geom, v_hinge_air_W, a_hinge_W, omega_W, omegadot_W)
    k, r, _ = _geometry_factors(geom, coeffs, rho)
    inv = 1.0 / np.where(kin.speed > 0, kin.speed, np.inf)
    vz_inv = kin.v_z * inv
    dF_N = (k[0] * (kin.v_x * kin.v_x) * vz_inv + k[2] * (kin.v_z * kin.v_z) * vz_inv
            + k[1] * (kin.w_y * kin.v_x) + k[3] * (np.abs(kin.w_y) * kin.w_y) + k[4] * kin.a_z
            + k[5] * kin.wdot_y)
    n = dF_N.shape[0]
    F = np.zeros((n, 3))
    M = np.zeros((n, 3))
    F[:, 2] = dF_N.sum(axis=1)
    M[:, 0] = dF_N @ r[0]
    if coeffs.variant == "extended":
        e, g0, g1 = centre_of_pressure_basis(geom, kin)
        x_cp = e + coeffs.cp_d0 * g0 + coeffs.cp_d1 * g1
        M[:, 1] = -(x_cp * dF_N).sum(axis=1)
        if coeffs.C_m_rd or coeffs.C_m_am:
            bm = feathering_moment_basis(geom, kin, rho)
            M[:, 1] += coeffs.C_m_rd * bm[0] + coeffs.C_m_am * bm[1]
        bx = chordwise_force_basis(geom, kin, rho)
        dF_x = coeffs.C_tan * bx[0] + coeffs.C_tan_rot * bx[1]
        F[:, 0] = dF_x.sum(axis=1)
        M[:, 2] = -(dF_x @ r[0])
    else:
        dF_x = np.zeros_like(dF_N)
    return WingLoads(F, M, dF_N, dF_x)


def aerodynamic_power(loads: WingLoads, omega_rel_W) -> np.ndarray:
    """Aerodynamic power of one wing, positive when the wing does work on the air (W), shape (n,).

    ``P = -M_hinge . omega_rel`` with ``omega_rel_W`` the wing's angular velocity relative to the body
    (wing frame): the rate of work the hinge actuator spends against the air (eq. 2.23; for the
    thesis variant it equals minus the sum of normal force times the normal velocity of the element
    due to the wing's rotation).
    """
    return -np.einsum("ij,ij->i", loads.M_hinge_W, _as2(omega_rel_W, "omega_rel_W"))


def body_loads(coeffs: BodyCoefficients, v_air_B, rho: float, length_m: float):
    """Aerodynamic force and moment on the body (eq. 2.24-2.27).

    Parameters
    ----------
    coeffs : BodyCoefficients
    v_air_B : array_like, (n, 3) or (3,)
        Velocity of the body's centre of mass relative to the air, body frame (m/s).
    rho : float
        Air density (kg/m^3).
    length_m : float
        The reference length R of eq. 2.24-2.25 (the wing length, m).

    Returns
    -------
    F_B, M_B : ndarray, (n, 3)
        Force (N) and moment about the centre of mass (N m), body frame.

    Notes
    -----
    The thesis' body frame has x toward the tail (its hinge offset (-6.8, 2.6, 2.6) mm lies ahead
    of the centre of mass and dorsal), i.e. it is ours turned by pi about z. In ours the angle of
    attack is ``lambda = arccos(u_x/|u|)`` (0 when flying head first), the lift
    ``F_L = -rho R^2 C_L sin(2 lambda) |u|^2 (u^ (u^ . x^) - x^)`` (upward for a nose-up body) and
    the drag ``F_D = -rho R^2 [C_D(0) cos^2 lambda + C_D(pi/2) sin^2 lambda] |u|^2 u^``.
    As in eq. 2.24 as printed, the lift direction vector is not normalised (its length is
    sin lambda), which is the form Table 2.5's coefficients belong to.
    """
    u = _as2(v_air_B, "v_air_B")
    speed2 = (u * u).sum(axis=1)
    speed = np.sqrt(speed2)
    inv = 1.0 / np.where(speed > 0, speed, np.inf)
    uh = u * inv[:, None]
    cos_l = uh[:, 0]
    sin2_l = np.maximum(1.0 - cos_l * cos_l, 0.0)
    k = rho * length_m ** 2 * speed2
    # lift: -C_L k sin(2 lambda) (u^ cos(lambda) - x^); drag: -k (C_D0 cos^2 + C_D90 sin^2) u^
    a = -coeffs.c_lift * k * 2.0 * cos_l * np.sqrt(sin2_l)
    d = k * (coeffs.c_drag_0 * cos_l * cos_l + coeffs.c_drag_90 * sin2_l)
    F = uh * (a * cos_l - d)[:, None]
    F[:, 0] -= a
    xp, zp = coeffs.x_p_hat * length_m, coeffs.z_p_hat * length_m
    M = np.zeros_like(F)
    M[:, 0] = -zp * F[:, 1]
    M[:, 1] = zp * F[:, 0] - xp * F[:, 2]
    M[:, 2] = xp * F[:, 1]
    return F, M


def load_wing_coefficients(path, variant: str) -> WingCoefficients:
    """Read one variant's coefficient set from a file written by ``flap-ros cdam fit --out``.

    Raises :class:`flap_ros.core.config.ConfigError` naming the file and key when the variant or a
    coefficient is missing, unknown or not a finite number.
    """
    from flap_ros.core.config import ConfigError, load_yaml

    doc = load_yaml(path)
    if variant not in VARIANTS:
        raise ConfigError(str(path), "models", f"unknown CDAM variant {variant!r} (allowed: {list(VARIANTS)})")
    try:
        raw = doc["models"][variant]["coefficients"]
    except (KeyError, TypeError):
        raise ConfigError(str(path), f"models.{variant}.coefficients", "missing") from None
    allowed = {f.name for f in dataclasses.fields(WingCoefficients)}
    values = {}
    for k, v in raw.items():
        key = f"models.{variant}.coefficients.{k}"
        if k not in allowed:
            raise ConfigError(str(path), key, f"unknown coefficient (allowed: {sorted(allowed)})")
        if k == "variant":
            if v != variant:
                raise ConfigError(str(path), key, f"says {v!r}, expected {variant!r}")
            continue
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
            raise ConfigError(str(path), key, f"expected a finite number, got {v!r}")
        values[k] = float(v)
    missing = [k for k in WING_TERMS if k not in values]
    if missing:
        raise ConfigError(str(path), f"models.{variant}.coefficients.{missing[0]}", "missing required key")
    return WingCoefficients(variant=variant, **values)
