r"""Hierarchical PD flight controller of thesis section 5.3 (and the longitudinal one of 5.2).

Once per stroke the controller reads the sensor (:class:`flap_ros.core.sensor.SensorReading`: the
delayed body rate, the attitude integrated from it, the delayed vision-like position and velocity)
and returns the wing command of :mod:`flap_ros.core.commands` for the next stroke (offsets to the
trimmed hover kinematics, rad; layout ``(amplitude, mean_positional, amplitude_rl,
mean_feathering_rl, mean_feathering)``).

Laws (nondimensional, as the thesis writes them; length ``c_m``, velocity ``U_ref``, time ``c_m/U_ref``)
------------------------------------------------------------------------------------------------
Six-DoF layout (section 5.3.1):

- indirect loop (eq. 5.30-5.32), x and y in the *heading frame* H (world axes turned by the sensed
  heading, so a yawed insect corrects along its own forward/lateral axes; at small yaw H = W)::

      chi_des = -k_x (x + tau_x x')          roll_des = -k_y (y + tau_y y')

  ``chi_des`` is a desired *nose-up* pitch change (the thesis' chi_x; the variable of
  :func:`flap_ros.flight.linearize.linearize`'s ``dax_dpitch``), so the direct loop's reference of
  theta_y (nose-down positive about our body y) is ``-chi_des``; ``roll_des`` is the reference of
  theta_x (about our body x, the variable of ``day_droll``). The signs follow the design,
  ``k = k_opt / (da/d angle)`` (:func:`flap_ros.control.modal_design.design_indirect_axis`): nose-up
  tilts the force backward (Fig. 5.5a, da_x/dchi < 0), so ``k_x < 0`` and a forward position error
  asks for nose-up; rolling about +x (left wing up) tilts the force to -y (da_y/droll < 0), so
  ``k_y < 0`` and a left error rolls the insect to its right.
- direct loop (eq. 5.29) on ``q = (z, theta_x, theta_y, theta_z)``, rates
  ``q' = (z', w_x, w_y, w_z)``, errors ``e = (z - z_ref, theta_x - roll_des, theta_y + chi_des,
  theta_z)``::

      (dPhi, dphi_mean, dPhi_RL, deta_mean_RL) = -(K_position e + K_rate q')

  with ``K_position = W^-1 P^-1 K P``, ``K_rate = W^-1 P^-1 K T P`` (``K = diag k_i``,
  ``T = diag tau_i``) when the gains file gives the modal form. Eq. 5.29 as printed omits the ``z``
  row of the position vector and the ``P`` in front of the rate vector; eq. 5.15 and the derivation
  (``xi = P q``, ``xi' = P q'``) require both, and both are kept here.

Longitudinal layout (eq. 5.15): ``q = (x, z, theta_y)``, rates ``(x', z', w_y)``, inputs
``(dPhi, dphi_mean, deta_mean)``; no indirect loop.

Conventions
-----------
- Attitude coordinates are the body-axis components theta_B of the attitude estimate integrated from
  the sensed body rate, as a rotation vector from the start attitude (:mod:`flap_ros.core.sensor`:
  the quaternion integral by default, equal to the per-axis integral to first order), our body frame
  B (x head, y left, z dorsal; :mod:`flap_ros.core.frames`).
  In the thesis' body axes (x tail, y right, z dorsal: ours turned by pi about z, the reading used by
  ``config/bumblebee.yaml`` and :mod:`flap_ros.core.cdam`) eq. 5.16 gives
  ``(rho' - psi'/sqrt2, chi', psi'/sqrt2) = (-w_x, -w_y, w_z)``; the thesis' ground frame is ours turned
  the same way (``x_thesis = -x``, ``y_thesis = -y``). A gains file with
  ``state_convention: thesis`` is mapped with :data:`THESIS_STATE_SIGNS` (``K_ours = K_thesis S``);
  for the indirect loop the thesis' ``chi_x = -k_x (x_th + ...)`` with ``x_th = -x`` gives
  ``k_x = -k_x,thesis`` and its ``rho_y = -k_y (y_th + ...)`` with ``rho = -theta_x`` gives
  ``k_y = k_y,thesis`` (:data:`THESIS_INDIRECT_SIGNS`).
- Command signs and layout are those of :mod:`flap_ros.core.commands` in either convention (the
  effect matrix W of the design must be computed for that layout: positive ``mean_positional`` moves
  both wings toward the head, ``amplitude_rl`` and ``mean_feathering_rl`` are right minus left).
- Physical sign of the pitch channel (used by the tests): with lift up, moving both wings toward the
  head puts the lift ahead of the centre of mass and pitches nose-up, i.e. ``dM_y/d dphi_mean < 0`` in
  our axes. A nose-up pitch error (theta_y < 0) is then corrected by ``dphi_mean < 0`` (wings moved
  toward the tail). The thesis' eq. 5.23 has ``dM_y/d dphi_mean = -7.36e-4`` with ``M_y`` nose-up
  positive (eq. 5.3), so its positional angle is positive toward the tail, consistent with its x axis.

Delays. The direct gains are designed for the feedback delay ``direct.rate_delay_strokes`` (eq. 5.27:
one stroke) and the indirect ones for ``indirect.latency_strokes``; the thesis takes 2 strokes, the
time the attitude loop needs to follow its reference (eq. 5.30-5.31). With the vision-like position
delayed as well, the indirect loop's latency is 2 + that delay, and the indirect gains should be
designed for it (docs/validation.md compares the two latencies on the linearised hover). The delays
the sensor applies are checked once (:meth:`HierarchicalPD.check_sensor_delays`, from the sensor's
declaration or the first reading) and any that differs from the design is noted
(:attr:`HierarchicalPD.notes`).

Limits (section 5.3.3) via :func:`flap_ros.core.commands.apply_limits`: each wing's amplitude within
``[0.1, 1.2]`` of hover, ``|dphi_mean| <= 20 deg``; every output says what saturated.

Gains come from ``config/controller_gains.yaml`` (:func:`load_controller_gains`, strict schema,
:class:`ControllerGains`), written by the design tools (``flap-ros design pd``, ``design tune``).
SI in, SI out; the conversion to the thesis' units is explicit (:class:`NondimUnits`, from
:class:`flap_ros.core.params.Morphology`).

Pure numpy; no ROS import.
"""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any, Literal, Mapping, NamedTuple

