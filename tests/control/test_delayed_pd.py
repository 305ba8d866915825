"""Delayed PD control theory of thesis chapter 4, checked against independent references.

References used: python-control's Pade approximation and closed-loop poles; closed-form solutions
without delay (critically damped via the Lambert W function, under-damped sine); the exact piecewise
polynomial solution of x' = -x(t-1); the algebraic double-root condition of P-only control; a
state-space (matrix exponential) impulse response; and the two optimum methods against each other.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.polynomial import Polynomial

from flap_ros.control import delayed_pd as dpd
from flap_ros.control.species import load_species
from flap_ros.core.config import ConfigError
from flap_ros.core.paths import config_file

TABLE = load_species()
CASES = sorted(TABLE.cases)


def _gains(case):
    """Measured Table 4.1 gains where printed, else the closed-loop-time optimum."""
    cs = TABLE.cases[case]
    if cs.kp_plus_measured is not None:
        return cs.kp_plus_measured, cs.lam_plus_measured
    opt = dpd.closed_loop_optimum(cs.c_plus, cs.dt_plus)
    return opt.kp, opt.lam


# ------------------------------------------------------------------------------------------------
# Pade and characteristic polynomial
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("dt", [0.25, 0.96, 2.5, 4.9])
def test_pade_is_the_same_rational_function_as_control_pade(dt):
    control = pytest.importorskip("control")
    num_c, den_c = control.pade(dt, 2)
    n, m = dpd.pade2(dt)
    # control normalises to a monic denominator: compare after the same normalisation
    np.testing.assert_allclose(np.asarray(num_c, float), n.coef[::-1] / m.coef[-1], rtol=1e-13)
    np.testing.assert_allclose(np.asarray(den_c, float), m.coef[::-1] / m.coef[-1], rtol=1e-13)
    s = 0.3 + 0.7j
    assert abs(n(s) / m(s) - np.exp(-dt * s)) < 0.05 * max(1, (dt * abs(s)) ** 5)


@pytest.mark.parametrize("c,dt,kp,lam", [(0.46, 0.96, 0.2964, 1.863), (0.75, 2.5, 0.169, 1.822),
                                         (-0.04, 2.0, 0.05, 7.0), (0.0, 1.0, 0.3, 0.0)])
def test_characteristic_polynomial_three_ways(c, dt, kp, lam):
    """Closed-form coefficients == polynomial products == s~ expansion == python-control poles."""
    q = dpd.characteristic_polynomial(c, dt, kp, lam)
    n, m = dpd.pade2(dt)
    prod = Polynomial([0, c, 1]) * m + kp * Polynomial([1, lam]) * n
    np.testing.assert_allclose(q.coef, prod.coef, rtol=1e-14, atol=1e-15)
    # s~ = s dt expansion (eq. 4.9-4.10 basis), times dt^4 * 12 / dt^2 ... : compare monic forms
    tilde = dpd.tilde_coefficients(c * dt, kp * dt ** 2, kp * lam * dt)
    monic_s = q.coef[::-1] / q.coef[-1]
    np.testing.assert_allclose(tilde / dt ** np.arange(5), monic_s, rtol=1e-12)
    control = pytest.importorskip("control")
    num, den = control.pade(dt, 2)
    loop = control.tf([kp * lam, kp], [1, c, 0]) * control.tf(num, den)
    cl = control.feedback(loop, 1)
    ref = np.sort_complex(np.asarray(cl.poles()))
    ours = np.sort_complex(dpd.poles(c, dt, kp, lam))
    np.testing.assert_allclose(ours, ref, rtol=1e-8, atol=1e-10)


# ------------------------------------------------------------------------------------------------
# closed-loop-time optimum: numeric minimax vs triple-pole algebra
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("c,dt", [(TABLE.cases[k].c_plus, TABLE.cases[k].dt_plus) for k in CASES]
                         + [(0.0, 1.0), (-0.04, 2.0), (3.0, 1.0)])
def test_closed_loop_optimum_two_methods_agree(c, dt):
    tp = dpd.closed_loop_optimum(c, dt, method="triple_pole")
    nu = dpd.closed_loop_optimum(c, dt, method="numeric")
    assert tp.stable and nu.stable
    assert nu.t_cl == pytest.approx(tp.t_cl, rel=1e-6)
    assert nu.kp == pytest.approx(tp.kp, rel=1e-5)
    assert nu.lam == pytest.approx(tp.lam, rel=1e-5)
    # the numeric optimum, found without any pole-structure assumption, shows the triple pole
    p = nu.poles
    assert np.all(np.abs(p[:3] - p[0]) < 2e-3 * abs(p[0]))
    assert p[3].real < p[0].real
    # and the triple-pole gains do give a (numerically) triple root
    q = dpd.poles(c, dt, tp.kp, tp.lam)
    assert np.all(np.abs(q[:3] - tp.poles[0]) < 1e-4 * abs(tp.poles[0]))


def test_triple_pole_solution_satisfies_derived_eq_4_10():
    cs = TABLE.cases["fruit_fly_roll"]
    a = cs.c_plus * cs.dt_plus
    opt = dpd.closed_loop_optimum(cs.c_plus, cs.dt_plus)
    kp_t, kd_t = opt.kp * cs.dt_plus ** 2, opt.kp * opt.lam * cs.dt_plus
    s2, s1 = (opt.poles[0] * cs.dt_plus).real, (opt.poles[3] * cs.dt_plus).real
    lhs = dpd.tilde_coefficients(a, kp_t, kd_t)
    rhs = np.poly([s1, s2, s2, s2])
    np.testing.assert_allclose(lhs, rhs, rtol=1e-10)
    # the first line of eq. 4.10 as printed (no minus sign) does not hold: an OCR/print sign slip
    assert abs((6 + kd_t + a) - (s1 + 3 * s2)) > 1.0
    assert 6 + kd_t + a == pytest.approx(-(s1 + 3 * s2), rel=1e-10)
    # t_CL is dt/(-s~2) with s~2 the dominant (triple) root, not dt/(-s~1) as printed
    assert opt.t_cl == pytest.approx(cs.dt_plus / -s2, rel=1e-12)


def test_closed_loop_optimum_is_not_beaten_by_any_swept_gain():
    cs = TABLE.cases["fruit_fly_yaw"]
    opt = dpd.closed_loop_optimum(cs.c_plus, cs.dt_plus)
    rng = np.random.default_rng(1)
    for kp, lam in zip(opt.kp * np.exp(rng.normal(0, 0.3, 400)), opt.lam * np.exp(rng.normal(0, 0.3, 400))):
        assert dpd.closed_loop_time(dpd.poles(cs.c_plus, cs.dt_plus, kp, lam)) >= opt.t_cl * (1 - 1e-9)


# ------------------------------------------------------------------------------------------------
# partial fractions and restoring time: analytic special cases
# ------------------------------------------------------------------------------------------------
def test_restoring_time_critically_damped_no_delay_lambert_w():
    """dt = 0, double pole at -w: xi = t exp(-w t); t_RT = -W_{-1}(-0.05/e)/w."""
    from scipy.special import lambertw

    w = 0.8
    c, lam, kp = 0.3, (2 * w - 0.3) / w ** 2, w ** 2  # c + kp lam = 2w, kp = w^2
    resp = dpd.pade_response(c, 0.0, kp, lam, "rate")
    assert list(resp.multiplicities) == [2]
    t = np.linspace(0, 20, 101)
    np.testing.assert_allclose(resp(t), t * np.exp(-w * t), atol=1e-12)
    rt = dpd.restoring_time(resp)
    exact = float(-lambertw(-0.05 / math.e, -1).real / w)
    assert rt.t_rt == pytest.approx(exact, rel=1e-9)
    assert rt.peak == pytest.approx(1 / (math.e * w), rel=1e-9)
    # the exact integrator (no delay: an ODE) agrees too
    ts, xs = dpd.simulate_delayed_pd(c, 0.0, kp, lam, 2 * exact, "rate", step=1e-3)
    assert dpd.restoring_time_from_samples(ts, xs[:, 0]) == pytest.approx(exact, rel=1e-5)


def test_restoring_time_underdamped_no_delay_closed_form():
    from scipy.optimize import brentq

    c, kp, lam = 0.2, 1.0, 0.1  # xi'' + 0.3 xi' + xi = 0
    zeta_w = 0.15
    wd = math.sqrt(1 - zeta_w ** 2)
    f = lambda t: math.exp(-zeta_w * t) * math.sin(wd * t) / wd  # noqa: E731
    resp = dpd.pade_response(c, 0.0, kp, lam, "rate")
    t = np.linspace(0, 40, 4001)
    np.testing.assert_allclose(resp(t), [f(v) for v in t], atol=1e-12)
    # independent restoring time: dense sampling of the closed form + Brent
    tt = np.linspace(0, 60, 600001)
    y = np.exp(-zeta_w * tt) * np.sin(wd * tt) / wd
    peak = np.abs(y).max()
    j = np.nonzero(np.abs(y) > 0.05 * peak)[0][-1]
    ref = brentq(lambda s: abs(f(s)) - 0.05 * peak, tt[j], tt[j + 1])
    assert dpd.restoring_time(resp).t_rt == pytest.approx(ref, rel=1e-7)
    # angle initial condition: xi = e^{-a t}(cos wd t + a/wd sin wd t)
    ra = dpd.pade_response(c, 0.0, kp, lam, "angle")
    np.testing.assert_allclose(ra(t), np.exp(-zeta_w * t) * (np.cos(wd * t) + zeta_w / wd * np.sin(wd * t)),
                               atol=1e-12)


def test_partial_fractions_of_triple_pole_match_state_space_impulse_response():
    """Eq. 4.14-4.15 (triple pole) against expm of a companion realisation of the same N/Q."""
    from scipy.linalg import expm

    cs = TABLE.cases["hummingbird"]
    opt = dpd.closed_loop_optimum(cs.c_plus, cs.dt_plus)
    resp = dpd.pade_response(cs.c_plus, cs.dt_plus, opt.kp, opt.lam, "rate")
    assert 3 in list(resp.multiplicities)
    q = dpd.characteristic_polynomial(cs.c_plus, cs.dt_plus, opt.kp, opt.lam)
    _n, m = dpd.pade2(cs.dt_plus)
    a = q.coef / q.coef[-1]
    b = np.zeros(4)
    b[:3] = m.coef / q.coef[-1]
    A = np.zeros((4, 4))
    A[:-1, 1:] = np.eye(3)
    A[-1] = -a[:4]
    for t in (0.5, 2.0, 5.0, 12.0):
        y = float(b @ expm(A * t)[:, -1])  # controllable companion form: impulse response of b/a
        assert resp(np.array([t]))[0] == pytest.approx(y, abs=1e-9)


# ------------------------------------------------------------------------------------------------
# method of steps
# ------------------------------------------------------------------------------------------------
def _exact_pure_delay(t):
    """x' = -x(t-1), x = 1 for t <= 0: x = sum_k (-1)^k (t - k + 1)_+^k / k! (method of steps by hand)."""
    return sum((-1) ** k * np.clip(t - k + 1, 0, None) ** k / math.factorial(k) for k in range(7))


