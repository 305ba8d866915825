"""The canonical delayed PD cascade (flap_ros.control.cascade_bound) against independent references.

- the per-stroke timing against the closed-form recursion of a double integrator under a held
  command, written out here;
- the continuous timing against the delay-differential equation integrated by the method of steps
  (delayed_pd.integrate_linear_dde), converging as the command updates get finer;
- the closed-loop matrix's spectral radius against the decay of the simulated response;
- the scaling that makes the bound universal (the coupling g only rescales k_p);
- the search: seeded, never worse than its start, the ordering of the timings, bad input.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from flap_ros.control import delayed_pd as dpd
from flap_ros.control.cascade_bound import KICKS, TIMINGS, CascadeLoop, cascade_bound, cascade_score

GAINS = (0.18, 3.5, 0.01, 25.0)        # (k, tau, k_p, tau_p): near the per-stroke optimum


def test_per_stroke_timing_is_the_held_command_recursion():
    """theta'' = u, p'' = theta with u held over a stroke: over one stroke theta gains w + u/2,
    w gains u, p gains v + theta/2 + w/6 + u/24, v gains theta + w/2 + u/6 (exact)."""
    k, tau, kp, taup = GAINS
    r = CascadeLoop("per_stroke", 1, 1, substeps=4).response(GAINS, "attitude_rate", strokes=40)
    th, w, p, v = 0.0, 1.0, 0.0, 0.0
    prev = (0.0, 0.0, 0.0, 0.0)        # the reading at n = 0: the settled hover before the kick
    for n in range(40):
        assert r.theta[4 * n] == pytest.approx(th, abs=1e-12)
        assert r.p[4 * n] == pytest.approx(p, abs=1e-12)
        rth, rw, rp, rv = prev
        u = -k * ((rth + kp * (rp + taup * rv)) + tau * rw)
        assert r.u[n] == pytest.approx(u, abs=1e-12)
        prev = (th, w, p, v)
        th, w, p, v = (th + w + u / 2, w + u, p + v + th / 2 + w / 6 + u / 24, v + th + w / 2 + u / 6)


@pytest.mark.parametrize("delays", [(0.5, 0.5), (0.3, 1.7), (1.0, 0.0)])
@pytest.mark.parametrize("kick", list(KICKS))
def test_a_fractional_delay_reads_inside_the_held_stroke(delays, kick):
    """A reading d strokes old, d a multiple of 1/m: simulated here on the fine grid of m samples per
    stroke, the state advanced exactly over each 1/m with the stroke's command held, every sample
    kept and the reading taken m d samples back."""
    m, strokes = 10, 30
    k, tau, kp, taup = GAINS
    h = 1.0 / m
    d_att, d_pos = (round(d * m) for d in delays)
    hist = [np.array(KICKS[kick], float)]          # samples from the kick on; before it the hover, 0
    read = lambda i: hist[i] if i >= 0 else np.zeros(4)
    theta, us = [], []
    for n in range(strokes):
        ra, rp = read(n * m - d_att), read(n * m - d_pos)
        u = -k * ((ra[0] + kp * (rp[2] + taup * rp[3])) + tau * ra[1])
        us.append(u)
        for _ in range(m):
            th, w, p, v = hist[-1]
            hist.append(np.array([th + w * h + u * h ** 2 / 2, w + u * h,
                                  p + v * h + th * h ** 2 / 2 + w * h ** 3 / 6 + u * h ** 4 / 24,
                                  v + th * h + w * h ** 2 / 2 + u * h ** 3 / 6]))
    ref = np.array(hist)
    r = CascadeLoop("per_stroke", *delays, substeps=m).response(GAINS, kick, strokes=strokes)
    assert np.allclose(r.u, us, rtol=1e-10, atol=1e-12 * np.max(np.abs(us)))
    assert np.allclose(r.theta, ref[:, 0], rtol=1e-9, atol=1e-11 * np.max(np.abs(ref[:, 0])))
    assert np.allclose(r.p, ref[:, 2], rtol=1e-9, atol=1e-11 * np.max(np.abs(ref[:, 2])))


def test_fractional_delays_keep_the_whole_stroke_loop_and_the_spectral_radius_is_the_decay():
    """1.0 given as a float is the whole-stroke loop bit for bit; with a fractional delay the
    command history joins the state, and the closed-loop matrix still gives the response's decay."""
    whole, same = CascadeLoop("per_stroke", 1, 1), CascadeLoop("per_stroke", 1.0, 1.0)
    assert same.n_u == 0 and np.array_equal(same.closed_loop_matrix(GAINS), whole.closed_loop_matrix(GAINS))
    assert np.array_equal(same.response(GAINS).theta, whole.response(GAINS).theta)
    loop = CascadeLoop("per_stroke", 0.5, 0.5)
    assert loop.n_u == 1 and loop.closed_loop_matrix(GAINS).shape == (9, 9)
    rho = loop.spectral_radius(GAINS)
    r = loop.response(GAINS, "attitude_rate", strokes=400)
    env = [np.max(np.abs(r.theta[10 * n:10 * (n + 20)])) for n in (200, 350)]
    assert math.log(env[1] / env[0]) / 150 == pytest.approx(math.log(rho), rel=0.05)
    # the attitude loop alone keeps the command history (the attitude feeds it)
    direct = (0.18, 3.5, 0.0, 0.0)
    assert loop.spectral_radius(direct, attitude_only=True) < 1.0 and loop.response(direct).stable
    # in the continuous timing a fractional delay is a whole number of command updates
    assert CascadeLoop("continuous", 0.5, 0.5).n_u == 0


