"""The predictive law (core/predictive.py): its schema, its prediction against the linear loop it was designed
on, the bound of its correction, its fixed point, and the gains file's law: key."""
from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
import yaml

from flap_ros.core.config import ConfigError
from flap_ros.core.laws import gains_from_data, load_gains, make_controller
from flap_ros.core.params import load_insect
from flap_ros.core.predictive import PredictiveController, PredictiveGains
from flap_ros.core.sensor import SensorReading, quat_exp, quat_mul

REPO = Path(__file__).resolve().parents[2]
SHIPPED = REPO / "config" / "controller_gains_predictive.yaml"
LINEAR = REPO / "config" / "controller_gains_predictive_linear.yaml"
CONTRACTIVE = REPO / "config" / "controller_gains_predictive_contractive.yaml"


@pytest.fixture(scope="module")
def data():
    return yaml.safe_load(SHIPPED.read_text())


@pytest.fixture(scope="module")
def insect():
    return load_insect(None)


def _reading(s, ctrl: PredictiveController, T: float) -> SensorReading:
    """The SI reading of a deviation state s (12,) from the law's hover (the inverse of reduced_deviation)."""
    h = ctrl.gains.hover
    L, U = h.mean_chord_m, h.reference_velocity_m_s
    q = quat_mul(np.array(h.q_WB), quat_exp(s[3:6]))
    p = ctrl.p_ref_W_m + s[0:3] * L
    v = np.array(h.v_WB_W_m_s) + s[6:9] * U
    w = np.array(h.w_WB_B_rad_s) + s[9:12] * U / L
    return SensorReading(0.0, w, np.zeros(3), q, np.zeros(3), 0.0, p, v, np.zeros(3), T, T)


def test_the_law_file_is_chosen_by_its_law_key(data, insect):
    g = load_gains(SHIPPED)
    assert isinstance(g, PredictiveGains) and isinstance(make_controller(g, insect), PredictiveController)
    pd = load_gains(None)                          # the shipped thesis PD: no law key = thesis_pd
    assert type(make_controller(pd, insect)).__name__ == "HierarchicalPD"
    bad = dict(data, law="smith")
    with pytest.raises(ConfigError, match="law.*unknown law 'smith'"):
        gains_from_data(bad)


@pytest.mark.parametrize("mutate, key", [
    (lambda d: d["model"].__setitem__("A", d["model"]["A"][:11]), "model.A"),
    (lambda d: d["model"]["B0"][0].append(0.0), "model.B0"),
    (lambda d: d["feedback"].__setitem__("G", [row[:11] for row in d["feedback"]["G"]]), "feedback.G"),
    (lambda d: d["feedback"]["G"][2].__setitem__(3, float("nan")), "feedback.G"),
    (lambda d: d["model"]["A"][0].__setitem__(0, float("inf")), "model.A"),
    (lambda d: d["prediction"].__setitem__("state_scale", [1.0] * 11), "prediction.state_scale"),
    (lambda d: d["hover"].__setitem__("q_WB", [1.0, 1.0, 0.0, 0.0]), "hover.q_WB"),
    (lambda d: d.pop("provenance"), "provenance"),
    (lambda d: d["hover"].__setitem__("stiffness", 1.0), "hover.stiffness"),
    (lambda d: d["fallback"].__setitem__("blend_to", d["fallback"]["blend_from"]), "fallback.blend_to"),
    (lambda d: d["fallback"]["thesis_pd"]["direct"].__setitem__("K_rate", [[1.0]]), "fallback.thesis_pd"),
    # the shipped file's scheduled feedback (feedback.far) and the PD blend's own scales
    (lambda d: d["feedback"].pop("far"), "feedback.far"),
    (lambda d: d["feedback"]["far"].__setitem__("G", [r[:11] for r in d["feedback"]["far"]["G"]]), "feedback.far.G"),
    (lambda d: d["feedback"]["far"]["G"][1].__setitem__(2, float("nan")), "feedback.far.G"),
    (lambda d: d["feedback"]["far"].__setitem__("blend_to", 0.5), "feedback.far.blend_to"),
    (lambda d: d["feedback"].__setitem__("structure", "static"), "feedback.far"),
    (lambda d: d["feedback"].__setitem__("far", [1, 2]), "feedback.far"),
    (lambda d: d["fallback"].__setitem__("state_scale", [1.0] * 11), "fallback.state_scale"),
])
def test_a_malformed_predictive_gains_file_is_refused_naming_the_key(data, tmp_path, mutate, key):
    d = copy.deepcopy(data)
    mutate(d)
    f = tmp_path / "g.yaml"
    f.write_text(yaml.safe_dump(d))
    with pytest.raises(ConfigError) as err:
        load_gains(f)
    assert err.value.key.startswith(key) and str(f) in str(err.value)


