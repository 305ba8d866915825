"""The predictive law's feedback tuned on the flown loop (control/predictive_tuning.py, `flap-ros design
tune --law predictive`): the scale factors touch exactly their group of G, the search is seeded, never
returns worse than its start and reports the restoring times its gains fly, keeps the efference-copy
recursion within its bound (the shipped file's included), the result is a gains file the controller takes,
and bad input is rejected with the reason."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from flap_ros.control import predictive_tuning as pt
from flap_ros.control.flown_tuning import flown_restoring
from flap_ros.core.laws import gains_from_data
from flap_ros.core.predictive import PredictiveGains

REPO = Path(__file__).resolve().parents[2]
START = yaml.safe_load((REPO / "config" / "controller_gains_predictive_contractive.yaml").read_text())
PD = yaml.safe_load((REPO / "config" / "controller_gains.yaml").read_text())


def test_each_factor_scales_exactly_its_row_and_dof():
    G0 = np.array(START["feedback"]["G"], float)
    groups = pt.active_groups(START)
    n = len(groups)
    assert np.array_equal(np.array(pt.scaled_gains(START, np.zeros(n))["feedback"]["G"]), G0)
    assert len(set(groups)) == n and set(groups) <= set(pt.GROUPS) and len(pt.GROUPS) == 15
    for i, (row, dof) in enumerate(groups):
        z = np.zeros(n)
        z[i] = np.log(2.0)
        G = np.array(pt.scaled_gains(START, z)["feedback"]["G"], float)
        cols = list(pt.DOF_STATES[dof])
        expect = G0.copy()
        expect[row, cols] *= 2.0
        assert np.allclose(G, expect, rtol=1e-15, atol=0)
    g = pt.scaled_gains(START, np.full(n, 0.1))
    assert {k: v for k, v in g.items() if k != "feedback"} == {k: v for k, v in START.items() if k != "feedback"}
    assert isinstance(gains_from_data(g), PredictiveGains)               # still a file the controller takes


def test_the_groups_are_those_the_start_feeds_back():
    """A group whose entries of G are all zero has no factor (a design without the mean feathering angle: the
    twelve of the thesis' four commands); the shipped design feeds the mean feathering angle back on x, z and
    pitch (control/predictive_design.py), fifteen."""
    assert pt.active_groups(START) == pt.GROUPS
    four = dict(START, feedback=dict(START["feedback"], G=[list(r) for r in START["feedback"]["G"]]))
    four["feedback"]["G"][4] = [0.0] * 12
    groups = pt.active_groups(four)
    assert len(groups) == 12 and all(row != 4 for row, _ in groups)
    G = np.array(pt.scaled_gains(four, np.full(12, 0.3))["feedback"]["G"], float)
    assert np.all(G[4] == 0.0)
    with pytest.raises(ValueError, match="must be 12 finite numbers"):
        pt.scaled_gains(four, np.zeros(15))


@pytest.mark.parametrize("start,z,msg", [
    (PD, np.zeros(15), "needs predictive gains"),
    (START, np.zeros(14), "must be 15 finite numbers"),
    (START, np.r_[np.zeros(14), np.nan], "must be 15 finite numbers"),
], ids=["thesis_pd", "length", "nan"])
def test_bad_scales_are_rejected(start, z, msg):
    with pytest.raises(ValueError, match=msg):
        pt.scaled_gains(start, z)


@pytest.mark.parametrize("kw,msg", [
    (dict(objective="fast"), "objective must be one of"),
    (dict(kicks=("kick_vy_large",)), "kicks must be some of"),
    (dict(evaluations=0), "evaluations must be an integer >= 1"),
    (dict(dofs=("z", "heave")), "dofs must be distinct names"),
    (dict(dofs=()), "dofs must be distinct names"),
    (dict(max_recursion_radius=0.0), "max_recursion_radius must be a positive finite number"),
    (dict(max_recursion_radius=float("nan")), "max_recursion_radius must be a positive finite number"),
    (dict(position_target=0.0), "position_target must be a positive finite"),
    (dict(position_target=float("inf")), "position_target must be a positive finite"),
], ids=["objective", "kick", "evaluations", "dof", "no_dofs", "radius_zero", "radius_nan", "target_zero", "target_inf"])
def test_bad_arguments_are_rejected(kw, msg):
    with pytest.raises(ValueError, match=msg):
        pt.tune_predictive_flown(START, **kw)


def test_a_small_search_is_seeded_never_worse_and_reports_what_it_flew():
    kw = dict(kicks=("kick_wx",), evaluations=4, popsize=4, hover_strokes=30, after_strokes=60, seed=3)
    a = pt.tune_predictive_flown(START, **kw)
    b = pt.tune_predictive_flown(START, **kw)
    assert a.gains == b.gains and a.objective == b.objective                   # seeded
    assert 4 <= a.evaluations <= 8 and a.objective <= a.start_objective
    assert a.gains == pt.scaled_gains(START, a.log_scale) or not np.any(a.log_scale)
    again = flown_restoring(a.gains, ("kick_wx",), hover_strokes=30, after_strokes=60)
    assert again == a.restoring                                                 # what its gains fly
    assert a.start_restoring == flown_restoring(START, ("kick_wx",), hover_strokes=30, after_strokes=60)
    # the position target is the objective's x/y penalty threshold: a target below the flown y time adds it
    from flap_ros.control.sampled_loop import restoring_score

    t = pt.tune_predictive_flown(START, **dict(kw, evaluations=1, popsize=2, position_target=10.0))
    assert t.settings["position_target"] == 10.0 and a.settings["position_target"] == 100.0
    assert t.start_objective == pytest.approx(restoring_score([a.start_restoring], 60, slow_target=10.0))
    assert t.start_objective > a.start_objective + 10.0
    c = pt.tune_predictive_flown(START, **dict(kw, evaluations=2, popsize=2, dofs=("roll",)))
    moved = {pt.active_groups(START)[i][1] for i in np.flatnonzero(c.log_scale)}
    assert moved <= {"roll"} and c.settings["dofs"] == ["roll"]                # only the DoFs searched


def test_recursion_radius_is_the_growth_rate_of_the_recursion_it_names():
    """Independent reference: iterate ``du_n = -G (B0 du_{n-1} + B1 du_{n-2})`` (the law with the reading frozen,
    constant term dropped) and compare the asymptotic growth per stroke with the radius; and a scalar case
    where the companion matrix's roots are known (``du_n = a du_{n-1} + b du_{n-2}``)."""
    from flap_ros.core.predictive import efference_recursion_radius

    for z in (np.zeros(15), np.r_[np.log([2.3, 3.6, 1.0, 3.2, 0.4, 1.7]), np.zeros(9)]):
        g = pt.scaled_gains(START, z)
        rho = pt.recursion_radius(g)
        G, B0, B1 = (np.array(a, float) for a in (g["feedback"]["G"], g["model"]["B0"], g["model"]["B1"]))
        rng = np.random.default_rng(0)
        d1, d2 = rng.standard_normal(5), rng.standard_normal(5)
        logs = []
        for n in range(600):
            d1, d2 = -G @ (B0 @ d1 + B1 @ d2), d1
            size = np.linalg.norm(np.r_[d1, d2])
            logs.append(np.log(size))
            d1, d2 = d1 / size, d2 / size
        assert np.mean(logs[300:]) == pytest.approx(np.log(rho), abs=2e-2)
    a, b = 0.5, 0.24                          # roots of r^2 - a r - b: 0.8 and -0.3
    G, B0, B1 = np.array([[1.0]]), np.array([[-a]]), np.array([[-b]])
    assert efference_recursion_radius(G, B0, B1) == pytest.approx(0.8, rel=1e-12)
    with pytest.raises(ValueError, match="B0, B1"):
        efference_recursion_radius(np.ones((5, 12)), np.ones((12, 4)), np.ones((12, 4)))


def test_the_shipped_file_keeps_a_contractive_far_feedback():
    """The shipped file is scheduled: away from hover its feedback is the contractive tuned file's (recursion radius
    within the tuning's default bound, the bound named in that file's source), near hover the unbounded design's,
    whose radius its source states."""
    from flap_ros.core.laws import load_gains

    g = load_gains(REPO / "config" / "controller_gains_predictive.yaml")
    c = load_gains(REPO / "config" / "controller_gains_predictive_contractive.yaml")
    assert g.feedback.structure == "scheduled" and c.feedback.structure == "static"
    assert np.array_equal(np.array(g.feedback.far.G), np.array(c.feedback.G))
    assert c.recursion_spectral_radius() <= pt.MAX_RECURSION_RADIUS and "recursion's spectral radius kept <=" in c.source
    assert g.recursion_spectral_radius("far") == pytest.approx(c.recursion_spectral_radius())
    assert f"{g.recursion_spectral_radius():.3f}" in g.source


def test_a_bounded_search_never_leaves_the_bound():
    """With the bound just above the start's radius, the result stays within it, and a factor set beyond it
    scores worse than any flown one without being flown; unconstrained (None) the same search is free to leave it."""
    r0 = pt.recursion_radius(START)
    kw = dict(kicks=("kick_wx",), evaluations=6, popsize=6, hover_strokes=30, after_strokes=60, seed=2,
              sigma0=1.0, dofs=("z",))
    a = pt.tune_predictive_flown(START, max_recursion_radius=r0 + 1e-6, **kw)
    assert a.recursion_radius <= r0 + 1e-6 and a.start_recursion_radius == pytest.approx(r0)
    assert a.objective < pt.INFEASIBLE and a.settings["max_recursion_radius"] == pytest.approx(r0 + 1e-6)
    z = np.zeros(len(pt.active_groups(START)))
    z[[1, 4]] = np.log(8.0)                                   # amplitude and mean positional angle on z, x8
    assert pt.recursion_radius(pt.scaled_gains(START, z)) > 1.0


def test_cli_writes_tuned_predictive_gains_the_controller_accepts(tmp_path):
    out = tmp_path / "tuned.yaml"
    exe = [sys.executable, "-m", "flap_ros.cli.main", "design", "tune", "--law", "predictive"]
    p = subprocess.run(exe + ["--gains", "config/controller_gains_predictive_contractive.yaml", "--kicks", "kick_wx",
                              "--evaluations", "1", "--popsize", "2", "--workers", "1",
                              "--out", str(out), "--json"], capture_output=True, text=True, timeout=900, cwd=REPO)
    assert p.returncode == 0, p.stderr
    r = json.loads(p.stdout)
    assert set(r) >= {"law", "restoring_strokes", "start_restoring_strokes", "worst_fast_strokes", "scale",
                      "objective", "start_objective", "evaluations", "gains", "out", "recursion_spectral_radius",
                      "start_recursion_spectral_radius"}
    assert r["recursion_spectral_radius"] <= pt.MAX_RECURSION_RADIUS
    assert list(r["restoring_strokes"]) == ["kick_wx"] and r["objective"] <= r["start_objective"]
    assert set(r["scale"]) == {"amplitude.x", "amplitude.z", "amplitude.pitch", "mean_positional.x",
                               "mean_positional.z", "mean_positional.pitch", "mean_feathering.x", "mean_feathering.z",
                               "mean_feathering.pitch", "amplitude_rl.y", "amplitude_rl.roll",
                               "amplitude_rl.yaw", "mean_feathering_rl.y", "mean_feathering_rl.roll",
                               "mean_feathering_rl.yaw"}
    text = out.read_text()
    cmd = ("flap-ros design tune --law predictive --gains config/controller_gains_predictive_contractive.yaml "
           "--objective all --evaluations 1 --seed 1 --popsize 2 --kicks kick_wx")
    assert cmd in text
    from flap_ros.core.laws import load_gains

    g = load_gains(out)
    assert isinstance(g, PredictiveGains) and g.provenance.command == cmd
    assert g.model == gains_from_data(START).model                             # the forward model kept
    p = subprocess.run(exe + ["--gains", str(REPO / "config" / "controller_gains.yaml"), "--evaluations", "1"],
                       capture_output=True, text=True, timeout=120, cwd=REPO)
    assert p.returncode == 2 and "tunes predictive gains" in p.stderr
    p = subprocess.run(exe + ["--delay-strokes", "1.5", "--evaluations", "1"], capture_output=True, text=True,
                       timeout=120, cwd=REPO)
    assert p.returncode == 2 and "one-stroke sensor delay" in p.stderr
    p = subprocess.run(exe + ["--max-recursion-radius", "0", "--evaluations", "1"], capture_output=True, text=True,
                       timeout=120, cwd=REPO)
    assert p.returncode == 2 and "--max-recursion-radius must be > 0" in p.stderr


def test_cli_refuses_a_bad_position_target_and_the_predictive_options_for_the_pd():
    exe = [sys.executable, "-m", "flap_ros.cli.main", "design", "tune"]
    p = subprocess.run(exe + ["--law", "predictive", "--position-target", "0", "--evaluations", "1"],
                       capture_output=True, text=True, timeout=120, cwd=REPO)
    assert p.returncode == 2 and "--position-target must be a positive number" in p.stderr
    for extra in (["--position-target", "60"], ["--as-shipped"]):
        p = subprocess.run(exe + extra + ["--evaluations", "1"], capture_output=True, text=True, timeout=120, cwd=REPO)
        assert p.returncode == 2 and "options of --law predictive" in p.stderr, extra
