"""Gains tuned on the flown loop (control/flown_tuning.py, `flap-ros design tune`): the restoring
times it optimises are the bags' (the shifted kicks measure what the shipped scenarios measure), the
modal structure survives the search, the search is seeded and never returns worse than its start,
and bad input is rejected with the reason."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from flap_ros.control import flown_tuning as ft
from flap_ros.core.config import from_mapping
from flap_ros.core.controller import ControllerGains

REPO = Path(__file__).resolve().parents[2]
SHIPPED = yaml.safe_load((REPO / "config" / "controller_gains.yaml").read_text())


def test_shifted_kicks_measure_what_the_shipped_scenarios_measure():
    """The tuning kicks after 2 strokes of the periodic hover (against its orbit) instead of the shipped 20 (against
    the hover flown): every restoring time agrees within 0.2 stroke, and so does the flown protocol's (60 strokes)."""
    names = ("kick_wx", "kick_wy")
    fast = ft.flown_restoring(SHIPPED, names)
    ref = ft.flown_restoring(SHIPPED, names, hover_strokes=None)             # as shipped: kicks at 20
    flown = ft.flown_restoring(SHIPPED, names, baseline="flown")             # kicks at 60, the hover flown
    for kick in names:
        for dof, t in ref[kick].items():
            assert fast[kick][dof] == pytest.approx(t, abs=0.2), (kick, dof, fast[kick][dof], t)
            assert flown[kick][dof] == pytest.approx(t, abs=0.2), (kick, dof, flown[kick][dof], t)
    assert fast["kick_wy"]["y"] == 0.0 and fast["kick_wx"]["roll"] > 5.0      # not moved / moved


def test_the_periodic_hover_is_its_first_stroke_repeated():
    """On a loop that is periodic from its start (the shipped gains and sensor) the hover flown for 210 strokes is
    its first stroke repeated (orbit_baseline: the same stamps, the poses equal to the nanosecond rounding of the
    delayed readings' stamps, which the orbit does not have), and the restoring times against it are those against
    the flown hover; loops whose start is not on their orbit are told apart and refused the orbit baseline."""
    import dataclasses

    from flap_ros.bags.metrics import subtract_baseline
    from flap_ros.core.closed_loop import run_closed_loop
    from flap_ros.core.insect_model import params_from_insect
    from flap_ros.core.laws import load_gains
    from flap_ros.core.params import load_insect
    from flap_ros.core.scenario import load_scenario
    from flap_ros.core.sensor import SensorConfig

    insect = load_insect(None)
    T, gains, hover = insect.period_s, from_mapping(ControllerGains, SHIPPED, source="shipped"), load_scenario("hover")
    assert ft.periodic_loop(hover, gains, T)
    for sensor in (SensorConfig(rate_delay_strokes=0.5, position_delay_strokes=0.5),
                   SensorConfig(rate_noise_sigma_rad_s=(0.01, 0.0, 0.0)), SensorConfig(rate_bias_rad_s=(0.0, 0.01, 0.0)),
                   SensorConfig(attitude_integration="quaternion")):
        assert not ft.periodic_loop(dataclasses.replace(hover, sensor=sensor), gains, T), sensor
    assert ft.periodic_loop(dataclasses.replace(hover, sensor=SensorConfig(rate_delay_strokes=2.0)), gains, T)
    assert not ft.periodic_loop(hover, load_gains(REPO / "config" / "controller_gains_predictive.yaml"), T)

    r = run_closed_loop("hover", strokes=210, gains=gains)
    p = params_from_insect(insect)
    orbit = ft.orbit_baseline(r, 210, p.step_s, p.steps_per_stroke)
    flown = ft._pose(r)[0]
    assert np.array_equal(orbit.t_s, flown.t_s)
    dev = {k: float(np.abs(v).max()) for k, v in subtract_baseline(flown, orbit).values.items()}
    assert max(dev.values()) < 1e-7 and dev["x"] < 1e-8, dev
    assert max(dev.values()) > 0                                  # the stamps' rounding: not the same numbers

    names = ("kick_wx", "kick_vz")
    on_orbit = ft.flown_restoring(SHIPPED, names, hover_strokes=60, baseline="orbit")
    on_flown = ft.flown_restoring(SHIPPED, names, hover_strokes=60, baseline="flown")
    for kick in names:
        for dof, t in on_flown[kick].items():
            assert on_orbit[kick][dof] == pytest.approx(t, abs=2e-3), (kick, dof, on_orbit[kick][dof], t)
    with pytest.raises(ValueError, match="baseline 'orbit' needs a loop that is periodic"):
        ft.flown_restoring(SHIPPED, names, baseline="orbit", sensor={"rate_delay_strokes": 0.5})
    with pytest.raises(ValueError, match="baseline must be one of"):
        ft.flown_restoring(SHIPPED, names, baseline="hover")