@pytest.mark.parametrize("key, factor", [("frequency_hz", 1.1), ("phi_amplitude_rad", 0.9), ("mean_chord_m", 1.05)])
def test_a_hover_that_does_not_match_the_insect_is_refused(data, insect, key, factor):
    d = copy.deepcopy(data)
    d["hover"][key] *= factor
    with pytest.raises(ConfigError, match=f"hover.{key}.*does not match the insect"):
        make_controller(gains_from_data(d), insect)


def _linear_map(g: PredictiveGains, t_stroke: float):
    from flap_ros.control.sampled_loop import StrokeMap

    A, B0, B1, _ = g.arrays()
    z = np.zeros_like(B0)
    return StrokeMap(sub=[(np.eye(12), z, z)] * 10 + [(A, B0, B1)], t_stroke=t_stroke, length_m=g.hover.mean_chord_m,
                     velocity_m_s=g.hover.reference_velocity_m_s, R_WB0=np.eye(3), reference_stroke=0, rel_change=0.0)


@pytest.mark.parametrize("kick", ["kick_vx", "kick_wx", "kick_wz"])
def test_the_law_is_the_designed_linear_loop_on_its_own_model(insect, kick):
    """On the linear plant of its own forward model, the law's commands are those of the loop `design bound
    --feedback predicted` searched (control/sampled_loop: u_n = -G (A s_{n-1} + B0 u_{n-1} + B1 u_{n-2})):
    the reading in SI, the hover offsets, the efference copy and the prediction all check out. (A tenth of
    the kick keeps the commands inside the limits of section 5.3.3, which the linear loop does not have.)"""
    from flap_ros.control.sampled_loop import SampledLoop

    g = load_gains(LINEAR)                       # the identified map as the forward model
    ctrl = make_controller(g, insect)
    ctrl.max_correction = np.inf
    ctrl.fallback = None
    T = insect.period_s
    model = _linear_map(g, 1.0)
    loop = SampledLoop(model, 1, 1, feedback="predicted")
    _, _, _, G = g.arrays()
    s0 = 0.1 * model.kick_state(kick)
    X, U = loop.simulate(G, np.zeros_like(G), s0, 40)
    S = X[::10]
    ctrl.last_command = ctrl.prev_command = ctrl.u_h.copy()       # a steady hover before the kick
    for n in range(40):
        s_read = S[n - 1] if n else np.zeros(12)
        out = ctrl.update(_reading(s_read, ctrl, T), n)
        np.testing.assert_allclose(out.command_unlimited - ctrl.u_h, U[n], atol=1e-9 * max(1.0, np.abs(U).max()))
    assert np.abs(U).max() > 1e-4                                 # the kick moved the wings
    assert not out.saturated


def test_far_from_hover_the_command_is_the_thesis_pds_and_near_it_the_laws(insect):
    """The blend (core/predictive.py): a reading beyond blend_to small-kick state scales gets exactly the command
    of the PD the file keeps (as that PD alone would give it), one within blend_from the predictive law's own."""
    from flap_ros.core.controller import HierarchicalPD

    g = load_gains(SHIPPED)
    fb = g.fallback
    assert fb is not None and fb.blend_to > fb.blend_from
    T = insect.period_s
    scale = np.array(fb.state_scale)                         # the shipped file measures the blend in the far scales
    for size, w in ((0.5 * fb.blend_from, 1.0), (2.0 * fb.blend_to, 0.0)):
        ctrl = make_controller(g, insect)
        pd = HierarchicalPD.from_insect(fb.thesis_pd, insect)
        s = np.zeros(12)
        s[11] = size * scale[11]                              # a yaw-rate deviation
        rd = _reading(s, ctrl, T)
        free = copy.deepcopy(ctrl)
        free.fallback = None
        out = ctrl.update(rd, 0)
        assert ctrl.last_blend == w
        want = free.update(rd, 0).command_unlimited if w == 1.0 else pd.update(rd, 0).command_unlimited
        np.testing.assert_allclose(out.command_unlimited, want, rtol=1e-12, atol=1e-15)


