"""Scenario loader: every shipped scenario loads and means what its name says; errors name file and key."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from flap_ros.core import gusts
from flap_ros.core.config import ConfigError
from flap_ros.core.scenario import BUMBLEBEE_PERIOD_S, Scenario, list_scenarios, load_scenario, scenario_dirs

T = BUMBLEBEE_PERIOD_S
ISSUE_5 = ["hover", "kick_vx", "kick_vy", "kick_vz", "kick_wx", "kick_wy", "kick_wz", "kick_vx_large",
           "kick_vy_large", "kick_vz_large", "kick_wx_large", "kick_wy_large", "kick_wz_large", "gust_1cos",
           "torque_pulse_roll"]
SHIPPED = Path(__file__).resolve().parents[2] / "config" / "scenarios"


def test_issue_5_scenarios_are_shipped():
    assert set(ISSUE_5) <= set(list_scenarios())
    assert scenario_dirs()[0] == SHIPPED


@pytest.mark.parametrize("name", sorted(p.stem for p in SHIPPED.glob("*.yaml")))
def test_every_shipped_scenario_loads(name):
    sc = load_scenario(name)
    assert sc.name == name and sc.file.endswith(f"{name}.yaml")
    assert sc.description.strip() and sc.source.strip()
    tl = sc.timeline(T)
    assert tl.rejected == []
    for p in tl.kicks + tl.pulses:
        t0 = p.breakpoints()[0]
        assert t0 >= 5 * T                        # after settled hover
        assert sc.strokes * T - t0 >= 100 * T     # at least 100 strokes to restore x and y
    assert gusts.wind_contract_reason(tl.wind_W) is None


@pytest.mark.parametrize("name, kind, vec", [
    ("kick_vx", gusts.VelocityKick, (0.03, 0, 0)), ("kick_vy", gusts.VelocityKick, (0, 0.03, 0)),
    ("kick_vz", gusts.VelocityKick, (0, 0, 0.03)), ("kick_wx", gusts.AngularVelocityKick, (5, 0, 0)),
    ("kick_wy", gusts.AngularVelocityKick, (0, 5, 0)), ("kick_wz", gusts.AngularVelocityKick, (0, 0, 5)),
])
def test_kick_scenarios_match_the_thesis_magnitudes(name, kind, vec):
    for suffix, scale in (("", 1.0), ("_large", 10.0)):
        tl = load_scenario(name + suffix).timeline(T)
        assert len(tl.kicks) == 1 and not tl.winds and not tl.pulses
        k = tl.kicks[0]
        assert isinstance(k, kind)
        got = k.delta_v_m_s if kind is gusts.VelocityKick else k.delta_w_B_rad_s
        np.testing.assert_allclose(got, np.array(vec, float) * scale)
        if kind is gusts.VelocityKick:
            assert k.frame == "world"
        assert k.t_s == pytest.approx(20 * T)    # the runs start on the periodic hover (test_lockstep_loop)


def test_torque_pulse_and_gust_scenarios():
    tl = load_scenario("torque_pulse_roll").timeline(T)
    (p,) = tl.pulses
    assert p.duration_s == 0.005
    # angular impulse of the small roll kick: I_xx (Table 2.1) * 5 rad/s
    assert p.impulse_B[3] == pytest.approx(2.2e-9 * 5.0)
    tl = load_scenario("gust_1cos").timeline(T)
    (g,) = tl.winds
    assert isinstance(g, gusts.OneMinusCosineGust)
    assert np.linalg.norm(tl.wind_W(g.peak_time_s)) == pytest.approx(0.5)
    assert load_scenario("hover").events == ()


def test_times_in_seconds_and_strokes_agree(tmp_path):
    base = {"name": "t", "description": "d", "source": "s", "strokes": 50}
    a = dict(base, events=[{"kind": "velocity_kick", "at_stroke": 10, "delta_v_m_s": [0.03, 0, 0]}])
    b = dict(base, events=[{"kind": "velocity_kick", "at_s": 10 * T, "delta_v_m_s": [0.03, 0, 0]}])
    fa, fb = tmp_path / "a.yaml", tmp_path / "b.yaml"
    fa.write_text(yaml.safe_dump(a))
    fb.write_text(yaml.safe_dump(b))
    assert load_scenario(fa).timeline(T).kicks == load_scenario(fb).timeline(T).kicks
    # a different insect period moves stroke-timed events, not second-timed ones
    assert load_scenario(fa).timeline(2 * T).kicks[0].t_s == pytest.approx(20 * T)
    assert load_scenario(fb).timeline(2 * T).kicks[0].t_s == pytest.approx(10 * T)


def test_seeds_are_stable_and_independent():
    sc = Scenario(name="s", description="d", source="s", strokes=10, seed=3)
    assert sc.seed_for("sensor") == Scenario(name="x", description="", source="", strokes=1, seed=3).seed_for("sensor")
    assert sc.seed_for("sensor") != sc.seed_for("events[0]")
    assert sc.seed_for("sensor") != Scenario(name="s", description="d", source="s", strokes=10, seed=4).seed_for("sensor")


def test_dryden_event_is_seeded_from_the_scenario(tmp_path):
    d = {"name": "t", "description": "d", "source": "s", "strokes": 50, "seed": 7,
         "events": [{"kind": "dryden"}]}
    f = tmp_path / "t.yaml"
    f.write_text(yaml.safe_dump(d))
    tl1, tl2 = load_scenario(f).timeline(T), load_scenario(f).timeline(T)
    w1 = [tl1.wind_W(k * 1e-3) for k in range(50)]
    w2 = [tl2.wind_W(k * 1e-3) for k in range(50)]
    np.testing.assert_array_equal(w1, w2)
    d["seed"] = 8
    f.write_text(yaml.safe_dump(d))
    tl3 = load_scenario(f).timeline(T)
    w3 = [tl3.wind_W(k * 1e-3) for k in range(50)]
    assert not np.array_equal(w1, w3)


def test_overrides(tmp_path):
    d = {"name": "t", "description": "d", "source": "s", "strokes": 50,
         "sensor": {"rate_delay_strokes": 2, "rate_noise_sigma_rad_s": [0.1, 0.1, 0.1]},
         "controller": {"enabled": False, "gains_file": "my_gains.yaml"}}
    f = tmp_path / "t.yaml"
    f.write_text(yaml.safe_dump(d))
    from flap_ros.core.controller import default_gains_path

    (tmp_path / "my_gains.yaml").write_text(default_gains_path().read_text())     # a file it names must exist
    sc = load_scenario(f)
    assert sc.sensor.rate_delay(T) == pytest.approx(2 * T)
    assert sc.controller.enabled is False
    assert sc.gains_path() == tmp_path.resolve() / "my_gains.yaml"


GOOD = {"name": "t", "description": "d", "source": "s", "strokes": 50,
        "events": [{"kind": "velocity_kick", "at_stroke": 10, "delta_v_m_s": [0.03, 0, 0]}]}


def _ev(**kw):
    e = dict(GOOD["events"][0])
    for k, v in kw.items():
        if v is None:
            e.pop(k, None)
        else:
            e[k] = v
    return dict(GOOD, events=[e])


@pytest.mark.parametrize("data, key", [
    (dict(GOOD, strokez=50), "strokez"),
    ({k: v for k, v in GOOD.items() if k != "strokes"}, "strokes"),
    (dict(GOOD, strokes=0), "strokes"),
    (dict(GOOD, strokes=1.5), "strokes"),
    (dict(GOOD, seed=-1), "seed"),
    (dict(GOOD, name="a b"), "name"),
    (_ev(delta_v_ms=[0.03, 0, 0], delta_v_m_s=None), "events[0].delta_v_ms"),
    (_ev(delta_v_m_s=[0.03, 0]), "events[0].delta_v_m_s"),
    (_ev(delta_v_m_s=[".nan", 0, 0]), "events[0].delta_v_m_s[0]"),
    (_ev(delta_v_m_s=[30.0, 0, 0]), "events[0].delta_v_m_s"),
    (_ev(at_stroke=-1), "events[0].at_stroke"),
    (_ev(at_stroke=None), "events[0]"),
    (_ev(at_s=0.1), "events[0]"),
    (_ev(at_stroke=60), "events[0]"),
    (_ev(frame="ned"), "events[0].frame"),
    (_ev(kind="velocity_kik"), "events[0].kind"),
    (dict(GOOD, events=[{"kind": "gust_1cos", "at_stroke": 1, "amplitude_m_s": 0.5,
                         "direction_W": [0, 0, 0], "duration_strokes": 5}]), "events[0].direction_W"),
    (dict(GOOD, events=[{"kind": "gust_1cos", "at_stroke": 1, "amplitude_m_s": 0.5,
                         "direction_W": [1, 0, 0]}]), "events[0]"),
    (dict(GOOD, events=[{"kind": "wrench_pulse", "at_stroke": 1, "duration_s": 0.005,
                         "torque_B_N_m": [1.0, 0, 0]}]), "events[0].torque_B_N_m"),
    (dict(GOOD, events=[{"kind": "dryden", "dt_s": 0.5}]), "events[0].dt_s"),
    (dict(GOOD, events=["kick"]), "events[0]"),
    (dict(GOOD, sensor={"rate_delay_s": -0.001}), "sensor.rate_delay_s"),
    (dict(GOOD, sensor={"rate_delay_strokez": 1}), "sensor.rate_delay_strokez"),
    (dict(GOOD, controller={"enabled": "yes"}), "controller.enabled"),
    (dict(GOOD, file="x"), "file"),
])
def test_bad_scenarios_name_file_and_key(tmp_path, data, key):
    f = tmp_path / "bad.yaml"
    text = yaml.safe_dump(data).replace("'.nan'", ".nan")
    f.write_text(text)
    with pytest.raises(ConfigError) as e:
        load_scenario(f)
    assert e.value.key == key, str(e.value)
    assert str(f) in str(e.value)


def test_unknown_scenario_name_lists_the_shipped_ones():
    with pytest.raises(ConfigError, match="kick_vx"):
        load_scenario("no_such_scenario")


def test_cutting_a_scenario_before_its_events_is_the_same_error_as_in_the_file(capsys):
    """`flap-ros sim --scenario kick_wx --strokes 100` dropped the kick (then at stroke 150) silently and exited 0;
    a scenario file of that length with that kick is an error. Both are now that error, before any process."""
    from flap_ros.cli.main import main

    sc = load_scenario("kick_wx")
    with pytest.raises(ConfigError, match=r"events\[0\].*after the end of the run \(15 strokes"):
        sc.with_strokes(15)
    assert sc.with_strokes(21).strokes == 21 and sc.with_strokes(None) is sc
    assert main(["sim", "--scenario", "kick_wx", "--strokes", "15", "--bag", "never"]) == 2
    err = capsys.readouterr().err
    assert "events[0]" in err and "after the end of the run" in err


def test_a_file_the_scenario_names_is_checked_at_load_with_the_places_tried(tmp_path, monkeypatch):
    """`controller: {gains_file: config/controller_gains_sampled.yaml}` in a scenario outside the project:
    found relative to the working directory when not beside the scenario; a missing or broken file is an
    error at load naming the key and both places tried (the controller died at start, unseen)."""
    from flap_ros.core.paths import config_dirs

    repo = config_dirs()[0].parent
    base = {"name": "g", "description": "d", "source": "s", "strokes": 5, "events": []}
    f = tmp_path / "sc.yaml"
    f.write_text(yaml.safe_dump(dict(base, controller={"gains_file": "config/controller_gains_sampled.yaml"})))
    monkeypatch.chdir(repo)
    sc = load_scenario(f)
    assert sc.gains_path() == repo / "config" / "controller_gains_sampled.yaml"
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ConfigError) as e:
        load_scenario(f)
    msg = str(e.value)
    assert "controller.gains_file" in msg and str(tmp_path / "config" / "controller_gains_sampled.yaml") in msg
    assert "relative to the scenario file" in msg and "relative to the working directory" in msg
    (tmp_path / "bad.yaml").write_text("direct: {}\n")
    f.write_text(yaml.safe_dump(dict(base, controller={"gains_file": "bad.yaml"})))
    with pytest.raises(ConfigError, match="bad.yaml"):
        load_scenario(f)
