"""DACE-style Kriging on synthetic data with known answers: interpolation, exact recovery of a
quadratic by poly2, accuracy and convergence on a smooth function, mse behaviour, an independent
(naive dense-matrix) implementation of the predictor and of the likelihood, reproducible theta,
serialisation round trips, the constant fallback, and rejected input."""
from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest
import yaml

from flap_ros.fit.kriging import KrigingModel, n_regression_terms, regression_matrix

#: the 12 training velocities of thesis Table 2.2 (forward, lateral, vertical; units of U_ref)
TABLE_2_2 = np.array([[-0.4, 0, 0], [-0.4, 0, 0.4], [-0.4, 0.4, 0], [-0.4, -0.4, 0], [-0.4, 0.4, 0.4],
                      [-0.4, -0.4, 0.4], [0.4, 0, 0], [0.4, 0, 0.4], [0.4, 0.4, 0], [0.4, -0.4, 0],
                      [0.4, 0.4, 0.4], [0.4, -0.4, 0.4]])


def grid(k, lo=-1.0, hi=1.0, d=3):
    g = np.linspace(lo, hi, k)
    return np.array(np.meshgrid(*([g] * d), indexing="ij")).reshape(d, -1).T


def smooth(X):
    """A smooth nonlinear 2-output test function on [-1, 1]^3."""
    return np.c_[np.sin(2 * X[:, 0]) * np.exp(0.5 * X[:, 1]) + 0.3 * X[:, 2] ** 2,
                 np.cos(X[:, 0] + X[:, 1] * X[:, 2])]


def quadratic(X):
    x, y, z = X.T
    return np.c_[1 + 2 * x - y + 0.5 * z + x ** 2 - 0.7 * x * y + 0.2 * z ** 2 + 0.3 * y * z,
                 -0.5 + 0.1 * x * z + y ** 2]


def coefficient_sets(V):
    """Synthetic 'CDAM coefficients' [C_T, C_R, C_D, C_rd, A_1, A_2] varying smoothly with velocity."""
    u, v, w = V.T
    return np.c_[1.6 + 0.3 * u - 0.2 * w ** 2, 1.5 + 0.1 * np.cos(3 * v), 3.2 - 0.4 * u * w,
                 5.0 + 0.0 * u, 1.0 + 0.05 * np.sin(2 * u + w), 0.8 - 0.1 * v ** 2]


# ------------------------------------------------------------------------------------------------
# Interpolation and accuracy
# ------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("regression", ["poly0", "poly1", "poly2"])
def test_exact_interpolation_and_zero_mse_at_training_points(regression):
    X = grid(4)
    Y = smooth(X)
    m = KrigingModel.fit(X, Y, regression)
    y, mse = m.predict(X)
    scale = Y.std(axis=0)
    assert np.all(np.abs(y - Y) <= 1e-6 * scale), np.abs(y - Y).max(axis=0) / scale
    assert np.all(mse <= 1e-9 * m.sigma2), (mse.max(axis=0), m.sigma2)
    assert m.kind == "kriging" and m.fallback_reason is None


def test_poly2_recovers_a_quadratic_exactly():
    rng = np.random.default_rng(3)
    X = rng.uniform(-1, 1, (20, 3))
    m = KrigingModel.fit(X, quadratic(X), "poly2")
    Xq = rng.uniform(-2, 2, (200, 3))                     # also outside the design
    y, mse = m.predict(Xq)
    assert np.abs(y - quadratic(Xq)).max() < 1e-9
    assert np.all(m.sigma2 < 1e-20) and np.all(mse < 1e-18)
    assert any("exactly" in s for s in m.notes), m.notes


def test_smooth_function_on_a_grid_to_stated_accuracy():
    """5^3 grid on [-1, 1]^3, poly0: max error < 2 % and rms < 0.5 % of each output's range at
    400 random points (measured: 1.3 % / 0.32 %); |error| <= 3 sqrt(mse) at >= 95 % of them."""
    rng = np.random.default_rng(1)
    Xq = rng.uniform(-1, 1, (400, 3))
    Yq = smooth(Xq)
    rng_y = np.ptp(Yq, axis=0)
    m = KrigingModel.fit(grid(5), smooth(grid(5)), "poly0")
    y, mse = m.predict(Xq)
    err = np.abs(y - Yq)
    report = f"max/range {err.max(axis=0) / rng_y}, rms/range {np.sqrt((err ** 2).mean(axis=0)) / rng_y}"
    assert np.all(err.max(axis=0) < 0.02 * rng_y), report
    assert np.all(np.sqrt((err ** 2).mean(axis=0)) < 0.005 * rng_y), report
    assert np.all((err <= 3 * np.sqrt(mse)).mean(axis=0) >= 0.95), report
    # the likelihood drives this dense, smooth design to an ill-conditioned R; the accuracy above
    # holds regardless, and the model says so
    assert any("ill-conditioned" in s for s in m.notes), m.notes


