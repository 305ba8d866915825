"""Wing kinematics: the three angles of one wing as analytic functions of time.

Units: angles in rad, angular rates in rad/s, angular accelerations in rad/s^2, time in s,
frequencies in Hz (the CFD-data constructor and parser also accept "time in periods", which is the
same thing with ``frequency_hz = 1``).

Angle names and signs of the project
------------------------------------
- positional angle ``phi``: sweep in the stroke plane, positive toward the head.
- elevation/deviation angle ``theta``: positive out of the stroke plane toward the dorsal side.
- feathering angle ``eta``: geometric angle of the chord, leading edge taken, above the stroke plane
  about the span; ``eta = 0`` wing flat with the leading edge pointing toward the head,
  ``eta = 90 deg`` wing perpendicular to the stroke plane, positive = leading edge up.

In hover the downstroke (first half period, ``t`` in ``[0, T/2)``) moves the wing from the back
(``phi_min``) to the front (``phi_max``) with the leading edge first (``eta ~ 45 deg`` = geometric
angle of attack); in the upstroke the wing has flipped so that the leading edge leads backward
(``eta ~ 135 deg``). The thesis' rotation matrices built from these angles (eq. 2.4-2.11) live in
the frames module, not here; this module only produces the angle histories.

Contents
--------
- :class:`FourierAngle`: truncated Fourier series, thesis eq. 2.1-2.3
  ``q(t) = a_0 + sum_{n>=1} [a_n cos(2 pi n f t) + b_n sin(2 pi n f t)]`` (``a_0`` is the mean),
  with :meth:`FourierAngle.from_wabbit` for the CFD-data convention (``a0`` halved, degrees, t in
  periods) and :meth:`FourierAngle.fit` (numerical projection of any periodic function).
- :class:`HarmonicAngle`, :class:`PlateauAngle`: the building blocks of the parametric hover model.
- :class:`HoverKinematics`: the parametric hover kinematics of docs/model.md ("Hover kinematics and wing commands"):
  sinusoidal ``phi``, smoothed-plateau ``eta``, small second-harmonic ``theta``.
- :class:`WingKinematics`: ``(phi, theta, eta)`` of one wing, ``evaluate(t) -> (angles, rates,
  accelerations)`` each of shape ``(3,) + t.shape``.
- :func:`load_wabbit_kinematics_ini`: parser of WABBIT/FLUSI Fourier kinematics files.
- :func:`rotation_sharpness_from_fraction` / :func:`rotation_fraction_from_sharpness`: the
  rotation-duration <-> ``C`` conversion of the plateau model (definition documented there).

Every angle object has ``evaluate(t) -> (q, dq/dt, d2q/dt2)`` (arrays of the shape of ``t``) and
``__call__(t) -> q``; all derivatives are analytic and vectorised. Pure numpy/scipy, no ROS.
"""
from __future__ import annotations

import dataclasses
import functools
import math
import re
from pathlib import Path
from typing import Any, Callable, NamedTuple, Protocol, runtime_checkable

import numpy as np
from scipy.optimize import brentq

from flap_ros.core.config import ConfigError

__all__ = [
    "AngleFunction", "FourierAngle", "HarmonicAngle", "PlateauAngle", "HoverKinematics",
    "WingKinematics", "WabbitKinematics", "load_wabbit_kinematics_ini",
    "rotation_sharpness_from_fraction", "rotation_fraction_from_sharpness",
    "MAX_ROTATION_FRACTION",
]

#: Upper bound (exclusive) of the rotation fraction of :class:`PlateauAngle`: ``1/pi`` is the
#: limit ``C -> 0`` (pure sinusoid), see :func:`rotation_sharpness_from_fraction`.
MAX_ROTATION_FRACTION = 1.0 / math.pi

Triple = tuple[np.ndarray, np.ndarray, np.ndarray]


@runtime_checkable
class AngleFunction(Protocol):
    """Contract of an angle history: value, rate and acceleration at times ``t``.

    ``evaluate(t)`` takes an array of times in s (any shape) and returns ``(q, dq, ddq)``, three float
    arrays of the shape of ``t``, in rad, rad/s and rad/s^2.
    """

    def evaluate(self, t: Any) -> Triple: ...


def _time(t: Any) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    return t