@pytest.mark.parametrize("kick", list(KICKS))
def test_continuous_timing_converges_to_the_delay_differential_equation(kick):
    k, tau, kp, taup = GAINS
    # x = (theta, w, p, v): x' = A x + A1 x(t - 1), the command of eq. 5.27 / 5.32 delayed one stroke
    A = np.array([[0, 1, 0, 0], [0, 0, 0, 0], [0, 0, 0, 1], [1, 0, 0, 0.]])
    A1 = np.zeros((4, 4))
    A1[1] = [-k, -k * tau, -k * kp, -k * kp * taup]
    t_ref, x_ref = dpd.integrate_linear_dde(A, [(A1, 1.0)], KICKS[kick], [0, 0, 0, 0], 60.0, step=1 / 200)
    errors = []
    for m in (10, 40):
        r = CascadeLoop("continuous", 1, 1, substeps=m).response(GAINS, kick, strokes=60)
        ref = np.interp(r.t_strokes, t_ref, x_ref[:, 0])
        errors.append(np.max(np.abs(r.theta - ref)) / np.max(np.abs(ref)))
    # a command held over 1/m of a stroke lags the continuous one by 1/(2m): first order in 1/m
    # (measured 4.7 % and 1.1 % of the peak for the rate kick)
    assert errors[1] < 0.3 * errors[0]
    assert errors[1] < 0.015


def test_spectral_radius_is_the_decay_of_the_response():
    loop = CascadeLoop("per_stroke")
    rho = loop.spectral_radius(GAINS)
    assert rho < 1.0
    r = loop.response(GAINS, "attitude_rate", strokes=400)
    env = [np.max(np.abs(r.theta[10 * n:10 * (n + 20)])) for n in (200, 350)]
    # over 150 strokes the envelope decays as rho^150 (within the dominant mode's oscillation)
    assert math.log(env[1] / env[0]) / 150 == pytest.approx(math.log(rho), rel=0.05)
    assert not loop.response((0.18, 0.1, 0.0, 0.0)).stable       # D term too small: unstable
    assert loop.response((0.18, 3.5, 0.0, 0.0)).stable           # the attitude loop alone


@pytest.mark.parametrize("timing", TIMINGS)
def test_coupling_only_rescales_the_position_gain(timing):
    """Why the bound is universal: with p'' = g theta, gains (k, tau, k_p / g, tau_p) give the same
    attitude and the position times g."""
    k, tau, kp, taup = GAINS
    base = CascadeLoop(timing).response(GAINS, "attitude_rate")
    for g in (-9.81, 0.37):
        r = CascadeLoop(timing, coupling=g).response((k, tau, kp / g, taup), "attitude_rate")
        assert np.allclose(r.theta, base.theta, atol=1e-12 * np.abs(base.theta).max())
        assert np.allclose(r.p, g * base.p, atol=1e-9 * abs(g) * np.abs(base.p).max())
        assert r.t_restore == pytest.approx(base.t_restore)


