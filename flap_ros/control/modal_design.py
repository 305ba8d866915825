"""Modal PD design of the bioinspired controller (thesis chapter 5, sections 5.2.1 and 5.3.1).

Units are the thesis' nondimensional ones (section 5.2.1): length ``c_m``, velocity ``U_ref``, time
``c_m/U_ref``, angles in rad. The linearised cycle-averaged dynamics near hovering are (eq. 5.5, 5.23)

    q'' = D q' + W u,

``q`` the generalised positions (longitudinal, n = 3: ``(x, z, chi)``; direct 6-DoF loop, n = 4:
``(z, rho - psi/sqrt2, chi, psi/sqrt2)``), ``u`` the wing-kinematics changes (n = 3:
``(dPhi, dphi_mean, deta_mean)``; n = 4: ``(dPhi, dphi_mean, dPhi_RL, deta_mean_RL)``).

Design (eq. 5.8-5.15 and 5.24-5.29)
------------------------------------
1. Diagonalise the damping matrix, ``P D P^-1 = Lambda`` (eq. 5.8, 5.24); ``xi = P q``.
2. With ``dp = P W u`` set mode-wise, ``xi_i'' = lambda_i xi_i' + dp_i`` (5.11, 5.25) and the delayed
   PD law ``dp_i = -k_i [xi_i(t - T) + tau_i xi_i'(t - T)]`` (5.13, 5.27) give the SISO loops 5.14 /
   5.28: eq. 4.4 with ``c = -lambda_i``. In stroke units (``T+ = U_ref/(f c_m)`` time units per stroke):
   ``c+ = -lambda_i T+``, ``dt+ = N`` strokes (default 1), ``kp+ = k_i T+^2``, ``lam+ = tau_i / T+``.
3. ``k_i, tau_i`` minimise each loop's closed-loop time constant (section 4.3, reused from
   :mod:`flap_ros.control.delayed_pd`); the optimum has a triple pole.
4. The explicit controller (5.15 / 5.29) is ``u = -W^-1 P^-1 K [P q + T_ P q']``, i.e.
   ``u = -(K_position q + K_rate q')`` with ``K_position = W^-1 P^-1 K P`` and
   ``K_rate = W^-1 P^-1 K T_ P`` (``K = diag k``, ``T_ = diag tau``). Eq. 5.29 as printed omits the
   ``P`` in front of the rate vector; 5.15 and the derivation (``xi' = P q'``) require it, and it is
   kept here. In 5.29 the positions are deviations from the references: ``z - z_ref``,
   ``rho - psi/sqrt2 - rho_y``, ``chi - pi/4 - chi_x``, ``psi/sqrt2``.

Indirect loop (eq. 5.30-5.32)
-----------------------------
Forward and lateral positions are steered through the desired pitch and roll: ``a_x = dFx/dvx v_x +
dFx/dchi chi(t - 2T)`` with ``chi_x = -k_x (x + tau_x x')``, which is eq. 4.4 with ``c = -dFx/dvx``,
a delay (latency) of 2 strokes by default and ``kp = dFx/dchi k_x``; likewise for ``y`` with roll.

Pure numerics (numpy, scipy); no ROS import.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np

from flap_ros.control import delayed_pd as dpd
from flap_ros.core.config import ConfigError, from_mapping, load_yaml

__all__ = [
    "stroke_time", "diagonalise", "ModeDesign", "IndirectAxisDesign", "ModalDesign", "design_mode",
    "design_indirect_axis", "modal_design", "IndirectAxisInputs", "IndirectInputs", "ModalInputs",
    "load_modal_inputs", "LAYOUTS",
]

#: names of positions / inputs and the controller equation for the thesis' two layouts
LAYOUTS = {
    3: {"equation": "5.15 (longitudinal)", "state": ["x", "z", "chi"],
        "inputs": ["dPhi", "dphi_mean", "deta_mean"]},
    4: {"equation": "5.29 (direct 6-DoF loop)", "state": ["z", "rho - psi/sqrt2", "chi", "psi/sqrt2"],
        "inputs": ["dPhi", "dphi_mean", "dPhi_RL", "deta_mean_RL"]},
}


def stroke_time(frequency_hz: float, chord_m: float, u_ref_m_s: float) -> float:
    """One stroke period in units of ``c_m/U_ref``: ``T+ = U_ref / (f c_m)``.

    Parameters
    ----------
    frequency_hz : float
        Flapping frequency ``f`` (Hz), > 0.
    chord_m : float
        Mean chord ``c_m`` (m), > 0.
    u_ref_m_s : float
        Reference velocity ``U_ref`` (m/s), > 0.
    """
    vals = {"frequency": frequency_hz, "chord": chord_m, "U_ref": u_ref_m_s}
    for name, v in vals.items():
        v = dpd.finite(name, v)
        if v <= 0:
            raise ValueError(f"{name} must be > 0, got {v!r}")
    return float(u_ref_m_s) / (float(frequency_hz) * float(chord_m))


def _matrix(name: str, M, n: int | None = None) -> np.ndarray:
    try:
        A = np.array(M, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric matrix (nested lists of equal length): {exc}") from None
    if A.ndim != 2 or A.shape[0] != A.shape[1] or A.shape[0] == 0:
        raise ValueError(f"{name} must be a non-empty square matrix, got shape {A.shape}")
    if n is not None and A.shape[0] != n:
        raise ValueError(f"{name} must be {n}x{n} like D, got shape {A.shape}")
    if not np.all(np.isfinite(A)):
        raise ValueError(f"{name} contains non-finite entries")
    return A


def _check_nonsingular(name: str, A: np.ndarray, role: str) -> None:
    sv = np.linalg.svd(A, compute_uv=False)
    if sv[-1] <= 1e-12 * sv[0] or sv[0] == 0:
        raise ValueError(f"{name} is singular (smallest/largest singular value {sv[-1]:.3g}/{sv[0]:.3g}): "
                         f"{role}")


def diagonalise(D) -> tuple[np.ndarray, np.ndarray]:
    """Eigen-decomposition ``P D P^-1 = Lambda`` of the damping matrix (eq. 5.8, 5.24).

    Parameters
    ----------
    D : array_like, shape (n, n)
        Passive damping matrix (1/time, time in ``c_m/U_ref``).

    Returns
    -------
    eigenvalues : numpy.ndarray, shape (n,)
        Real eigenvalues ``lambda_i``, sorted descending (least damped mode first).
    P : numpy.ndarray, shape (n, n)
        Rows are left eigenvectors, each scaled to unit Euclidean norm with its largest-magnitude entry
        positive (the row scale of ``P`` is free: it rescales ``xi_i`` only and leaves ``k_i, tau_i``
        unchanged).

    Raises
    ------
    ValueError
        Non-square or non-finite ``D``; singular ``D``; complex eigenvalues (an oscillatory passive
        mode, for which the real SISO design of eq. 5.14 does not apply); a non-diagonalisable
        (defective) ``D``.
    """
    D = _matrix("D", D)
    _check_nonsingular("D", D, "a mode without passive damping; the modal design requires "
                               "an invertible damping matrix")
    lam, V = np.linalg.eig(D)
    scale = float(np.max(np.abs(lam)))
    if np.any(np.abs(lam.imag) > 1e-9 * scale):
        raise ValueError(f"D has complex eigenvalues {np.round(lam, 12).tolist()}: the modal SISO design "
                         "(eq. 5.14) needs real eigenvalues")
    lam = lam.real
    V = V.real
    order = np.argsort(-lam, kind="stable")
    lam, V = lam[order], V[:, order]
    if np.linalg.cond(V) > 1e10:
        raise ValueError("D is not diagonalisable (defective: repeated eigenvalue without a full set of "
                         "eigenvectors)")
    P = np.linalg.inv(V)
    for i in range(P.shape[0]):
        row = P[i] / np.linalg.norm(P[i])
        j = int(np.argmax(np.abs(row)))
        P[i] = row if row[j] > 0 else -row
    return lam, P


@dataclass(frozen=True)
class ModeDesign:
    """PD gains of one decoupled mode (eq. 5.14 / 5.28).

    Attributes
    ----------
    index : int
    eigenvalue : float
        ``lambda_i`` (1/time, time unit ``c_m/U_ref``).
    k : float
        Proportional gain ``k_i`` (1/time^2).
    tau : float
        Controller time constant ``tau_i`` (time).
    poles : numpy.ndarray of complex, shape (4,)
        Pade closed-loop poles (1/time), dominant (triple) first.
    t_cl : float
        Closed-loop time constant (time).
    c_plus, kp_plus, lam_plus, t_cl_strokes, rate_delay_strokes : float
        The same loop in stroke units (chapter 4).
    """

    index: int
    eigenvalue: float
    k: float
    tau: float
    poles: np.ndarray
    t_cl: float
    c_plus: float
    kp_plus: float
    lam_plus: float
    t_cl_strokes: float
    rate_delay_strokes: float

    def to_dict(self) -> dict:
        return {"lambda": self.eigenvalue, "k": self.k, "tau": self.tau, "poles": dpd.pole_pairs(self.poles),
                "t_cl": self.t_cl}


def design_mode(eigenvalue: float, t_stroke: float, rate_delay_strokes: float = 1.0, index: int = 0,
                method: str = "triple_pole", criterion: str = "closed_loop") -> ModeDesign:
    """Optimal gains of ``xi'' = lambda xi' - k [xi(t - N T) + tau xi'(t - N T)]``.

    ``criterion="closed_loop"`` (default, what chapter 5 uses): the closed-loop-time optimum
    (triple real pole). ``criterion="restoring"``: the restoring-time optimum on the family of three
    poles with equal real parts (section 4.5.3), which chapter 4 finds insects use and which restores
    about 1.3 times faster here (the exact delay equation, not only the Pade model).

    Parameters
    ----------
    eigenvalue : float
        ``lambda_i`` (1/time, time unit ``c_m/U_ref``).
    t_stroke : float
        Stroke period in time units (``T+`` of :func:`stroke_time`).
    rate_delay_strokes : float
        Feedback delay ``N`` in strokes (> 0).
    method : {"triple_pole", "numeric"}
        Passed to :func:`flap_ros.control.delayed_pd.closed_loop_optimum`.
    """
    lam = dpd.finite("eigenvalue", eigenvalue)
    T = dpd.finite("t_stroke", t_stroke)
    if T <= 0:
        raise ValueError("t_stroke must be > 0")
    N = dpd.positive_delay("rate_delay_strokes", rate_delay_strokes)
    c_plus = -lam * T
    if criterion == "restoring":
        opt = dpd.restoring_optimum_constrained(c_plus, N)
    elif criterion == "closed_loop":
        opt = dpd.closed_loop_optimum(c_plus, N, method=method)
    else:
        raise ValueError(f"criterion must be 'closed_loop' or 'restoring', got {criterion!r}")
    if not opt.stable:
        raise ValueError(f"mode {index} (lambda={lam!r}): no stabilising PD gains found")
    return ModeDesign(index=index, eigenvalue=lam, k=opt.kp / T ** 2, tau=opt.lam * T, poles=opt.poles / T,
                      t_cl=opt.t_cl * T, c_plus=c_plus, kp_plus=opt.kp, lam_plus=opt.lam,
                      t_cl_strokes=opt.t_cl, rate_delay_strokes=N)


@dataclass(frozen=True)
class IndirectAxisDesign:
    """Indirect position loop through an attitude (eq. 5.30-5.32).

    Attributes
    ----------
    axis : str
        ``"x"`` (through pitch ``chi_x``) or ``"y"`` (through roll ``rho_y``).
    damping, effect : float
        ``dF/dv`` (1/time) and ``dF/d(angle)`` (acceleration per rad).
    k : float
        ``k_x`` or ``k_y`` (rad per unit length); its sign follows ``effect``.
    tau : float
        ``tau_x`` or ``tau_y`` (time).
    poles : numpy.ndarray of complex, shape (4,)
        1/time.
    t_cl : float
        Time.
    latency_strokes : float
    """

    axis: str
    damping: float
    effect: float
    k: float
    tau: float
    poles: np.ndarray
    t_cl: float
    latency_strokes: float

    def to_dict(self) -> dict:
        return {"k": self.k, "tau": self.tau, "poles": dpd.pole_pairs(self.poles), "t_cl": self.t_cl,
                "damping": self.damping, "effect": self.effect, "latency_strokes": self.latency_strokes}


def design_indirect_axis(axis: str, damping: float, effect: float, t_stroke: float,
                         latency_strokes: float = 2.0, method: str = "triple_pole",
                         criterion: str = "closed_loop") -> IndirectAxisDesign:
    """Gains of eq. 5.32 for one axis: ``x'' = d x' - e k [x(t - L) + tau x'(t - L)]``, ``L = 2 T``.

    The loop is eq. 4.4 with ``c = -d`` and proportional gain ``e k``; the closed-loop-time optimum
    fixes ``e k`` and ``tau``, so ``k = (e k)_opt / e``.
    """
    d = dpd.finite(f"indirect.{axis}.damping", damping)
    e = dpd.finite(f"indirect.{axis}.effect", effect)
    if e == 0:
        raise ValueError(f"indirect.{axis}.effect is zero: the attitude has no effect on this axis")
    m = design_mode(d, t_stroke, latency_strokes, method=method, criterion=criterion)
    return IndirectAxisDesign(axis=axis, damping=d, effect=e, k=m.k / e, tau=m.tau, poles=m.poles,
                              t_cl=m.t_cl, latency_strokes=m.rate_delay_strokes)


@dataclass(frozen=True)
class ModalDesign:
    """Result of :func:`modal_design`.

    Attributes
    ----------
    D : numpy.ndarray, shape (n, n)
    W : numpy.ndarray, shape (n, n) or None
    eigenvalues : numpy.ndarray, shape (n,)
    P : numpy.ndarray, shape (n, n)
        ``P D P^-1 = diag(eigenvalues)``.
    modes : tuple of ModeDesign
    t_stroke : float
        Stroke period in ``c_m/U_ref``.
    rate_delay_strokes : float
    K_position, K_rate : numpy.ndarray, shape (n, n) or None
        ``u = -(K_position q + K_rate q')`` (eq. 5.15 / 5.29); None without ``W``.
    indirect : dict axis -> IndirectAxisDesign
    """

    D: np.ndarray
    W: np.ndarray | None
    eigenvalues: np.ndarray
    P: np.ndarray
    modes: tuple
    t_stroke: float
    rate_delay_strokes: float
    K_position: np.ndarray | None
    K_rate: np.ndarray | None
    indirect: Mapping[str, IndirectAxisDesign]

    def control(self, q, q_dot) -> np.ndarray:
        """Wing-kinematics change ``u = -(K_position q + K_rate q')`` for (delayed) positions and rates.

        Parameters
        ----------
        q, q_dot : array_like, shape (n,)
            Deviations of the positions from their references and the rates (nondimensional).
        """
        if self.K_position is None:
            raise ValueError("no effect matrix W given: the explicit controller is not available")
        return -(self.K_position @ np.asarray(q, float) + self.K_rate @ np.asarray(q_dot, float))

    def to_dict(self) -> dict:
        n = self.D.shape[0]
        layout = LAYOUTS.get(n, {"equation": "generic modal PD", "state": [f"q{i}" for i in range(n)],
                                 "inputs": [f"u{i}" for i in range(n)]})
        out = {
            "units": "time c_m/U_ref, length c_m, angles rad",
            "t_stroke": self.t_stroke,
            "rate_delay_strokes": self.rate_delay_strokes,
            "eigenvalues": self.eigenvalues.tolist(),
            "P": self.P.tolist(),
            "modes": [m.to_dict() for m in self.modes],
            "controller": None,
        }
        if self.K_position is not None:
            out["controller"] = {"equation": layout["equation"], "state": layout["state"],
                                 "inputs": layout["inputs"],
                                 "law": "u = -(K_position q + K_rate q_dot), q and q_dot delayed by the "
                                        "feedback delay",
                                 "K_position": self.K_position.tolist(), "K_rate": self.K_rate.tolist()}
        if self.indirect:
            out["indirect"] = {k: v.to_dict() for k, v in self.indirect.items()}
        return out


def modal_design(D, W=None, *, frequency_hz: float, chord_m: float, u_ref_m_s: float,
                 rate_delay_strokes: float = 1.0, indirect: Mapping[str, tuple[float, float]] | None = None,
                 indirect_latency_strokes: float = 2.0, method: str = "triple_pole",
                 criterion: str = "closed_loop") -> ModalDesign:
    """Chapter-5 modal PD design (see the module docstring for the equations).

    Parameters
    ----------
    D : array_like, shape (n, n)
        Passive damping matrix (1/time; time ``c_m/U_ref``).
    W : array_like, shape (n, n), optional
        Effect matrix (acceleration per rad of wing kinematics); needed for the explicit controller.
    frequency_hz, chord_m, u_ref_m_s : float
        ``f`` (Hz), ``c_m`` (m), ``U_ref`` (m/s): one stroke is ``T+ = U_ref/(f c_m)`` time units.
    rate_delay_strokes : float
        Feedback delay of the direct loop in strokes (default 1, eq. 5.13).
    indirect : mapping {"x": (dFx/dvx, dFx/dchi), "y": (dFy/dvy, dFy/drho)}, optional
        Derivatives of eq. 5.30-5.31 for the indirect loop.
    indirect_latency_strokes : float
        Latency of the indirect loop (default 2 strokes).
    method : {"triple_pole", "numeric"}
    criterion : {"closed_loop", "restoring"}
        Per-mode optimum (see :func:`design_mode`).

    Raises
    ------
    ValueError
        Bad matrices (see :func:`diagonalise`), a singular ``W``, non-positive physical scales.
    """
    D = _matrix("D", D)
    n = D.shape[0]
    Wm = None
    if W is not None:
        Wm = _matrix("W", W, n)
        _check_nonsingular("W", Wm, "the wing kinematics cannot produce every modal input (W^-1 needed)")
    T = stroke_time(frequency_hz, chord_m, u_ref_m_s)
    lam, P = diagonalise(D)
    modes = tuple(design_mode(l, T, rate_delay_strokes, i, method, criterion) for i, l in enumerate(lam))
    Kp = Kd = None
    if Wm is not None:
        K = np.diag([m.k for m in modes])
        Tau = np.diag([m.tau for m in modes])
        WiPi = np.linalg.solve(Wm, np.linalg.inv(P))
        Kp = WiPi @ K @ P
        Kd = WiPi @ K @ Tau @ P
    ind = {}
    for axis, pair in (indirect or {}).items():
        if axis not in ("x", "y"):
            raise ValueError(f"indirect axis must be 'x' or 'y', got {axis!r}")
        dmp, eff = pair
        ind[axis] = design_indirect_axis(axis, dmp, eff, T, indirect_latency_strokes, method, criterion)
    return ModalDesign(D=D, W=Wm, eigenvalues=lam, P=P, modes=modes, t_stroke=T,
                       rate_delay_strokes=float(rate_delay_strokes), K_position=Kp, K_rate=Kd, indirect=ind)


# --------------------------------------------------------------------------------------------------
# input files
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class IndirectAxisInputs:
    """``dF/dv`` (damping) and ``dF/d(angle)`` (effect) of one indirect axis (eq. 5.30-5.31)."""

    damping: float
    effect: float


@dataclass(frozen=True)
class IndirectInputs:
    x: IndirectAxisInputs | None = None
    y: IndirectAxisInputs | None = None


@dataclass(frozen=True)
class ModalInputs:
    """Contents of a modal-design input file (YAML or JSON): ``D``, ``W`` as nested lists."""

    D: tuple[tuple[float, ...], ...] | None = None
    W: tuple[tuple[float, ...], ...] | None = None
    indirect: IndirectInputs | None = None
    scale: float = 1.0
    note: str = ""

    def validate(self):
        for name in ("D", "W"):
            M = getattr(self, name)
            if M is None:
                continue
            if not M or any(len(r) != len(M) for r in M):
                raise ConfigError("", name, f"must be a square matrix (nested lists), got row lengths "
                                            f"{[len(r) for r in M]}")
        if not math.isfinite(self.scale) or self.scale == 0:
            raise ValueError("scale must be finite and non-zero")

    def matrix(self, name: str) -> np.ndarray | None:
        M = getattr(self, name)
        return None if M is None else np.array(M, float) * self.scale


def _load_one(path: str | Path) -> ModalInputs:
    data = load_yaml(path)  # YAML is a superset of JSON
    try:
        return from_mapping(ModalInputs, data, source=str(path))
    except ConfigError as exc:
        if exc.source == "":
            raise ConfigError(str(path), exc.key, exc.message) from None
        raise


def load_modal_inputs(damping_path: str | Path, effect_path: str | Path | None = None):
    """Read ``D`` (and ``W``, optional ``indirect``) from one or two YAML/JSON files.

    A file holds a mapping with ``D`` and/or ``W`` as nested lists; ``scale`` (default 1) multiplies
    both, so ``D: [[-4.47, ...]]`` with ``scale: 1.0e-4`` reproduces eq. 5.7 as printed. ``indirect``
    may hold ``x: {damping: dFx/dvx, effect: dFx/dchi}`` and ``y: {damping: dFy/dvy, effect: dFy/drho}``.

    Returns
    -------
    D : numpy.ndarray, shape (n, n)
    W : numpy.ndarray or None
    indirect : dict axis -> (damping, effect)
    """
    first = _load_one(damping_path)
    second = _load_one(effect_path) if effect_path is not None else None
    D = first.matrix("D")
    if D is None:
        raise ConfigError(str(damping_path), "D", "missing required key (the damping matrix)")
    if second is not None and second.D is not None:
        raise ConfigError(str(effect_path), "D", "the effect-matrix file must not contain D")
    W = first.matrix("W")
    if second is not None:
        if second.W is None:
            raise ConfigError(str(effect_path), "W", "missing required key (the effect matrix)")
        if W is not None:
            raise ConfigError(str(effect_path), "W", f"W is given in both {damping_path} and {effect_path}")
        W = second.matrix("W")
    indirect = {}
    for src in (first, second):
        if src is not None and src.indirect is not None:
            for axis in ("x", "y"):
                v = getattr(src.indirect, axis)
                if v is not None:
                    indirect[axis] = (v.damping, v.effect)
    return D, W, indirect