def test_error_falls_as_the_grid_is_refined():
    rng = np.random.default_rng(2)
    Xq = rng.uniform(-1, 1, (300, 3))
    Yq = smooth(Xq)
    rms = []
    for k in (3, 4, 5):
        m = KrigingModel.fit(grid(k), smooth(grid(k)), "poly0")
        rms.append(np.sqrt(((m(Xq) - Yq) ** 2).mean(axis=0)))
    assert np.all(rms[1] < rms[0] / 2) and np.all(rms[2] < rms[1] / 1.5), rms


def test_mse_grows_away_from_the_data():
    X = grid(4)
    m = KrigingModel.fit(X, smooth(X), "poly0")
    corner = np.ones(3)
    ts = [0.0, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0]
    mse = np.array([m.predict(corner * (1 + t))[1] for t in ts])
    assert np.all(mse[0] <= 1e-9 * m.sigma2)
    assert np.all(np.diff(mse, axis=0) > 0), mse
    # far away it tends to the process variance plus the variance of the regression estimate
    assert np.all(mse[-1] >= m.sigma2) and np.all(mse[-1] < 2 * m.sigma2)
    # between grid nodes it is positive but small
    mid = np.array([-1 / 3, 1 / 3, 0.0])
    _, mse_mid = m.predict(mid)
    assert np.all(mse_mid > 1e-8 * m.sigma2) and np.all(mse_mid < 0.2 * m.sigma2)


def test_thesis_design_with_six_coefficients():
    """12 velocities of Table 2.2, six coefficient outputs, shared theta (as DACE)."""
    Y = coefficient_sets(TABLE_2_2)
    names = ("C_T", "C_R", "C_D", "C_rd", "A_1", "A_2")
    for reg in ("poly0", "poly1"):
        m = KrigingModel.fit(TABLE_2_2, Y, reg, input_names=("u", "v", "w"), output_names=names)
        y, mse = m.predict(TABLE_2_2)
        np.testing.assert_allclose(y, Y, atol=1e-8)
        assert m.theta.shape == (3,) and m.beta.shape == (n_regression_terms(reg, 3), 6)
        # the constant output (C_rd) is reproduced everywhere with zero process variance
        yq, mq = m.predict(np.array([[0.1, -0.2, 0.3], [0.0, 0.0, 0.0]]))
        np.testing.assert_allclose(yq[:, 3], 5.0, atol=1e-12)
        assert m.sigma2[3] == 0.0
        assert m.output_names == names
    # a quadratic cannot be identified from two levels of forward and vertical speed
    with pytest.raises(ValueError, match="rank"):
        KrigingModel.fit(TABLE_2_2, Y, "poly2")


# ------------------------------------------------------------------------------------------------
# Independent reference implementation (naive dense algebra, normalised as DACE)
# ------------------------------------------------------------------------------------------------

def _naive(X, Y, regression, theta, Xq):
    mx, sx = X.mean(0), X.std(0, ddof=1)
    my, sy = Y.mean(0), Y.std(0, ddof=1)
    S, Yn, Sq = (X - mx) / sx, (Y - my) / sy, (Xq - mx) / sx
    n = len(S)

    def corr(A, B):
        return np.exp(-np.sum(theta * (A[:, None, :] - B[None, :, :]) ** 2, axis=2))
    R = corr(S, S) + (10 + n) * np.finfo(float).eps * np.eye(n)
    Ri = np.linalg.inv(R)
    F = regression_matrix(S, regression)
    beta = np.linalg.solve(F.T @ Ri @ F, F.T @ Ri @ Yn)
    res = Yn - F @ beta
    sigma2 = np.sum(res * (Ri @ res), axis=0) / n
    psi = math.log(sigma2.sum()) + np.linalg.slogdet(R)[1] / n
    r = corr(Sq, S)
    f = regression_matrix(Sq, regression)
    y = my + sy * (f @ beta + r @ Ri @ res)
    u = F.T @ Ri @ r.T - f.T
    fac = 1 + np.sum(u * np.linalg.solve(F.T @ Ri @ F, u), axis=0) - np.sum(r.T * (Ri @ r.T), axis=0)
    return y, fac[:, None] * (sy ** 2 * sigma2)[None, :], psi