@pytest.mark.parametrize("omega", [2.0, 5.0])
def test_undelayed_critically_damped_loop_restores_at_the_analytic_time(omega):
    """Without delay, k = omega^2 and tau = 2/omega give theta = t exp(-omega t) after a unit rate
    kick, which leaves 5 % of its peak exp(-1)/omega for good at omega t = x, x exp(-x) = 0.05/e."""
    from scipy.optimize import brentq

    x = brentq(lambda x: x * math.exp(-x) - 0.05 / math.e, 2.0, 20.0)
    r = CascadeLoop("continuous", 0, 0, substeps=160).response((omega ** 2, 2.0 / omega, 0.0, 0.0), "attitude_rate")
    assert r.stable
    assert r.t_restore["attitude"] == pytest.approx(x / omega, rel=0.01)
    # the command held over 1/160 stroke lags by 1/320 stroke: omega / 320 = 1.6 % less peak at omega = 5
    assert np.max(np.abs(r.theta)) == pytest.approx(math.exp(-1) / omega, rel=0.025)


@pytest.mark.parametrize("timing", TIMINGS)
def test_damping_without_control_is_the_exponential_decay(timing):
    """theta'' = -c_a theta' and p'' = -c_p p' with the gains off: after a unit kick the deviation is
    (1 - exp(-c t)) / c."""
    loop = CascadeLoop(timing, attitude_damping=0.3, position_damping=0.05)
    for kick, c, key in (("attitude_rate", 0.3, "theta"), ("position_velocity", 0.05, "p")):
        r = loop.response((0.0, 0.0, 0.0, 0.0), kick, strokes=50)
        assert np.allclose(getattr(r, key), (1.0 - np.exp(-c * r.t_strokes)) / c, rtol=1e-10, atol=1e-12)
        assert not r.stable                     # the angle itself is not restored without control
    # negative damping (an aerodynamic instability, as the thesis' printed dF_x/dv_x > 0): the same law grows
    r = CascadeLoop(timing, position_damping=-0.02).response((0.0, 0.0, 0.0, 0.0), "position_velocity", strokes=50)
    assert np.allclose(r.p, (1.0 - np.exp(0.02 * r.t_strokes)) / -0.02, rtol=1e-10, atol=1e-12)


def test_search_is_seeded_never_worse_than_its_start_and_reports_what_it_found():
    loop = CascadeLoop("per_stroke")
    a = cascade_bound(loop, evaluations=120, restarts=1, seed=3, start=GAINS)
    b = cascade_bound(loop, evaluations=120, restarts=1, seed=3, start=GAINS)
    assert a == b
    assert a["objective"] <= a["start_objective"]
    g = a["gains"]
    r = {name: loop.response((g["k"], g["tau"], g["k_p"], g["tau_p"]), name).t_restore for name in KICKS}
    for name in KICKS:
        assert a["restoring_strokes"][name] == pytest.approx(r[name])
    assert a["worst_attitude_strokes"] == pytest.approx(max(v["attitude"] for v in r.values()))
    assert a["worst_position_strokes"] <= 100.0
    assert a["spectral_radius"] < 1.0 and a["evaluations"] >= 120


def test_the_nodes_timing_costs_restoring_time():
    """The single-axis optimum (no indirect loop) in the two timings: holding the command over the
    stroke after a one-stroke-old reading is slower than the thesis' continuous one-stroke delay,
    and both are within 20 % of the chapter-4 value evaluated on the exact DDE."""
    per = cascade_bound(CascadeLoop("per_stroke"), direct_only=True, evaluations=200, restarts=1)
    cont = cascade_bound(CascadeLoop("continuous", substeps=20), direct_only=True, evaluations=200, restarts=1)
    assert per["worst_position_strokes"] is None and per["gains"]["k_p"] == 0.0
    assert cont["worst_attitude_strokes"] < per["worst_attitude_strokes"]
    o = dpd.restoring_optimum_unconstrained(0.0, 1.0)
    t, x = dpd.simulate_delayed_pd(0.0, 1.0, o.kp, o.lam, 60.0)
    exact_at_ch4_gains = dpd.restoring_time_from_samples(t, x[:, 0])
    assert cont["worst_attitude_strokes"] <= 1.2 * exact_at_ch4_gains