def test_method_of_steps_matches_exact_piecewise_solution_fourth_order():
    errs = []
    for h in (0.05, 0.025, 0.0125):
        t, x = dpd.integrate_linear_dde([[0.0]], [([[-1.0]], 1.0)], [1.0], [1.0], 5.0, step=h)
        assert t[-1] == pytest.approx(5.0)
        errs.append(np.abs(x[:, 0] - _exact_pure_delay(t)).max())
    # up to t = 3 the solution is a piecewise cubic and RK4 + Hermite is exact; beyond it, fourth order
    assert errs[2] < 1e-9
    assert errs[0] / errs[1] > 12 and errs[1] / errs[2] > 12


def test_method_of_steps_history_conventions_and_convergence():
    cs = TABLE.cases["fruit_fly_roll"]
    kp, lam = _gains("fruit_fly_roll")
    r = []
    for step in (cs.dt_plus / 40, cs.dt_plus / 80):
        t, x = dpd.simulate_delayed_pd(cs.c_plus, cs.dt_plus, kp, lam, 12.0, "angle", step=step)
        r.append(x[-1, 0])
    t, x = dpd.simulate_delayed_pd(cs.c_plus, cs.dt_plus, kp, lam, 12.0, "angle", step=cs.dt_plus / 160)
    e1, e2 = abs(r[0] - x[-1, 0]), abs(r[1] - x[-1, 0])
    assert e2 < e1 / 8
    # constant history: xi'' = -kp xi0 during [0, dt); inactive history: xi'' = 0 there
    t, x = dpd.simulate_delayed_pd(cs.c_plus, cs.dt_plus, kp, lam, 0.5, "angle", "constant", step=1e-3)
    np.testing.assert_allclose(x[:, 1], -kp / cs.c_plus * (1 - np.exp(-cs.c_plus * t)), atol=1e-10)
    t, x = dpd.simulate_delayed_pd(cs.c_plus, cs.dt_plus, kp, lam, 0.5, "angle", "inactive", step=1e-3)
    np.testing.assert_allclose(x[:, 0], 1.0, atol=1e-12)


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("initial", ["rate", "angle"])
def test_pade_and_method_of_steps_restoring_times_agree(case, initial):
    cs = TABLE.cases[case]
    kp, lam = _gains(case)
    rt = dpd.restoring_time(dpd.pade_response(cs.c_plus, cs.dt_plus, kp, lam, initial))
    t, x = dpd.simulate_delayed_pd(cs.c_plus, cs.dt_plus, kp, lam, 1.5 * rt.t_rt + 3 * cs.dt_plus, initial,
                                   step=cs.dt_plus / 200)
    exact = dpd.restoring_time_from_samples(t, x[:, 0])
    assert exact == pytest.approx(rt.t_rt, rel=0.03)
    assert np.abs(x[:, 0]).max() == pytest.approx(rt.peak, rel=0.03)