@pytest.mark.parametrize("regression", ["poly0", "poly1", "poly2"])
def test_predictor_and_mse_match_a_naive_implementation(regression):
    rng = np.random.default_rng(5)
    X = rng.uniform(-1, 1, (25, 3))
    Y = smooth(X)
    theta = np.array([0.7, 1.3, 0.4])
    m = KrigingModel.fit(X, Y, regression, theta0=theta, optimize_theta=False)
    Xq = rng.uniform(-1.2, 1.2, (50, 3))
    y_ref, mse_ref, psi_ref = _naive(X, Y, regression, theta, Xq)
    y, mse = m.predict(Xq)
    np.testing.assert_allclose(y, y_ref, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(mse, mse_ref, rtol=1e-6, atol=1e-12)
    assert m.objective == pytest.approx(psi_ref, rel=1e-9)


def test_mle_theta_is_the_likelihood_minimum_and_reproducible():
    """theta from the search is at least as good as the best of a 31 x 31 grid (independent
    likelihood), identical on a refit, and close when the training points are shuffled."""
    rng = np.random.default_rng(7)
    X = rng.uniform(-1, 1, (30, 2))
    Y = np.c_[np.sin(3 * X[:, 0]) + 0.1 * X[:, 1], np.cos(2 * X[:, 0]) - 0.05 * X[:, 1]]
    m = KrigingModel.fit(X, Y, "poly0")
    lg = np.linspace(-3, 3, 31)
    grid_best = min(_naive(X, Y, "poly0", 10.0 ** np.array([a, b]), X[:1])[2] for a, b in itertools.product(lg, lg))
    psi_hat = _naive(X, Y, "poly0", m.theta, X[:1])[2]
    assert psi_hat <= grid_best + 1e-9, (psi_hat, grid_best, m.theta)
    # (the naive inverse loses digits here: R is ill-conditioned at the long x2 correlation length)
    assert m.objective == pytest.approx(psi_hat, abs=1e-3)
    m2 = KrigingModel.fit(X, Y, "poly0")
    np.testing.assert_array_equal(m.theta, m2.theta)
    perm = rng.permutation(len(X))
    m3 = KrigingModel.fit(X[perm], Y[perm], "poly0")
    np.testing.assert_allclose(m3.theta, m.theta, rtol=2e-2)
    # anisotropy is found: fast variation along x1, a gentle trend along x2
    assert m.theta[0] > 10 * m.theta[1], m.theta


# ------------------------------------------------------------------------------------------------
# Serialisation
# ------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("regression", ["poly0", "poly1", "poly2"])
def test_dict_round_trip_gives_identical_predictions(regression):
    X = grid(3)
    m = KrigingModel.fit(X, smooth(X), regression, input_names=("u", "v", "w"), output_names=("a", "b"))
    Xq = np.random.default_rng(0).uniform(-1.5, 1.5, (100, 3))
    y, mse = m.predict(Xq)
    for text_round_trip in (lambda d: json.loads(json.dumps(d)), lambda d: yaml.safe_load(yaml.safe_dump(d))):
        back = KrigingModel.from_dict(text_round_trip(m.to_dict()))
        y2, mse2 = back.predict(Xq)
        np.testing.assert_array_equal(y2, y)
        np.testing.assert_array_equal(mse2, mse)
        np.testing.assert_array_equal(back.theta, m.theta)
        assert (back.regression, back.kind, back.notes, back.input_names) == (m.regression, m.kind, m.notes,
                                                                               m.input_names)


def test_from_dict_rejects_bad_data():
    X = grid(3)
    d = KrigingModel.fit(X, smooth(X)).to_dict()
    for bad, match in [({k: v for k, v in d.items() if k != "theta"}, "missing keys"),
                       ({**d, "colour": 1}, "unknown keys"),
                       ({**d, "theta": [1.0, 2.0]}, "theta has shape"),
                       ({**d, "format": "dace"}, "format"),
                       ({**d, "regression": "poly3"}, "regression"),
                       ({**d, "beta": [["x", 1.0]]}, "malformed")]:
        with pytest.raises(ValueError, match=match):
            KrigingModel.from_dict(bad)


# ------------------------------------------------------------------------------------------------
# Degenerate designs and bad input
# ------------------------------------------------------------------------------------------------

def test_single_point_falls_back_to_a_constant_model():
    X = np.array([[0.3, 0.0, 0.1]])
    Y = np.array([[1.5, 2.5, -0.3]])
    m = KrigingModel.fit(X, Y, "poly1")
    assert m.kind == "constant" and m.is_constant and "single" in m.fallback_reason
    y, mse = m.predict(np.array([[0.0, 0.0, 0.0], [1.0, -1.0, 2.0]]))
    np.testing.assert_array_equal(y, np.repeat(Y, 2, axis=0))
    np.testing.assert_array_equal(mse, 0.0)
    back = KrigingModel.from_dict(json.loads(json.dumps(m.to_dict())))
    np.testing.assert_array_equal(back.predict(np.zeros(3))[0], Y[0])


def test_identical_inputs_fall_back_to_the_mean():
    X = np.tile([0.4, 0.0, 0.0], (3, 1))
    Y = np.array([[1.0, 2.0], [1.2, 2.0], [1.4, 2.0]])
    m = KrigingModel.fit(X, Y)
    assert m.kind == "constant" and "same inputs" in m.fallback_reason
    y, mse = m.predict([0.0, 0.3, 0.0])
    np.testing.assert_allclose(y, [1.2, 2.0])
    np.testing.assert_allclose(mse, [0.04, 0.0])


def test_an_input_that_does_not_vary_is_left_out():
    rng = np.random.default_rng(4)
    X = np.c_[rng.uniform(-1, 1, (12, 2)), np.full(12, 0.25)]
    Y = np.sin(X[:, :1] + X[:, 1:2])
    m = KrigingModel.fit(X, Y, "poly1", input_names=("u", "v", "w"))
    assert m.active_inputs == (0, 1) and m.theta.shape == (2,)
    assert any("input w does not vary" in s for s in m.notes), m.notes
    q = np.array([0.1, -0.2, 0.25])
    np.testing.assert_array_equal(m(q), m(q + [0, 0, 3.0]))
    np.testing.assert_allclose(m(X), Y, atol=1e-8)


@pytest.mark.parametrize("X, Y, kwargs, match", [
    (np.array([[0.0, np.nan], [1.0, 0.0]]), np.ones((2, 1)), {}, "X has non-finite"),
    (np.eye(2), np.array([[1.0], [np.inf]]), {}, "Y has non-finite"),
    (np.eye(3), np.ones((2, 1)), {}, "3 rows.*Y has 2"),
    (np.eye(3), np.ones((3, 1)), {"regression": "cubic"}, "regression must be one of"),
    (grid(2)[:9 - 1], np.ones((8, 1)), {"regression": "poly2"}, "10 terms but there are only 8"),
    (np.eye(3), np.ones((3, 1)), {"regression": "poly1"}, "4 terms but there are only 3"),
    (np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 0.0]]), np.ones((3, 1)), {}, r"repeated design sites: rows \[0, 2\]"),
    (np.eye(3), np.ones((3, 1)), {"bounds": (1.0, 0.1)}, "exceeds upper"),
    (np.eye(3), np.ones((3, 1)), {"bounds": (0.0, 1.0)}, "positive"),
    (np.eye(3), np.ones((3, 1)), {"theta0": [1.0, 2.0]}, "theta0 must be a scalar or have 3"),
    (np.eye(3), np.ones((3, 1)), {"output_names": ("a", "b")}, "output_names"),
    (np.zeros((0, 3)), np.zeros((0, 1)), {}, "shape"),
])
def test_bad_input_is_rejected_with_a_clear_message(X, Y, kwargs, match):
    with pytest.raises(ValueError, match=match):
        KrigingModel.fit(X, Y, **kwargs)


def test_bad_query_is_rejected():
    X = grid(3)
    m = KrigingModel.fit(X, smooth(X))
    with pytest.raises(ValueError, match="shape"):
        m.predict(np.zeros(2))
    with pytest.raises(ValueError, match="non-finite"):
        m.predict([0.0, np.nan, 0.0])
    y, mse = m.predict(np.zeros(3))
    assert y.shape == (2,) and mse.shape == (2,)
    with pytest.raises(ValueError):
        m.theta[0] = 5.0                                 # frozen, read-only state