import numpy as np

from flap_ros.core.commands import N_COMMAND, CommandLimits, Saturation, apply_limits
from flap_ros.core.config import ConfigError, field_spec, load_yaml, from_mapping
from flap_ros.core.paths import config_file

__all__ = [
    "LAYOUTS", "THESIS_STATE_SIGNS", "THESIS_INDIRECT_SIGNS", "INDIRECT_ATTITUDE_LATENCY_STROKES", "ModalGains", "DirectGains", "IndirectAxisGains", "IndirectGains",
    "ControllerLimits", "ControllerGains", "load_controller_gains", "NondimUnits", "ControllerOutput",
    "HierarchicalPD", "default_gains_path", "DEFAULT_GAINS_FILE",
]

DEFAULT_GAINS_FILE = "controller_gains.yaml"

Matrix = tuple[tuple[float, ...], ...]


class Layout(NamedTuple):
    """States, rates and command indices of one controller layout."""

    equation: str
    states: tuple[str, ...]
    rates: tuple[str, ...]
    inputs: tuple[int, ...]


#: the two layouts of the thesis (inputs index the command vector of flap_ros.core.commands)
LAYOUTS = {
    "six_dof": Layout("5.29", ("z", "theta_x", "theta_y", "theta_z"), ("z_dot", "w_x", "w_y", "w_z"),
                      (0, 1, 2, 3)),
    "longitudinal": Layout("5.15", ("x", "z", "theta_y"), ("x_dot", "z_dot", "w_y"), (0, 1, 4)),
}