def test_sensor_overrides_fly_what_a_scenario_file_with_that_sensor_flies(tmp_path):
    """`design tune --rate-delay-strokes 0.5 --position-delay-strokes 0.5`: every run, the hover's too, with
    half-stroke readings, the same restoring times as scenario files whose `sensor:` says so (flown
    here through the scenario loader and run_closed_loop), and not those of the one-stroke sensor."""
    from flap_ros.bags.metrics import dof_metrics, pose_arrays
    from flap_ros.core.closed_loop import run_closed_loop

    sensor = {"rate_delay_strokes": 0.5, "position_delay_strokes": 0.5}
    paths = {}
    for name, strokes in (("kick_wz", 90), ("hover", 90)):
        doc = yaml.safe_load((REPO / "config" / "scenarios" / f"{name}.yaml").read_text())
        doc.update(strokes=strokes, sensor=sensor)
        for ev in doc["events"]:
            ev["at_stroke"] = 30
        paths[name] = tmp_path / f"{name}.yaml"
        paths[name].write_text(yaml.safe_dump(doc))
    gains = from_mapping(ControllerGains, SHIPPED, source="shipped")
    runs = {name: run_closed_loop(path, gains=gains) for name, path in paths.items()}
    pose = {name: pose_arrays(r.t_ns / 1e9, r.x[:, 0:3], r.x[:, 3:7]) for name, r in runs.items()}
    T = runs["hover"].period_s
    ref = dof_metrics(pose["kick_wz"], t_perturbation_s=30 * T, stroke_period_s=T, baseline=pose["hover"])
    got = ft.flown_restoring(SHIPPED, ("kick_wz",), hover_strokes=30, after_strokes=60, sensor=sensor,
                             periodic_solver="chord")                 # run_closed_loop's start, bit for bit
    assert got["kick_wz"] == {dof: q["t_restore_strokes"] for dof, q in ref.items()}
    one = ft.flown_restoring(SHIPPED, ("kick_wz",), hover_strokes=30, after_strokes=60)
    assert abs(one["kick_wz"]["yaw"] - got["kick_wz"]["yaw"]) > 0.5         # the delay matters
    # a delay in strokes replaces one a scenario gives in seconds (and the other way round)
    import dataclasses

    from flap_ros.core.scenario import load_scenario
    from flap_ros.core.sensor import SensorConfig

    in_s = dataclasses.replace(load_scenario("kick_wz"), sensor=SensorConfig(rate_delay_s=0.004))
    assert ft._with_sensor(in_s, {"rate_delay_strokes": 0.5}).sensor.rate_delay(T) == 0.5 * T
    assert ft._with_sensor(in_s, {"rate_delay_s": 0.001}).sensor.rate_delay(T) == 0.001
    with pytest.raises(ValueError, match="sensor.rate_delay"):
        ft.flown_restoring(SHIPPED, ("kick_wz",), sensor={"rate_delay": 0.5})
    with pytest.raises(ValueError, match="rate_delay_strokes"):
        ft.flown_restoring(SHIPPED, ("kick_wz",), sensor={"rate_delay_strokes": -1.0})


def test_modal_parameters_round_trip_and_reject_other_structures():
    rng = np.random.default_rng(3)
    W = np.eye(4) + 0.3 * rng.standard_normal((4, 4))
    P = np.eye(4) + 0.3 * rng.standard_normal((4, 4))
    k, tau = np.array([1e-3, 2e-3, 5e-4, 3e-3]), np.array([50.0, 80.0, 20.0, 120.0])
    g = ft.modal_gains(SHIPPED, W, P, k, tau, (-0.1, 200.0, -0.2, 150.0))
    k2, tau2 = ft.modal_parameters(g["direct"]["K_position"], g["direct"]["K_rate"], W, P)
    assert np.allclose(k2, k, rtol=1e-10) and np.allclose(tau2, tau, rtol=1e-10)
    assert g["indirect"]["y"] == {"k": -0.2, "tau": 150.0} and SHIPPED["indirect"]["y"]["k"] != -0.2  # a copy
    Kp = np.array(g["direct"]["K_position"])
    Kp[0, 1] += 0.05 * np.abs(Kp).max()
    with pytest.raises(ValueError, match="not in the modal structure of eq. 5.29"):
        ft.modal_parameters(Kp, g["direct"]["K_rate"], W, P)
    with pytest.raises(ValueError, match="positive modal k"):
        ft.modal_parameters(-np.array(g["direct"]["K_position"]), g["direct"]["K_rate"], W, P)