def _cycle_phase(t: np.ndarray, frequency_hz: float) -> np.ndarray:
    """``2 pi * frac(f t)``: the phase in [0, 2 pi), reduced before multiplying (keeps precision)."""
    x = frequency_hz * t
    return 2.0 * math.pi * (x - np.floor(x))


def _check_frequency(frequency_hz: float) -> float:
    f = float(frequency_hz)
    if not (math.isfinite(f) and f > 0):
        raise ValueError(f"frequency_hz must be finite and > 0, got {frequency_hz!r}")
    return f


# --------------------------------------------------------------------------------------------------
# Fourier series (thesis eq. 2.1-2.3)
# --------------------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True, eq=False)
class FourierAngle:
    """Truncated Fourier series of an angle, thesis eq. 2.1-2.3.

    ``q(t) = a0 + sum_{n=1}^{N} [a_n cos(2 pi n f t) + b_n sin(2 pi n f t)]``

    (the thesis writes the sum from ``n = 0``; its ``n = 0`` cosine term is the mean ``a0`` and its
    ``n = 0`` sine term vanishes).

    Parameters
    ----------
    a0 : float
        Mean value, rad (NOT halved; see :meth:`from_wabbit` for the halved convention).
    a, b : array_like, shape (N,)
        Cosine and sine coefficients of harmonics ``n = 1..N``, rad. ``N`` may be 0.
    frequency_hz : float
        Fundamental frequency ``f``, Hz (use 1.0 for time measured in periods).
    """

    a0: float
    a: np.ndarray
    b: np.ndarray
    frequency_hz: float = 1.0

    def __post_init__(self):
        a = np.array(self.a, dtype=float).reshape(-1)
        b = np.array(self.b, dtype=float).reshape(-1)
        if a.shape != b.shape:
            raise ValueError(f"cosine and sine coefficients differ in length ({a.size} vs {b.size})")
        a0 = float(self.a0)
        if not (math.isfinite(a0) and np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
            raise ValueError("Fourier coefficients must be finite")
        a.setflags(write=False)
        b.setflags(write=False)
        object.__setattr__(self, "a0", a0)
        object.__setattr__(self, "a", a)
        object.__setattr__(self, "b", b)
        object.__setattr__(self, "frequency_hz", _check_frequency(self.frequency_hz))

    # -- constructors -------------------------------------------------------------------------------
    @classmethod
    def from_wabbit(cls, a0_deg: float, a_deg: Any, b_deg: Any, frequency_hz: float = 1.0) -> "FourierAngle":
        """Series given in the CFD-data (WABBIT/FLUSI) convention.

        ``Q(t) = a0/2 + sum_{k>=1} [a_k cos(2 pi k t) + b_k sin(2 pi k t)]`` with ``a0`` HALVED, angles in
        degrees and ``t`` in periods. The result is in rad, with our ``a0`` = half theirs.

        Parameters
        ----------
        a0_deg : float
            Their ``a0`` (twice the mean), deg.
        a_deg, b_deg : array_like, shape (N,)
            Cosine / sine coefficients, deg.
        frequency_hz : float, optional
            Frequency to attach, Hz. The default 1.0 keeps time in periods, as in the data.
        """
        d = math.pi / 180.0
        return cls(0.5 * float(a0_deg) * d, np.asarray(a_deg, dtype=float) * d,
                   np.asarray(b_deg, dtype=float) * d, frequency_hz)

    def to_wabbit(self) -> tuple[float, np.ndarray, np.ndarray]:
        """Inverse of :meth:`from_wabbit`: ``(a0_deg (halved convention), a_deg, b_deg)``."""
        r = 180.0 / math.pi
        return 2.0 * self.a0 * r, self.a * r, self.b * r

    @classmethod
    def fit(cls, function: Callable[[np.ndarray], Any], frequency_hz: float, n_harmonics: int,
            n_samples: int | None = None) -> "FourierAngle":
        """Fourier series of a periodic function, by the DFT of uniform samples over one period.

        The coefficients are the discrete projections on ``cos``/``sin`` of ``n_samples`` equally spaced
        samples; for a smooth (analytic) periodic function the aliasing error decays exponentially with
        ``n_samples``, and the truncation error with ``n_harmonics``.

        Parameters
        ----------
        function : callable
            ``function(t)`` with ``t`` an array of times in s; returns the angle in rad, or a tuple whose
            first item is the angle (any :class:`AngleFunction` ``evaluate`` works, as does ``q(t)``).
        frequency_hz : float
            Frequency of ``function``, Hz.
        n_harmonics : int
            Number ``N >= 0`` of harmonics kept.
        n_samples : int, optional
            Samples per period; default ``max(512, 16 (N + 1))``. Must exceed ``2 N``.
        """
        f = _check_frequency(frequency_hz)
        n_harmonics = int(n_harmonics)
        if n_harmonics < 0:
            raise ValueError("n_harmonics must be >= 0")
        m = int(n_samples) if n_samples is not None else max(512, 16 * (n_harmonics + 1))
        if m <= 2 * n_harmonics:
            raise ValueError(f"n_samples ({m}) must exceed 2 n_harmonics ({2 * n_harmonics})")
        t = np.arange(m) / (m * f)
        q = function(t)
        if isinstance(q, tuple):
            q = q[0]
        q = np.asarray(q, dtype=float).reshape(-1)
        if q.shape != (m,):
            raise ValueError(f"function returned shape {q.shape}, expected ({m},)")
        c = np.fft.rfft(q) / m
        n = np.arange(1, n_harmonics + 1)
        return cls(float(c[0].real), 2.0 * c[n].real, -2.0 * c[n].imag, f)

    # -- evaluation ---------------------------------------------------------------------------------
    @property
    def n_harmonics(self) -> int:
        """Number ``N`` of harmonics."""
        return int(self.a.size)

    @property
    def period_s(self) -> float:
        """Period ``T = 1/f``, s."""
        return 1.0 / self.frequency_hz

    def evaluate(self, t: Any) -> Triple:
        """Value, first and second time derivative (analytic) at times ``t``.

        Parameters
        ----------
        t : array_like, any shape
            Times, s.

        Returns
        -------
        q, dq, ddq : ndarray, shape of ``t``
            rad, rad/s, rad/s^2.
        """
        t = _time(t)
        w = 2.0 * math.pi * self.frequency_hz
        if self.n_harmonics == 0:
            z = np.zeros_like(t)
            return z + self.a0, z, z.copy()
        n = np.arange(1, self.n_harmonics + 1, dtype=float)
        x = self.frequency_hz * t
        frac = (x - np.floor(x))[..., None]
        arg = 2.0 * math.pi * frac * n
        cs, sn = np.cos(arg), np.sin(arg)
        nw = n * w
        q = self.a0 + cs @ self.a + sn @ self.b
        dq = sn @ (-nw * self.a) + cs @ (nw * self.b)
        ddq = -(cs @ (nw ** 2 * self.a) + sn @ (nw ** 2 * self.b))
        return q, dq, ddq

    def __call__(self, t: Any) -> np.ndarray:
        return self.evaluate(t)[0]

    def __repr__(self) -> str:
        return (f"FourierAngle(a0={self.a0!r}, a={self.a.tolist()!r}, b={self.b.tolist()!r}, "
                f"frequency_hz={self.frequency_hz!r})")


# --------------------------------------------------------------------------------------------------
# Building blocks of the parametric hover kinematics
# --------------------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class HarmonicAngle:
    """``q(t) = mean + semi_amplitude cos(2 pi harmonic f t + phase)``.

    Parameters
    ----------
    mean : float
        Mean, rad.
    semi_amplitude : float
        Coefficient of the cosine, rad (half the peak-to-peak range; its sign matters).
    frequency_hz : float
        Wingbeat frequency ``f``, Hz.
    harmonic : int
        Multiple ``k >= 1`` of ``f`` (2 for the figure-of-eight elevation).
    phase : float
        Phase, rad.
    """

    mean: float
    semi_amplitude: float
    frequency_hz: float
    harmonic: int = 1
    phase: float = 0.0

    def __post_init__(self):
        _check_frequency(self.frequency_hz)
        if int(self.harmonic) != self.harmonic or self.harmonic < 1:
            raise ValueError(f"harmonic must be an integer >= 1, got {self.harmonic!r}")

    def evaluate(self, t: Any) -> Triple:
        """Value (rad), rate (rad/s), acceleration (rad/s^2) at times ``t`` (s), shape of ``t``."""
        t = _time(t)
        k = int(self.harmonic)
        w = 2.0 * math.pi * k * self.frequency_hz
        arg = k * _cycle_phase(t, self.frequency_hz) + self.phase
        c, s = np.cos(arg), np.sin(arg)
        A = self.semi_amplitude
        return self.mean + A * c, -A * w * s, -A * w * w * c

    def __call__(self, t: Any) -> np.ndarray:
        return self.evaluate(t)[0]


def rotation_fraction_from_sharpness(sharpness: float) -> float:
    """Rotation duration, as a fraction of the period, of a :class:`PlateauAngle` with ``C = sharpness``.

    Definition (used throughout flap_ros): the rotation duration ``tau_rot`` of one stroke reversal is
    the time a rotation at the peak feathering rate would take to cover the whole feathering range,
    ``tau_rot = Delta_eta / max|d eta/dt|`` (the ramp time of the equivalent trapezoid). The peak rate of
    the plateau model occurs at stroke reversal, ``max|d eta/dt| = (Delta_eta/2) C (2 pi f) / tanh(C)``,
    hence

        ``r = tau_rot / T = tanh(C) / (pi C)``,

    which decreases monotonically from ``1/pi`` (``C -> 0``, sinusoidal feathering) to 0 (``C -> inf``,
    instantaneous flips). There are two reversals per period, so a fraction ``r`` leaves plateaus of
    ``(1/2 - r) T`` per half-stroke.
    """
    c = float(sharpness)
    if not (math.isfinite(c) and c > 0):
        raise ValueError(f"sharpness C must be finite and > 0, got {sharpness!r}")
    return math.tanh(c) / (math.pi * c)


def rotation_sharpness_from_fraction(rotation_fraction: float) -> float:
    """``C`` of :class:`PlateauAngle` giving a rotation duration of ``rotation_fraction`` of the period.

    Inverse of :func:`rotation_fraction_from_sharpness` (see there for the definition): solves
    ``tanh(C) / (pi C) = rotation_fraction``. Valid for ``0 < rotation_fraction < 1/pi``
    (:data:`MAX_ROTATION_FRACTION`, about 0.318).
    """
    r = float(rotation_fraction)
    if not (math.isfinite(r) and 0.0 < r < MAX_ROTATION_FRACTION):
        raise ValueError(f"rotation fraction must lie in (0, 1/pi = {MAX_ROTATION_FRACTION:.6f}) "
                         f"(tau_rot = Delta_eta / max|d eta/dt|, see rotation_fraction_from_sharpness); "
                         f"got {rotation_fraction!r}")

    def g(c):
        return math.tanh(c) / (math.pi * c) - r

    lo = 1e-12                       # g(lo) = 1/pi - r > 0
    hi = 1.0 / (math.pi * r) + 1.0   # g(hi) < 1/(pi hi) - r < 0
    return float(brentq(g, lo, hi, xtol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=200))


@dataclasses.dataclass(frozen=True)
class PlateauAngle:
    """Smoothed-plateau (smoothed square wave) angle, used for the feathering angle.

    ``q(t) = mean - (amplitude/2) tanh(C sin(2 pi f t)) / tanh(C)``

    so that ``q(0) = mean`` (stroke reversal, peak rate), ``q(T/4) = mean - amplitude/2`` (mid-downstroke
    plateau), ``q(3T/4) = mean + amplitude/2`` (mid-upstroke plateau). ``C -> 0`` gives a sinusoid,
    large ``C`` a square wave; see :func:`rotation_sharpness_from_fraction` for ``C`` from a rotation
    duration.

    Parameters
    ----------
    mean : float
        Mean, rad.
    amplitude : float
        Peak-to-peak range ``Delta``, rad.
    sharpness : float
        ``C > 0``, dimensionless.
    frequency_hz : float
        Wingbeat frequency ``f``, Hz.
    """

    mean: float
    amplitude: float
    sharpness: float
    frequency_hz: float

    def __post_init__(self):
        _check_frequency(self.frequency_hz)
        rotation_fraction_from_sharpness(self.sharpness)  # validates C

    @property
    def rotation_fraction(self) -> float:
        """Rotation duration per reversal as a fraction of the period (see the conversion helpers)."""
        return rotation_fraction_from_sharpness(self.sharpness)

    def evaluate(self, t: Any) -> Triple:
        """Value (rad), rate (rad/s), acceleration (rad/s^2) at times ``t`` (s), shape of ``t``.

        With ``s = sin(w t)``, ``c = cos(w t)``, ``u = C s``, ``k = (Delta/2)/tanh(C)``:
        ``q' = -k C w c sech^2 u`` and ``q'' = k C w^2 sech^2 u (s + 2 C c^2 tanh u)``.
        """
        t = _time(t)
        C = float(self.sharpness)
        w = 2.0 * math.pi * self.frequency_hz
        arg = _cycle_phase(t, self.frequency_hz)
        s, c = np.sin(arg), np.cos(arg)
        u = C * s
        th = np.tanh(u)
        sech2 = 1.0 / np.cosh(u) ** 2
        k = 0.5 * self.amplitude / math.tanh(C)
        q = self.mean - k * th
        dq = -k * C * w * c * sech2
        ddq = k * C * w * w * sech2 * (s + 2.0 * C * c * c * th)
        return q, dq, ddq

    def __call__(self, t: Any) -> np.ndarray:
        return self.evaluate(t)[0]


# --------------------------------------------------------------------------------------------------
# One wing
# --------------------------------------------------------------------------------------------------
class _ConstantAngle:
    def __init__(self, value: float):
        self.value = float(value)
        if not math.isfinite(self.value):
            raise ValueError(f"constant angle must be finite, got {value!r}")

    def evaluate(self, t):
        t = _time(t)
        z = np.zeros_like(t)
        return z + self.value, z, z.copy()

    def __repr__(self):
        return f"constant({self.value!r})"


class _CallableAngle:
    def __init__(self, fn: Callable, name: str):
        self.fn = fn
        self.name = name

    def evaluate(self, t):
        t = _time(t)
        out = self.fn(t)
        if not (isinstance(out, (tuple, list)) and len(out) == 3):
            raise TypeError(f"{self.name}: a callable angle must return (value, rate, acceleration), "
                            f"got {type(out).__name__}")
        return tuple(np.broadcast_to(np.asarray(o, dtype=float), t.shape).copy() for o in out)

    def __repr__(self):
        return f"callable({self.fn!r})"


def _as_angle(obj: Any, name: str):
    if isinstance(obj, (int, float)) and not isinstance(obj, bool):
        return _ConstantAngle(obj)
    if hasattr(obj, "evaluate") and callable(obj.evaluate):
        return obj
    if callable(obj):
        return _CallableAngle(obj, name)
    raise TypeError(f"{name}: expected a number, an object with evaluate(t) or a callable "
                    f"t -> (value, rate, acceleration); got {type(obj).__name__}")


class WingKinematics:
    """The three angles ``(phi, theta, eta)`` of one wing (signs: see the module docstring).

    Parameters
    ----------
    phi, theta, eta :
        Each one of: a number (constant angle, rad); an object with ``evaluate(t) -> (q, dq, ddq)``
        (:class:`FourierAngle`, :class:`HarmonicAngle`, :class:`PlateauAngle`, ...); or a callable
        ``f(t) -> (q, dq, ddq)`` (rad, rad/s, rad/s^2, ``t`` an array in s). The contract is checked
        once here (shapes, finite values).
    frequency_hz : float, optional
        Wingbeat frequency, Hz. Default: the common ``frequency_hz`` of the components that have one
        (None if they have none).
    """

    def __init__(self, phi: Any, theta: Any, eta: Any, frequency_hz: float | None = None):
        self.phi = _as_angle(phi, "phi")
        self.theta = _as_angle(theta, "theta")
        self.eta = _as_angle(eta, "eta")
        if frequency_hz is None:
            freqs = {float(getattr(a, "frequency_hz")) for a in (self.phi, self.theta, self.eta)
                     if getattr(a, "frequency_hz", None) is not None}
            frequency_hz = freqs.pop() if len(freqs) == 1 else None
        self.frequency_hz = None if frequency_hz is None else _check_frequency(frequency_hz)
        probe = np.array([0.0, 1.0e-4, 2.5e-3])
        for name, ang in (("phi", self.phi), ("theta", self.theta), ("eta", self.eta)):
            out = ang.evaluate(probe)
            if len(out) != 3 or any(np.shape(o) != probe.shape for o in out):
                raise ValueError(f"{name}: evaluate(t) must return three arrays of the shape of t")
            if not all(np.all(np.isfinite(o)) for o in out):
                raise ValueError(f"{name}: evaluate(t) returned non-finite values")

    @property
    def period_s(self) -> float | None:
        """Wingbeat period, s (None if no frequency is known)."""
        return None if self.frequency_hz is None else 1.0 / self.frequency_hz

    def evaluate(self, t: Any) -> Triple:
        """Angles, rates and accelerations at times ``t``.

        Parameters
        ----------
        t : array_like, shape (n,) (or scalar, or any shape ``S``)
            Times, s.

        Returns
        -------
        angles : ndarray, shape (3, n) (``(3,) + S`` in general)
            ``(phi, theta, eta)``, rad.
        rates : ndarray, shape (3, n)
            Their time derivatives, rad/s.
        accelerations : ndarray, shape (3, n)
            Second time derivatives, rad/s^2.
        """
        t = _time(t)
        parts = [a.evaluate(t) for a in (self.phi, self.theta, self.eta)]
        return tuple(np.stack([np.asarray(p[i], dtype=float) for p in parts]) for i in range(3))

    def __call__(self, t: Any) -> np.ndarray:
        return self.evaluate(t)[0]

    def __repr__(self) -> str:
        return f"WingKinematics(phi={self.phi!r}, theta={self.theta!r}, eta={self.eta!r})"


# --------------------------------------------------------------------------------------------------
# Parametric hover kinematics (docs/model.md "Hover kinematics and wing commands")
# --------------------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class HoverKinematics:
    """Parametric hover wing kinematics (one wing; both wings use it in symmetric hover).

    - positional angle ``phi(t) = phi_mean - (Phi/2) cos(2 pi f t)`` (``Phi`` peak-to-peak), so
      ``phi(0) = phi_min`` (back), ``phi(T/2) = phi_max`` (front): the downstroke is ``[0, T/2)``.
    - feathering angle ``eta(t) = eta_mean - (Delta_eta/2) tanh(C sin(2 pi f t)) / tanh(C)``
      (:class:`PlateauAngle`): ``eta_mean - Delta_eta/2`` at mid-downstroke, ``eta_mean + Delta_eta/2``
      at mid-upstroke.
    - elevation ``theta(t) = theta_mean + theta_amplitude cos(2 (2 pi f t) + theta_phase)`` (small or zero).

    All fields are SI/rad; :meth:`from_degrees` and :meth:`from_params` take degrees.

    Parameters
    ----------
    frequency_hz : float
        Wingbeat frequency ``f``, Hz.
    phi_amplitude : float
        Peak-to-peak positional amplitude ``Phi``, rad.
    phi_mean : float
        Mean positional angle, rad.
    eta_mean : float
        Mean feathering angle, rad (``pi/2`` = symmetric strokes).
    eta_amplitude : float
        Peak-to-peak feathering amplitude ``Delta_eta``, rad.
    rotation_sharpness : float
        ``C > 0`` of the plateau model (see :func:`rotation_sharpness_from_fraction`).
    theta_mean, theta_amplitude, theta_phase : float
        Elevation mean, semi-amplitude (coefficient of the cosine), phase; rad.
    """

    frequency_hz: float
    phi_amplitude: float
    phi_mean: float
    eta_mean: float
    eta_amplitude: float
    rotation_sharpness: float
    theta_mean: float = 0.0
    theta_amplitude: float = 0.0
    theta_phase: float = 0.0

    def __post_init__(self):
        _check_frequency(self.frequency_hz)
        rotation_fraction_from_sharpness(self.rotation_sharpness)
        for name in ("phi_amplitude", "phi_mean", "eta_mean", "eta_amplitude", "theta_mean",
                     "theta_amplitude", "theta_phase"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name} must be finite")

    # -- constructors -------------------------------------------------------------------------------
    @classmethod
    def from_degrees(cls, frequency_hz: float, phi_amplitude_deg: float, phi_mean_deg: float,
                     eta_mean_deg: float, eta_amplitude_deg: float, *, rotation_fraction: float | None = None,
                     rotation_sharpness: float | None = None, theta_mean_deg: float = 0.0,
                     theta_amplitude_deg: float = 0.0, theta_phase_deg: float = 0.0) -> "HoverKinematics":
        """Build from angles in degrees and exactly one of ``rotation_fraction`` / ``rotation_sharpness``."""
        if (rotation_fraction is None) == (rotation_sharpness is None):
            raise ValueError("give exactly one of rotation_fraction and rotation_sharpness")
        c = (rotation_sharpness if rotation_sharpness is not None
             else rotation_sharpness_from_fraction(rotation_fraction))
        d = math.radians
        return cls(frequency_hz, d(phi_amplitude_deg), d(phi_mean_deg), d(eta_mean_deg),
                   d(eta_amplitude_deg), float(c), d(theta_mean_deg), d(theta_amplitude_deg),
                   d(theta_phase_deg))

    @classmethod
    def from_params(cls, p: Any) -> "HoverKinematics":
        """From a :class:`flap_ros.core.params.HoverKinematicsParams` (degree fields)."""
        return cls.from_degrees(p.frequency_hz, p.phi_amplitude_deg, p.phi_mean_deg, p.eta_mean_deg,
                                p.eta_amplitude_deg, rotation_fraction=p.rotation_fraction,
                                rotation_sharpness=p.rotation_sharpness, theta_mean_deg=p.theta_mean_deg,
                                theta_amplitude_deg=p.theta_amplitude_deg, theta_phase_deg=p.theta_phase_deg)

    def replace(self, **changes) -> "HoverKinematics":
        """Copy with some fields changed (e.g. by the trim or a stroke command)."""
        return dataclasses.replace(self, **changes)

    # -- derived ------------------------------------------------------------------------------------
    @property
    def period_s(self) -> float:
        return 1.0 / self.frequency_hz

    @property
    def phi_min(self) -> float:
        """Most posterior positional angle (start of the downstroke), rad."""
        return self.phi_mean - 0.5 * self.phi_amplitude

    @property
    def phi_max(self) -> float:
        """Most anterior positional angle (start of the upstroke), rad."""
        return self.phi_mean + 0.5 * self.phi_amplitude

    @property
    def eta_downstroke(self) -> float:
        """Feathering angle of the mid-downstroke plateau, ``eta_mean - Delta_eta/2``, rad."""
        return self.eta_mean - 0.5 * self.eta_amplitude

    @property
    def eta_upstroke(self) -> float:
        """Feathering angle of the mid-upstroke plateau, ``eta_mean + Delta_eta/2``, rad."""
        return self.eta_mean + 0.5 * self.eta_amplitude

    @property
    def rotation_fraction(self) -> float:
        """Rotation duration per reversal / period (definition: :func:`rotation_fraction_from_sharpness`)."""
        return rotation_fraction_from_sharpness(self.rotation_sharpness)

    @functools.cached_property
    def phi_angle(self) -> HarmonicAngle:
        return HarmonicAngle(self.phi_mean, -0.5 * self.phi_amplitude, self.frequency_hz, 1, 0.0)

    @functools.cached_property
    def theta_angle(self) -> HarmonicAngle:
        return HarmonicAngle(self.theta_mean, self.theta_amplitude, self.frequency_hz, 2, self.theta_phase)

    @functools.cached_property
    def eta_angle(self) -> PlateauAngle:
        return PlateauAngle(self.eta_mean, self.eta_amplitude, self.rotation_sharpness, self.frequency_hz)

    # -- evaluation ---------------------------------------------------------------------------------
    def wing_kinematics(self) -> WingKinematics:
        """This model as a :class:`WingKinematics` (analytic components)."""
        return WingKinematics(self.phi_angle, self.theta_angle, self.eta_angle, self.frequency_hz)

    def evaluate(self, t: Any) -> Triple:
        """``(angles, rates, accelerations)``, each of shape ``(3,) + t.shape`` in the order
        ``(phi, theta, eta)``; rad, rad/s, rad/s^2; ``t`` in s."""
        parts = [a.evaluate(t) for a in (self.phi_angle, self.theta_angle, self.eta_angle)]
        return tuple(np.stack([p[i] for p in parts]) for i in range(3))

    def to_fourier(self, n_harmonics: int = 20, n_samples: int | None = None) -> WingKinematics:
        """Numerical Fourier series (eq. 2.1-2.3) of the three angles, ``n_harmonics`` harmonics each.

        ``phi`` and ``theta`` are exact for ``n_harmonics >= 1`` and ``>= 2``; the plateau ``eta`` is
        analytic in ``t``, so its truncation error decays exponentially (faster for small ``C``).
        See :meth:`FourierAngle.fit`.
        """
        f = self.frequency_hz
        return WingKinematics(*(FourierAngle.fit(a.evaluate, f, n_harmonics, n_samples)
                                for a in (self.phi_angle, self.theta_angle, self.eta_angle)), frequency_hz=f)


# --------------------------------------------------------------------------------------------------
# WABBIT / FLUSI kinematics files
# --------------------------------------------------------------------------------------------------
class WabbitKinematics(NamedTuple):
    """Angles of a WABBIT/FLUSI Fourier kinematics file, in that file's OWN convention, rad.

    ``phi`` (positional), ``alpha`` (feathering), ``theta`` (deviation) of FLUSI; their mapping to the
    project's ``(phi, theta, eta)`` is done in the frames module. Time in periods unless a frequency
    was given to :func:`load_wabbit_kinematics_ini`.
    """

    phi: FourierAngle
    alpha: FourierAngle
    theta: FourierAngle


_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eEdD][-+]?\d+)?")