#: q_thesis = S q_ours per layout (diagonal signs; see the module docstring)
THESIS_STATE_SIGNS = {"six_dof": (1.0, -1.0, -1.0, 1.0), "longitudinal": (-1.0, 1.0, -1.0)}
#: the thesis' latency of the attitude response that the indirect loop sees (eq. 5.30-5.31), strokes;
#: the indirect design latency should be this plus the sensor's vision delay (noted otherwise)
INDIRECT_ATTITUDE_LATENCY_STROKES = 2.0

#: (k_x, k_y) ours = signs * thesis' (see the module docstring)
THESIS_INDIRECT_SIGNS = (-1.0, 1.0)


# ------------------------------------------------------------------------------------------------
# gains file schema


@dataclasses.dataclass(frozen=True)
class ModalGains:
    """Modal form of the direct loop (eq. 5.24-5.28): ``W``, ``P`` (n x n), ``k``, ``tau`` (n).

    Units: W acceleration per rad of wing kinematics (nondimensional), k 1/time^2, tau time.
    """

    W: Matrix
    P: Matrix
    k: tuple[float, ...]
    tau: tuple[float, ...] = field_spec(nonnegative=True)


@dataclasses.dataclass(frozen=True)
class DirectGains:
    """Direct loop: either ``K_position`` and ``K_rate`` (n x n, rows = inputs, columns = states), or
    ``modal``. ``rate_delay_strokes`` is the feedback delay the gains were designed for (informative: the
    controller reports a sensor delay that differs)."""

    K_position: Matrix | None = None
    K_rate: Matrix | None = None
    modal: Any = None              # ModalGains or None (see _optional)
    rate_delay_strokes: float = field_spec(1.0, nonnegative=True)

    def __post_init__(self):
        object.__setattr__(self, "modal", _optional(ModalGains, self.modal, "direct.modal"))


@dataclasses.dataclass(frozen=True)
class IndirectAxisGains:
    """``k`` (rad per c_m) and ``tau`` (c_m/U_ref) of one indirect axis (eq. 5.32): x through the
    nose-up pitch change chi, y through the roll about body x (module docstring)."""

    k: float
    tau: float = field_spec(nonnegative=True)


@dataclasses.dataclass(frozen=True)
class IndirectGains:
    """Indirect loop (eq. 5.30-5.32); ``latency_strokes`` is the latency it was designed for."""

    x: IndirectAxisGains
    y: IndirectAxisGains
    latency_strokes: float = field_spec(2.0, nonnegative=True)


@dataclasses.dataclass(frozen=True)
class ControllerLimits:
    """Limits of section 5.3.3 (defaults as in the thesis) plus optional ones not in the thesis.

    Attributes
    ----------
    amplitude_min_ratio, amplitude_max_ratio : float
        Each wing's positional amplitude relative to hover (0.1, 1.2).
    mean_positional_max_deg : float
        Largest |change of the mean positional angle|, deg (20).
    mean_feathering_max_deg : float or None
        Optional bound of |mean feathering change| (longitudinal layout), deg.
    desired_attitude_max_deg : float or None
        Optional bound of |chi_des|, |roll_des| of the indirect loop, deg.
    feathering_rl_max_deg : float or None
        Optional bound of |right-minus-left mean feathering difference|, deg.
    """

    amplitude_min_ratio: float = field_spec(0.1, nonnegative=True)
    amplitude_max_ratio: float = field_spec(1.2, positive=True)
    mean_positional_max_deg: float = field_spec(20.0, nonnegative=True, maximum=180.0)
    mean_feathering_max_deg: float | None = field_spec(None, nonnegative=True, maximum=180.0)
    desired_attitude_max_deg: float | None = field_spec(None, nonnegative=True, maximum=90.0)
    feathering_rl_max_deg: float | None = field_spec(None, nonnegative=True, maximum=180.0)

    def command_limits(self) -> CommandLimits:
        rad = lambda deg: None if deg is None else math.radians(deg)      # noqa: E731
        return CommandLimits(
            amplitude_min_ratio=self.amplitude_min_ratio, amplitude_max_ratio=self.amplitude_max_ratio,
            mean_positional_max_rad=rad(self.mean_positional_max_deg),
            mean_feathering_max_rad=rad(self.mean_feathering_max_deg),
            feathering_rl_max_rad=rad(self.feathering_rl_max_deg))