def test_inactive_history_pade_matches_method_of_steps():
    cs = TABLE.cases["fruit_fly_yaw"]
    kp, lam = _gains("fruit_fly_yaw")
    resp = dpd.pade_response(cs.c_plus, cs.dt_plus, kp, lam, "angle", "inactive")
    t, x = dpd.simulate_delayed_pd(cs.c_plus, cs.dt_plus, kp, lam, 25.0, "angle", "inactive",
                                   step=cs.dt_plus / 100)
    assert np.abs(resp(t) - x[:, 0]).max() < 0.03
    assert dpd.restoring_time_from_samples(t, x[:, 0]) == pytest.approx(dpd.restoring_time(resp).t_rt, rel=0.03)


# ------------------------------------------------------------------------------------------------
# restoring-time optima and P-only control
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("case", CASES)
def test_restoring_optima(case):
    cs = TABLE.cases[case]
    c, dt = cs.c_plus, cs.dt_plus
    cl = dpd.closed_loop_optimum(c, dt)
    rc = dpd.restoring_optimum_constrained(c, dt)
    ru = dpd.restoring_optimum_unconstrained(c, dt)
    assert rc.stable and ru.stable
    # constraint of section 4.5.3: three poles with one real part, two of them a complex pair
    p = rc.poles
    trio = p[:3]
    assert np.ptp(trio.real) < 1e-6 * abs(trio[0].real)
    assert np.sum(np.abs(trio.imag) > 1e-6) == 2
    assert rc.sigma == pytest.approx(trio[0].real, rel=1e-6)
    # both optima restore faster than the closed-loop-time optimum (section 4.5.2-4.5.3), with a
    # larger closed-loop time constant; the unconstrained optimum is at least as good as the constrained
    t_rt_cl = dpd.evaluate(c, dt, cl.kp, cl.lam).t_rt
    assert rc.t_rt < 0.8 * t_rt_cl
    assert ru.t_rt <= rc.t_rt * (1 + 1e-9)
    assert rc.t_cl > cl.t_cl and ru.t_cl > cl.t_cl
    # the optimiser's value is the restoring time of its gains
    assert dpd.evaluate(c, dt, ru.kp, ru.lam).t_rt == pytest.approx(ru.t_rt, rel=1e-9)
    if cs.kp_plus_measured is not None:
        assert ru.t_rt <= dpd.evaluate(c, dt, cs.kp_plus_measured, cs.lam_plus_measured).t_rt
    # no member of the family nearby does better than the refined constrained optimum
    for s in rc.sigma * np.array([0.98, 0.99, 1.01, 1.02]):
        for kp, lam, _om, _s4 in dpd.three_pole_family(c, dt, s):
            assert dpd.evaluate(c, dt, kp, lam).t_rt >= rc.t_rt * (1 - 1e-9)


