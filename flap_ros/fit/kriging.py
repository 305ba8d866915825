r"""DACE-style Kriging: CDAM coefficient sets interpolated over flight velocity (thesis section 2.4.1).

The thesis fits one set of quasi-steady coefficients :math:`I = [C_T, C_R, C_D, C_{rd}, A_1, A_2]`
(eq. 2.20) per flight velocity by least squares (eq. 2.33-2.34) and interpolates the sets over the
3-D velocity space with the Kriging surrogate of the MATLAB toolbox DACE (Lophaven, Nielsen &
Sondergaard 2002, IMM-TR-2002-12; thesis Fig. 2.5). This module re-implements that model natively
(numpy/scipy), following the DACE report:

- Normalisation (DACE ``dacefit``): inputs and outputs are centred and scaled by their sample mean
  and standard deviation (ddof = 1); a zero standard deviation is replaced by 1.
- Model: :math:`y(x) = f(x)^T\beta + z(x)`, regression :math:`f` = ``poly0`` (constant),
  ``poly1`` (linear) or ``poly2`` (quadratic, DACE's term order), :math:`z` a Gaussian process with
  correlation :math:`\mathcal R(\theta, w, x) = \exp(-\sum_j \theta_j (w_j - x_j)^2)`
  (DACE ``corrgauss``, in normalised inputs).
- Generalised least squares with the correlation matrix R (plus DACE's ``(10 + n) eps`` on the
  diagonal): Cholesky R = C C^T, :math:`\tilde F = C^{-1}F = QG`,
  :math:`\beta = G^{-1}Q^T C^{-1}Y`, :math:`\sigma^2 = \|C^{-1}(Y - F\beta)\|^2 / n`.
- Maximum likelihood for :math:`\theta`: minimise DACE's objective
  :math:`\psi(\theta) = |R|^{1/n}\sum_k\sigma_k^2` (the concentrated likelihood; we minimise its
  logarithm, stored as ``objective``) over a box, in :math:`\log_{10}\theta`: an isotropic scan
  :math:`\theta_j = t` across the box, then a bounded coordinate pattern search (Hooke-Jeeves, like
  DACE's ``boxmin``) from the best scan point and from :math:`\theta_0`. The search compares values
  only, so the round-off noise of :math:`\log|R|` for a nearly singular R does not stall it (it
  stalls finite-difference gradients). Dense designs of smooth data drive the optimum to long
  correlation lengths and cond(R) up to the ~1/((10+n) eps) allowed by DACE's diagonal term;
  ``notes`` says so when cond(R) > 1e12 (the predictor stays accurate there: tests check it against
  held-out data). Deterministic: the same data give the same :math:`\theta`.
- Several outputs share one :math:`\theta` (as in DACE, whose objective sums :math:`\sigma^2` over
  the outputs), each with its own :math:`\beta` and process variance :math:`\sigma_k^2`.
- Predictor and its mean squared error (DACE ``predictor``):
  :math:`\hat y = f^T\beta + r^T\gamma`, :math:`\gamma = R^{-1}(Y - F\beta)`,
  :math:`\mathrm{mse} = \sigma^2(1 + u^T(F^TR^{-1}F)^{-1}u - r^TR^{-1}r)`,
  :math:`u = F^TR^{-1}r - f`; it interpolates the data (mse = 0 there).

Degenerate designs, made explicit rather than failing: with one training point, or with all inputs
identical, the model is a constant (velocity-independent coefficients: the mean of the outputs) and
``kind == "constant"`` with the reason in ``fallback_reason``. An input column that does not vary is
left out of the model (``active_inputs``): the coefficients are then taken as independent of that
input. Bad data (NaN / inf, mismatched shapes, fewer points than regression terms, repeated design
sites, a regression matrix without full rank at the design sites) raise ``ValueError`` saying what
is wrong.

A fitted :class:`KrigingModel` is frozen and round-trips exactly through a plain dict
(:meth:`KrigingModel.to_dict` / :meth:`KrigingModel.from_dict`), e.g. JSON or YAML.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any, Mapping, Sequence

import numpy as np
from scipy import linalg
from scipy.linalg import lapack

__all__ = ["KrigingModel", "REGRESSIONS", "regression_matrix", "n_regression_terms", "gaussian_correlation"]

REGRESSIONS = ("poly0", "poly1", "poly2")
FORMAT = "flap_ros.kriging/1"
_EPS = np.finfo(float).eps
#: default box for theta (normalised inputs): correlation lengths 1/sqrt(theta) from ~0.03 to ~30
#: standard deviations of the design
DEFAULT_BOUNDS = (1e-3, 1e3)
DEFAULT_THETA0 = 1.0
#: above this condition number of R the fitted model carries a note
ILL_CONDITIONED = 1e12
_N_SCAN = 17


# --------------------------------------------------------------------------------------------------
# Building blocks
# --------------------------------------------------------------------------------------------------

def n_regression_terms(regression: str, d: int) -> int:
    """Number p of regression functions of ``regression`` in ``d`` inputs (1, 1 + d, (d+1)(d+2)/2)."""
    if regression == "poly0":
        return 1
    if regression == "poly1":
        return 1 + d
    if regression == "poly2":
        return (d + 1) * (d + 2) // 2
    raise ValueError(f"regression must be one of {REGRESSIONS}, got {regression!r}")


def regression_matrix(S: np.ndarray, regression: str) -> np.ndarray:
    """Regression functions at the points ``S`` (k, d): F of shape (k, p), DACE ``regpoly0/1/2``.

    Term order as DACE: ``1``; then ``x_1 .. x_d``; then for i = 1..d: ``x_i x_i, x_i x_{i+1}, ..., x_i x_d``.
    """
    S = np.atleast_2d(np.asarray(S, dtype=float))
    k, d = S.shape
    cols = [np.ones((k, 1))]
    if regression in ("poly1", "poly2"):
        cols.append(S)
    if regression == "poly2":
        for i in range(d):
            cols.append(S[:, i:i + 1] * S[:, i:])
    if regression not in REGRESSIONS:
        raise ValueError(f"regression must be one of {REGRESSIONS}, got {regression!r}")
    return np.hstack(cols)


def gaussian_correlation(theta: np.ndarray, A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Gaussian correlation exp(-sum_j theta_j (a_j - b_j)^2) between rows of A (k, d) and B (n, d) -> (k, n)."""
    A = np.atleast_2d(A)
    B = np.atleast_2d(B)
    d2 = np.zeros((A.shape[0], B.shape[0]))
    for j, t in enumerate(np.asarray(theta, dtype=float)):
        d2 += t * (A[:, j:j + 1] - B[None, :, j]) ** 2
    return np.exp(-d2)