def _optional(cls, value, key: str):
    """An optional nested section: None, an instance, or a mapping loaded strictly with its dotted key.

    (``config.from_mapping`` reports an error inside an ``X | None`` field only as "matches none of";
    loading the section here keeps the exact key, e.g. ``indirect.x.k``.)
    """
    if value is None or isinstance(value, cls):
        return value
    return from_mapping(cls, value, source="", prefix=key)


def _square(name: str, M, n: int) -> np.ndarray:
    A = np.array(M, dtype=float) if M else np.zeros((0, 0))
    if A.shape != (n, n):
        raise ConfigError("", name, f"must be a {n}x{n} matrix, got shape {A.shape}")
    return A


@dataclasses.dataclass(frozen=True)
class ControllerGains:
    """Contents of ``config/controller_gains.yaml``.

    Attributes
    ----------
    law : {'thesis_pd'}
        The controller law (optional; absent = ``thesis_pd``). A file with ``law: predictive`` is the
        other law's (:mod:`flap_ros.core.predictive`; :func:`flap_ros.core.laws.load_gains` reads both).
    layout : {'six_dof', 'longitudinal'}
        Eq. 5.29 + 5.32, or eq. 5.15 (see :data:`LAYOUTS`).
    state_convention : {'body_flu', 'thesis'}
        Axes of the state columns of the matrices: our body/world axes, or the thesis' (mapped by
        :data:`THESIS_STATE_SIGNS`). Required: a file must say which.
    units : {'thesis_nondimensional'}
        Length c_m, velocity U_ref, time c_m/U_ref, angles rad (inputs and states).
    source : str
        Provenance (tool, command line, linearization it came from). Required, non-empty.
    direct : DirectGains
    indirect : IndirectGains or None
        Required for ``six_dof``, forbidden for ``longitudinal``.
    limits : ControllerLimits
    """

    layout: Literal["six_dof", "longitudinal"]
    state_convention: Literal["body_flu", "thesis"]
    units: Literal["thesis_nondimensional"]
    source: str
    direct: DirectGains
    indirect: Any = None           # IndirectGains or None (see _optional)
    limits: ControllerLimits = dataclasses.field(default_factory=ControllerLimits)
    law: Literal["thesis_pd"] = "thesis_pd"

    def __post_init__(self):
        object.__setattr__(self, "indirect", _optional(IndirectGains, self.indirect, "indirect"))

    def validate(self) -> None:
        n = len(LAYOUTS[self.layout].states)
        if not self.source.strip():
            raise ConfigError("", "source", "must name where the gains come from (non-empty)")
        d = self.direct
        explicit = d.K_position is not None or d.K_rate is not None
        if explicit and d.modal is not None:
            raise ConfigError("", "direct.modal", "give either K_position and K_rate, or modal, not both")
        if not explicit and d.modal is None:
            raise ConfigError("", "direct", "missing gains: give K_position and K_rate, or modal")
        if explicit:
            for name in ("K_position", "K_rate"):
                if getattr(d, name) is None:
                    raise ConfigError("", f"direct.{name}", "missing required key (K_position and K_rate "
                                                            "come together)")
                _square(f"direct.{name}", getattr(d, name), n)
        else:
            m = d.modal
            W = _square("direct.modal.W", m.W, n)
            P = _square("direct.modal.P", m.P, n)
            for name in ("k", "tau"):
                if len(getattr(m, name)) != n:
                    raise ConfigError("", f"direct.modal.{name}", f"must have {n} entries, got "
                                                                  f"{len(getattr(m, name))}")
            for name, A in (("W", W), ("P", P)):
                sv = np.linalg.svd(A, compute_uv=False)
                if not sv[-1] > 1e-12 * sv[0]:
                    raise ConfigError("", f"direct.modal.{name}", "is singular (its inverse is needed, eq. 5.29)")
        if self.layout == "six_dof" and self.indirect is None:
            raise ConfigError("", "indirect", "the six_dof layout needs the indirect loop gains (eq. 5.32)")
        if self.layout == "longitudinal" and self.indirect is not None:
            raise ConfigError("", "indirect", "the longitudinal layout (eq. 5.15) has no indirect loop")
        lim = self.limits
        if lim.amplitude_min_ratio > lim.amplitude_max_ratio:
            raise ConfigError("", "limits.amplitude_min_ratio",
                              f"must be <= amplitude_max_ratio ({lim.amplitude_max_ratio})")

    def matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """``(K_position, K_rate)`` in our axes (body_flu), nondimensional, shape (n, n)."""
        d = self.direct
        if d.modal is None:
            Kp, Kd = np.array(d.K_position, float), np.array(d.K_rate, float)
        else:
            W, P = np.array(d.modal.W, float), np.array(d.modal.P, float)
            WiPi = np.linalg.solve(W, np.linalg.inv(P))
            K = np.diag(np.asarray(d.modal.k, float))
            Tau = np.diag(np.asarray(d.modal.tau, float))
            Kp, Kd = WiPi @ K @ P, WiPi @ K @ Tau @ P
        if self.state_convention == "thesis":
            S = np.diag(THESIS_STATE_SIGNS[self.layout])
            Kp, Kd = Kp @ S, Kd @ S
        return Kp, Kd

    def indirect_gains(self) -> tuple[float, float, float, float]:
        """``(k_x, tau_x, k_y, tau_y)`` of the indirect loop in our axes (zeros without one)."""
        if self.indirect is None:
            return 0.0, 0.0, 0.0, 0.0
        sx, sy = THESIS_INDIRECT_SIGNS if self.state_convention == "thesis" else (1.0, 1.0)
        i = self.indirect
        return sx * i.x.k, i.x.tau, sy * i.y.k, i.y.tau