@pytest.fixture(scope="module")
def modal_start():
    """The shipped gains' own modal structure: (W, P) of the pipeline's design."""
    from flap_ros.flight.cycle import CycleAverager
    from flap_ros.control.design_pd import design_pd, modal_structure

    return modal_structure(design_pd(CycleAverager.from_insect(n_samples=256), sampled_report=False)["report"])


def test_a_small_search_is_seeded_never_worse_and_reports_what_it_flew(modal_start):
    W, P = modal_start
    kw = dict(kicks=("kick_wy",), evaluations=4, popsize=4, hover_strokes=30, after_strokes=60, seed=5)
    a = ft.tune_flown(SHIPPED, W, P, **kw)
    b = ft.tune_flown(SHIPPED, W, P, **kw)
    assert a.gains == b.gains and a.objective == b.objective                   # seeded
    assert 4 <= a.evaluations <= 8 and a.objective <= a.start_objective   # the budget, in whole generations
    from_mapping(ControllerGains, a.gains, source="tuned")                     # the controller takes it
    k, tau = ft.modal_parameters(a.gains["direct"]["K_position"], a.gains["direct"]["K_rate"], W, P)
    assert np.allclose(k, a.k, rtol=1e-9) and np.allclose(tau, a.tau, rtol=1e-9)
    assert np.sign(a.indirect[0]) == np.sign(SHIPPED["indirect"]["x"]["k"])
    again = ft.flown_restoring(a.gains, ("kick_wy",), hover_strokes=30, after_strokes=60)
    assert again == a.restoring
    assert a.start_restoring == ft.flown_restoring(SHIPPED, ("kick_wy",), hover_strokes=30, after_strokes=60)
    assert a.gains["direct"]["rate_delay_strokes"] == 1.0 and a.settings["sensor"] is None
    half = {"rate_delay_strokes": 0.5, "position_delay_strokes": 0.5}
    c = ft.tune_flown(SHIPPED, W, P, **dict(kw, evaluations=1, popsize=2), sensor=half)
    assert c.gains["direct"]["rate_delay_strokes"] == 0.5 and c.settings["sensor"] == half      # what it is designed for
    assert c.start_restoring == ft.flown_restoring(SHIPPED, ("kick_wy",), hover_strokes=30, after_strokes=60,
                                                   sensor=half)


@pytest.mark.parametrize("kw,msg", [
    (dict(objective="fast"), "objective must be one of"),
    (dict(kicks=("kick_q",)), "kicks must be some of"),
    (dict(evaluations=0), "evaluations must be an integer >= 1"),
    (dict(workers=0), "workers must be an integer >= 1"),
], ids=["objective", "kick", "evaluations", "workers"])
def test_bad_arguments_are_rejected(kw, msg, modal_start):
    W, P = modal_start
    with pytest.raises(ValueError, match=msg):
        ft.tune_flown(SHIPPED, W, P, **kw)
    with pytest.raises(ValueError, match="six_dof"):
        ft.tune_flown(dict(SHIPPED, layout="longitudinal"), W, P)


def test_cli_writes_tuned_gains_the_controller_accepts(tmp_path):
    """`flap-ros design tune` on one kick, one CMA-ES generation: a gains file with its command and
    flown figures in the header, the JSON contract, and a clear error for bad input."""
    out = tmp_path / "tuned.yaml"
    exe = [sys.executable, "-m", "flap_ros.cli.main", "design", "tune"]
    p = subprocess.run(exe + ["--kicks", "kick_wy", "--evaluations", "1", "--out", str(out), "--json"],
                       capture_output=True, text=True, timeout=600, cwd=REPO)
    assert p.returncode == 0, p.stderr
    r = json.loads(p.stdout)
    assert set(r) >= {"restoring_strokes", "start_restoring_strokes", "worst_fast_strokes", "worst_slow_strokes",
                      "objective", "start_objective", "evaluations", "k", "tau", "indirect", "gains", "out"}
    assert list(r["restoring_strokes"]) == ["kick_wy"] and r["objective"] <= r["start_objective"]
    text = out.read_text()
    assert "flap-ros design tune --objective all --evaluations 1 --seed 1 --kicks kick_wy" in text
    from flap_ros.core.controller import load_controller_gains

    assert load_controller_gains(out).layout == "six_dof"
    # every kick run flown in full: the same restoring times as the runs stopped once settled (core/settle.py)
    p = subprocess.run(exe + ["--kicks", "kick_wy", "--evaluations", "1", "--full-runs", "--json"],
                       capture_output=True, text=True, timeout=600, cwd=REPO)
    assert p.returncode == 0, p.stderr
    full = json.loads(p.stdout)
    assert r["settings"]["settle"] is True and full["settings"]["settle"] is False
    assert full["restoring_strokes"] == r["restoring_strokes"] and full["objective"] == r["objective"]
    assert "--full-runs" in full["gains"]["source"]
    p = subprocess.run(exe + ["--delay-strokes", "nan"], capture_output=True, text=True, timeout=120, cwd=REPO)
    assert p.returncode == 2 and "--rate-delay-strokes must be finite" in p.stderr
    p = subprocess.run(exe + ["--vision-delay-strokes", "-1", "--evaluations", "1"], capture_output=True, text=True,
                       timeout=120, cwd=REPO)
    assert p.returncode == 2 and "position_delay_strokes" in p.stderr
    p = subprocess.run(exe + ["--workers", "0"], capture_output=True, text=True, timeout=120, cwd=REPO)
    assert p.returncode == 2 and "--workers must be >= 1" in p.stderr
    p = subprocess.run(exe + ["--gains", str(tmp_path / "none.yaml")], capture_output=True, text=True,
                       timeout=120, cwd=REPO)
    assert p.returncode == 2 and "none.yaml" in p.stderr


