"""The exact delay-differential equation of the loop (eq. 4.4), integrated by the method of steps: the
independent reference for the Pade responses.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from flap_ros.control.delayed_pd.checks import History, InitialCondition, nonnegative_delay, finite, _history, _initial


# --------------------------------------------------------------------------------------------------
# exact delay-differential equation: method of steps
# --------------------------------------------------------------------------------------------------
def _steps_for(delays: Sequence[float], step: float) -> tuple[float, list[int]]:
    pos = [d for d in delays if d > 0]
    if not pos:
        return step, [0 for _ in delays]
    dmin = min(pos)
    n0 = max(1, math.ceil(dmin / step - 1e-9))
    for n in range(n0, 64 * n0 + 1):
        h = dmin / n
        ks = [d / h for d in delays]
        if all(abs(k - round(k)) < 1e-9 * max(1.0, k) for k in ks):
            return h, [int(round(k)) for k in ks]
    raise ValueError(f"no step near {step} makes all delays {list(delays)} integer multiples of it")


def integrate_linear_dde(A: np.ndarray, delayed: Sequence[tuple[np.ndarray, float]], x0: Sequence[float],
                         x_history: Sequence[float], t_end: float, step: float = 1 / 400):
    """Integrate ``x'(t) = A x(t) + sum_j A_j x(t - d_j)`` by the method of steps.

    Classical RK4 with a step ``h`` chosen (close to ``step``) so that every delay is an integer
    number of steps; the delayed state at the RK4 half-step is the cubic Hermite interpolant of the
    stored grid solution and its derivative (one-sided derivatives are stored at every node, so the
    derivative jumps that the delay propagates, at ``t = k d_j``, fall on nodes and are respected).
    Fourth-order accurate.

    Parameters
    ----------
    A : array_like, shape (n, n)
    delayed : sequence of (A_j, d_j)
        ``A_j`` shape (n, n); ``d_j >= 0`` the delay (same time unit as ``t_end``).
    x0 : array_like, shape (n,)
        State at ``t = 0``.
    x_history : array_like, shape (n,)
        Constant state for ``t < 0`` (its derivative is zero there). It may differ from ``x0``.
    t_end : float
        End time (> 0).
    step : float
        Target step.

    Returns
    -------
    t : numpy.ndarray, shape (N+1,)
    x : numpy.ndarray, shape (N+1, n)
    """
    A = np.asarray(A, float)
    n = A.shape[0]
    if A.shape != (n, n):
        raise ValueError(f"A must be square, got shape {A.shape}")
    mats = []
    delays = []
    for Aj, dj in delayed:
        Aj = np.asarray(Aj, float)
        if Aj.shape != (n, n):
            raise ValueError(f"delayed matrix must have shape {(n, n)}, got {Aj.shape}")
        dj = nonnegative_delay("delay", dj)
        if dj == 0:
            A = A + Aj
        else:
            mats.append(Aj)
            delays.append(dj)
    t_end = finite("t_end", t_end)
    if t_end <= 0:
        raise ValueError("t_end must be > 0")
    if not (np.all(np.isfinite(A)) and all(np.all(np.isfinite(M)) for M in mats)):
        raise ValueError("system matrices must be finite")
    h, ks = _steps_for(delays, finite("step", step))
    N = int(math.ceil(t_end / h - 1e-9))
    # plain-Python arithmetic is much faster than numpy for these tiny systems
    Al = A.tolist()
    Ml = [M.tolist() for M in mats]
    xh = [float(v) for v in x_history]
    X = [[0.0] * n for _ in range(N + 1)]
    dR = [[0.0] * n for _ in range(N + 1)]
    dL = [[0.0] * n for _ in range(N + 1)]
    X[0] = [float(v) for v in x0]
    rn = range(n)

    def rhs(x, dls):
        out = [sum(Al[i][k] * x[k] for k in rn) for i in rn]
        for M, y in zip(Ml, dls):
            for i in rn:
                out[i] += sum(M[i][k] * y[k] for k in rn)
        return out

    for i in range(N):
        d0, d1, d2 = [], [], []
        for kj in ks:
            j = i - kj
            if j < 0:
                d0.append(xh), d1.append(xh), d2.append(xh)
            else:
                a, b, da, db = X[j], X[j + 1], dR[j], dL[j + 1]
                d0.append(a)
                d2.append(b)
                d1.append([0.5 * (a[r] + b[r]) + 0.125 * h * (da[r] - db[r]) for r in rn])
        x = X[i]
        k1 = rhs(x, d0)
        dR[i] = k1
        k2 = rhs([x[r] + 0.5 * h * k1[r] for r in rn], d1)
        k3 = rhs([x[r] + 0.5 * h * k2[r] for r in rn], d1)
        k4 = rhs([x[r] + h * k3[r] for r in rn], d2)
        xn = [x[r] + h / 6.0 * (k1[r] + 2 * k2[r] + 2 * k3[r] + k4[r]) for r in rn]
        X[i + 1] = xn
        dL[i + 1] = rhs(xn, d2)
    return np.arange(N + 1) * h, np.array(X)


def simulate_delayed_pd(c: float, dt: float, kp: float, lam: float, t_end: float,
                        initial: InitialCondition = "rate", history: History = "constant",
                        step: float = 1 / 400):
    """Exact (un-approximated) delay-differential equation 4.4 by the method of steps.

    State ``(xi, xi')``; ``xi'' = -c xi' - kp [xi(t - dt) + lam xi'(t - dt)]``. ``history="constant"``:
    ``xi = xi(0)``, ``xi' = 0`` for ``t < 0``; ``"inactive"``: delayed terms zero for ``t < dt``.

    Returns
    -------
    t : numpy.ndarray, shape (N+1,)
        Strokes.
    x : numpy.ndarray, shape (N+1, 2)
        ``(xi+, xi+')``.
    """
    c, dt, kp, lam = (finite("c", c), nonnegative_delay("dt", dt), finite("kp", kp), finite("lam", lam))
    x0, v0 = _initial(initial)
    xh = [x0, 0.0] if _history(history) == "constant" else [0.0, 0.0]
    A = [[0.0, 1.0], [0.0, -c]]
    Ad = [[0.0, 0.0], [-kp, -kp * lam]]
    return integrate_linear_dde(A, [(Ad, dt)], [x0, v0], xh, t_end, step)