def test_restoring_optimum_unconstrained_beats_a_gain_grid():
    cs = TABLE.cases["fruit_fly_roll"]
    ru = dpd.restoring_optimum_unconstrained(cs.c_plus, cs.dt_plus)
    pm = dpd.performance_map(cs.c_plus, cs.dt_plus, n=14)
    cl = dpd.closed_loop_optimum(cs.c_plus, cs.dt_plus)
    assert np.nanmin(pm.t_rt) >= ru.t_rt * (1 - 1e-9)
    assert np.nanmin(pm.t_cl) >= cl.t_cl * (1 - 1e-9)
    assert np.isnan(pm.t_rt).any()  # the sweep reaches unstable gains, flagged as nan, not a number


@pytest.mark.parametrize("case", CASES)
def test_p_only_optimum_is_the_double_root_of_eq_4_26(case):
    cs = TABLE.cases[case]
    c, dt = cs.c_plus, cs.dt_plus
    po = dpd.p_only_optimum(c, dt)
    n, m = dpd.pade2(dt)
    A, B = Polynomial([0, c, 1]) * m, n
    cands = []
    for s in (A * B.deriv() - A.deriv() * B).roots():
        if abs(s.imag) > 1e-9 or s.real >= 0:
            continue
        kp = -A(s.real) / B(s.real)
        if kp > 0 and abs(dpd.poles(c, dt, kp, 0.0)[0].real - s.real) < 1e-5 * abs(s.real):
            cands.append((1 / -s.real, kp))
    t_ref, kp_ref = min(cands)
    assert po.t_cl == pytest.approx(t_ref, rel=1e-6)
    assert po.kp == pytest.approx(kp_ref, rel=1e-4)
    # section 4.6.4: P control is slower and needs a much smaller gain than PD control
    cl = dpd.closed_loop_optimum(c, dt)
    assert po.t_cl > cl.t_cl and po.kp < cl.kp


