"""The response of the Pade loop by partial fractions (eq. 4.11-4.15, repeated poles handled) and its
restoring time (section 4.5.3).
"""
from __future__ import annotations

import cmath
import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numpy.polynomial import Polynomial

from flap_ros.bags.signals import RESTORING_FRACTION
from flap_ros.control.delayed_pd.checks import History, InitialCondition, nonnegative_delay, finite, _fraction, _history, _initial
from flap_ros.control.delayed_pd.poles import _roots, characteristic_polynomial


# --------------------------------------------------------------------------------------------------
# partial-fraction response (eq. 4.11-4.15)
# --------------------------------------------------------------------------------------------------
def _pmul(a: Sequence[complex], b: Sequence[complex]) -> list:
    """Product of two ascending coefficient lists (plain Python: fast for these tiny degrees)."""
    out = [0j] * (len(a) + len(b) - 1)
    for i, x in enumerate(a):
        for j, y in enumerate(b):
            out[i + j] += x * y
    return out


def _taylor(poly: Sequence[complex], p: complex, n: int) -> np.ndarray:
    """First ``n`` Taylor coefficients of polynomial ``poly`` (ascending) about ``p``.

    Repeated synthetic division by ``(s - p)``: the successive remainders are the Taylor coefficients.
    """
    c = [complex(v) for v in poly][::-1]  # descending
    out = np.zeros(n, complex)
    for k in range(n):
        if not c:
            break
        acc = 0j
        q = []
        for v in c:
            acc = acc * p + v
            q.append(acc)
        out[k] = q.pop()
        c = q
    return out


@dataclass(frozen=True)
class PoleResidueResponse:
    """Inverse Laplace transform of a strictly proper rational function (eq. 4.12-4.15).

    ``x(t) = sum_i sum_k coef[i][k] t^k exp(pole[i] t)`` for ``t >= 0``; a pole of multiplicity
    ``m`` carries ``m`` coefficients (eq. 4.15 for the triple pole: ``(q2 t^2/2 + q3 t + q4) e^{s2 t}``).

    Attributes
    ----------
    poles : numpy.ndarray of complex, shape (n,)
        Distinct poles (clusters of numerically repeated roots merged to their mean).
    coefficients : tuple of numpy.ndarray of complex
        ``coefficients[i]`` has shape ``(multiplicity_i,)``, coefficient of ``t^k e^{p_i t}``.
    """

    poles: np.ndarray
    coefficients: tuple

    def __post_init__(self):
        terms = [(complex(p), [complex(v) for v in cs][::-1]) for p, cs in zip(self.poles, self.coefficients)]
        object.__setattr__(self, "_terms", terms)
        object.__setattr__(self, "_abs_terms", [(p.real, [abs(v) for v in cs]) for p, cs in terms])

    def scalar(self, t: float) -> float:
        """``x(t)`` for one time (fast, plain Python)."""
        y = 0j
        for p, cs in self._terms:
            acc = 0j
            for v in cs:
                acc = acc * t + v
            y += acc * cmath.exp(p * t)
        return y.real

    def scalar_bound(self, t: float) -> float:
        """:meth:`bound` for one time."""
        y = 0.0
        for re, cs in self._abs_terms:
            acc = 0.0
            for v in cs:
                acc = acc * t + v
            y += acc * math.exp(re * t)
        return y

    @property
    def multiplicities(self) -> np.ndarray:
        return np.array([len(c) for c in self.coefficients], int)

    @classmethod
    def from_rational(cls, num: Polynomial, den: Polynomial, cluster_tol: float = 1e-4,
                      roots: np.ndarray | None = None) -> "PoleResidueResponse":
        """Partial fractions of ``num(s)/den(s)`` (``deg num < deg den``), repeated poles included.

        Roots closer than ``cluster_tol * max(1, |p|)`` are treated as one repeated pole (numerical
        roots of an exact ``m``-fold root scatter by ~``eps^(1/m)``; their mean is accurate). For a
        pole ``p`` of multiplicity ``m`` and ``R(s) = den(s)/(s - p)^m`` the Laurent coefficients
        follow from the Taylor series of ``num/R`` about ``p`` (series division).
        """
        if den.degree() < 1 or num.degree() >= den.degree():
            raise ValueError("response must be a strictly proper rational function")
        r = _roots(den) if roots is None else np.asarray(roots, complex)
        groups: list[list[complex]] = []
        for z in r:
            for g in groups:
                if abs(z - g[0]) <= cluster_tol * max(1.0, abs(g[0])):
                    g.append(z)
                    break
            else:
                groups.append([z])
        centres = [complex(np.mean(g)) for g in groups]
        mult = [len(g) for g in groups]
        lead = complex(den.coef[-1])
        coefs = []
        for i, (p, m) in enumerate(zip(centres, mult)):
            rest = [lead]
            for j, (q, mj) in enumerate(zip(centres, mult)):
                if j != i:
                    for _ in range(mj):
                        rest = _pmul(rest, [-q, 1.0])
            a = _taylor(num.coef, p, m)
            b = _taylor(rest, p, m)
            h = np.zeros(m, complex)
            for k in range(m):
                h[k] = (a[k] - sum(b[j] * h[k - j] for j in range(1, k + 1))) / b[0]
            # h[k] multiplies 1/(s-p)^(m-k)  ->  t^(m-k-1)/(m-k-1)! e^{pt}
            coefs.append(np.array([h[m - 1 - n] / math.factorial(n) for n in range(m)], complex))
        return cls(np.array(centres, complex), tuple(coefs))

    def __call__(self, t) -> np.ndarray:
        """``x(t)``, real, same shape as ``t``."""
        t = np.asarray(t, float)
        y = np.zeros(t.shape, complex)
        for p, cs in zip(self.poles, self.coefficients):
            y += np.polyval(cs[::-1], t) * np.exp(p * t)
        return y.real

    def bound(self, t) -> np.ndarray:
        """Envelope ``sum |coef| t^k exp(Re(p) t) >= |x(t)|``."""
        t = np.asarray(t, float)
        y = np.zeros(t.shape, float)
        for p, cs in zip(self.poles, self.coefficients):
            y += np.polyval(np.abs(cs)[::-1], t) * np.exp(p.real * t)
        return y

    @property
    def abscissa(self) -> float:
        return float(np.max(self.poles.real))


