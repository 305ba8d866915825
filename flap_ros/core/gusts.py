r"""Perturbation models: wind fields, velocity and angular-velocity kicks, external wrench pulses.

docs/model.md "Perturbations"; thesis Fig. 5.8-5.11 (velocity kicks of 0.03 m/s and angular-velocity kicks
of 5 rad/s, and ten times those) and chapter 4 (a magnetic roll-torque pulse of about 5 ms).

Wind fields
-----------
A wind field is a callable ``wind_W(t_s, p_W_m) -> (3,)``: the air velocity (m/s) in the world frame W
(x forward, y left, z up) at sim time ``t_s`` (s) and position ``p_W_m`` (m). The contract (finite,
shape (3,), float) is checked once at start by :func:`check_wind` (or :func:`wind_contract_reason`,
which returns the reason instead of raising). The air velocity enters the aerodynamics (the CDAM sees
the body and wing velocities relative to the air).

- :class:`SteadyWind`: constant.
- :class:`StepWind`: constant from ``t_start_s`` (until ``t_end_s`` if given), zero before.
- :class:`OneMinusCosineGust`: the discrete "1-cos" gust in its full-wave form (as in the
  certification gust of CS/FAR-25, with the gust gradient H = duration/2), in time at the insect::

      v(t) = (A/2) (1 - cos(2 pi (t - t0) / tau)) d_hat     for t0 <= t <= t0 + tau, 0 otherwise

  peak A at ``t0 + tau/2``, integral ``A tau / 2`` (m), continuous with a continuous first derivative.
  Uniform in space: the insect (~2 cm) is small compared with any gust it can feel for a stroke.
- :class:`DrydenTurbulence`: seeded Dryden turbulence, MIL-F-8785C forms (also in MIL-HDBK-1797),
  along the mean-wind axes (longitudinal u along the horizontal mean wind, or world x when it is
  zero; lateral v = z x u; vertical w = world z). With Taylor's frozen-turbulence hypothesis and
  convection (air) speed V, ``T_i = L_i / V``::

      H_u(s) = sigma_u sqrt(2 T_u) / (1 + T_u s)                       (first order)
      H_v(s) = sigma_v sqrt(T_v) (1 + sqrt3 T_v s) / (1 + T_v s)^2       (same for w)

  driven by unit-intensity white noise, so the output variance is exactly ``sigma_i^2`` (the PSD
  shapes are those of
  MIL-F-8785C: ``Phi_u ~ 1/(1 + (L Omega)^2)``, ``Phi_v ~ (1 + 3 (L Omega)^2)/(1 + (L Omega)^2)^2``), and
  the autocorrelations are ``R_u(tau) = sigma_u^2 exp(-tau/T_u)`` and
  ``R_v(tau) = sigma_v^2 (1 - tau/(2 T_v)) exp(-tau/T_v)``. The filters are discretised *exactly* for
  white-noise input (``x_{k+1} = Phi x_k + w_k``, ``Phi = exp(A dt)``, ``Cov w = P - Phi P Phi^T`` with
  ``P`` the stationary covariance; stationary initial state), on a fixed step ``dt_s`` from
  ``t_start_s``, with seeded white noise (one independent stream per axis). Samples are generated in
  order on demand and stored, so the field is a deterministic function of (seed, parameters, t) no
  matter how it is queried; between samples it is interpolated linearly. It is a point model (``p``
  is not used): the insect is small compared with the scale lengths.

  Scale lengths and intensities. MIL-F-8785C's low-altitude model (:func:`mil_f_8785c_low_altitude`)
  holds for 10 ft <= h <= 1000 ft and gives ``L_w = h``, ``L_u = L_v = h / (0.177 + 0.000823 h)^1.2``
  (ft), ``sigma_w = 0.1 W20``, ``sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4``: at h = 3 m
  that is ``L_u = 23 m``, far beyond what a bumblebee near flowers meets and, at the convection speeds
  of 0.1-1 m/s where a bee hovers, correlation times of tens of seconds. The defaults here are
  therefore our choice for an insect in a light breeze, not a standard: ``L = 0.1 m`` on all axes
  (a few body lengths: eddies shed by leaves and flowers), ``sigma = 0.1 m/s`` on all axes (20 %
  turbulence intensity at a 0.5 m/s mean wind), ``V = |mean wind| = 0.5 m/s``, so ``T = 0.2 s``
  (about 28 strokes of the bumblebee: slower than the ~10-stroke attitude recovery, faster than the
  ~100-stroke position loop). ``dt_s = 1 ms`` (200 samples per correlation time).

Kicks and pulses
----------------
- :class:`VelocityKick`: an instantaneous change of the body's centre-of-mass velocity at ``t_s``,
  ``delta_v_m_s`` in the world frame (default; the thesis' forward / lateral / vertical kicks of
  Fig. 5.8, 5.10) or in the body frame.
- :class:`AngularVelocityKick`: an instantaneous change of ``w_WB_B`` (body frame, rad/s) at ``t_s``
  (the thesis' kicks "along b_x, b_y, b_z" of Fig. 5.9, 5.11).
- :class:`WrenchPulse`: a rectangular external force (N) and torque (N m) in the body frame, about the
  centre of mass, over ``[t_start_s, t_start_s + duration_s)`` (e.g. the ~5 ms magnetic roll pulse of
  chapter 4, section 4.5.1).

:func:`apply_kick` applies kicks to ``(v_B, w_WB_B)`` (the state layout of
:mod:`flap_ros.core.dynamics`: velocity of the centre of mass and angular velocity, both body frame).

Validation
----------
:func:`validate_perturbation` returns a reason string (or None): non-finite values, wrong shapes,
negative times, non-positive durations, a zero direction and magnitudes beyond
:class:`PerturbationLimits` are rejected, never raised. :func:`make_perturbation` builds one from a
kind name and fields (e.g. from a ROS message) the same way. :class:`PerturbationTimeline` keeps the
accepted ones (and the rejected ones with their reasons) and answers the physics' questions: the wind
at (t, p), the kicks due in a step, the external wrench at t, the discontinuities in a step.

Pure numpy; no ROS import.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable, Literal, Sequence

import numpy as np

__all__ = [
    "PerturbationLimits", "SteadyWind", "StepWind", "OneMinusCosineGust", "DrydenTurbulence",
    "VelocityKick", "AngularVelocityKick", "WrenchPulse", "KINDS", "validate_perturbation",
    "make_perturbation", "PerturbationTimeline", "apply_kick", "check_wind", "wind_contract_reason",
    "mil_f_8785c_low_altitude", "dryden_autocorrelation", "DRYDEN_DEFAULTS", "still_air",
]

FT = 0.3048

#: our insect defaults (module docstring): scale length (m), intensity (m/s), step (s), mean wind (m/s)
DRYDEN_DEFAULTS = {"length_m": (0.1, 0.1, 0.1), "sigma_m_s": (0.1, 0.1, 0.1), "dt_s": 1e-3,
                   "mean_wind_W_m_s": (0.5, 0.0, 0.0)}


def still_air(t_s: float, p_W_m) -> np.ndarray:
    """The zero wind field."""
    return np.zeros(3)


# ------------------------------------------------------------------------------------------------
# limits and checks


@dataclasses.dataclass(frozen=True)
class PerturbationLimits:
    """Largest accepted magnitudes (beyond them a perturbation is rejected as out of range).

    Defaults are generous for a bumblebee (weight ~4e-3 N, body inertia ~1e-9 kg m^2) and far above the
    thesis' cases (0.3 m/s, 50 rad/s): they catch unit slips (mm/s for m/s, deg/s for rad/s) and
    garbage, not science.

    Attributes
    ----------
    max_wind_m_s : float
        |air velocity| of any wind component (steady, step, gust amplitude, turbulence mean and sigma).
    max_velocity_kick_m_s : float
    max_angular_kick_rad_s : float
    max_force_N, max_torque_N_m : float
        |force|, |torque| of a wrench pulse.
    max_duration_s : float
        Longest pulse or gust.
    max_time_s : float
        Latest start time accepted.
    """

    max_wind_m_s: float = 10.0
    max_velocity_kick_m_s: float = 5.0
    max_angular_kick_rad_s: float = 500.0
    max_force_N: float = 0.05
    max_torque_N_m: float = 1e-4
    max_duration_s: float = 600.0
    max_time_s: float = 1.0e6


def _vec(name: str, v) -> tuple[np.ndarray | None, str | None]:
    try:
        a = np.asarray(v, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        return None, f"{name} must be 3 numbers, got {v!r}"
    if a.shape != (3,):
        return None, f"{name} must have 3 components, got {a.size}"
    if not np.all(np.isfinite(a)):
        return None, f"{name} must be finite, got {a.tolist()}"
    return a, None


def _num(name: str, v, *, minimum: float | None = None, positive: bool = False,
         maximum: float | None = None) -> str | None:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
        return f"{name} must be a number, got {v!r}"
    v = float(v)
    if not math.isfinite(v):
        return f"{name} must be finite, got {v!r}"
    if positive and not v > 0:
        return f"{name} must be > 0, got {v!r}"
    if minimum is not None and v < minimum:
        return f"{name} must be >= {minimum}, got {v!r}"
    if maximum is not None and v > maximum:
        return f"{name} = {v!r} is out of range (> {maximum})"
    return None


def _mag(name: str, a: np.ndarray, limit: float, unit: str) -> str | None:
    m = float(np.linalg.norm(a))
    if m > limit:
        return f"|{name}| = {m:.6g} {unit} is out of range (limit {limit:g} {unit})"
    return None


# ------------------------------------------------------------------------------------------------
# wind fields


@dataclasses.dataclass(frozen=True)
class SteadyWind:
    """Constant air velocity ``velocity_W_m_s`` (world frame, m/s)."""

    #: the same air velocity everywhere: the compiled integrator may sample it per RK4 stage
    spatially_uniform = True

    velocity_W_m_s: tuple[float, float, float]
    kind = "steady_wind"

    def __call__(self, t_s: float, p_W_m=None) -> np.ndarray:
        return np.array(self.velocity_W_m_s, float)

    def check(self, limits: PerturbationLimits) -> str | None:
        a, r = _vec("velocity_W_m_s", self.velocity_W_m_s)
        return r or _mag("velocity_W_m_s", a, limits.max_wind_m_s, "m/s")

    def breakpoints(self) -> list[float]:
        return []

    def varies(self, t0_s: float, t1_s: float) -> bool:
        """Whether the value may differ anywhere in ``[t0_s, t1_s]`` other than at :meth:`breakpoints`: never."""
        return False


@dataclasses.dataclass(frozen=True)
class StepWind:
    """``velocity_W_m_s`` (m/s, world) for ``t_start_s <= t < t_end_s`` (forever if None), else 0."""

    #: the same air velocity everywhere: the compiled integrator may sample it per RK4 stage
    spatially_uniform = True

    velocity_W_m_s: tuple[float, float, float]
    t_start_s: float
    t_end_s: float | None = None
    kind = "step_wind"

    def __call__(self, t_s: float, p_W_m=None) -> np.ndarray:
        t = float(t_s)
        if t >= self.t_start_s and (self.t_end_s is None or t < self.t_end_s):
            return np.array(self.velocity_W_m_s, float)
        return np.zeros(3)

    def check(self, limits: PerturbationLimits) -> str | None:
        a, r = _vec("velocity_W_m_s", self.velocity_W_m_s)
        r = r or _mag("velocity_W_m_s", a, limits.max_wind_m_s, "m/s")
        r = r or _num("t_start_s", self.t_start_s, minimum=0.0, maximum=limits.max_time_s)
        if r is None and self.t_end_s is not None:
            r = _num("t_end_s", self.t_end_s, maximum=limits.max_time_s)
            if r is None and not self.t_end_s > self.t_start_s:
                r = f"t_end_s ({self.t_end_s}) must be after t_start_s ({self.t_start_s})"
        return r

    def breakpoints(self) -> list[float]:
        return [float(self.t_start_s)] + ([] if self.t_end_s is None else [float(self.t_end_s)])

    def varies(self, t0_s: float, t1_s: float) -> bool:
        """Whether the value may differ anywhere in ``[t0_s, t1_s]`` other than at :meth:`breakpoints`: never."""
        return False


@dataclasses.dataclass(frozen=True)
class OneMinusCosineGust:
    """Full-wave 1-cos gust (module docstring): amplitude (m/s), unit direction (world), start, duration (s)."""

    #: the same air velocity everywhere: the compiled integrator may sample it per RK4 stage
    spatially_uniform = True

    amplitude_m_s: float
    direction_W: tuple[float, float, float]
    t_start_s: float
    duration_s: float
    kind = "gust_1cos"

    def __call__(self, t_s: float, p_W_m=None) -> np.ndarray:
        x = (float(t_s) - self.t_start_s) / self.duration_s
        if not 0.0 <= x <= 1.0:
            return np.zeros(3)
        d = np.asarray(self.direction_W, float)
        d = d / np.linalg.norm(d)
        return 0.5 * self.amplitude_m_s * (1.0 - math.cos(2.0 * math.pi * x)) * d

    @property
    def peak_time_s(self) -> float:
        return self.t_start_s + 0.5 * self.duration_s

    def check(self, limits: PerturbationLimits) -> str | None:
        r = _num("amplitude_m_s", self.amplitude_m_s, minimum=0.0, maximum=limits.max_wind_m_s)
        if r:
            return r
        d, r = _vec("direction_W", self.direction_W)
        if r:
            return r
        if not np.linalg.norm(d) > 1e-12:
            return "direction_W must be a non-zero vector"
        return (_num("t_start_s", self.t_start_s, minimum=0.0, maximum=limits.max_time_s)
                or _num("duration_s", self.duration_s, positive=True, maximum=limits.max_duration_s))

    def breakpoints(self) -> list[float]:
        return [float(self.t_start_s), float(self.t_start_s + self.duration_s)]

    def varies(self, t0_s: float, t1_s: float) -> bool:
        """Whether the value may differ anywhere in ``[t0_s, t1_s]`` other than at :meth:`breakpoints`: where that
        overlaps the gust (zero before and after it)."""
        return t1_s >= self.t_start_s and t0_s <= self.t_start_s + self.duration_s


def dryden_autocorrelation(axis: str, tau_s, sigma_m_s: float, length_m: float, airspeed_m_s: float):
    """Analytic autocorrelation of the Dryden forms (MIL-F-8785C), (m/s)^2.

    ``axis = 'u'``: ``sigma^2 exp(-V tau / L)``; ``'v'`` or ``'w'``: ``sigma^2 (1 - V tau/(2L)) exp(-V tau/L)``.
    """
    x = np.abs(np.asarray(tau_s, float)) * airspeed_m_s / length_m
    if axis == "u":
        return sigma_m_s ** 2 * np.exp(-x)
    if axis in ("v", "w"):
        return sigma_m_s ** 2 * (1.0 - 0.5 * x) * np.exp(-x)
    raise ValueError(f"axis must be 'u', 'v' or 'w', got {axis!r}")


def mil_f_8785c_low_altitude(h_m: float, w20_m_s: float) -> dict:
    """MIL-F-8785C low-altitude Dryden scale lengths and intensities.

    Parameters
    ----------
    h_m : float
        Altitude, m; the model holds for 10 ft (3.05 m) <= h <= 1000 ft (304.8 m).
    w20_m_s : float
        Wind speed at 20 ft, m/s.

    Returns
    -------
    dict
        ``length_m`` (L_u, L_v, L_w), m, and ``sigma_m_s`` (sigma_u, sigma_v, sigma_w), m/s.
    """
    h = float(h_m) / FT
    if not 10.0 - 1e-9 <= h <= 1000.0 + 1e-9:
        raise ValueError(f"MIL-F-8785C low-altitude model holds for 10-1000 ft, got h = {h:.3g} ft")
    base = 0.177 + 0.000823 * h
    Lw = h
    Luv = h / base ** 1.2
    sw = 0.1 * float(w20_m_s)
    suv = sw / base ** 0.4
    return {"length_m": (Luv * FT, Luv * FT, Lw * FT), "sigma_m_s": (suv, suv, sw)}


def _sqrt_psd(Q: np.ndarray) -> np.ndarray:
    """Lower-triangular L with L L^T = Q for a symmetric positive semi-definite 2x2 Q."""
    try:
        return np.linalg.cholesky(Q)
    except np.linalg.LinAlgError:
        lam, V = np.linalg.eigh(Q)
        M = V @ np.diag(np.sqrt(np.clip(lam, 0.0, None)))
        # a QR of M^T gives a triangular factor with the same product
        r = np.linalg.qr(M.T, mode="r")
        return r.T


class DrydenTurbulence:
    """Seeded Dryden turbulence plus its mean wind (module docstring).

    Parameters
    ----------
    sigma_m_s : (3,) float
        Intensities (sigma_u, sigma_v, sigma_w), m/s, >= 0.
    length_m : (3,) float
        Scale lengths (L_u, L_v, L_w), m, > 0.
    mean_wind_W_m_s : (3,) float
        Mean wind, world frame, m/s; its horizontal direction is the longitudinal axis u.
    airspeed_m_s : float, optional
        Convection speed V (m/s) of the frozen turbulence; default ``|mean_wind_W_m_s|`` (must then be
        > 0: a hovering insect in still air needs an explicit V).
    dt_s : float
        Fixed generation step, s.
    seed : int
        Seed (an independent stream per axis is spawned from it).
    t_start_s : float
        Time of the first sample (the field is zero before).
    t_end_s : float, optional
        End of the field (zero from then on).

    Notes
    -----
    Not a frozen dataclass: it stores the generated samples (state); construction does not validate
    (use :meth:`check` or :func:`validate_perturbation`), so malformed input never raises here.
    """

    #: the same air velocity everywhere: the compiled integrator may sample it per RK4 stage
    spatially_uniform = True

    kind = "dryden"

    def __init__(self, sigma_m_s=DRYDEN_DEFAULTS["sigma_m_s"], length_m=DRYDEN_DEFAULTS["length_m"],
                 mean_wind_W_m_s=DRYDEN_DEFAULTS["mean_wind_W_m_s"], airspeed_m_s: float | None = None,
                 dt_s: float = DRYDEN_DEFAULTS["dt_s"], seed: int = 0, t_start_s: float = 0.0,
                 t_end_s: float | None = None):
        self.sigma_m_s = tuple(sigma_m_s) if np.ndim(sigma_m_s) else sigma_m_s
        self.length_m = tuple(length_m) if np.ndim(length_m) else length_m
        self.mean_wind_W_m_s = tuple(mean_wind_W_m_s) if np.ndim(mean_wind_W_m_s) else mean_wind_W_m_s
        self.airspeed_m_s = airspeed_m_s
        self.dt_s = dt_s
        self.seed = seed
        self.t_start_s = t_start_s
        self.t_end_s = t_end_s
        self._ready = False

    def __repr__(self) -> str:
        return (f"DrydenTurbulence(sigma_m_s={self.sigma_m_s}, length_m={self.length_m}, "
                f"mean_wind_W_m_s={self.mean_wind_W_m_s}, airspeed_m_s={self.airspeed_m_s}, dt_s={self.dt_s}, "
                f"seed={self.seed}, t_start_s={self.t_start_s}, t_end_s={self.t_end_s})")

    # -- validation ---------------------------------------------------------------------------------
    @property
    def convection_speed_m_s(self) -> float:
        if self.airspeed_m_s is not None:
            return float(self.airspeed_m_s)
        return float(np.linalg.norm(np.asarray(self.mean_wind_W_m_s, float)))

    def check(self, limits: PerturbationLimits) -> str | None:
        s, r = _vec("sigma_m_s", self.sigma_m_s)
        if r:
            return r
        if np.any(s < 0):
            return f"sigma_m_s must be >= 0, got {s.tolist()}"
        if np.any(s > limits.max_wind_m_s):
            return f"sigma_m_s = {s.tolist()} is out of range (limit {limits.max_wind_m_s:g} m/s)"
        L, r = _vec("length_m", self.length_m)
        if r:
            return r
        if not np.all(L > 0):
            return f"length_m must be > 0, got {L.tolist()}"
        m, r = _vec("mean_wind_W_m_s", self.mean_wind_W_m_s)
        r = r or _mag("mean_wind_W_m_s", m, limits.max_wind_m_s, "m/s")
        if r:
            return r
        if self.airspeed_m_s is not None:
            r = _num("airspeed_m_s", self.airspeed_m_s, positive=True, maximum=100.0)
            if r:
                return r
        elif not self.convection_speed_m_s > 0:
            return "airspeed_m_s is needed when the mean wind is zero (the convection speed of the turbulence)"
        r = _num("dt_s", self.dt_s, positive=True)
        if r:
            return r
        t_min = float(L.min()) / self.convection_speed_m_s
        if self.dt_s > 0.25 * t_min:
            return (f"dt_s = {self.dt_s:g} s is too coarse for the shortest correlation time L/V = {t_min:g} s "
                    f"(need dt_s <= L/(4V))")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            return f"seed must be an integer >= 0, got {self.seed!r}"
        r = _num("t_start_s", self.t_start_s, minimum=0.0, maximum=limits.max_time_s)
        if r is None and self.t_end_s is not None:
            r = _num("t_end_s", self.t_end_s, maximum=limits.max_time_s)
            if r is None and not self.t_end_s > self.t_start_s:
                r = f"t_end_s ({self.t_end_s}) must be after t_start_s ({self.t_start_s})"
        return r

    # -- generation ---------------------------------------------------------------------------------
    def _setup(self) -> None:
        reason = self.check(PerturbationLimits(max_wind_m_s=math.inf, max_time_s=math.inf))
        if reason:
            raise ValueError(f"invalid Dryden turbulence: {reason}")
        V = self.convection_speed_m_s
        self._T = np.asarray(self.length_m, float) / V
        sig = np.asarray(self.sigma_m_s, float)
        dt = float(self.dt_s)
        m = np.asarray(self.mean_wind_W_m_s, float)
        h = np.array([m[0], m[1], 0.0])
        ex = h / np.linalg.norm(h) if np.linalg.norm(h) > 1e-12 else np.array([1.0, 0.0, 0.0])
        ez = np.array([0.0, 0.0, 1.0])
        ey = np.cross(ez, ex)
        self._axes = np.stack([ex, ey, ez], -1)         # columns u, v, w in world coordinates
        streams = np.random.SeedSequence(int(self.seed)).spawn(3)
        self._rng = [np.random.Generator(np.random.PCG64(s)) for s in streams]
        # u: exact AR(1)
        Tu = self._T[0]
        phi = math.exp(-dt / Tu)
        self._u = (phi, sig[0] * math.sqrt(max(0.0, 1.0 - phi * phi)), sig[0])
        # v, w: x = [y1, y1'] of 1/(1 + T s)^2 driven by unit white noise; y = K (y1 + sqrt3 T y1')
        self._vw = []
        for i in (1, 2):
            T = self._T[i]
            om = 1.0 / T
            e = math.exp(-om * dt)
            Phi = e * np.array([[1.0 + om * dt, dt], [-om * om * dt, 1.0 - om * dt]])
            P = np.diag([1.0 / (4.0 * T), 1.0 / (4.0 * T ** 3)])
            Q = P - Phi @ P @ Phi.T
            Q = 0.5 * (Q + Q.T)
            Lq = _sqrt_psd(Q)
            K = sig[i] * math.sqrt(T)
            c = np.array([K, K * math.sqrt(3.0) * T])
            x0 = np.sqrt(np.diag(P)) * self._rng[i].standard_normal(2)      # stationary start
            self._vw.append([Phi, Lq, c, x0])
        self._x_u = self._u[2] * self._rng[0].standard_normal()
        self._samples = np.zeros((0, 3))
        self._ready = True

    def _extend(self, n_total: int) -> None:
        n_old = self._samples.shape[0]
        n_new = max(n_total - n_old, 4096)
        out = np.empty((n_new, 3))
        phi, g, _ = self._u
        x = self._x_u
        noise = self._rng[0].standard_normal(n_new)
        for k in range(n_new):
            out[k, 0] = x
            x = phi * x + g * noise[k]
        self._x_u = x
        for j, (Phi, Lq, c, x0) in enumerate(self._vw):
            a, b, cc, d = Phi[0, 0], Phi[0, 1], Phi[1, 0], Phi[1, 1]
            l00, l10, l11 = Lq[0, 0], Lq[1, 0], Lq[1, 1]
            c0, c1 = c
            n = self._rng[j + 1].standard_normal((n_new, 2))
            x1, x2 = float(x0[0]), float(x0[1])
            col = out[:, j + 1]
            for k in range(n_new):
                col[k] = c0 * x1 + c1 * x2
                n0, n1 = n[k, 0], n[k, 1]
                x1, x2 = a * x1 + b * x2 + l00 * n0, cc * x1 + d * x2 + l10 * n0 + l11 * n1
            self._vw[j][3] = np.array([x1, x2])
        self._samples = np.concatenate([self._samples, out], 0)

    def turbulence_uvw(self, n: int) -> np.ndarray:
        """The first ``n`` samples (u, v, w) along the mean-wind axes, shape (n, 3), m/s."""
        if not self._ready:
            self._setup()
        if self._samples.shape[0] < n:
            self._extend(n)
        return self._samples[:n].copy()

    def __call__(self, t_s: float, p_W_m=None) -> np.ndarray:
        if not self._ready:
            self._setup()
        t = float(t_s)
        if t < self.t_start_s or (self.t_end_s is not None and t >= self.t_end_s):
            return np.zeros(3)
        x = (t - self.t_start_s) / self.dt_s
        k = int(math.floor(x))
        a = x - k
        if a < 1e-9:
            a = 0.0
        elif a > 1.0 - 1e-9:
            k, a = k + 1, 0.0
        if self._samples.shape[0] < k + 2:
            self._extend(k + 2)
        uvw = (1.0 - a) * self._samples[k] + a * self._samples[k + 1] if a else self._samples[k]
        return np.asarray(self.mean_wind_W_m_s, float) + self._axes @ uvw

    def breakpoints(self) -> list[float]:
        return [float(self.t_start_s)] + ([] if self.t_end_s is None else [float(self.t_end_s)])

    def varies(self, t0_s: float, t1_s: float) -> bool:
        """Whether the value may differ anywhere in ``[t0_s, t1_s]`` other than at :meth:`breakpoints`: where that
        overlaps the turbulence (zero before and after it)."""
        return t1_s >= self.t_start_s and (self.t_end_s is None or t0_s <= self.t_end_s)


# ------------------------------------------------------------------------------------------------
# kicks and pulses


@dataclasses.dataclass(frozen=True)
class VelocityKick:
    """Instantaneous change ``delta_v_m_s`` (m/s) of the centre-of-mass velocity at ``t_s`` (s),
    in the world frame (``frame='world'``, default) or the body frame."""

    t_s: float
    delta_v_m_s: tuple[float, float, float]
    frame: Literal["world", "body"] = "world"
    kind = "velocity_kick"

    def check(self, limits: PerturbationLimits) -> str | None:
        a, r = _vec("delta_v_m_s", self.delta_v_m_s)
        r = r or _mag("delta_v_m_s", a, limits.max_velocity_kick_m_s, "m/s")
        if r is None and self.frame not in ("world", "body"):
            r = f"frame must be 'world' or 'body', got {self.frame!r}"
        return r or _num("t_s", self.t_s, minimum=0.0, maximum=limits.max_time_s)

    def breakpoints(self) -> list[float]:
        return [float(self.t_s)]


@dataclasses.dataclass(frozen=True)
class AngularVelocityKick:
    """Instantaneous change ``delta_w_B_rad_s`` (rad/s, body frame) of ``w_WB_B`` at ``t_s`` (s)."""

    t_s: float
    delta_w_B_rad_s: tuple[float, float, float]
    kind = "angular_velocity_kick"

    def check(self, limits: PerturbationLimits) -> str | None:
        a, r = _vec("delta_w_B_rad_s", self.delta_w_B_rad_s)
        r = r or _mag("delta_w_B_rad_s", a, limits.max_angular_kick_rad_s, "rad/s")
        return r or _num("t_s", self.t_s, minimum=0.0, maximum=limits.max_time_s)

    def breakpoints(self) -> list[float]:
        return [float(self.t_s)]


@dataclasses.dataclass(frozen=True)
class WrenchPulse:
    """Rectangular external wrench in the body frame about the centre of mass: ``force_B_N`` (N) and
    ``torque_B_N_m`` (N m) over ``[t_start_s, t_start_s + duration_s)``."""

    t_start_s: float
    duration_s: float
    force_B_N: tuple[float, float, float] = (0.0, 0.0, 0.0)
    torque_B_N_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    kind = "wrench_pulse"

    def wrench_B(self, t_s: float) -> np.ndarray:
        """``(F_x, F_y, F_z, M_x, M_y, M_z)`` at ``t_s``, body frame, N and N m."""
        t = float(t_s)
        if self.t_start_s <= t < self.t_start_s + self.duration_s:
            return np.concatenate([np.asarray(self.force_B_N, float), np.asarray(self.torque_B_N_m, float)])
        return np.zeros(6)

    @property
    def impulse_B(self) -> np.ndarray:
        """Linear (N s) and angular (N m s) impulse, shape (6,)."""
        return self.duration_s * np.concatenate([np.asarray(self.force_B_N, float),
                                                 np.asarray(self.torque_B_N_m, float)])

    def check(self, limits: PerturbationLimits) -> str | None:
        f, r = _vec("force_B_N", self.force_B_N)
        r = r or _mag("force_B_N", f, limits.max_force_N, "N")
        if r:
            return r
        m, r = _vec("torque_B_N_m", self.torque_B_N_m)
        r = r or _mag("torque_B_N_m", m, limits.max_torque_N_m, "N m")
        return (r or _num("t_start_s", self.t_start_s, minimum=0.0, maximum=limits.max_time_s)
                or _num("duration_s", self.duration_s, positive=True, maximum=limits.max_duration_s))

    def breakpoints(self) -> list[float]:
        return [float(self.t_start_s), float(self.t_start_s + self.duration_s)]


#: kind name -> class (names as used in scenarios and by the gust injector)
KINDS: dict[str, type] = {c.kind: c for c in (SteadyWind, StepWind, OneMinusCosineGust, DrydenTurbulence,
                                              VelocityKick, AngularVelocityKick, WrenchPulse)}
_WINDS = (SteadyWind, StepWind, OneMinusCosineGust, DrydenTurbulence)
_KICKS = (VelocityKick, AngularVelocityKick)


def validate_perturbation(p: Any, limits: PerturbationLimits = PerturbationLimits()) -> str | None:
    """Why ``p`` is not acceptable (a reason string), or None. Never raises."""
    if not isinstance(p, tuple(KINDS.values())):
        return f"not a perturbation: {type(p).__name__}"
    try:
        return p.check(limits)
    except Exception as exc:  # noqa: BLE001 - a reason, never an exception that kills a node
        return f"invalid {p.kind}: {type(exc).__name__}: {exc}"


def make_perturbation(kind: str, limits: PerturbationLimits = PerturbationLimits(), **fields):
    """Build and validate a perturbation from its kind name and fields. Never raises.

    Returns
    -------
    (perturbation, None) or (None, reason)
    """
    cls = KINDS.get(kind)
    if cls is None:
        return None, f"unknown perturbation kind {kind!r} (known: {', '.join(sorted(KINDS))})"
    try:
        p = cls(**fields)
    except TypeError as exc:
        return None, f"{kind}: {exc}"
    reason = validate_perturbation(p, limits)
    return (None, f"{kind}: {reason}") if reason else (p, None)


def apply_kick(kick, v_B_m_s, w_WB_B_rad_s, q_WB) -> tuple[np.ndarray, np.ndarray]:
    """New ``(v_B, w_WB_B)`` after a kick (body-frame velocity in m/s and angular velocity in rad/s).

    Parameters
    ----------
    kick : VelocityKick or AngularVelocityKick
    v_B_m_s, w_WB_B_rad_s : array_like (3,)
    q_WB : array_like (4,)
        Attitude (w, x, y, z), to rotate a world-frame velocity kick into the body frame.
    """
    v = np.array(v_B_m_s, float)
    w = np.array(w_WB_B_rad_s, float)
    if isinstance(kick, VelocityKick):
        dv = np.asarray(kick.delta_v_m_s, float)
        if kick.frame == "world":
            from flap_ros.core.frames import quat_to_R
            dv = quat_to_R(np.asarray(q_WB, float)).T @ dv
        return v + dv, w
    if isinstance(kick, AngularVelocityKick):
        return v, w + np.asarray(kick.delta_w_B_rad_s, float)
    raise TypeError(f"not a kick: {type(kick).__name__}")


def wind_contract_reason(wind: Callable, t_s: float = 0.0, p_W_m=(0.0, 0.0, 0.0)) -> str | None:
    """Check the wind contract once: ``wind(t, p_W) -> (3,)`` finite m/s. Returns the reason or None."""
    if not callable(wind):
        return f"wind must be a callable wind(t_s, p_W_m) -> (3,), got {type(wind).__name__}"
    try:
        w = np.asarray(wind(float(t_s), np.asarray(p_W_m, float)), dtype=float)
    except Exception as exc:  # noqa: BLE001
        return f"wind(t, p_W) raised {type(exc).__name__}: {exc}"
    if w.shape != (3,):
        return f"wind(t, p_W) must return shape (3,) (m/s, world frame), got {w.shape}"
    if not np.all(np.isfinite(w)):
        return f"wind(t={t_s}, p_W={list(p_W_m)}) returned non-finite values {w.tolist()}"
    return None


def check_wind(wind: Callable, t_s: float = 0.0, p_W_m=(0.0, 0.0, 0.0)) -> None:
    """:func:`wind_contract_reason`, raising ValueError with the reason (for start-up)."""
    r = wind_contract_reason(wind, t_s, p_W_m)
    if r:
        raise ValueError(r)


# ------------------------------------------------------------------------------------------------
# timeline


class PerturbationTimeline:
    """Accepted perturbations, keyed to sim time; the physics' view of them.

    Parameters
    ----------
    perturbations : sequence, optional
        Added with :meth:`add` in order (rejected ones are recorded, not raised).
    limits : PerturbationLimits

    Attributes
    ----------
    winds, kicks, pulses : lists of the accepted perturbations by type
    rejected : list of (perturbation, reason)
    """

    def __init__(self, perturbations: Sequence = (), limits: PerturbationLimits = PerturbationLimits()):
        self.limits = limits
        self.winds: list = []
        self.kicks: list = []
        self.pulses: list = []
        self.rejected: list[tuple[Any, str]] = []
        for p in perturbations:
            self.add(p)

    def add(self, p, now_s: float | None = None) -> str | None:
        """Validate and keep ``p``; returns None, or the reason it was rejected (and records it).

        ``now_s``: the current sim time; a kick before it or a pulse/gust already over is rejected
        (it can no longer be applied as specified).
        """
        reason = validate_perturbation(p, self.limits)
        if reason is None and now_s is not None:
            end = max(p.breakpoints(), default=math.inf)
            if isinstance(p, (SteadyWind, DrydenTurbulence)) or (isinstance(p, StepWind) and p.t_end_s is None):
                end = math.inf
            if end < now_s:
                reason = f"{p.kind} at {end:g} s is in the past (now {now_s:g} s)"
        if reason is not None:
            self.rejected.append((p, reason))
            return reason
        if isinstance(p, _WINDS):
            self.winds.append(p)
        elif isinstance(p, _KICKS):
            self.kicks.append(p)
        else:
            self.pulses.append(p)
        return None

    def wind_W(self, t_s: float, p_W_m=(0.0, 0.0, 0.0)) -> np.ndarray:
        """Sum of the wind fields at ``(t_s, p_W_m)``, world frame, m/s (the wind contract)."""
        out = np.zeros(3)
        for w in self.winds:
            out += w(t_s, p_W_m)
        return out

    def wind_varies(self, t0_s: float, t1_s: float) -> bool:
        """Whether the summed wind may differ anywhere in ``[t0_s, t1_s]`` other than at the winds' breakpoints (between
        them it is then the same, bit for bit)."""
        return any(w.varies(t0_s, t1_s) for w in self.winds)

    def kicks_between(self, t0_s: float, t1_s: float) -> list:
        """Kicks with ``t0_s <= t_s < t1_s`` in time order (each kick falls in exactly one step)."""
        due = [k for k in self.kicks if t0_s <= k.t_s < t1_s]
        return sorted(due, key=lambda k: k.t_s)

    def wrench_B(self, t_s: float) -> np.ndarray:
        """Sum of the active external wrench pulses at ``t_s``, body frame, (F, M) in N and N m, (6,)."""
        out = np.zeros(6)
        for p in self.pulses:
            out += p.wrench_B(t_s)
        return out

    def breakpoints(self, t0_s: float, t1_s: float) -> list[float]:
        """Times in ``(t0_s, t1_s)`` where a perturbation switches (kicks, pulse and gust edges): an
        integrator that splits its step there integrates pulses exactly."""
        ts = set()
        for p in self.winds + self.kicks + self.pulses:
            for t in p.breakpoints():
                if t0_s < t < t1_s:
                    ts.add(float(t))
        return sorted(ts)