def test_every_kick_run_of_one_gains_has_the_same_orbit_so_each_is_measured_where_it_is_flown():
    """The tuning's runs (kicks after 2 strokes of the periodic hover) share their first stroke to the bit, so the
    orbit baseline of any one of them is every other's (orbit_restoring measures each run against its own, in the
    worker), and flown_restoring gives orbit_restoring of each run."""
    from flap_ros.core.closed_loop import run_closed_loop
    from flap_ros.core.insect_model import params_from_insect
    from flap_ros.core.params import load_insect

    p = params_from_insect(load_insect(None))
    names = ("kick_wx", "kick_vz", "kick_wy")
    gains = from_mapping(ControllerGains, SHIPPED, source="shipped")
    runs = {k: run_closed_loop(ft._shifted(k, ft.PERIODIC_HOVER_STROKES, 40), periodic_solver="linearised", gains=gains)
            for k in names}
    orbits = [ft.orbit_baseline(r, 42, p.step_s, p.steps_per_stroke) for r in runs.values()]
    for o in orbits[1:]:
        assert np.array_equal(o.t_s, orbits[0].t_s)
        assert all(np.array_equal(o.values[k], orbits[0].values[k]) for k in orbits[0].values)
    # what the parent measured before: every run against the first run's orbit
    from flap_ros.bags.metrics import dof_metrics

    for workers, settle in ((1, False), (2, True)):
        got = ft.flown_restoring(SHIPPED, names, after_strokes=40, workers=workers, settle=settle)
        for k, r in runs.items():
            pose, T, _ = ft._pose(r)
            met = dof_metrics(pose, t_perturbation_s=ft.PERIODIC_HOVER_STROKES * T, stroke_period_s=T, baseline=orbits[0])
            assert got[k] == {q: v["t_restore_strokes"] for q, v in met.items()}, (k, workers, settle)


def test_orbit_restoring_reads_the_orbit_only_as_far_as_the_run_went():
    """A run stopped once settled is measured against the orbit of its own length: the same restoring times, to the
    bit, as against the orbit of the full run's length (the metrics read the baseline at the run's stamps only)."""
    from flap_ros.bags.metrics import DOF_RESOLUTION, DOFS, dof_metrics
    from flap_ros.core.closed_loop import run_closed_loop
    from flap_ros.core.insect_model import params_from_insect
    from flap_ros.core.params import load_insect
    from flap_ros.core.settle import OrbitSettled

    p = params_from_insect(load_insect(None))
    n = ft.PERIODIC_HOVER_STROKES + 150
    rule = OrbitSettled(ft.PERIODIC_HOVER_STROKES, n, tuple(DOF_RESOLUTION[d] for d in DOFS))
    gains = from_mapping(ControllerGains, SHIPPED, source="shipped")
    r = run_closed_loop(ft._shifted("kick_wx", ft.PERIODIC_HOVER_STROKES, 150), periodic_solver="linearised",
                        gains=gains, settle=rule)
    assert r.commands.shape[0] < n                      # stopped early
    pose, T, _ = ft._pose(r)
    full = dof_metrics(pose, t_perturbation_s=ft.PERIODIC_HOVER_STROKES * T, stroke_period_s=T,
                       baseline=ft.orbit_baseline(r, n, p.step_s, p.steps_per_stroke))
    got = ft.orbit_restoring(r, at_stroke=ft.PERIODIC_HOVER_STROKES, strokes=n, step_s=p.step_s,
                             steps_per_stroke=p.steps_per_stroke)
    assert got == {q: v["t_restore_strokes"] for q, v in full.items()}