# ------------------------------------------------------------------------------------------------
# root locus, hawkmoth, config, errors
# ------------------------------------------------------------------------------------------------
def test_root_locus_end_points():
    cs = TABLE.cases["fruit_fly_yaw"]
    loc = dpd.root_locus(cs.c_plus, cs.dt_plus, cs.lam_plus_measured)
    assert loc.kp[0] == 0
    np.testing.assert_allclose(np.sort_complex(loc.poles[0]), np.sort_complex(loc.open_loop_poles), atol=1e-9)
    big = loc.poles[-1]
    for z in loc.zeros:  # three branches end at the zeros, the fourth leaves to infinity
        assert np.min(np.abs(big - z)) < 2e-2 * max(1, abs(z))
    assert np.max(np.abs(big)) > 100


def test_hawkmoth_model():
    hm = TABLE.hawkmoth
    model = hm.model()
    assert model.c == pytest.approx(hm.c_plus_table, rel=5e-3)  # SI inputs reproduce Table 4.1's c+
    kp, lam = hm.kp_plus_measured, hm.lam_plus_measured
    # decoupled limit (kappa = 0, equal delays): poles = SISO poles + Pade denominator roots + (-a)
    dec = dpd.HawkmothModel(c=model.c, a=model.a, kappa=0.0, dt_angle=1.0, dt_rate=1.0)
    _n, m = dpd.pade2(1.0)
    ref = np.concatenate([dpd.poles(model.c, 1.0, kp, lam), m.roots(), [-model.a]])
    np.testing.assert_allclose(np.sort_complex(dec.poles(kp, lam)), np.sort_complex(ref), atol=1e-7)
    # coupled model, separate delays: Pade rational response vs method of steps (forward velocity)
    assert np.all(model.poles(kp, lam).real < 0)
    for ic in ({"theta0": 0.0, "rate0": 1.0, "v0": 0.0}, {"theta0": 0.2, "rate0": -0.5, "v0": 1.0}):
        rt = model.restoring_time(kp, lam, **ic)
        t, x = model.simulate(kp, lam, 1.5 * rt.t_rt + 3, step=1 / 200, **ic)
        assert dpd.restoring_time_from_samples(t, x[:, 0]) == pytest.approx(rt.t_rt, rel=0.03)
        pitch = model.response(kp, lam, output="pitch", **ic)
        assert np.abs(pitch(t) - x[:, 1]).max() < 0.03 * np.abs(x[:, 1]).max() + 1e-3