@pytest.mark.parametrize("kwargs, match", [
    ({"timing": "half_stroke"}, "timing must be one of"),
    ({"rate_delay_strokes": -1}, "rate_delay_strokes must be >= 0 strokes and a whole multiple of 1/sub"),
    ({"position_delay_strokes": 0.55}, "position_delay_strokes must be >= 0 strokes and a whole multiple of 1/sub"),
    ({"rate_delay_strokes": 0.5, "substeps": 3}, "a whole multiple of 1/substeps = 1/3"),
    ({"rate_delay_strokes": float("nan")}, "rate_delay_strokes must be >= 0"),
    ({"position_delay_strokes": True}, "position_delay_strokes must be >= 0"),
    ({"attitude_damping": float("nan")}, "attitude_damping must be finite"),
    ({"position_damping": float("inf")}, "position_damping must be finite"),
    ({"coupling": 0.0}, "coupling must be finite and non-zero"),
    ({"substeps": 0}, "substeps must be a whole number >= 1"),
])
def test_bad_loop_settings_are_rejected(kwargs, match):
    with pytest.raises(ValueError, match=match):
        CascadeLoop(**kwargs)


def test_bad_gains_kicks_and_search_settings_are_rejected():
    loop = CascadeLoop()
    with pytest.raises(ValueError, match="gains must be finite"):
        loop.response((0.1, float("inf"), 0.0, 1.0))
    with pytest.raises(ValueError, match="kick must be one of"):
        loop.response(GAINS, (1.0, 0.0))
    with pytest.raises(ValueError, match="kick must be one of"):
        loop.response(GAINS, "kick_wx")
    with pytest.raises(ValueError, match="attitude_only needs the position loop off"):
        loop.spectral_radius(GAINS, attitude_only=True)
    with pytest.raises(ValueError, match="start gains must be > 0"):
        cascade_bound(loop, start=(0.1, 3.0, -0.01, 20.0), evaluations=5)
    with pytest.raises(ValueError, match="evaluations must be a whole number >= 1"):
        cascade_bound(loop, evaluations=0)
    with pytest.raises(ValueError, match="slow_target_strokes must be finite and > 0"):
        cascade_bound(loop, slow_target_strokes=0.0, evaluations=5)


#: the optima `flap-ros design cascade` found with its defaults (docs/validation.md), (k, tau, k_p, tau_p)
PER_STROKE_OPTIMUM = (0.13266772761513174, 3.7354590914085652, 0.003597217765681007, 37.47834858791961)
CONTINUOUS_OPTIMUM = (0.27432864343966135, 2.6654491671938834, 0.005468718528435075, 36.11217858956787)
#: ... with `--rate-delay-strokes 0.5 --position-delay-strokes 0.5` (per-stroke timing)
HALF_STROKE_OPTIMUM = (0.2805342805776253, 2.6772785094249123, 0.005470850528142835, 36.141753508191286)

OPTIMA = {"per_stroke": (CascadeLoop("per_stroke"), PER_STROKE_OPTIMUM),
          "continuous": (CascadeLoop("continuous"), CONTINUOUS_OPTIMUM),
          "half_stroke_readings": (CascadeLoop("per_stroke", 0.5, 0.5), HALF_STROKE_OPTIMUM)}


def _objective(loop, gains):
    """The search's own objective (worst attitude time, position against its 100-stroke target)."""
    return cascade_score(loop, tuple(gains), tuple(KICKS), 300, 100.0)