def _as_2d(name: str, a, ncols: int | None = None) -> np.ndarray:
    try:
        arr = np.array(a, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric array: {exc}") from None
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2 or arr.shape[0] == 0 or arr.shape[1] == 0:
        raise ValueError(f"{name} must have shape (n, {'d' if name == 'X' else 'm'}) with n, "
                         f"{'d' if name == 'X' else 'm'} >= 1, got {np.shape(a)}")
    if ncols is not None and arr.shape[1] != ncols:
        raise ValueError(f"{name} has {arr.shape[1]} columns, expected {ncols}")
    bad = ~np.isfinite(arr)
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise ValueError(f"{name} has non-finite values (first at row {i}, column {j}: {arr[i, j]})")
    return arr


class _Fit:
    """GLS quantities of one theta in normalised units (internal)."""

    __slots__ = ("psi", "C", "Ft", "G", "beta", "gamma", "sigma2", "ok")

    def __init__(self, S, F, Yn, theta):
        n = S.shape[0]
        R = gaussian_correlation(theta, S, S)
        R[np.diag_indices(n)] += (10 + n) * _EPS
        self.ok = False
        self.psi = math.inf
        try:
            C = linalg.cholesky(R, lower=True, check_finite=False)
        except linalg.LinAlgError:
            return
        Ft = linalg.solve_triangular(C, F, lower=True, check_finite=False)
        Q, G = np.linalg.qr(Ft)
        rc = np.abs(np.diag(G))
        if rc.min() < 1e-10 * max(rc.max(), 1e-300):
            return
        Yt = linalg.solve_triangular(C, Yn, lower=True, check_finite=False)
        beta = linalg.solve_triangular(G, Q.T @ Yt, lower=False, check_finite=False)
        rho = Yt - Ft @ beta
        sigma2 = np.sum(rho ** 2, axis=0) / n
        logdet = 2.0 * np.sum(np.log(np.diag(C)))
        total = float(np.sum(sigma2))
        self.C, self.Ft, self.G, self.beta, self.sigma2 = C, Ft, G, beta, sigma2
        self.gamma = linalg.solve_triangular(C.T, rho, lower=False, check_finite=False)   # R^-1 (Y - F beta)
        self.psi = (math.log(total) + logdet / n) if total > 0 else -math.inf
        self.ok = True


def _pattern_search(f, x0, lo, hi, min_step=1e-3, max_eval=2000):
    """Deterministic bounded coordinate pattern search (Hooke-Jeeves, in the spirit of DACE ``boxmin``).

    Only compares function values, so it is robust to the round-off noise of log|R| when R is
    nearly singular (where finite-difference gradients fail). Steps start at 1/8 of each box side
    and halve when no coordinate move improves; stops below ``min_step`` (log10 units here).
    Returns ``(x, f(x))``.
    """
    x = np.clip(np.asarray(x0, float), lo, hi)
    fx = f(x)
    step = (hi - lo) / 8.0
    nev = 1
    while np.any(step > min_step) and nev < max_eval:
        x_old = x.copy()
        for j in range(x.size):
            if step[j] <= min_step:
                continue
            for sgn in (1.0, -1.0):
                y = x.copy()
                y[j] = min(max(x[j] + sgn * step[j], lo[j]), hi[j])
                if y[j] == x[j]:
                    continue
                fy = f(y)
                nev += 1
                if fy < fx:
                    x, fx = y, fy
                    break
        if np.array_equal(x, x_old):
            step = step / 2.0
            continue
        # pattern move along the direction of the successful sweep
        y = np.clip(x + (x - x_old), lo, hi)
        fy = f(y)
        nev += 1
        if fy < fx:
            x, fx = y, fy
    return x, fx


# --------------------------------------------------------------------------------------------------
# The model
# --------------------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True, eq=False)
class KrigingModel:
    """A fitted DACE-style Kriging model, ``X (n, d) -> Y (n, m)``; build it with :meth:`fit`.

    Attributes
    ----------
    kind : str
        ``"kriging"``, or ``"constant"`` for the velocity-independent fallback.
    fallback_reason : str or None
        Why the constant model was used (None for ``kind == "kriging"``).
    regression : str
        ``poly0``, ``poly1`` or ``poly2`` (``poly0`` for the constant model).
    n_inputs, n_outputs : int
        d and m.
    active_inputs : tuple of int
        Input columns the model depends on (columns that vary over the design).
    input_names, output_names : tuple of str
        Labels (for example velocity components and coefficient names), carried for provenance.
    X, Y : array, (n, d) and (n, m)
        Training data, in the caller's units.
    x_mean, x_std : array, (d,)
        Input normalisation (std 1 for constant columns).
    y_mean, y_std : array, (m,)
        Output normalisation.
    theta : array, (d_active,)
        Correlation parameters for the normalised active inputs.
    beta : array, (p, m)
        Regression coefficients (normalised units).
    gamma : array, (n, m)
        R^-1 (Y - F beta), normalised units.
    C : array, (n, n)
        Lower Cholesky factor of R.
    Ft : array, (n, p)
        C^-1 F.
    G : array, (p, p)
        Upper-triangular factor of Ft = Q G.
    sigma2 : array, (m,)
        Process variance of each output, in output units squared.
    objective : float or None
        log(|R|^(1/n) sum sigma2) at theta (normalised units), the quantity minimised; None for
        the constant model.
    notes : tuple of str
        What happened during the fit worth knowing (theta at a bound, exact regression, ...).
    """

    kind: str
    regression: str
    n_inputs: int
    n_outputs: int
    active_inputs: tuple
    X: np.ndarray
    Y: np.ndarray
    x_mean: np.ndarray
    x_std: np.ndarray
    y_mean: np.ndarray
    y_std: np.ndarray
    theta: np.ndarray
    beta: np.ndarray
    gamma: np.ndarray
    C: np.ndarray
    Ft: np.ndarray
    G: np.ndarray
    sigma2: np.ndarray
    objective: float | None
    fallback_reason: str | None = None
    notes: tuple = ()
    input_names: tuple = ()
    output_names: tuple = ()

    def __post_init__(self):
        for f in ("X", "Y", "x_mean", "x_std", "y_mean", "y_std", "theta", "beta", "gamma", "C", "Ft", "G",
                  "sigma2"):
            # C-contiguous copies: the same memory layout after a dict round trip, hence the
            # same BLAS summation order and bit-identical predictions
            a = np.ascontiguousarray(np.array(getattr(self, f), dtype=float))
            a.setflags(write=False)
            object.__setattr__(self, f, a)
        object.__setattr__(self, "active_inputs", tuple(int(i) for i in self.active_inputs))
        object.__setattr__(self, "notes", tuple(str(s) for s in self.notes))
        object.__setattr__(self, "input_names", tuple(str(s) for s in self.input_names))
        object.__setattr__(self, "output_names", tuple(str(s) for s in self.output_names))

    # ------------------------------------------------------------------------------------------
    @classmethod
    def fit(cls, X, Y, regression: str = "poly0", theta0=DEFAULT_THETA0, bounds=DEFAULT_BOUNDS, *,
            optimize_theta: bool = True, input_names: Sequence[str] = (),
            output_names: Sequence[str] = ()) -> "KrigingModel":
        """Fit the model to training data.

        Parameters
        ----------
        X : array_like, shape (n, d)
            Design sites, e.g. flight velocities (any consistent unit; the thesis uses U_ref).
            A 1-D array is read as n sites of one input.
        Y : array_like, shape (n, m)
            Responses, e.g. the m = 6 coefficients of eq. 2.20 per site. 1-D: one output.
        regression : {"poly0", "poly1", "poly2"}
            Regression model (DACE ``regpoly0/1/2``).
        theta0 : float or array_like (d,)
            Starting (or, with ``optimize_theta=False``, fixed) correlation parameters for the
            normalised inputs.
        bounds : (lo, hi)
            Box for theta, scalars or arrays (d,), 0 < lo <= hi. Ignored with ``optimize_theta=False``.
        optimize_theta : bool
            Maximum-likelihood estimation of theta within ``bounds`` (default), or keep ``theta0``.
        input_names, output_names : sequence of str, optional
            Labels stored with the model (lengths d and m).

        Returns
        -------
        KrigingModel

        Raises
        ------
        ValueError
            NaN/inf or mismatched shapes, unknown regression, bad theta0/bounds, repeated design
            sites (with different inputs elsewhere), fewer points than regression terms, or a
            regression matrix without full rank at the design sites.
        """
        X = _as_2d("X", X)
        Y = _as_2d("Y", Y)
        n, d = X.shape
        m = Y.shape[1]
        if Y.shape[0] != n:
            raise ValueError(f"X has {n} rows (design sites) but Y has {Y.shape[0]}")
        if regression not in REGRESSIONS:
            raise ValueError(f"regression must be one of {REGRESSIONS}, got {regression!r}")
        input_names = tuple(input_names)
        output_names = tuple(output_names)
        if input_names and len(input_names) != d:
            raise ValueError(f"input_names has {len(input_names)} entries, X has {d} columns")
        if output_names and len(output_names) != m:
            raise ValueError(f"output_names has {len(output_names)} entries, Y has {m} columns")
        theta0_full = cls._vector("theta0", theta0, d)
        if optimize_theta:
            lo, hi = cls._bounds(bounds, d)
        names = dict(input_names=input_names, output_names=output_names)

        # constant fallback: a single site, or all sites at the same inputs
        if n == 1 or np.all(X == X[0]):
            reason = ("a single training point" if n == 1 else f"all {n} training points have the same inputs")
            return cls._constant(X, Y, reason + ": coefficients taken as independent of the inputs "
                                          "(mean of the training outputs)", **names)

        # repeated design sites make R singular (DACE refuses them too)
        _, first, counts = np.unique(X, axis=0, return_index=True, return_counts=True)
        if np.any(counts > 1):
            row = X[first[np.argmax(counts > 1)]]
            dup = np.nonzero(np.all(X == row, axis=1))[0]
            raise ValueError(f"repeated design sites: rows {dup.tolist()} of X are identical ({row.tolist()}); "
                             "average their outputs into one site first")

        x_mean = X.mean(axis=0)
        x_std = X.std(axis=0, ddof=1)
        active = np.nonzero(x_std > 0)[0]
        x_std = np.where(x_std > 0, x_std, 1.0)
        y_mean = Y.mean(axis=0)
        y_std = Y.std(axis=0, ddof=1)
        y_std = np.where(y_std > 0, y_std, 1.0)
        S = ((X - x_mean) / x_std)[:, active]
        Yn = (Y - y_mean) / y_std
        da = active.size
        notes = []
        if da < d:
            fixed = [input_names[j] if input_names else str(j) for j in range(d) if j not in set(active)]
            what = f"input {fixed[0]} does" if len(fixed) == 1 else f"inputs {', '.join(fixed)} do"
            notes.append(f"{what} not vary over the design: the model does not depend on "
                         f"{'it' if len(fixed) == 1 else 'them'}")

        p = n_regression_terms(regression, da)
        if n < p:
            raise ValueError(f"{regression} regression in {da} varying inputs has {p} terms but there are only "
                             f"{n} training points; use a lower-order regression or more points")
        F = regression_matrix(S, regression)
        rank = np.linalg.matrix_rank(F)
        if rank < p:
            raise ValueError(f"the {regression} regression matrix has rank {rank} < {p} terms at these design sites "
                             f"(poor combination of regression model and design sites, e.g. only two levels "
                             f"of an input for a quadratic); use a lower-order regression")

        theta0_a = theta0_full[active]
        if not optimize_theta:
            theta = theta0_a
            notes.append("theta fixed at theta0 (no likelihood optimisation)")
        elif n == p:
            theta = theta0_a
            notes.append(f"as many points as regression terms ({n}): the regression interpolates, the "
                         f"likelihood is flat; theta kept at theta0")
        else:
            lo_a, hi_a = lo[active], hi[active]
            theta, extra = cls._maximum_likelihood(S, F, Yn, np.clip(theta0_a, lo_a, hi_a), lo_a, hi_a)
            notes.extend(extra)
        fit = _Fit(S, F, Yn, theta)
        if not fit.ok:
            raise ValueError(f"correlation matrix not positive definite or regression ill-conditioned at "
                             f"theta={np.asarray(theta).tolist()}; widen the bounds or rescale the inputs")
        rcond = float(lapack.dpocon(fit.C, float(np.abs(fit.C @ fit.C.T).sum(axis=0).max()), uplo="L")[0])
        if rcond * ILL_CONDITIONED < 1.0:
            notes.append(f"correlation matrix ill-conditioned (cond ~ {1.0 / max(rcond, 1e-300):.1e}; DACE's "
                         f"diagonal term keeps it factorisable): long correlation lengths, check predictions "
                         f"against held-out data")
        return cls(kind="kriging", regression=regression, n_inputs=d, n_outputs=m,
                   active_inputs=tuple(active.tolist()), X=X, Y=Y, x_mean=x_mean, x_std=x_std,
                   y_mean=y_mean, y_std=y_std, theta=np.asarray(theta, float), beta=fit.beta, gamma=fit.gamma,
                   C=fit.C, Ft=fit.Ft, G=fit.G, sigma2=y_std ** 2 * fit.sigma2, objective=fit.psi,
                   notes=tuple(notes), **names)

    @staticmethod
    def _vector(name, v, d) -> np.ndarray:
        a = np.array(v, dtype=float)
        if a.ndim == 0:
            a = np.full(d, float(a))
        if a.shape != (d,):
            raise ValueError(f"{name} must be a scalar or have {d} entries (one per input), got shape {a.shape}")
        if not np.all(np.isfinite(a)) or np.any(a <= 0):
            raise ValueError(f"{name} must be positive and finite, got {a.tolist()}")
        return a

    @classmethod
    def _bounds(cls, bounds, d):
        try:
            lo, hi = bounds
        except (TypeError, ValueError):
            raise ValueError(f"bounds must be a pair (lo, hi), got {bounds!r}") from None
        lo = cls._vector("bounds[0]", lo, d)
        hi = cls._vector("bounds[1]", hi, d)
        if np.any(lo > hi):
            raise ValueError(f"bounds: lower {lo.tolist()} exceeds upper {hi.tolist()}")
        return lo, hi

    @staticmethod
    def _maximum_likelihood(S, F, Yn, theta0, lo, hi):
        """Minimise log psi(theta) over the box in log10(theta): isotropic scan, then pattern search."""
        llo, lhi = np.log10(lo), np.log10(hi)

        def f(lt):
            return _Fit(S, F, Yn, 10.0 ** np.clip(lt, llo, lhi)).psi

        notes = []
        start = _Fit(S, F, Yn, theta0)
        if start.ok and float(np.sum(start.sigma2)) <= 1e-20:
            notes.append("the regression reproduces the training data exactly (sigma^2 = 0): the likelihood "
                         "does not determine theta; theta kept at theta0")
            return theta0, notes
        scan = [llo + u * (lhi - llo) for u in np.linspace(0.0, 1.0, _N_SCAN)]
        vals = [f(lt) for lt in scan]
        best_lt, best_v = None, math.inf
        for lt0 in (np.log10(theta0), scan[int(np.argmin(vals))]):
            lt, v = _pattern_search(f, np.asarray(lt0, float), llo, lhi)
            if v < best_v:
                best_lt, best_v = lt, v
        if not math.isfinite(best_v):
            raise ValueError("no theta in the bounds gives a positive-definite correlation matrix; "
                             "widen the bounds toward larger theta")
        span = lhi - llo
        at_lo = (best_lt - llo <= 1e-2 * span) & (span > 0)
        at_hi = (lhi - best_lt <= 1e-2 * span) & (span > 0)
        if at_lo.any():
            notes.append(f"theta at its lower bound for active inputs {np.nonzero(at_lo)[0].tolist()}: "
                         "the data look (close to) the regression trend along them")
        if at_hi.any():
            notes.append(f"theta at its upper bound for active inputs {np.nonzero(at_hi)[0].tolist()}: "
                         "the data decorrelate faster than the design resolves")
        return 10.0 ** best_lt, notes

    @classmethod
    def _constant(cls, X, Y, reason, input_names=(), output_names=()):
        n, d = X.shape
        m = Y.shape[1]
        y_mean = Y.mean(axis=0)
        var = Y.var(axis=0, ddof=1) if n > 1 else np.zeros(m)
        return cls(kind="constant", regression="poly0", n_inputs=d, n_outputs=m, active_inputs=(),
                   X=X, Y=Y, x_mean=X.mean(axis=0), x_std=np.ones(d), y_mean=y_mean, y_std=np.ones(m),
                   theta=np.zeros(0), beta=np.zeros((1, m)), gamma=np.zeros((n, m)), C=np.zeros((0, 0)),
                   Ft=np.zeros((0, 1)), G=np.zeros((1, 1)), sigma2=var, objective=None,
                   fallback_reason=reason, notes=(reason,), input_names=input_names, output_names=output_names)

    # ------------------------------------------------------------------------------------------
    @property
    def is_constant(self) -> bool:
        """True for the velocity-independent fallback model."""
        return self.kind == "constant"

    def predict(self, x) -> tuple[np.ndarray, np.ndarray]:
        """Predictions and their mean squared errors.

        Parameters
        ----------
        x : array_like, shape (d,) or (k, d)
            Query points, in the units of the training inputs.

        Returns
        -------
        y, mse : arrays, shape (m,) or (k, m)
            Predicted outputs and the Kriging mean squared error of each (output units squared;
            0 at the training points). For the constant model ``mse`` is the sample variance of the
            training outputs (0 for a single point): the scatter of the data, not a velocity trend.
        """
        xa = np.asarray(x, dtype=float)
        single = xa.ndim == 1
        if single:
            xa = xa[None, :]
        if xa.ndim != 2 or xa.shape[1] != self.n_inputs:
            raise ValueError(f"x must have shape ({self.n_inputs},) or (k, {self.n_inputs}), got {np.shape(x)}")
        if not np.all(np.isfinite(xa)):
            raise ValueError("x has non-finite values")
        k = xa.shape[0]
        if self.is_constant:
            y = np.broadcast_to(self.y_mean, (k, self.n_outputs)).copy()
            mse = np.broadcast_to(self.sigma2, (k, self.n_outputs)).copy()
        else:
            act = list(self.active_inputs)
            S = ((self.X - self.x_mean) / self.x_std)[:, act]
            sx = ((xa - self.x_mean) / self.x_std)[:, act]
            f = regression_matrix(sx, self.regression)                    # (k, p)
            r = gaussian_correlation(self.theta, sx, S)                   # (k, n)
            sy = f @ self.beta + r @ self.gamma
            y = self.y_mean + self.y_std * sy
            rt = linalg.solve_triangular(self.C, r.T, lower=True, check_finite=False)      # (n, k)
            u = self.Ft.T @ rt - f.T                                                     # (p, k)
            v = linalg.solve_triangular(self.G.T, u, lower=True, check_finite=False)     # G^-T u
            fac = 1.0 + np.sum(v ** 2, axis=0) - np.sum(rt ** 2, axis=0)                 # (k,)
            mse = np.maximum(fac, 0.0)[:, None] * self.sigma2[None, :]
        if single:
            return y[0], mse[0]
        return y, mse

    def __call__(self, x) -> np.ndarray:
        """Predicted outputs only, shape (m,) or (k, m); see :meth:`predict`."""
        return self.predict(x)[0]

    # ------------------------------------------------------------------------------------------
    _ARRAYS = ("X", "Y", "x_mean", "x_std", "y_mean", "y_std", "theta", "beta", "gamma", "C", "Ft", "G", "sigma2")

    def to_dict(self) -> dict:
        """Plain-Python dict (lists, floats, str): JSON / YAML safe; exact round trip via :meth:`from_dict`."""
        out: dict[str, Any] = {
            "format": FORMAT, "kind": self.kind, "regression": self.regression,
            "correlation": "gauss", "n_inputs": self.n_inputs, "n_outputs": self.n_outputs,
            "active_inputs": list(self.active_inputs),
            "objective": None if self.objective is None else float(self.objective),
            "fallback_reason": self.fallback_reason, "notes": list(self.notes),
            "input_names": list(self.input_names), "output_names": list(self.output_names),
        }
        for k in self._ARRAYS:
            out[k] = np.asarray(getattr(self, k)).tolist()
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "KrigingModel":
        """Restore a model written by :meth:`to_dict`; a missing, unknown or mis-shaped entry is a ValueError."""
        if not isinstance(data, Mapping):
            raise ValueError(f"Kriging model must be a mapping, got {type(data).__name__}")
        if data.get("format") != FORMAT:
            raise ValueError(f"Kriging model: format must be {FORMAT!r}, got {data.get('format')!r}")
        scalars = ("kind", "regression", "correlation", "n_inputs", "n_outputs", "active_inputs", "objective",
                   "fallback_reason", "notes", "input_names", "output_names")
        expected = {"format", *scalars, *cls._ARRAYS}
        unknown = sorted(set(data) - expected)
        missing = sorted(expected - set(data))
        if unknown:
            raise ValueError(f"Kriging model: unknown keys {unknown}")
        if missing:
            raise ValueError(f"Kriging model: missing keys {missing}")
        if data["kind"] not in ("kriging", "constant"):
            raise ValueError(f"Kriging model: kind must be 'kriging' or 'constant', got {data['kind']!r}")
        if data["regression"] not in REGRESSIONS:
            raise ValueError(f"Kriging model: regression must be one of {REGRESSIONS}, got {data['regression']!r}")
        if data["correlation"] != "gauss":
            raise ValueError(f"Kriging model: only correlation 'gauss' is supported, got {data['correlation']!r}")
        try:
            d, m = int(data["n_inputs"]), int(data["n_outputs"])
            arrays = {k: np.array(data[k], dtype=float) for k in cls._ARRAYS}
        except (TypeError, ValueError) as exc:
            raise ValueError(f"Kriging model: malformed entry ({exc})") from None
        active = tuple(int(i) for i in data["active_inputs"])
        n = arrays["X"].shape[0] if arrays["X"].ndim == 2 else -1
        da = len(active)
        constant = data["kind"] == "constant"
        p = 1 if constant else n_regression_terms(data["regression"], da)
        nc = 0 if constant else n
        shapes = {"X": (n, d), "Y": (n, m), "x_mean": (d,), "x_std": (d,), "y_mean": (m,), "y_std": (m,),
                  "theta": (0 if constant else da,), "beta": (p, m), "gamma": (n, m), "C": (nc, nc),
                  "Ft": (nc, p), "G": (p, p), "sigma2": (m,)}
        for k, shp in shapes.items():
            if arrays[k].size == 0 and 0 in shp:
                arrays[k] = arrays[k].reshape(shp)          # empty arrays come back from lists as (0,)
            if arrays[k].shape != shp:
                raise ValueError(f"Kriging model: {k} has shape {arrays[k].shape}, expected {shp}")
            if not np.all(np.isfinite(arrays[k])):
                raise ValueError(f"Kriging model: {k} has non-finite values")
        if any(not 0 <= i < d for i in active):
            raise ValueError(f"Kriging model: active_inputs {list(active)} out of range for {d} inputs")
        return cls(kind=data["kind"], regression=data["regression"], n_inputs=d, n_outputs=m,
                   active_inputs=active,
                   objective=None if data["objective"] is None else float(data["objective"]),
                   fallback_reason=data["fallback_reason"], notes=tuple(data["notes"]),
                   input_names=tuple(data["input_names"]), output_names=tuple(data["output_names"]), **arrays)