def test_species_file_is_strict(tmp_path):
    for name, cs in TABLE.cases.items():
        assert cs.source and cs.dt_plus > 0
    assert {"fruit_fly_roll", "fruit_fly_yaw", "honeybee", "hummingbird"} <= set(TABLE.cases)
    text = config_file("species.yaml").read_text().replace("    c_plus: 0.46\n", "    c_pluss: 0.46\n")
    bad = tmp_path / "species.yaml"
    bad.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_species(bad)
    assert str(bad) in str(err.value) and "cases.fruit_fly_roll.c_pluss" in str(err.value)


def test_bad_inputs_raise_clear_errors():
    with pytest.raises(ValueError, match="delay"):
        dpd.poles(0.4, -1.0, 0.2, 1.0)
    with pytest.raises(ValueError, match="delay"):
        dpd.closed_loop_optimum(0.4, -0.5)
    with pytest.raises(ValueError, match="> 0"):
        dpd.closed_loop_optimum(0.4, 0.0)
    with pytest.raises(ValueError, match="finite"):
        dpd.poles(float("nan"), 1.0, 0.2, 1.0)
    with pytest.raises(ValueError, match="finite"):
        dpd.simulate_delayed_pd(0.4, 1.0, float("inf"), 1.0, 5.0)
    with pytest.raises(ValueError, match="initial"):
        dpd.pade_response(0.4, 1.0, 0.2, 1.0, initial="velocity")
    with pytest.raises(ValueError, match="triple-pole"):
        dpd.closed_loop_optimum(-2.0, 1.0)
    # an unstabilisable plant: the numeric optimum is flagged, never a silent NaN
    res = dpd.closed_loop_optimum(-2.0, 1.0, method="numeric")
    assert res.stable is False and res.t_cl == math.inf
    ev = dpd.evaluate(0.4, 1.0, 5.0, 0.0)  # far too much gain: unstable
    assert ev.stable is False and ev.t_rt == math.inf and ev.t_cl == math.inf
    assert not any(math.isnan(v) for v in (ev.t_cl, ev.t_rt))