def test_a_position_error_alone_does_not_blend_into_the_pd(insect):
    """The blend is set by the attitude, velocity and rate deviations: a position error of any size (here beyond
    blend_to, like the PD's own steady-state offset after a 10x kick) keeps the predictive law's command, an attitude
    error of the same size in scales gets the PD's."""
    g = load_gains(SHIPPED)
    fb = g.fallback
    scale = np.array(fb.state_scale)                         # the blend's own scales (the far file's)
    for i, w in ((0, 1.0), (1, 1.0), (2, 1.0), (4, 0.0)):     # x, y, z; pitch
        ctrl = make_controller(g, insect)
        s = np.zeros(12)
        s[i] = 2.0 * fb.blend_to * scale[i]
        ctrl.update(_reading(s, ctrl, insect.period_s), 0)
        assert ctrl.last_blend == w, i


def test_the_correction_is_bounded_and_small_deviations_are_predicted_in_full(insect):
    g = load_gains(LINEAR)                       # the identified map (the physics model's: test_internal_model.py)
    ctrl = make_controller(g, insect)
    ctrl.fallback = None
    T = insect.period_s
    A, B0, B1, G = g.arrays()
    scale = np.array(g.prediction.state_scale)
    r = g.prediction.max_correction
    for size, full in ((0.2, True), (30.0, False)):          # in small-kick scales: within / far beyond the range
        s = np.zeros(12)
        s[9] = size * scale[9]                                # a roll-rate deviation
        c = (A - np.eye(12)) @ s
        c_size = np.max(np.abs(c / scale))
        c2 = copy.deepcopy(ctrl)
        out = c2.update(_reading(s, c2, T), 0)
        u_expect = c2.u_h - G @ (s + (1.0 if c_size <= r else r / c_size) * c)
        np.testing.assert_allclose(out.command_unlimited, u_expect, rtol=1e-9, atol=1e-12)
        assert (c2.last_correction_scale == 1.0) == full
        if not full:
            assert np.max(np.abs(c2.last_correction_scale * c / scale)) == pytest.approx(r)


@pytest.mark.parametrize("path", [CONTRACTIVE, LINEAR], ids=["contractive", "linear_design"])
def test_steady_command_is_the_fixed_point_of_the_update(insect, path):
    """steady_command is the update's fixed point for a constant reading (with the efference copy holding it,
    the update returns it), and iterated from the hover command the update reaches it: the efference-copy
    recursion ``du_n = -G (A s + B0 du_{n-1} + B1 du_{n-2})`` contracts for both files (the linear design's by
    its design, the flown-tuned contractive one's, the shipped file's far feedback, by the tuning's bound,
    control/predictive_tuning.py)."""
    g = load_gains(path)
    ctrl = make_controller(g, insect)
    s = np.zeros(12)
    s[2], s[4], s[8] = 0.01, 2e-3, 1e-3
    rd = _reading(s, ctrl, insect.period_s)
    u_star = ctrl.steady_command(rd)
    c = copy.deepcopy(ctrl)
    c.max_correction = np.inf
    c.fallback = None
    f = copy.deepcopy(c)
    f.last_command, f.prev_command = u_star.copy(), u_star.copy()
    np.testing.assert_allclose(f.update(rd, 0).command_unlimited, u_star, atol=1e-12)
    assert g.recursion_spectral_radius() < 1.0
    for n in range(1000):           # (the physics' recursion about this reading contracts by about 0.97 a stroke)
        out = c.update(rd, n)
    np.testing.assert_allclose(out.command_unlimited, u_star, atol=1e-10)


def _scheduled(base: dict, G_far, blend=(1.0, 2.0)) -> dict:
    d = copy.deepcopy(base)
    d["feedback"] = {"structure": "scheduled", "G": d["feedback"]["G"],
                     "far": {"G": [list(map(float, r)) for r in np.asarray(G_far, float)],
                             "blend_from": blend[0], "blend_to": blend[1]}}
    return d


def _readings(ctrl, T, sizes):
    """Readings of deviations along one direction, ``size`` state scales in its largest entry (no position)."""
    rng = np.random.default_rng(3)
    d = rng.normal(size=12)
    d[0:3] = 0.0
    d /= np.max(np.abs(d))
    return [_reading(k * d * ctrl.scale, ctrl, T) for k in sizes]