@pytest.mark.parametrize("name", sorted(OPTIMA))
def test_the_documented_optima_are_local_minima_that_meet_the_position_target(name):
    """Each optimum the search documents is one: every kick restored, the position within its target, and
    no 1 % change of any gain does better (a wrong search, or a changed loop, fails here)."""
    loop, gains = OPTIMA[name]
    f0, table = _objective(loop, gains)
    assert all(r["attitude"] is not None and r["position"] is not None and r["position"] <= 100.0
               for r in table.values())
    assert f0 == pytest.approx(max(r["attitude"] for r in table.values())
                               + 0.01 * max(r["position"] for r in table.values()))
    for i in range(4):
        for scale in (0.99, 1.01):
            g = list(gains)
            g[i] *= scale
            assert _objective(loop, g)[0] > f0, (name, i, scale)


def test_what_the_timing_does_to_the_optima():
    """Each timing's optimum in the other: the thesis' continuous-timing optimum is unstable with the command
    held over the stroke (the continuous-time design's trouble in the nodes' loop), and the per-stroke one
    is slower than the continuous one in the continuous timing."""
    per, cont = CascadeLoop("per_stroke"), CascadeLoop("continuous")
    assert per.spectral_radius(CONTINUOUS_OPTIMUM) > 1.0
    assert per.response(CONTINUOUS_OPTIMUM).t_restore == {"attitude": None, "position": None}
    worst = {n: max(r["attitude"] for r in _objective(*OPTIMA[n])[1].values()) for n in OPTIMA}
    assert cont.response(PER_STROKE_OPTIMUM).t_restore["attitude"] > worst["continuous"]
    assert worst["per_stroke"] > worst["half_stroke_readings"] > worst["continuous"]   # latency 1.5 > 1.0


def test_holding_the_command_over_a_stroke_is_half_a_stroke_of_delay():
    """The per-stroke loop with half-stroke readings (the hold adds half a stroke on average) is the
    thesis' continuous loop with one-stroke delays: the search's optimum there has the continuous optimum's
    gains within 3 %, and the continuous optimum restores there, where with the nodes' one-stroke readings
    it is unstable."""
    half, cont = CascadeLoop("per_stroke", 0.5, 0.5), CascadeLoop("continuous")
    for a, b in zip(HALF_STROKE_OPTIMUM, CONTINUOUS_OPTIMUM):
        assert a == pytest.approx(b, rel=0.03)
    worst_half = max(r["attitude"] for r in _objective(half, HALF_STROKE_OPTIMUM)[1].values())
    for kick in KICKS:
        t = half.response(CONTINUOUS_OPTIMUM, kick).t_restore
        assert t["attitude"] < 1.3 * worst_half and t["position"] <= 100.0
    # the slow (position) mode is the same: a stroke of the one is ten updates of the other
    assert half.spectral_radius(CONTINUOUS_OPTIMUM) == pytest.approx(cont.spectral_radius(CONTINUOUS_OPTIMUM) ** 10,
                                                                     rel=1e-6)
    assert CascadeLoop("per_stroke").spectral_radius(CONTINUOUS_OPTIMUM) > 1.0


def test_the_delay_sweep_point_is_the_search_and_rejects_a_delay_off_the_samples(tmp_path):
    """`flap-ros sweep grid --function flap_ros.studies.sweep_points:cascade_point --param rate_delay_strokes=...`:
    each point is `design cascade` at that delay; a delay between samples fails with the reason."""
    from flap_ros.studies import sweep

    fn = "flap_ros.studies.sweep_points:cascade_point"
    pts = sweep.grid({"rate_delay_strokes": sweep.parse_range("0.3:0.55:2")}, {"evaluations": 40, "restarts": 1})
    res = sweep.run_sweep(fn, pts, tmp_path, workers=1, progress=False)
    ok, bad = res.rows
    direct = cascade_bound(CascadeLoop("per_stroke", 0.3, 0.3), evaluations=40, restarts=1)
    assert ok["status"] == "ok" and ok["results"]["attitude_strokes"] == direct["worst_attitude_strokes"]
    assert ok["results"]["k"] == direct["gains"]["k"] and ok["results"]["position_strokes"] <= 100.0
    assert bad["status"] == "failed" and "whole multiple of 1/substeps" in bad["reason"]