def default_gains_path() -> Path:
    """The shipped ``controller_gains.yaml`` (:func:`flap_ros.core.paths.config_file`)."""
    try:
        return config_file(DEFAULT_GAINS_FILE)
    except FileNotFoundError as exc:
        raise ConfigError(DEFAULT_GAINS_FILE, "", f"{exc} (write it with the design tool, `flap-ros design pd`)") \
            from None


#: keys of gains files written before the delays had one name: old dotted key -> new key in that section
DEPRECATED_GAINS_KEYS = {"direct.delay_strokes": "rate_delay_strokes"}


def gains_from_mapping(data, source: str = "gains") -> ControllerGains:
    """:class:`ControllerGains` from a mapping, strictly (:func:`flap_ros.core.config.from_mapping`); a key of
    :data:`DEPRECATED_GAINS_KEYS` is read under its new name, with a DeprecationWarning naming both."""
    import copy
    import warnings

    if isinstance(data, Mapping):
        data = copy.deepcopy(dict(data))
        for old, new in DEPRECATED_GAINS_KEYS.items():
            section, key = old.split(".")
            sec = data.get(section)
            if isinstance(sec, dict) and key in sec:
                if new in sec:
                    raise ConfigError(source, old, f"give {section}.{new} only ({key} is its deprecated name)")
                warnings.warn(f"{source}: {old} is deprecated, read as {section}.{new}", DeprecationWarning,
                              stacklevel=2)
                sec[new] = sec.pop(key)
    return from_mapping(ControllerGains, data, source=source)


def load_controller_gains(path: str | Path | None = None) -> ControllerGains:
    """Strictly load a gains file (default :func:`default_gains_path`).

    Raises
    ------
    ConfigError
        Naming the file and the dotted key: unknown or missing key, wrong type, NaN, a matrix of the
        wrong shape, a singular modal W or P, an indirect section missing or superfluous.
    """
    path = Path(path) if path is not None else default_gains_path()
    data = load_yaml(path)
    if isinstance(data, Mapping) and data.get("law", "thesis_pd") != "thesis_pd":
        raise ConfigError(str(path), "law", f"{data.get('law')!r} is not the thesis PD's gains file (read any law's "
                                            f"with flap_ros.core.laws.load_gains)")
    try:
        return gains_from_mapping(data, source=str(path))
    except ConfigError as exc:
        if exc.source == "":
            raise ConfigError(str(path), exc.key, exc.message) from None
        raise


