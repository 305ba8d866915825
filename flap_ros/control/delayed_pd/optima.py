"""Optimal delayed-PD gains: the closed-loop-time-constant optimum (section 4.3, two independent
methods), the restoring-time optima with and without the three-equal-real-parts constraint (section
4.5.3), the P-only optimum (eq. 4.25-4.26) and the ``(t_CL, t_RT)`` map of Fig. 4.6c-d.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
from numpy.polynomial import Polynomial

from flap_ros.bags.signals import RESTORING_FRACTION
from flap_ros.control.delayed_pd.checks import History, InitialCondition, finite, positive_delay
from flap_ros.control.delayed_pd.poles import pole_pairs, closed_loop_time, pade2, poles, spectral_abscissa
from flap_ros.control.delayed_pd.response import _taylor, pade_response, restoring_time


# --------------------------------------------------------------------------------------------------
# closed-loop-time-constant optimum (section 4.3)
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ClosedLoopOptimum:
    """Minimal closed-loop time constant ``t_CL+* = min 1/|Re p_dominant|`` over ``(kp+, lam+)``.

    Attributes
    ----------
    kp, lam : float
        Optimal ``kp+`` (1/stroke^2) and ``lam+`` (strokes).
    t_cl : float
        ``t_CL+`` (strokes); ``inf`` if no stabilising optimum.
    poles : numpy.ndarray of complex, shape (4,)
        Closed-loop poles (1/stroke), dominant first.
    stable : bool
        All poles in the open left half plane.
    method : str
        ``"numeric"`` or ``"triple_pole"``.
    """

    kp: float
    lam: float
    t_cl: float
    poles: np.ndarray
    stable: bool
    method: str

    def to_dict(self) -> dict:
        return {"kp": self.kp, "lam": self.lam, "t_cl": self.t_cl, "poles": pole_pairs(self.poles),
                "stable": self.stable, "method": self.method}


def _triple_pole_candidates(a: float) -> list[tuple[float, float, float, float]]:
    """Solutions of eq. 4.9 in ``s~``: ``(s~2, kp~, kd~, s~1)`` with ``s~2`` a triple root.

    A triple root at ``s2`` of ``Q~(s) = A(s) + kp~ B(s) + kd~ C(s)`` (``A = (s^2 + a s)(12 + 6 s + s^2)``,
    ``B = 12 - 6 s + s^2``, ``C = s B``) means ``Q~ = Q~' = Q~'' = 0`` at ``s2``. The first two fix
    ``(kp~, kd~)`` linearly; the third is then a polynomial in ``s2`` alone. ``s~1`` follows from the
    ``s~^3`` coefficient (first line of eq. 4.10, sign as derived in :func:`tilde_coefficients`).
    """
    A = Polynomial([0.0, a, 1.0]) * Polynomial([12.0, 6.0, 1.0])
    B = Polynomial([12.0, -6.0, 1.0])
    C = Polynomial([0.0, 1.0]) * B
    A1, A2, B1, B2, C1, C2 = A.deriv(), A.deriv(2), B.deriv(), B.deriv(2), C.deriv(), C.deriv(2)
    det = B * C1 - B1 * C
    num_kp = -(A * C1 - A1 * C)
    num_kd = -(B * A1 - B1 * A)
    g = det * A2 + B2 * num_kp + C2 * num_kd
    out = []
    for r in g.roots():
        if abs(r.imag) > 1e-9 * max(1.0, abs(r)):
            continue
        s2 = float(r.real)
        dv = det(s2)
        if abs(dv) < 1e-300:
            continue
        kp_t = float(num_kp(s2) / dv)
        kd_t = float(num_kd(s2) / dv)
        s1 = -(6.0 + a + kd_t) - 3.0 * s2
        out.append((s2, kp_t, kd_t, s1))
    return out


def _triple_pole_optimum(c: float, dt: float) -> ClosedLoopOptimum:
    a = c * dt
    valid = [cand for cand in _triple_pole_candidates(a)
             if cand[1] > 0 and cand[2] > 0 and cand[3] < cand[0] < 0]
    if not valid:
        raise ValueError(f"no stabilising triple-pole configuration (eq. 4.9) for c+ = {c!r}, dt+ = {dt!r}")
    s2, kp_t, kd_t, s1 = min(valid, key=lambda x: x[0])
    kp = kp_t / dt ** 2
    lam = kd_t * dt / kp_t
    p = np.array([s2, s2, s2, s1], complex) / dt
    return ClosedLoopOptimum(kp, lam, dt / -s2, p, True, "triple_pole")


def _minimise_abscissa(fun: Callable[[np.ndarray], float], grid: Sequence[np.ndarray]) -> tuple[np.ndarray, float]:
    from scipy.optimize import minimize

    mesh = np.meshgrid(*grid, indexing="ij")
    pts = np.stack([m.ravel() for m in mesh], axis=1)
    vals = np.array([fun(x) for x in pts])
    x0 = pts[int(np.argmin(vals))]
    best = (x0, float(np.min(vals)))
    for _ in range(2):  # Nelder-Mead restarted once from its own result (standard practice)
        res = minimize(fun, best[0], method="Nelder-Mead",
                       options={"xatol": 1e-10, "fatol": 1e-13, "maxfev": 3000})
        if res.fun < best[1] - 1e-15:
            best = (res.x, float(res.fun))
        else:
            break
    return best


def closed_loop_optimum(c: float, dt: float, method: str = "triple_pole") -> ClosedLoopOptimum:
    """Gains minimising the closed-loop time constant of eq. 4.4 (section 4.3).

    Parameters
    ----------
    c : float
        Aerodynamic damping ``c+`` (1/stroke); may be negative (passively unstable).
    dt : float
        Feedback delay ``dt+`` (strokes), ``> 0``.
    method : {"triple_pole", "numeric"}
        ``"triple_pole"``: solve eq. 4.9-4.10 (three identical real poles ``s~2`` dominating a fourth
        ``s~1 < s~2``) exactly, see :func:`_triple_pole_candidates`; ``t_CL = dt / (-s~2)`` (the thesis
        prints ``dt/(-s~1)``, an index slip: ``s~2`` is the dominant pole). ``"numeric"``: minimise the
        dominant real part of the Pade quartic directly over ``(log kp~, log kd~)`` (grid, then
        Nelder-Mead), with no use of the triple-pole structure. The two agree (tests).

    Returns
    -------
    ClosedLoopOptimum
        The triple-pole method raises ``ValueError`` when no stabilising configuration exists; the
        numeric one returns ``stable=False`` and ``t_cl=inf`` then.
    """
    c = finite("c", c)
    dt = positive_delay("dt", dt)
    if method == "triple_pole":
        return _triple_pole_optimum(c, dt)
    if method != "numeric":
        raise ValueError(f"method must be 'triple_pole' or 'numeric', got {method!r}")

    def fun(x):  # x = (ln kp~, ln kd~)
        kp = math.exp(x[0]) / dt ** 2
        lam = math.exp(x[1]) * dt / math.exp(x[0])
        return spectral_abscissa(poles(c, dt, kp, lam)) * dt

    grid = (np.log(np.geomspace(1e-3, 30, 28)), np.log(np.geomspace(1e-2, 30, 24)))
    x, _ = _minimise_abscissa(fun, grid)
    kp = math.exp(x[0]) / dt ** 2
    lam = math.exp(x[1]) * dt / math.exp(x[0])
    p = poles(c, dt, kp, lam)
    t_cl = closed_loop_time(p)
    return ClosedLoopOptimum(kp, lam, t_cl, p, bool(math.isfinite(t_cl)), "numeric")


# --------------------------------------------------------------------------------------------------
# evaluation and restoring-time optima
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Evaluation:
    """``t_CL``, ``t_RT`` and poles of given gains (stroke units)."""

    kp: float
    lam: float
    t_cl: float
    t_rt: float
    poles: np.ndarray
    stable: bool

    def to_dict(self) -> dict:
        return {"kp": self.kp, "lam": self.lam, "t_cl": self.t_cl, "t_rt": self.t_rt,
                "poles": pole_pairs(self.poles), "stable": self.stable}


def evaluate(c: float, dt: float, kp: float, lam: float, initial: InitialCondition = "rate",
             history: History = "constant", fraction: float = RESTORING_FRACTION) -> Evaluation:
    """Closed-loop time constant and Pade restoring time of given gains."""
    p = poles(c, dt, kp, lam)
    t_cl = closed_loop_time(p)
    if not math.isfinite(t_cl):
        return Evaluation(float(kp), float(lam), math.inf, math.inf, p, False)
    rt = restoring_time(pade_response(c, dt, kp, lam, initial, history), fraction)
    return Evaluation(float(kp), float(lam), t_cl, rt.t_rt, p, rt.stable)


def _trt(c, dt, kp, lam, initial, history, fraction) -> float:
    if not (kp > 0 and lam >= 0):
        return math.inf
    p = poles(c, dt, kp, lam)
    if spectral_abscissa(p) >= -1e-9:
        return math.inf
    return restoring_time(pade_response(c, dt, kp, lam, initial, history), fraction).t_rt


@dataclass(frozen=True)
class RestoringOptimum:
    """Gains minimising the restoring time (section 4.5.3).

    Attributes
    ----------
    kp, lam : float
        ``kp+`` (1/stroke^2), ``lam+`` (strokes).
    t_rt : float
        Pade restoring time (strokes).
    t_cl : float
        Closed-loop time constant of these gains (strokes).
    poles : numpy.ndarray of complex, shape (4,)
    stable : bool
    constrained : bool
        True for the three-equal-real-parts family.
    sigma : float or None
        Common real part of the three poles (constrained case), 1/stroke.
    """

    kp: float
    lam: float
    t_rt: float
    t_cl: float
    poles: np.ndarray
    stable: bool
    constrained: bool
    sigma: float | None = None

    def to_dict(self) -> dict:
        d = {"kp": self.kp, "lam": self.lam, "t_rt": self.t_rt, "t_cl": self.t_cl,
             "poles": pole_pairs(self.poles), "stable": self.stable}
        if self.sigma is not None:
            d["sigma"] = self.sigma
        return d


def three_pole_family(c: float, dt: float, sigma: float) -> list[tuple[float, float, float, float]]:
    """Gains for which three Pade poles share the real part ``sigma`` (section 4.5.3 constraint).

    The constraint is one condition on ``(kp, lam)``, so the admissible gains form a curve. It is not
    a graph over ``lam`` (it folds back), so it is parametrised by ``sigma`` itself: with
    ``Q(sigma + x) = sum q_k x^k`` the poles are ``sigma, sigma +- i omega`` and ``s4`` iff
    ``q_0 = 0`` and ``q_1 q_4 = q_2 q_3`` (then ``omega^2 = q_2/q_4``, ``s4 = sigma - q_3/q_4``).
    ``Q = A + kp B0 + (kp lam) B1`` is affine in ``u = kp``, ``w = kp lam``, so ``q_0 = 0`` gives ``u(w)``
    and the second condition is a quadratic in ``w``.

    Parameters
    ----------
    c, dt : float
        Stroke units, ``dt > 0``.
    sigma : float
        Common real part (1/stroke), ``< 0``.

    Returns
    -------
    list of (kp, lam, omega, s4)
        Admissible solutions: ``kp > 0``, ``lam >= 0``, a genuine complex pair (``omega > 0``) and
        the fourth pole left of the trio (``s4 < sigma``, so the trio is dominant).
    """
    c = finite("c", c)
    dt = positive_delay("dt", dt)
    sigma = finite("sigma", sigma)
    n, m = pade2(dt)
    A = Polynomial([0.0, c, 1.0]) * m
    B0 = n
    B1 = Polynomial([0.0, 1.0]) * n
    a, b0, b1 = (_taylor(P.coef, sigma, 5).real for P in (A, B0, B1))
    al = a - a[0] * b0 / b0[0]
    be = b1 - b1[0] * b0 / b0[0]
    q4 = al[4]
    c2 = -be[2] * be[3]
    c1 = be[1] * q4 - (al[2] * be[3] + be[2] * al[3])
    c0 = al[1] * q4 - al[2] * al[3]
    out = []
    for w in np.roots([c2, c1, c0]):
        if abs(w.imag) > 1e-10 * max(1.0, abs(w)):
            continue
        w = float(w.real)
        u = -(a[0] + w * b1[0]) / b0[0]
        q = al + w * be
        if not (u > 0 and w >= 0):
            continue
        om2, bb = q[2] / q[4], q[3] / q[4]
        if om2 <= 0 or bb <= 0:
            continue
        out.append((float(u), float(w / u), float(math.sqrt(om2)), float(sigma - bb)))
    return out


def restoring_optimum_constrained(c: float, dt: float, initial: InitialCondition = "rate",
                                  history: History = "constant", fraction: float = RESTORING_FRACTION,
                                  n_grid: int = 240) -> RestoringOptimum:
    """Minimal restoring time on the three-equal-real-parts family (section 4.5.3, ``kp+RT, lam+RT``).

    The family (:func:`three_pole_family`) is swept over ``sigma`` from the triple-pole optimum
    ``sigma_CL`` (where the family starts, with ``omega = 0``) towards 0, on every branch; the best
    grid point is refined by bounded scalar minimisation between its neighbours (the restoring time
    is piecewise continuous: it jumps where an overshoot lobe crosses the threshold, so a local
    continuous optimiser alone would not do).
    """
    from scipy.optimize import minimize_scalar

    c = finite("c", c)
    dt = positive_delay("dt", dt)
    cl = _triple_pole_optimum(c, dt)
    s_cl = float(cl.poles[0].real)
    sig = s_cl * (1.0 - np.linspace(0.0, 0.97, n_grid + 1)[1:])
    best = None  # (t_rt, sigma_index, branch)
    table = []
    for i, s in enumerate(sig):
        sols = three_pole_family(c, dt, s)
        table.append(sols)
        for b, (kp, lam, _om, _s4) in enumerate(sols):
            t = _trt(c, dt, kp, lam, initial, history, fraction)
            if best is None or t < best[0]:
                best = (t, i, b)
    if best is None or not math.isfinite(best[0]):
        raise ValueError(f"no stable member of the three-equal-real-parts family for c+={c}, dt+={dt}")
    _, i, b = best

    def on_branch(s):
        sols = three_pole_family(c, dt, s)
        if not sols:
            return None
        ref = table[i][b]
        return min(sols, key=lambda z: abs(z[0] - ref[0]) + abs(z[1] - ref[1]))

    def f(s):
        z = on_branch(s)
        return math.inf if z is None else _trt(c, dt, z[0], z[1], initial, history, fraction)

    lo = sig[max(i - 1, 0)]
    hi = sig[min(i + 1, len(sig) - 1)]
    s_best, t_best = float(sig[i]), best[0]
    if lo != hi:
        res = minimize_scalar(f, bounds=(min(lo, hi), max(lo, hi)), method="bounded",
                              options={"xatol": 1e-10})
        if res.fun < t_best:
            s_best, t_best = float(res.x), float(res.fun)
    kp, lam, _om, _s4 = on_branch(s_best) if s_best != sig[i] else table[i][b]
    p = poles(c, dt, kp, lam)
    return RestoringOptimum(kp, lam, t_best, closed_loop_time(p), p, True, True, s_best)


def restoring_optimum_unconstrained(c: float, dt: float, initial: InitialCondition = "rate",
                                    history: History = "constant", fraction: float = RESTORING_FRACTION,
                                    seed: int = 0, maxiter: int = 60) -> RestoringOptimum:
    """Minimal restoring time over all stabilising ``(kp+, lam+)`` (no pole constraint).

    Seeded, deterministic ``scipy.optimize.differential_evolution`` over
    ``kp in [0.05, 6] kp_CL``, ``lam in [0.05, 5] lam_CL`` (the box is widened if the optimum touches
    it), followed by a Nelder-Mead polish that is kept only if it improves.
    """
    from scipy.optimize import differential_evolution, minimize

    c = finite("c", c)
    dt = positive_delay("dt", dt)
    cl = _triple_pole_optimum(c, dt)
    lo_k, hi_k, lo_l, hi_l = 0.05, 6.0, 0.05, 5.0

    def f(x):
        t = _trt(c, dt, x[0], x[1], initial, history, fraction)
        return t if math.isfinite(t) else 1e6

    for _attempt in range(3):
        bounds = [(lo_k * cl.kp, hi_k * cl.kp), (lo_l * cl.lam, hi_l * cl.lam)]
        res = differential_evolution(f, bounds, seed=seed, tol=1e-9, atol=1e-9, polish=False,
                                     maxiter=maxiter, popsize=15, init="sobol")
        x, fx = res.x, float(res.fun)
        nm = minimize(f, x, method="Nelder-Mead", options={"xatol": 1e-10, "fatol": 1e-10, "maxiter": 400})
        if nm.fun < fx and nm.x[0] > 0 and nm.x[1] >= 0:
            x, fx = nm.x, float(nm.fun)
        touch_k = x[0] > 0.98 * bounds[0][1]
        touch_l = x[1] > 0.98 * bounds[1][1]
        if not (touch_k or touch_l):
            break
        hi_k *= 3 if touch_k else 1
        hi_l *= 3 if touch_l else 1
    kp, lam = float(x[0]), float(x[1])
    p = poles(c, dt, kp, lam)
    stable = fx < 1e6
    return RestoringOptimum(kp, lam, fx if stable else math.inf, closed_loop_time(p), p, stable, False)


# --------------------------------------------------------------------------------------------------
# P-only control (eq. 4.25-4.26)
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class POnlyOptimum:
    """Proportional-only control minimising ``t_CL`` (eq. 4.25-4.26, ``lam+ = 0``)."""

    kp: float
    t_cl: float
    poles: np.ndarray
    stable: bool

    def to_dict(self) -> dict:
        return {"kp": self.kp, "t_cl": self.t_cl, "poles": pole_pairs(self.poles), "stable": self.stable}


def p_only_optimum(c: float, dt: float) -> POnlyOptimum:
    """Minimise the dominant real part of eq. 4.26 (Pade) over ``kp+`` alone (grid + bounded search)."""
    from scipy.optimize import minimize_scalar

    c = finite("c", c)
    dt = positive_delay("dt", dt)
    grid = np.geomspace(1e-4, 30.0, 400) / dt ** 2
    vals = np.array([spectral_abscissa(poles(c, dt, k, 0.0)) for k in grid])
    i = int(np.argmin(vals))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
    res = minimize_scalar(lambda lk: spectral_abscissa(poles(c, dt, math.exp(lk), 0.0)),
                          bounds=(math.log(lo), math.log(hi)), method="bounded", options={"xatol": 1e-12})
    kp = math.exp(res.x) if res.fun <= vals[i] else float(grid[i])
    p = poles(c, dt, kp, 0.0)
    t_cl = closed_loop_time(p)
    return POnlyOptimum(kp, t_cl, p, bool(math.isfinite(t_cl)))


# --------------------------------------------------------------------------------------------------
# (t_CL, t_RT) map (Fig. 4.6c-d, 4.7, 4.9)
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PerformanceMap:
    """``t_CL`` and ``t_RT`` over a grid of gains (nan where unstable).

    Attributes
    ----------
    kp : numpy.ndarray, shape (nk,)
    lam : numpy.ndarray, shape (nl,)
    t_cl, t_rt : numpy.ndarray, shape (nk, nl)
        Strokes; ``nan`` marks unstable gains.
    """

    c: float
    dt: float
    kp: np.ndarray
    lam: np.ndarray
    t_cl: np.ndarray
    t_rt: np.ndarray


def performance_map(c: float, dt: float, kp: Sequence[float] | None = None,
                    lam: Sequence[float] | None = None, initial: InitialCondition = "rate",
                    history: History = "constant", fraction: float = RESTORING_FRACTION,
                    n: int = 36) -> PerformanceMap:
    """Sweep the gains (default: log grids ``[0.1, 5] kp_CL`` x ``[0.1, 4] lam_CL``)."""
    c = finite("c", c)
    dt = positive_delay("dt", dt)
    if kp is None or lam is None:
        cl = _triple_pole_optimum(c, dt)
        kp = np.geomspace(0.1, 5.0, n) * cl.kp if kp is None else kp
        lam = np.geomspace(0.1, 4.0, n) * cl.lam if lam is None else lam
    kp = np.asarray(kp, float)
    lam = np.asarray(lam, float)
    tcl = np.full((kp.size, lam.size), np.nan)
    trt = np.full((kp.size, lam.size), np.nan)
    for i, k in enumerate(kp):
        for j, l in enumerate(lam):
            e = evaluate(c, dt, k, l, initial, history, fraction)
            if e.stable:
                tcl[i, j], trt[i, j] = e.t_cl, e.t_rt
    return PerformanceMap(c, dt, kp, lam, tcl, trt)