def pade_response(c: float, dt: float, kp: float, lam: float, initial: InitialCondition = "rate",
                  history: History = "constant") -> PoleResidueResponse:
    """Free response of eq. 4.4 with the delay replaced by eq. 4.8, by partial fractions (eq. 4.11-4.15).

    Laplace transform of eq. 4.4 (``tau+ = 0``) with the chosen history, times ``m(s)``::

        Xi(s) = N(s) / Q(s),
        N = [(s + c) xi0 + xi0'] m + kp lam xi0 n - kp dt xi0   ("constant" history: xi = xi0 for t < 0)
        N = [(s + c) xi0 + xi0'] m + kp lam xi0 n               ("inactive": controller off for t < dt)

    (the ``-kp dt xi0`` term is ``-kp xi0 (m - n)/s``: the proportional feedback of the held history).
    For ``initial="rate"`` (``xi0 = 0``, ``xi0' = 1``) ``Xi = m/Q = G(s)``, the chapter's eq. 4.11.

    Parameters
    ----------
    c, dt, kp, lam : float
        Stroke units (see module docstring).
    initial : {"rate", "angle"}
    history : {"constant", "inactive"}

    Returns
    -------
    PoleResidueResponse
        ``xi+(t+)`` (deviation in units of the initial rate x 1 stroke, resp. of the initial angle).
    """
    c, dt, kp, lam = (finite("c", c), nonnegative_delay("dt", dt), finite("kp", kp), finite("lam", lam))
    x0, v0 = _initial(initial)
    history = _history(history)
    q = characteristic_polynomial(c, dt, kp, lam)
    d2 = dt * dt / 12.0
    m = [1.0, dt / 2, d2]
    n = [1.0, -dt / 2, d2]
    num = [u + kp * lam * x0 * w for u, w in zip(_pmul([c * x0 + v0, x0], m) + [0.0], n + [0.0, 0.0])]
    if history == "constant":
        num[0] -= kp * dt * x0
    num = Polynomial(np.real(num[:4])).trim() if dt > 0 else Polynomial([c * x0 + v0 + kp * lam * x0, x0])
    return PoleResidueResponse.from_rational(num, q)


# --------------------------------------------------------------------------------------------------
# restoring time (section 4.5.3)
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RestoringTime:
    """Restoring time: after ``t_rt`` the deviation stays within ``fraction`` of its maximum.

    Attributes
    ----------
    t_rt : float
        Restoring time (same unit as the response's time; strokes here), ``inf`` if unstable.
    peak : float
        Maximal ``|deviation|``.
    t_peak : float
        Time of the maximum.
    stable : bool
    """

    t_rt: float
    peak: float
    t_peak: float
    stable: bool


def restoring_time(response: PoleResidueResponse, fraction: float = RESTORING_FRACTION,
                   max_points: int = 400_000) -> RestoringTime:
    """Restoring time of an analytic response (section 4.5.3).

    The response is sampled with a step of ``0.05/max|p|`` up to a horizon beyond which the envelope
    :meth:`PoleResidueResponse.bound` stays below half the threshold (so no later excursion is
    missed); the peak and the last threshold crossing are then refined by bounded scalar search and
    Brent's method.
    """
    from scipy.optimize import brentq, minimize_scalar

    fraction = _fraction(fraction)
    alpha = response.abscissa
    if not alpha < -1e-12:
        return RestoringTime(math.inf, math.inf, math.inf, False)
    pmax = float(np.max(np.abs(response.poles)))
    h = 0.05 / pmax
    mmax = int(np.max(response.multiplicities))
    t_end = max(4.0 / -alpha, (mmax - 1) / -alpha, 20 * h)
    t_probe = np.linspace(0, t_end, 200)
    peak_probe = float(np.max(np.abs(response(t_probe))))
    for _ in range(60):
        if response.scalar_bound(t_end) < 0.5 * fraction * peak_probe:
            break
        t_end *= 1.3
    n = int(min(max_points, math.ceil(t_end / h) + 1))
    t = np.linspace(0.0, t_end, n)
    y = response(t)
    ay = np.abs(y)
    i = int(np.argmax(ay))
    peak, t_peak = float(ay[i]), float(t[i])
    if 0 < i < n - 1:
        res = minimize_scalar(lambda s: -abs(response.scalar(s)),
                              bounds=(t[i - 1], t[i + 1]), method="bounded", options={"xatol": 1e-12})
        if -res.fun > peak:
            peak, t_peak = float(-res.fun), float(res.x)
    thr = fraction * peak
    above = np.nonzero(ay > thr)[0]
    j = int(above[-1])
    if j >= n - 1:  # should not happen: the horizon guarantees decay below the threshold
        raise RuntimeError("restoring-time horizon too short")
    g = lambda s: abs(response.scalar(s)) - thr
    t_rt = brentq(g, t[j], t[j + 1], xtol=1e-12)
    return RestoringTime(float(t_rt), peak, t_peak, True)