def test_a_scheduled_feedback_equal_to_its_near_one_is_the_static_law_bit_for_bit(insect):
    base = yaml.safe_load(LINEAR.read_text())
    static = make_controller(gains_from_data(copy.deepcopy(base)), insect)
    sched = make_controller(gains_from_data(_scheduled(base, base["feedback"]["G"])), insect)
    for n, rd in enumerate(_readings(static, insect.period_s, [0.1, 0.5, 1.2, 1.7, 2.5, 3.5, 0.3, 6.0, 0.05])):
        a, b = static.update(rd, n), sched.update(rd, n)
        assert np.array_equal(a.command, b.command) and np.array_equal(a.command_unlimited, b.command_unlimited)


def test_the_scheduled_gain_is_near_g_near_hover_far_g_away_and_their_mix_between(insect):
    """Against a static controller of the same file (the same prediction) and the schedule computed here: the
    gain ``G_far + phi (G - G_far)``, ``phi`` linear in the larger of the reading's and the prediction's size."""
    base = yaml.safe_load(LINEAR.read_text())
    # the PD blend out of reach, measured in scales of its own: the schedule must use prediction.state_scale
    base["fallback"]["state_scale"] = [1e6 * v for v in base["prediction"]["state_scale"]]
    G = np.array(base["feedback"]["G"], float)
    G_far = 0.5 * G
    static = make_controller(gains_from_data(copy.deepcopy(base)), insect)
    sched = make_controller(gains_from_data(_scheduled(base, G_far, (1.0, 2.0))), insect)
    seen = set()
    for n, rd in enumerate(_readings(static, insect.period_s, [0.2, 0.9, 1.3, 1.6, 2.4, 4.0, 0.4])):
        s = static.deviation(rd)
        s_hat, _ = static._predict(s, static.last_command - static.u_h, static.prev_command - static.u_h, rd)
        size = max(np.max(np.abs(s[3:] / static.scale[3:])), np.max(np.abs(s_hat[3:] / static.scale[3:])))
        phi = min(1.0, max(0.0, (2.0 - size) / 1.0))
        seen.add("near" if phi == 1 else "far" if phi == 0 else "mix")
        want = static.u_h - (G_far + phi * (G - G_far)) @ s_hat
        out = sched.update(rd, n)
        np.testing.assert_allclose(out.command_unlimited, want, rtol=1e-12, atol=1e-15)
        assert sched.last_schedule == pytest.approx(phi)
        static.update(rd, n)                                # the same efference copy in both
        static.prev_command, static.last_command = sched.prev_command.copy(), sched.last_command.copy()
    assert seen == {"near", "mix", "far"}


def test_the_pd_blend_of_a_scheduled_file_is_measured_in_its_own_scale(insect):
    """``fallback.state_scale`` sets where the PD comes in: twice the scales, twice the deviation before the PD."""
    base = yaml.safe_load(LINEAR.read_text())
    d = _scheduled(base, base["feedback"]["G"])
    d["fallback"]["state_scale"] = [2.0 * v for v in base["prediction"]["state_scale"]]
    wide = make_controller(gains_from_data(d), insect)
    plain = make_controller(gains_from_data(copy.deepcopy(base)), insect)
    fb = base["fallback"]
    mid = 0.5 * (fb["blend_from"] + fb["blend_to"])
    rd, = _readings(plain, insect.period_s, [mid])
    plain.update(rd, 0)
    wide.update(rd, 0)
    assert 0.0 < plain.last_blend < 1.0 and wide.last_blend == 1.0


def test_on_a_frozen_reading_the_shipped_scheduled_law_stays_bounded(insect):
    """The shipped file's near feedback does not contract on a frozen reading (its recursion radius is above 1): the
    commands grow until the prediction they feed leaves the near range, where the contractive far feedback takes
    over; they stay bounded (no settling: they cycle between the two). The far file alone settles (the test above)."""
    g = load_gains(SHIPPED)
    assert g.feedback.structure == "scheduled" and g.recursion_spectral_radius() > 1.0
    assert g.recursion_spectral_radius("far") < 1.0
    ctrl = make_controller(g, insect)
    s = np.zeros(12)
    s[2], s[4], s[8] = 0.01, 2e-3, 1e-3
    rd = _reading(s, ctrl, insect.period_s)
    u, phis = [], []
    for n in range(1000):
        out = ctrl.update(rd, n)
        u.append(out.command_unlimited)
        phis.append(ctrl.last_schedule)
    u = np.array(u)
    assert np.all(np.isfinite(u)) and np.degrees(np.abs(u).max()) < 60.0
    assert min(phis) < 1.0 and phis[0] == 1.0           # near first, the far feedback reached
