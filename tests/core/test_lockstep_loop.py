"""The lockstep loop's pure cores: time base, held signals, the perturbation player, the physics stepper
and the in-process closed loop (the reference the ROS runs are compared with in tests/ros)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from flap_ros.core import frames, gusts
from flap_ros.core.closed_loop import LoopSensor, run_closed_loop, sample_stamps_ns, sensor_inputs
from flap_ros.core.lockstep import HeldSignal, ns_to_s, s_to_ns, stroke_of_stamp, stroke_stamp_ns, stroke_start_s
from flap_ros.core.perturbation_player import PerturbationPlayer
from flap_ros.core.scenario import Scenario
from flap_ros.core.sensor import SensorConfig

T = 1.0 / 139.0


# ----------------------------------------------------------------------------- time base
def test_stroke_stamps_round_trip_and_reject_other_times():
    for n in list(range(0, 2000)) + [10**5, 10**6 + 7]:
        ns = stroke_stamp_ns(n, T)
        assert stroke_of_stamp(ns, T) == n
        assert stroke_of_stamp(ns + 1, T) is None and stroke_of_stamp(ns - 1, T) is None
        t = stroke_start_s(n, T)
        assert math.floor(t / T) == n and abs(t - n * T) <= 4 * math.ulp(max(n * T, 1e-300))
    assert stroke_of_stamp(s_to_ns(0.5 * T), T) is None
    assert ns_to_s(stroke_stamp_ns(7, T)) == stroke_stamp_ns(7, T) / 1e9


def test_held_signal_is_a_zero_order_hold():
    h = HeldSignal(3)
    assert np.array_equal(h(1.0), np.zeros(3))
    h.add(1.0, [1, 0, 0])
    h.add(2.0, [2, 0, 0])
    h.add(2.0, [3, 0, 0])                       # same stamp: the later one wins
    h.add(1.5, [1, 0, 0])                       # repeats the held value: not a change
    assert h(0.999)[0] == 0 and h(1.0)[0] == 1 and h(1.9)[0] == 1 and h(2.0)[0] == 3 and h(9.0)[0] == 3
    ch = h.changes(0.0, 5.0)
    assert [(t, v[0]) for t, v in ch] == [(1.0, 1.0), (2.0, 3.0)]
    h.prune(2.5)
    assert h(2.5)[0] == 3 and len(h) == 1
    with pytest.raises(ValueError):
        h.add(3.0, [np.nan, 0, 0])


# ----------------------------------------------------------------------------- perturbation player
def _timeline(*ps):
    tl = gusts.PerturbationTimeline(ps)
    assert tl.rejected == []
    return tl


def _stream(player, horizons):
    out = []
    for h in horizons:
        out += player.advance(h)
    return [(o.kind, o.t_ns, o.frame, tuple(o.a), tuple(o.b)) for o in out]


def test_stream_does_not_depend_on_how_the_horizon_advances():
    def make():
        tl = _timeline(gusts.OneMinusCosineGust(0.5, (-1.0, 0.0, 0.0), 10 * T, 10 * T),
                       gusts.StepWind((0.0, 0.2, 0.0), 3.3 * T, 7.7 * T),
                       gusts.VelocityKick(5 * T, (0.03, 0, 0)), gusts.AngularVelocityKick(12 * T, (0, 5.0, 0)),
                       gusts.WrenchPulse(4 * T, 0.005, (0, 0, 0), (2.2e-6, 0, 0)))
        p = PerturbationPlayer(tl, T, 20)
        assert p.inject_wind(6.5 * T, (0.0, 0.0, 0.1)) is None
        return p
    end = stroke_stamp_ns(30, T)
    one = _stream(make(), [stroke_stamp_ns(n, T) for n in range(1, 31)])
    big = _stream(make(), [stroke_stamp_ns(7, T), stroke_stamp_ns(19, T), end])
    assert one == big
    kinds = [k for k, *_ in one]
    assert kinds.count("velocity_kick") == 2 and kinds.count("wrench") == 2
    times = [t for _, t, *_ in one]
    assert times == sorted(times)


def test_held_wind_is_evaluated_only_at_its_breaks_and_sends_the_same_stream(monkeypatch):
    """Where no wind varies but at its breakpoints the player evaluates only the cells at the breaks: the stream is
    the one of every grid cell evaluated, bit for bit, with every wind kind and injected winds, stroke by stroke."""
    def make():
        tl = _timeline(gusts.OneMinusCosineGust(0.5, (-1.0, 0.0, 0.0), 10 * T, 10 * T),
                       gusts.OneMinusCosineGust(0.3, (0.0, 1.0, 0.0), 60.2 * T, 3 * T),
                       gusts.StepWind((0.0, 0.2, 0.0), 3.3 * T, 37.7 * T), gusts.SteadyWind((0.05, 0.0, 0.01)),
                       gusts.DrydenTurbulence(t_start_s=80 * T, t_end_s=95.5 * T, seed=4))
        p = PerturbationPlayer(tl, T, 20)
        assert p.inject_wind(6.5 * T, (0.0, 0.0, 0.1)) is None
        assert p.inject_wind(44.25 * T, (0.1, 0.0, 0.0)) is None
        return p
    horizons = [stroke_stamp_ns(n, T) for n in range(1, 121)]
    fast = make()
    evaluated = []
    wind_W = fast.wind_W
    monkeypatch.setattr(fast, "wind_W", lambda t: (evaluated.append(t), wind_W(t))[1])
    got = _stream(fast, horizons)
    every = make()
    monkeypatch.setattr(every.timeline, "wind_varies", lambda t0, t1: True)      # every grid cell evaluated
    assert got == _stream(every, horizons)
    assert sum(k == "wind" for k, *_ in got) > 60
    assert len(evaluated) < 0.5 * 20 * 120              # the held strokes cost one evaluation per break, not 20


def test_wind_samples_midpoint_rule_and_exact_steps():
    A, dur, t0 = 0.5, 10 * T, 10 * T
    g = gusts.OneMinusCosineGust(A, (-1.0, 0.0, 0.0), t0, dur)
    p = PerturbationPlayer(_timeline(g, gusts.StepWind((0.0, 0.3, 0.0), 3.25 * T, 5.5 * T)), T, 20)
    out = p.advance(stroke_stamp_ns(40, T))
    winds = [(ns_to_s(o.t_ns), o.a) for o in out if o.kind == "wind"]
    h = HeldSignal(3)
    for t, v in winds:
        h.add(t, v)
    # the held x component integrates to the gust's A * dur / 2 (second-order accurate)
    ts = np.linspace(0, 40 * T, 400001)
    vals = np.array([h(t)[0] for t in ts])
    integral = np.trapezoid(vals, ts)
    assert integral == pytest.approx(-A * dur / 2, rel=2e-3)
    # the step wind's edges are exact
    assert h(3.25 * T + 1e-9)[1] == pytest.approx(0.3) and h(3.25 * T - 1e-9)[1] == 0.0
    assert h(5.5 * T - 1e-9)[1] == pytest.approx(0.3) and h(5.5 * T + 1e-9)[1] == 0.0
    # the peak of the held gust is within the midpoint sampling of the analytic peak
    assert min(v[0] for _, v in winds) == pytest.approx(-A, rel=2e-2)


def test_wrench_pulse_is_two_exact_samples_and_injections_apply_from_the_horizon():
    pulse = gusts.WrenchPulse(4 * T, 0.005, (0, 0, 0), (2.2e-6, 0, 0))
    p = PerturbationPlayer(_timeline(pulse), T, 20)
    out = p.advance(stroke_stamp_ns(5, T))
    w = [o for o in out if o.kind == "wrench"]
    assert [o.t_ns for o in w] == [s_to_ns(4 * T), s_to_ns(4 * T + 0.005)]
    assert w[0].b[0] == 2.2e-6 and not np.any(w[1].b) and not np.any(w[1].a)
    # a request stamped in the promised past takes effect at the horizon
    assert p.inject_kick(0.0, (0.01, 0, 0), (0, 0, 0), "world") is None
    k = [o for o in p.advance(stroke_stamp_ns(6, T)) if o.kind == "velocity_kick"]
    assert [o.t_ns for o in k] == [stroke_stamp_ns(5, T)] and k[0].source == "inject"


@pytest.mark.parametrize("kind, args, words", [
    ("kick", (0.1, (np.nan, 0, 0), (0, 0, 0), "world"), "non-finite"),
    ("kick", (0.1, (0, 0, 0), (np.inf, 0, 0), "body"), "non-finite"),
    ("kick", (0.1, (10.0, 0, 0), (0, 0, 0), "world"), "out of range"),
    ("kick", (0.1, (0.0, 0, 0), (0, 0, 0), "world"), "zero"),
    ("kick", (0.1, (0.1, 0, 0), (0, 0, 0), "map"), "frame_id"),
    ("kick", (-1.0, (0.1, 0, 0), (0, 0, 0), "world"), "negative"),
    ("wind", (0.1, (50.0, 0, 0)), "out of range"),
    ("wind", (0.1, (np.nan, 0, 0)), "non-finite"),
    ("wind", (0.1, (1.0, 0, 0), "body"), "frame_id"),
    ("wrench", (0.1, (1.0, 0, 0), (0, 0, 0)), "out of range"),
    ("wrench", (0.1, (0, 0, 0), (0, np.nan, 0)), "non-finite"),
])
def test_bad_requests_are_rejected_with_a_reason(kind, args, words):
    p = PerturbationPlayer(_timeline(), T)
    reason = getattr(p, f"inject_{kind}")(*args)
    assert reason is not None and words in reason
    assert p.advance(stroke_stamp_ns(10, T)) == []


# ----------------------------------------------------------------------------- physics stepper
@pytest.fixture(scope="module")
def stepper_factory():
    from flap_ros.core.physics_stepper import PhysicsStepper
    from flap_ros.core.params import load_insect

    insect = load_insect()
    return lambda **kw: PhysicsStepper.from_insect(insect, **kw)


def test_stroke_by_stroke_equals_one_integration(stepper_factory):
    st = stepper_factory(samples_per_stroke=10)
    x0 = st.x.copy()
    u = np.array([0.01, 0.005, 0.0, 0.0, 0.0])
    xs = [st.integrate_stroke(u).x for _ in range(3)]
    ref = st.fd.integrate(x0, 0.0, 3 * st.steps_per_stroke, [u, u, u, u], u_before=np.zeros(5))
    got = np.concatenate(xs)
    np.testing.assert_allclose(got, ref.x[10::10], rtol=1e-9, atol=1e-12)


def test_kick_is_applied_at_its_step_boundary_in_the_body_frame(stepper_factory):
    st = stepper_factory(samples_per_stroke=10)
    st.integrate_stroke(np.zeros(5))
    t_k = T + 37.4 * st.step_s                  # between steps 37 and 38 of stroke 1
    assert st.add_kick(t_k, (0.03, 0.0, 0.0), (0.0, 0.0, 0.0), "world") == (None, False)
    res = st.integrate_stroke(np.zeros(5))
    (k,) = res.kicks
    assert k.t_s == pytest.approx(T + 38 * st.step_s, abs=1e-15)
    # the world-frame kick in body axes: R_WB^T dv, at the attitude of the kick time
    ref = stepper_factory(samples_per_stroke=100)
    ref.integrate_stroke(np.zeros(5))
    tr = ref.fd.integrate(ref.x, T, 38, [np.zeros(5)] * 2, u_before=np.zeros(5))
    R = frames.quat_to_R(tr.x[-1][3:7])
    np.testing.assert_allclose(k.delta_v_B_m_s, R.T @ np.array([0.03, 0, 0]), atol=1e-15)
    np.testing.assert_allclose(R @ k.delta_v_B_m_s, [0.03, 0, 0], atol=1e-15)
    assert not np.any(k.delta_w_B_rad_s)
    # a kick stamped in the integrated past is late: applied at the start of the next stroke
    r, late = st.add_kick(0.5 * T, (0, 0, 0), (1.0, 0, 0), "body")
    assert r is None and late
    res = st.integrate_stroke(np.zeros(5))
    assert res.kicks[0].t_s == pytest.approx(2 * T) and res.kicks[0].delta_w_B_rad_s[0] == 1.0


def test_held_wind_and_wrench_are_reported_as_applied(stepper_factory):
    st = stepper_factory(samples_per_stroke=10)
    assert st.set_wind(0.3 * T, (0.0, 0.0, -0.2)) == (None, False)
    assert st.set_wrench(0.5 * T, (0, 0, 0), (2.2e-6, 0, 0)) == (None, False)
    assert st.set_wrench(0.9 * T, (0, 0, 0), (0, 0, 0)) == (None, False)
    res = st.integrate_stroke(np.zeros(5))
    assert [(t, v[2]) for t, v in res.wind_changes] == [(0.3 * T, -0.2)]
    assert [(t, v[3]) for t, v in res.wrench_changes] == [(0.5 * T, 2.2e-6), (0.9 * T, 0.0)]
    # the torque pulse spun the body up about x by about impulse / (I_xx of body + wings)
    assert res.x[-1][10] > 0.5 * 2.2e-6 * 0.4 * T / 2.2e-9
    r, _ = st.set_wind(T, (np.nan, 0, 0))
    assert "non-finite" in r


def test_divergence_stops_with_the_valid_samples(stepper_factory):
    from flap_ros.core.physics_stepper import Divergence

    st = stepper_factory(samples_per_stroke=10, max_attitude_deviation_rad=0.2)
    st.add_kick(0.0, (0, 0, 0), (200.0, 0, 0), "body")
    with pytest.raises(Divergence) as ei:
        for _ in range(5):
            st.integrate_stroke(np.zeros(5))
    e = ei.value
    assert e.quantity == "attitude deviation angle" and e.value > 0.2 and "attitude" in e.reason
    assert e.partial is None or np.all(np.diff(e.partial.t_s) > 0)


# ----------------------------------------------------------------------------- loop cores
def test_sensor_inputs_is_the_rotation_of_frames():
    rng = np.random.default_rng(3)
    for _ in range(50):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        v = rng.normal(size=3)
        np.testing.assert_allclose(sensor_inputs(v, q), frames.quat_to_R(q) @ v, atol=1e-14)


def test_loop_sensor_publishes_at_stroke_boundaries():
    s = LoopSensor(SensorConfig(), T, seed=1)
    q = np.array([math.cos(math.pi / 8), 0, -math.sin(math.pi / 8), 0])
    out = []
    for n in range(3):
        for t_ns in sample_stamps_ns([n * T + k * T / 10 for k in range(1, 11)], n, T):
            out.append(s.on_state(int(t_ns), np.zeros(3), q, np.zeros(3), np.array([0.0, 1.0, 0.0])))
    got = [w.t_ns for w in out if w is not None]
    assert got == [stroke_stamp_ns(n, T) for n in (1, 2, 3)]
    with pytest.raises(ValueError):
        s.on_state(stroke_stamp_ns(3, T), np.zeros(3), q, np.zeros(3), np.zeros(3))


def test_closed_loop_is_deterministic_and_holds_hover():
    sc = Scenario(name="t", description="d", source="s", strokes=12, seed=5,
                  events=[{"kind": "angular_velocity_kick", "at_stroke": 3, "delta_w_B_rad_s": [5.0, 0, 0]}],
                  sensor={"rate_noise_sigma_rad_s": [0.5, 0.5, 0.5]})
    a = run_closed_loop(sc)
    b = run_closed_loop(sc)
    # 10 samples per stroke + t = 0 + the post-kick sample 1 ns after the kick (msg_docs/state.md)
    assert a.divergence is None and a.x.shape == (12 * 10 + 2, 25)
    i = int(np.flatnonzero(np.diff(a.t_ns) == 1)[0])          # the pre/post-kick pair, one stamp tick apart
    assert abs(a.t_ns[i] - 3 * a.period_s * 1e9) <= 1                  # at the stroke-3 boundary
    assert a.x[i + 1, 10] - a.x[i, 10] == pytest.approx(5.0, abs=1e-9)     # the whole jump in w_x
    assert np.array_equal(a.x, b.x) and np.array_equal(a.t_ns, b.t_ns) and np.array_equal(a.commands, b.commands)
    c = run_closed_loop(sc, seed=6)                 # another sensor-noise stream
    assert not np.array_equal(a.commands, c.commands)
    assert np.all(np.abs(a.x[:, 0:3]) < 0.01)


def _estimate_errors(t_kick_s=None, strokes=4, delay_strokes=0.0):
    """Attitude-estimate error vectors (log(q_true(t - d)^-1 q_est(t)), rad) at every sample, for the
    sensor delay ``d``; and the sensed rates."""
    from flap_ros.core.params import load_insect
    from flap_ros.core.physics_stepper import PhysicsStepper
    from flap_ros.core.sensor import quat_conj, quat_log, quat_mul

    stepper = PhysicsStepper.from_insect(load_insect(), samples_per_stroke=10)
    T = stepper.period_s
    sensor = LoopSensor(SensorConfig(rate_delay_strokes=delay_strokes, position_delay_strokes=delay_strokes), T,
                        publish_every_sample=True)
    x = stepper.x
    sensor.on_state(0, x[0:3], x[3:7], x[7:10], x[10:13])
    if t_kick_s is not None:
        assert stepper.add_kick(t_kick_s, [0.0, 0.0, 0.0], [5.0, 0.0, 0.0], "body")[0] is None
    out, rates, truth = {}, {}, [(0, x[3:7].copy())]
    for n in range(strokes):
        res = stepper.integrate_stroke(np.zeros(5))
        for t_ns, xs in zip(sample_stamps_ns(res.t_s, n, T), res.x):
            w = sensor.on_state(int(t_ns), xs[0:3], xs[3:7], xs[7:10], xs[10:13])
            truth.append((int(t_ns), xs[3:7].copy()))
            d_ns = round(delay_strokes * T * 1e9)
            q_then = [q for t, q in truth if abs(t - (int(t_ns) - d_ns)) <= 1]
            if q_then:
                out[int(t_ns)] = quat_log(quat_mul(quat_conj(q_then[0]), w.q_WB))
                rates[int(t_ns)] = w.w_B_rad_s
    return T, stepper.step_s, out, rates


def test_the_perturbation_scenarios_perturb_a_steady_hover():
    """The runs start on the periodic hover (core/periodic_hover.py); from rest, the start-up transient
    (mostly the slow indirect x loop) had to be over when a scenario perturbs the hover, or the bag alone
    (``flap-ros sim``'s summary) measures the kick against a moving hover. From the stroke before the
    first perturbation of the shipped kick, pulse and gust scenarios (stroke 20) to the end of the
    longest of them, the hover's stroke means stay within 20 nm in position and 1e-6 rad in attitude:
    far below 5 % of the smallest peak a small kick leaves (x after kick_wx ~6 um, z ~1.5 um, pitch
    ~1.6e-3 rad). From rest, with the kicks at stroke 60, the hover still moved 13 um in x, 0.37 um in z
    and 2.2e-4 rad in pitch."""
    from flap_ros.core.frames import quat_to_euler_rpy
    from flap_ros.core.scenario import list_scenarios, load_scenario

    starts, ends = [], []
    for name in list_scenarios():
        sc = load_scenario(name)
        tl = sc.timeline(1.0)                      # times in strokes
        first = [p.breakpoints()[0] for p in (*tl.kicks, *tl.pulses, *tl.winds) if p.breakpoints()]
        if first and min(first) > 0:               # (turbulence blows from the start, by design)
            starts.append(min(first))
            ends.append(sc.strokes)
    assert len(starts) >= 14, f"perturbation scenarios: {len(starts)}"
    n0 = int(math.floor(min(starts))) - 1
    r = run_closed_loop("hover", strokes=max(ends))
    stroke = np.floor(r.t_ns / 1e9 / r.period_s + 1e-6).astype(int)
    V = np.concatenate([r.x[:, 0:3], quat_to_euler_rpy(r.x[:, 3:7])], axis=1)
    means = np.array([V[stroke == n].mean(axis=0) for n in range(n0, max(ends))])
    drift = np.abs(means - means[0]).max(axis=0)
    assert drift[:3].max() < 20e-9, f"hover position moves by {drift[:3]} m after stroke {n0}"
    assert drift[3:].max() < 1e-6, f"hover attitude moves by {drift[3:]} rad after stroke {n0}"


@pytest.mark.parametrize("at_step", [0, 37])          # at a stroke boundary, and between two samples
def test_attitude_estimate_sees_a_kick_where_it_happens(at_step):
    """The pre/post-kick samples let the haltere's attitude integral follow an instantaneous rate jump:
    the kick adds much less to the estimate's error (the flapping ripple's own trapezoid error is
    there with or without it) than the dw dt / 2 = 1.8e-3 rad a ramp over one sample interval would
    (5 rad/s, 10 samples per stroke). Measured: 3e-5 / 2.0e-4 rad (kick on a sample / between two),
    1.8e-3 / 7.2e-4 without the two samples."""
    T, h, base, _ = _estimate_errors()
    _, _, kicked, _ = _estimate_errors(2 * T + at_step * h)
    common = [t for t in kicked if t in base and t > round((2 * T + at_step * h) * 1e9) + 1]
    added = max(float(np.linalg.norm(kicked[t] - base[t])) for t in common[:10])   # the stroke after it
    assert added < 3e-4, added


def test_delayed_reading_carries_the_whole_kick_one_stroke_later():
    """With the default one-stroke delay the reading at the stroke boundary one stroke after a kick at
    a boundary carries the kicked rate (the state at the kick time is the post-kick one), not an
    interpolation across the 1 ns pre/post pair by the nanosecond rounding of the stamps (it carried
    2.0 of the 5 rad/s before), and the attitude estimate has no ramp across the jump: the same
    small added error as with zero delay (previous test)."""
    T, h, base, base_w = _estimate_errors(strokes=5, delay_strokes=1.0)
    _, _, kicked, kicked_w = _estimate_errors(2 * T, strokes=5, delay_strokes=1.0)
    t3 = round(3 * T * 1e9)
    (t_read,) = [t for t in kicked_w if abs(t - t3) <= 1]
    assert kicked_w[t_read][0] - base_w[t_read][0] == pytest.approx(5.0, abs=1e-9)
    assert np.allclose(kicked_w[t_read][1:], base_w[t_read][1:], atol=1e-9)
    common = [t for t in kicked if t in base and t > t_read]
    added = max(float(np.linalg.norm(kicked[t] - base[t])) for t in common[:10])
    assert added < 3e-4, added


def test_a_change_to_zero_exactly_on_a_stroke_boundary_is_reported_as_applied():
    """The wind changed to zero exactly at a stroke start (an injection stamped 1.0 s = stroke 139) is what
    the integration uses from there on, and what the stroke reports as applied (it reported nothing: the
    held signal forgot the value before the boundary, so the change looked like zero to zero)."""
    from flap_ros.core.physics_stepper import PhysicsStepper

    sp = PhysicsStepper.from_insect(samples_per_stroke=2)
    T = sp.period_s
    n0 = 137
    sp.stroke = n0                                      # the state is irrelevant here: two strokes of hover
    t_wind, t_zero = stroke_start_s(n0, T), stroke_start_s(n0 + 2, T)
    assert t_zero == 1.0                                # 139 strokes of 1/139 s
    assert sp.set_wind(t_wind, [0.2, 0.0, 0.0]) == (None, False)
    assert sp.set_wind(t_zero, [0.0, 0.0, 0.0]) == (None, False)
    first = sp.integrate_stroke(np.zeros(5))
    assert [(t, list(v)) for t, v in first.wind_changes] == [(t_wind, [0.2, 0.0, 0.0])]
    sp.integrate_stroke(np.zeros(5))
    third = sp.integrate_stroke(np.zeros(5))
    assert [(t, list(v)) for t, v in third.wind_changes] == [(t_zero, [0.0, 0.0, 0.0])]
    assert np.array_equal(sp.wind(t_zero), np.zeros(3))                 # what the integration used
