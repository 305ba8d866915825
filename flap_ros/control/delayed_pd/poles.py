"""Pade approximation, characteristic polynomial, poles and root locus of the delayed PD loop (eq. 4.4-4.10).

The delay is replaced by the second-order Pade approximation of eq. 4.8 (:func:`pade2`; the same rational
function as ``control.pade(dt, 2)``); eq. 4.7 times ``(s^2 + c s) m(s)`` is the quartic of
:func:`characteristic_polynomial`. The root locus over ``kp+`` is data (:class:`RootLocus`);
:func:`flap_ros.control.plots.plot_root_locus` draws it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numpy.polynomial import Polynomial

from flap_ros.control.delayed_pd.checks import nonnegative_delay, finite, positive_delay


# --------------------------------------------------------------------------------------------------
# Pade approximation and characteristic polynomial (eq. 4.7, 4.8)
# --------------------------------------------------------------------------------------------------
def pade2(delay: float) -> tuple[Polynomial, Polynomial]:
    """Second-order Pade approximation of ``exp(-delay s)`` (eq. 4.8).

    Parameters
    ----------
    delay : float
        Delay (any time unit; ``s`` is in the inverse unit), ``>= 0``.

    Returns
    -------
    n, m : numpy.polynomial.Polynomial
        ``n(s) = 1 - delay s/2 + delay^2 s^2/12`` and ``m(s) = 1 + delay s/2 + delay^2 s^2/12``
        (ascending coefficients), ``exp(-delay s) ~ n(s)/m(s)``. Note ``m - n = delay s``.
    """
    d = nonnegative_delay("delay", delay)
    return Polynomial([1.0, -d / 2, d * d / 12]), Polynomial([1.0, d / 2, d * d / 12])


def characteristic_polynomial(c: float, dt: float, kp: float, lam: float) -> Polynomial:
    """Quartic whose roots are the Pade-approximated closed-loop poles (eq. 4.7 with 4.8).

    ``Q(s) = (s^2 + c s) m(s) + kp (1 + lam s) n(s)`` with ``n/m`` of :func:`pade2`. For ``dt = 0`` it
    degenerates to the exact quadratic ``s^2 + (c + kp lam) s + kp``.

    Parameters
    ----------
    c, dt, kp, lam : float
        ``c+`` (1/stroke), ``dt+`` (strokes, ``>= 0``), ``kp+`` (1/stroke^2), ``lam+`` (strokes).

    Returns
    -------
    numpy.polynomial.Polynomial
        Ascending coefficients in ``s+`` (1/stroke); degree 4 for ``dt > 0``.

    Notes
    -----
    Expanded in ``s~ = s dt`` and multiplied by ``12/dt^2`` (derived here from 4.7 + 4.8; it is the basis
    of the triple-pole conditions 4.9-4.10, see :func:`tilde_coefficients`)::

        s~^4 + (6 + a + kd~) s~^3 + (12 + 6a + kp~ - 6 kd~) s~^2 + (12a - 6 kp~ + 12 kd~) s~ + 12 kp~

    with ``a = c dt``, ``kp~ = kp dt^2``, ``kd~ = kp lam dt``.
    """
    c = finite("c", c)
    dt = nonnegative_delay("dt", dt)
    kp = finite("kp", kp)
    lam = finite("lam", lam)
    if dt == 0:
        return Polynomial([kp, c + kp * lam, 1.0])
    d2 = dt * dt / 12.0
    # expansion of (s^2 + c s) m(s) + kp (1 + lam s) n(s); a test checks it against the polynomial
    # products and against control.pade
    return Polynomial([kp, c - kp * dt / 2 + kp * lam, 1.0 + c * dt / 2 + kp * d2 - kp * lam * dt / 2,
                       dt / 2 + c * d2 + kp * lam * d2, d2])


def tilde_coefficients(a: float, kp_t: float, kd_t: float) -> np.ndarray:
    """Monic quartic in ``s~ = s dt`` (hand expansion of eq. 4.7 x 4.8, see Notes of
    :func:`characteristic_polynomial`), descending coefficients, shape (5,).

    Parameters
    ----------
    a : float
        ``c+ dt+`` (dimensionless).
    kp_t, kd_t : float
        ``kp~ = kp+ dt+^2`` and ``kd~ = kp+ lam+ dt+`` (dimensionless).

    Notes
    -----
    Comparing with ``(s~ - s~1)(s~ - s~2)^3`` (eq. 4.9) gives the four conditions of eq. 4.10 with the
    signs derived here::

        6 + kd~ + a                 = -(s~1 + 3 s~2)        (4.10 prints the right side without the minus)
        12 + kp~ - 6 kd~ + 6 a      = 3 s~2^2 + 3 s~1 s~2
        -6 kp~ + 12 kd~ + 12 a      = -3 s~2^2 s~1 - s~2^3
        12 kp~                      = s~1 s~2^3
    """
    return np.array([1.0, 6 + a + kd_t, 12 + 6 * a + kp_t - 6 * kd_t, 12 * a - 6 * kp_t + 12 * kd_t,
                     12 * kp_t])


def _roots(poly: Polynomial) -> np.ndarray:
    r = np.roots(poly.coef[::-1]) if poly.degree() > 0 else np.array([], complex)
    r = np.asarray(r, dtype=complex)
    return r[np.lexsort((-r.imag, -r.real))]


def poles(c: float, dt: float, kp: float, lam: float) -> np.ndarray:
    """Pade-approximated closed-loop poles of eq. 4.4 (roots of :func:`characteristic_polynomial`).

    Returns
    -------
    numpy.ndarray of complex, shape (4,) (shape (2,) for ``dt = 0``)
        ``s+`` in 1/stroke, sorted by descending real part (the dominant pole first).
    """
    return _roots(characteristic_polynomial(c, dt, kp, lam))


def spectral_abscissa(p: np.ndarray) -> float:
    """Largest real part of the poles ``p`` (the dominant pole's real part)."""
    return float(np.max(np.real(p)))


def closed_loop_time(p: np.ndarray) -> float:
    """Closed-loop time constant ``t_CL = 1/|Re(p_dominant)|`` (section 4.3); ``inf`` if not stable."""
    alpha = spectral_abscissa(p)
    return 1.0 / -alpha if alpha < 0 else math.inf


def pole_pairs(p: np.ndarray) -> list[list[float]]:
    return [[float(z.real), float(z.imag)] for z in np.asarray(p, complex)]


# --------------------------------------------------------------------------------------------------
# root locus
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RootLocus:
    """Root locus of eq. 4.7 over the proportional gain for fixed ``lam+`` (Fig. 4.2, 4.4b).

    Attributes
    ----------
    c, dt, lam : float
        System and controller time constant (stroke units).
    kp : numpy.ndarray, shape (n,)
        Swept ``kp+`` (1/stroke^2), ascending, starting at 0.
    poles : numpy.ndarray of complex, shape (n, 4)
        Poles for each ``kp`` (1/stroke), each row sorted by descending real part.
    open_loop_poles : numpy.ndarray of complex, shape (4,)
        ``kp = 0`` end points (roots of ``(s^2 + c s) m(s)``; marked x).
    zeros : numpy.ndarray of complex, shape (3,)
        ``kp -> inf`` end points (roots of ``(1 + lam s) n(s)``; marked o); the fourth branch goes to
        infinity.
    """

    c: float
    dt: float
    lam: float
    kp: np.ndarray
    poles: np.ndarray
    open_loop_poles: np.ndarray
    zeros: np.ndarray


def root_locus(c: float, dt: float, lam: float, kp: Sequence[float] | None = None,
               kp_ref: float | None = None) -> RootLocus:
    """Sweep ``kp+`` from 0 to (practically) infinity for given ``lam+`` (section 4.3).

    Parameters
    ----------
    c, dt, lam : float
        ``c+`` (1/stroke), ``dt+`` (strokes, > 0), ``lam+`` (strokes).
    kp : sequence of float, optional
        Gains to evaluate (1/stroke^2). Default: 0 and 600 log-spaced values over ``[1e-4, 1e3] kp_ref``.
    kp_ref : float, optional
        Scale of the default sweep; default ``1/dt^2``.
    """
    c = finite("c", c)
    dt = positive_delay("dt", dt)
    lam = finite("lam", lam)
    if kp is None:
        ref = 1.0 / dt ** 2 if kp_ref is None else finite("kp_ref", kp_ref)
        kp = np.concatenate([[0.0], np.geomspace(1e-4, 1e3, 600) * ref])
    kp = np.sort(np.asarray([finite("kp", k) for k in kp], float))
    rows = np.array([poles(c, dt, k, lam) for k in kp])
    n, m = pade2(dt)
    ol = _roots(Polynomial([0.0, c, 1.0]) * m)
    zeros = _roots(Polynomial([1.0, lam]) * n)
    return RootLocus(c, dt, lam, kp, rows, ol, zeros)