# ------------------------------------------------------------------------------------------------
# controller


@dataclasses.dataclass(frozen=True)
class NondimUnits:
    """The thesis' units: length ``c_m`` (m), velocity ``U_ref`` (m/s), time ``c_m/U_ref`` (s)."""

    length_m: float
    velocity_m_s: float

    @property
    def time_s(self) -> float:
        return self.length_m / self.velocity_m_s

    @classmethod
    def from_morphology(cls, morphology) -> "NondimUnits":
        """From :class:`flap_ros.core.params.Morphology` (``mean_chord_m``, ``reference_velocity_m_s``)."""
        return cls(float(morphology.mean_chord_m), float(morphology.reference_velocity_m_s))


class ControllerOutput(NamedTuple):
    """What :meth:`HierarchicalPD.update` returns.

    Attributes
    ----------
    command : ndarray (5,)
        Applied (limited) wing command, rad (:mod:`flap_ros.core.commands` layout).
    command_unlimited : ndarray (5,)
        The PD law before the limits, rad.
    saturation : Saturation
        Which limit clipped (amplitude left/right, mean positional, mean feathering).
    saturated : bool
        Any limit active (including ``desired_attitude_max_deg``).
    consecutive_saturated : int
        Strokes in a row with a limit active, including this one.
    chi_des_rad : float
        Desired nose-up pitch change from the indirect loop (theta_y reference = -chi_des), rad.
    roll_des_B_rad : float
        Desired roll about body x (theta_x reference), rad. Both 0 for the longitudinal layout.
    error : ndarray (n,)
        Position error e of the direct loop, nondimensional (z/c_m or x/c_m, angles rad).
    error_rate : ndarray (n,)
        Rates q', nondimensional.
    valid : bool
        False when the reading was unusable (non-finite, missing vision): the last command is held.
    reason : str
        Why it was not valid ('' otherwise).
    stroke : int or None
    """

    command: np.ndarray
    command_unlimited: np.ndarray
    saturation: Saturation
    saturated: bool
    consecutive_saturated: int
    chi_des_rad: float
    roll_des_B_rad: float
    error: np.ndarray
    error_rate: np.ndarray
    valid: bool
    reason: str
    stroke: int | None


_NO_SAT = Saturation(False, False, False, False)


def begin_update(ctrl, reading, stroke):
    """The start of every controller law's per-stroke update: ``stroke`` must increase (ValueError on a second
    update in the same stroke; it becomes ``ctrl.last_stroke``), and a reading without the vision channel holds
    the last command (returns ``ctrl._hold(...)``'s output; None when the update goes on)."""
    if stroke is not None:
        if ctrl.last_stroke is not None and not stroke > ctrl.last_stroke:
            raise ValueError(f"controller updated twice for stroke {stroke} (last {ctrl.last_stroke})")
        ctrl.last_stroke = int(stroke)
    if reading.p_WB_W_m is None or reading.v_WB_W_m_s is None:
        return ctrl._hold("the reading has no position/velocity (vision channel)", stroke)
    return None