def _ini_values(path: Path) -> dict[str, str]:
    text = path.read_text()
    values: dict[str, str] = {}
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        line = lines[i].strip()
        i += 1
        if not line or line[0] in ";%#!" or line.startswith("["):
            continue
        if "=" not in line:
            continue
        key, _, value = line.partition("=")
        key = key.strip().lower()
        value = value.strip()
        if value.startswith("(/"):              # multi-line array (/ ... /)
            while "/)" not in value and i < len(lines):
                value += " " + lines[i].split(";")[0].split("%")[0]
                i += 1
            value = value.replace("(/", " ").split("/)")[0]
        else:
            value = value.split(";")[0]
        values[key] = value.strip()
    return values


def _numbers(values: dict[str, str], key: str, source: str) -> list[float]:
    raw = values.get(key, "")
    cleaned = raw.replace(",", " ")
    tokens = cleaned.split()
    out = []
    for tok in tokens:
        if not _NUMBER.fullmatch(tok):
            raise ConfigError(source, key, f"not a number: {tok!r}")
        out.append(float(tok.replace("d", "e").replace("D", "e")))
    return out


def load_wabbit_kinematics_ini(path: str | Path, frequency_hz: float = 1.0) -> WabbitKinematics:
    """Read a WABBIT/FLUSI Fourier wing-kinematics ``.ini`` file.

    The file holds, for each of ``phi``, ``alpha``, ``theta``: ``nfft_X`` (number of harmonics),
    ``a0_X`` (HALVED mean convention, ``Q = a0/2 + sum ...``), ``ai_X`` and ``bi_X`` (``nfft_X`` values
    each), in degrees with time in periods. Comments start with ``;`` or ``%``; every value ends at the
    first ``;``. Arrays may also be written ``(/ ... /)`` over several lines.

    Parameters
    ----------
    path : str or Path
        The ``.ini`` file.
    frequency_hz : float, optional
        Frequency attached to the series (default 1.0: time in periods, as in the file).

    Returns
    -------
    WabbitKinematics
        ``(phi, alpha, theta)`` as :class:`FourierAngle`, in the file's angle convention, rad.

    Raises
    ------
    ConfigError
        Unreadable file, non-Fourier type, missing key, or coefficient count different from ``nfft``;
        the message names the file and the key.
    """
    path = Path(path)
    source = str(path)
    try:
        values = _ini_values(path)
    except OSError as exc:
        raise ConfigError(source, "", f"cannot read file ({exc.strerror})") from exc
    kind = values.get("type", "fourier").strip().lower()
    if kind != "fourier":
        raise ConfigError(source, "type", f"only Fourier kinematics are supported, got {kind!r}")
    series = {}
    for name in ("phi", "alpha", "theta"):
        nk = f"nfft_{name}"
        if nk not in values:
            raise ConfigError(source, nk, "missing required key")
        nf = _numbers(values, nk, source)
        if len(nf) != 1 or nf[0] != int(nf[0]) or nf[0] < 0:
            raise ConfigError(source, nk, f"expected one integer >= 0, got {values[nk]!r}")
        n = int(nf[0])
        a0k = f"a0_{name}"
        a0 = _numbers(values, a0k, source)
        if len(a0) != 1:
            raise ConfigError(source, a0k, f"expected one number, got {values.get(a0k, '<missing>')!r}")
        coef = {}
        for c in ("ai", "bi"):
            key = f"{c}_{name}"
            if n > 0 and key not in values:
                raise ConfigError(source, key, "missing required key")
            v = _numbers(values, key, source)
            if len(v) != n:
                raise ConfigError(source, key, f"expected {n} coefficients ({nk}), got {len(v)}")
            coef[c] = v
        series[name] = FourierAngle.from_wabbit(a0[0], coef["ai"], coef["bi"], frequency_hz)
    return WabbitKinematics(**series)
