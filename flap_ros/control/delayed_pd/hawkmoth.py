"""The coupled pitch/forward model of the hawkmoth with separate angle and rate delays (section 4.6.2,
eq. 4.20-4.24).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.polynomial import Polynomial

from flap_ros.bags.signals import RESTORING_FRACTION
from flap_ros.control.delayed_pd.checks import History, nonnegative_delay, finite, _history
from flap_ros.control.delayed_pd.dde import integrate_linear_dde
from flap_ros.control.delayed_pd.optima import ClosedLoopOptimum, RestoringOptimum, _minimise_abscissa
from flap_ros.control.delayed_pd.poles import _roots, closed_loop_time, pade2, spectral_abscissa
from flap_ros.control.delayed_pd.response import PoleResidueResponse, RestoringTime, restoring_time


# --------------------------------------------------------------------------------------------------
# coupled hawkmoth pitch / forward model (section 4.6.2, eq. 4.20-4.24)
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class HawkmothModel:
    """Longitudinal hawkmoth model of Cheng, Deng et al. (2011) as used in section 4.6.2.

    Eq. 4.20-4.21 with ``sin(theta - theta0) ~ theta - theta0`` and no delay on the gravity term::

        x''     = -(k_x/m) x' + g theta
        theta'' = -(k_p/I) theta(t - dt_theta) - (k_d/I) theta'(t - dt_rate) - (M_theta/I) theta'
                  - (k_x^theta/I) x'

    (``theta`` is the deviation from ``theta0``; eq. 4.21 as printed carries ``dt_theta`` on both
    feedback terms, an OCR slip: its own text defines separate delays for angle and rate.)
    Nondimensional with ``t+ = t/T``, ``v+ = x'/(g T)``::

        v+'     = -a+ v+ + theta
        theta'' = -c+ theta' - kappa+ v+ - kp+ [theta(t - dt_theta+) + lam+ theta'(t - dt_rate+)]

    ``c+ = M_theta T/I``, ``a+ = k_x T/m``, ``kappa+ = g k_x^theta T^3/I``, ``kp+ = k_p T^2/I``,
    ``lam+ = k_d/(T k_p)``. Characteristic equation 4.24 times ``(s + a)`` and both Pade denominators
    (degree 7): ``[(s^2 + c s) m1 m2 + kp n1 m2 + kp lam s n2 m1](s + a) + kappa m1 m2``.

    Attributes
    ----------
    c, a, kappa : float
        Nondimensional coefficients (stroke units).
    dt_angle, dt_rate : float
        Delays of the angle and rate feedback (strokes).
    """

    c: float
    a: float
    kappa: float
    dt_angle: float
    dt_rate: float

    def __post_init__(self):
        for name in ("c", "a", "kappa"):
            finite(name, getattr(self, name))
        nonnegative_delay("dt_angle", self.dt_angle)
        nonnegative_delay("dt_rate", self.dt_rate)

    @classmethod
    def from_physical(cls, inertia: float, mass: float, m_theta: float, kx_theta: float, kx: float,
                      period: float, dt_angle: float, dt_rate: float, g: float = 9.81) -> "HawkmothModel":
        """From SI parameters (kg m^2, kg, N m s, N s, N s/m, s) and delays in strokes."""
        vals = {k: finite(k, v) for k, v in dict(inertia=inertia, mass=mass, period=period, g=g).items()}
        for k, v in vals.items():
            if v <= 0:
                raise ValueError(f"{k} must be > 0, got {v}")
        T, I, m = vals["period"], vals["inertia"], vals["mass"]
        return cls(c=finite("m_theta", m_theta) * T / I, a=finite("kx", kx) * T / m,
                   kappa=vals["g"] * finite("kx_theta", kx_theta) * T ** 3 / I,
                   dt_angle=dt_angle, dt_rate=dt_rate)

    def _parts(self, kp: float, lam: float):
        n1, m1 = pade2(self.dt_angle)
        n2, m2 = pade2(self.dt_rate)
        s = Polynomial([0.0, 1.0])
        inner = Polynomial([0.0, self.c, 1.0]) * m1 * m2 + kp * n1 * m2 + kp * lam * s * n2 * m1
        return n1, m1, n2, m2, inner

    def characteristic_polynomial(self, kp: float, lam: float) -> Polynomial:
        """Degree-7 polynomial of eq. 4.24 with Pade on both delays (ascending, ``s+`` in 1/stroke)."""
        kp, lam = finite("kp", kp), finite("lam", lam)
        _n1, m1, _n2, m2, inner = self._parts(kp, lam)
        return inner * Polynomial([self.a, 1.0]) + self.kappa * m1 * m2

    def poles(self, kp: float, lam: float) -> np.ndarray:
        """Closed-loop poles (1/stroke), dominant first."""
        return _roots(self.characteristic_polynomial(kp, lam))

    def response(self, kp: float, lam: float, theta0: float = 0.0, rate0: float = 1.0, v0: float = 0.0,
                 output: Literal["velocity", "pitch"] = "velocity",
                 history: History = "constant") -> PoleResidueResponse:
        """Pade response of ``v+`` (default, the quantity of the hawkmoth restoring time) or ``theta``.

        Laplace transform (constant history)::

            R(s)  = (s + c) th0 + th0' - kp th0 (1 - e1)/s + kp lam th0 e2
            H(s)  = (s^2 + c s + kp e1 + kp lam s e2)(s + a) + kappa
            V(s)  = [v0 (s^2 + c s + kp e1 + kp lam s e2) + R] / H
            Th(s) = [R (s + a) - kappa v0] / H

        with ``e1, e2`` the delay exponentials, then replaced by eq. 4.8.
        """
        kp, lam = finite("kp", kp), finite("lam", lam)
        th0, r0, v0 = finite("theta0", theta0), finite("rate0", rate0), finite("v0", v0)
        n1, m1, n2, m2, inner = self._parts(kp, lam)
        mm = m1 * m2
        R = (Polynomial([self.c, 1.0]) * th0 + r0) * mm + kp * lam * th0 * n2 * m1
        if _history(history) == "constant":
            R = R - kp * th0 * self.dt_angle * m2
        H = inner * Polynomial([self.a, 1.0]) + self.kappa * mm
        if output == "velocity":
            num = v0 * inner + R
        elif output == "pitch":
            num = R * Polynomial([self.a, 1.0]) - self.kappa * v0 * mm
        else:
            raise ValueError(f"output must be 'velocity' or 'pitch', got {output!r}")
        return PoleResidueResponse.from_rational(num, H)

    def simulate(self, kp: float, lam: float, t_end: float, theta0: float = 0.0, rate0: float = 1.0,
                 v0: float = 0.0, history: History = "constant", step: float = 1 / 400):
        """Exact DDE (two delays) by the method of steps; state ``(v+, theta, theta')``.

        Returns
        -------
        t : numpy.ndarray, shape (N+1,)
        x : numpy.ndarray, shape (N+1, 3)
        """
        kp, lam = finite("kp", kp), finite("lam", lam)
        x0 = [float(v0), float(theta0), float(rate0)]
        xh = [float(v0), float(theta0), 0.0] if _history(history) == "constant" else [0.0, 0.0, 0.0]
        A = [[-self.a, 1.0, 0.0], [0.0, 0.0, 1.0], [-self.kappa, 0.0, -self.c]]
        A1 = [[0.0] * 3, [0.0] * 3, [0.0, -kp, 0.0]]
        A2 = [[0.0] * 3, [0.0] * 3, [0.0, 0.0, -kp * lam]]
        return integrate_linear_dde(A, [(A1, self.dt_angle), (A2, self.dt_rate)], x0, xh, t_end, step)

    def restoring_time(self, kp: float, lam: float, fraction: float = RESTORING_FRACTION,
                       **ic) -> RestoringTime:
        """Restoring time of the forward velocity (section 4.6.2 definition)."""
        if spectral_abscissa(self.poles(kp, lam)) >= -1e-9:
            return RestoringTime(math.inf, math.inf, math.inf, False)
        return restoring_time(self.response(kp, lam, **ic), fraction)

    def closed_loop_optimum(self) -> ClosedLoopOptimum:
        """Minimise the dominant real part of the degree-7 polynomial over ``(kp+, lam+)`` (numeric)."""
        def fun(x):
            return spectral_abscissa(self.poles(math.exp(x[0]), math.exp(x[1])))

        grid = (np.log(np.geomspace(1e-3, 30, 40)), np.log(np.geomspace(1e-2, 30, 36)))
        x, _ = _minimise_abscissa(fun, grid)
        kp, lam = math.exp(x[0]), math.exp(x[1])
        p = self.poles(kp, lam)
        t_cl = closed_loop_time(p)
        return ClosedLoopOptimum(kp, lam, t_cl, p, bool(math.isfinite(t_cl)), "numeric")

    def restoring_optimum(self, fraction: float = RESTORING_FRACTION, seed: int = 0, maxiter: int = 60,
                          **ic) -> RestoringOptimum:
        """Unconstrained minimal restoring time of the forward velocity (seeded differential evolution)."""
        from scipy.optimize import differential_evolution

        cl = self.closed_loop_optimum()

        def f(x):
            t = self.restoring_time(x[0], x[1], fraction, **ic).t_rt
            return t if math.isfinite(t) else 1e6

        bounds = [(0.05 * cl.kp, 6 * cl.kp), (0.05 * cl.lam, 5 * cl.lam)]
        res = differential_evolution(f, bounds, seed=seed, tol=1e-9, atol=1e-9, polish=False,
                                     maxiter=maxiter, init="sobol")
        kp, lam = float(res.x[0]), float(res.x[1])
        p = self.poles(kp, lam)
        stable = res.fun < 1e6
        return RestoringOptimum(kp, lam, float(res.fun) if stable else math.inf, closed_loop_time(p), p,
                                stable, False)