class HierarchicalPD:
    """The controller of section 5.3 (or 5.2), SI in and out (module docstring).

    Parameters
    ----------
    gains : ControllerGains
    units : NondimUnits
        The thesis' units for the conversion (``NondimUnits.from_morphology(insect.morphology)``).
    hover_amplitude_rad : float
        Peak-to-peak positional amplitude of the (trimmed) hover kinematics, rad (for the limits).
    p_ref_W_m : array_like (3,)
        Position to hold, world frame, m.
    period_s : float, optional
        Stroke period (s): only to compare the sensor's delays with the design delays.

    State
    -----
    Last applied command, last stroke index, consecutive saturated strokes, delay notes.
    """

    def __init__(self, gains: ControllerGains, units: NondimUnits, hover_amplitude_rad: float,
                 p_ref_W_m=(0.0, 0.0, 0.0), period_s: float | None = None):
        gains.validate()
        if not (math.isfinite(hover_amplitude_rad) and hover_amplitude_rad > 0):
            raise ValueError(f"hover_amplitude_rad must be finite and > 0, got {hover_amplitude_rad!r}")
        if not (units.length_m > 0 and units.velocity_m_s > 0
                and math.isfinite(units.length_m) and math.isfinite(units.velocity_m_s)):
            raise ValueError(f"nondimensional units must be finite and > 0, got {units}")
        self.gains = gains
        self.layout = LAYOUTS[gains.layout]
        self.units = units
        self.hover_amplitude_rad = float(hover_amplitude_rad)
        self.K_position, self.K_rate = gains.matrices()
        self._indirect = gains.indirect_gains()
        self.command_limits = gains.limits.command_limits()
        self.period_s = None if period_s is None else float(period_s)
        self.set_reference(p_ref_W_m)
        self.last_command = np.zeros(N_COMMAND)
        self.last_stroke: int | None = None
        self.consecutive_saturated = 0
        self.notes: list[str] = []
        self._checked_delays = False

    @classmethod
    def from_insect(cls, gains: ControllerGains, insect, p_ref_W_m=(0.0, 0.0, 0.0)) -> "HierarchicalPD":
        """From :class:`flap_ros.core.params.InsectParams`: units of its morphology, the positional
        amplitude of its *trimmed* hover (``insect.hover()``, the kinematics the commands offset) and
        the period of its hover kinematics."""
        hover = insect.hover()
        return cls(gains, NondimUnits.from_morphology(insect.morphology), float(hover.phi_amplitude),
                   p_ref_W_m, period_s=insect.period_s)

    def set_reference(self, p_ref_W_m) -> None:
        """Set the position to hold (world frame, m)."""
        p = np.array(p_ref_W_m, float).reshape(-1)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValueError(f"p_ref_W_m must be a finite (3,) vector, got {p_ref_W_m!r}")
        self.p_ref_W_m = p

    def _check_delays(self, reading) -> None:
        self.check_sensor_delays(reading.rate_delay_s, reading.position_delay_s)

    def check_sensor_delays(self, rate_delay_s: float, position_delay_s: float) -> list[str]:
        """Compare the delays the sensor applies (s) with the ones the gains were designed for; notes a
        mismatch (:attr:`notes`, returned too). Called once: by the first update, or before it with the
        delays the sensor declares (the controller node's ``/flap/diagnostics``)."""
        self._checked_delays = True
        before = len(self.notes)
        if self.period_s is None:
            return []
        design = self.gains.direct.rate_delay_strokes * self.period_s
        for what, d in (("rate", rate_delay_s), ("position", position_delay_s)):
            if abs(d - design) > 1e-9 * self.period_s:
                self.notes.append(f"sensor {what} delay {d / self.period_s:.3g} strokes differs from the "
                                  f"{self.gains.direct.rate_delay_strokes:.3g} strokes the gains were designed for")
        ind = self.gains.indirect
        if ind is not None:
            want = INDIRECT_ATTITUDE_LATENCY_STROKES + position_delay_s / self.period_s
            if abs(ind.latency_strokes - want) > 1e-6:
                self.notes.append(
                    f"indirect gains designed for a latency of {ind.latency_strokes:.3g} strokes; the loop's is "
                    f"about {INDIRECT_ATTITUDE_LATENCY_STROKES:g} (attitude response, eq. 5.30-5.31) + "
                    f"{position_delay_s / self.period_s:.3g} (vision delay) = {want:.3g} strokes")
        return self.notes[before:]

    def steady_command(self, reading) -> np.ndarray:
        """The command of a constant reading (the PD law is static: one update of a copy; unlimited), rad."""
        import copy

        c = copy.deepcopy(self)
        c.last_stroke = None
        return c.update(reading).command_unlimited

    def _hold(self, reason: str, stroke) -> ControllerOutput:
        n = len(self.layout.states)
        nan = np.full(n, np.nan)
        return ControllerOutput(self.last_command.copy(), self.last_command.copy(), _NO_SAT, False,
                                self.consecutive_saturated, 0.0, 0.0, nan, nan, False, reason, stroke)

    def update(self, reading, stroke: int | None = None) -> ControllerOutput:
        """Command for the next stroke from a sensor reading (once per stroke).

        Parameters
        ----------
        reading : flap_ros.core.sensor.SensorReading
            Uses ``attitude_B_rad``, ``w_WB_B_rad_s``, ``heading_W_rad``, ``p_WB_W_m``, ``v_WB_W_m_s``.
        stroke : int, optional
            Index of the stroke the command is for; must increase between calls.

        Returns
        -------
        ControllerOutput
            An unusable reading (non-finite values, no vision channel) is not an exception: the last
            command is held and ``valid`` is False with the reason.

        Raises
        ------
        ValueError
            If ``stroke`` does not increase (a second update in the same stroke).
        """
        held = begin_update(self, reading, stroke)
        if held is not None:
            return held
        vals = [np.asarray(v, float) for v in (reading.attitude_B_rad, reading.w_WB_B_rad_s,
                                                 reading.p_WB_W_m, reading.v_WB_W_m_s)]
        if not (np.isfinite(np.concatenate([v.reshape(-1) for v in vals])).all()
                and math.isfinite(reading.heading_W_rad)):
            return self._hold("non-finite sensor reading", stroke)
        if not self._checked_delays:
            self._check_delays(reading)
        att, w, p, v = vals
        L, U, Tu = self.units.length_m, self.units.velocity_m_s, self.units.time_s
        # position error and velocity in the heading frame (x forward, y left, z up), nondimensional
        c, s = math.cos(reading.heading_W_rad), math.sin(reading.heading_W_rad)
        d0, d1, d2 = (p - self.p_ref_W_m).tolist()        # (Python floats: the same double arithmetic)
        v0, v1, v2 = v.tolist()
        e_H = np.array([c * d0 + s * d1, -s * d0 + c * d1, d2]) / L
        v_H = np.array([c * v0 + s * v1, -s * v0 + c * v1, v2]) / U
        w_nd = w * Tu
        chi_des = roll_des = 0.0
        sat_att = False
        if self.gains.layout == "six_dof":
            kx, tx, ky, ty = self._indirect
            chi_des = -kx * (e_H[0] + tx * v_H[0])                  # eq. 5.32: nose-up pitch change
            roll_des = -ky * (e_H[1] + ty * v_H[1])                 # eq. 5.32: reference of theta_x
            lim = self.gains.limits.desired_attitude_max_deg
            if lim is not None:
                m = math.radians(lim)
                cp, cr = min(max(chi_des, -m), m), min(max(roll_des, -m), m)
                sat_att = (cp != chi_des) or (cr != roll_des)
                chi_des, roll_des = cp, cr
            e = np.array([e_H[2], att[0] - roll_des, att[1] + chi_des, att[2]])
            qd = np.array([v_H[2], w_nd[0], w_nd[1], w_nd[2]])
        else:
            e = np.array([e_H[0], e_H[2], att[1]])
            qd = np.array([v_H[0], v_H[2], w_nd[1]])
        u_n = -(self.K_position @ e + self.K_rate @ qd)              # eq. 5.29 / 5.15
        u = np.zeros(N_COMMAND)
        u[list(self.layout.inputs)] = u_n
        if not np.isfinite(u).all():
            return self._hold("non-finite command from the PD law", stroke)
        u_applied, sat = apply_limits(u, self.hover_amplitude_rad, self.command_limits)
        saturated = sat.any or sat_att
        self.consecutive_saturated = self.consecutive_saturated + 1 if saturated else 0
        self.last_command = u_applied
        return ControllerOutput(u_applied.copy(), u, sat, saturated, self.consecutive_saturated,
                                float(chi_des), float(roll_des), e, qd, True, "", stroke)
