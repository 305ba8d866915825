"""The design pipeline (trim -> linearize -> modal design) and the gains it ships."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from flap_ros.flight.cycle import CycleAverager
from flap_ros.control.design_pd import design_pd
from flap_ros.core.controller import load_controller_gains

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def result():
    return design_pd(CycleAverager.from_insect(n_samples=128))


def _restoring_strokes(D, W, Kp, Kd, T, x0_rate, strokes=40, steps_per_stroke=200):
    """Linear direct loop q'' = D q' + W u(t - T), u = -(Kp q + Kd q') by the method of steps; the
    time (strokes) after which |q| stays within 5 % of its peak, per component of the kicked axis."""
    dt = T / steps_per_stroke
    n = int(strokes * steps_per_stroke)
    lag = steps_per_stroke
    q = np.zeros((n + 1, 4))
    v = np.zeros((n + 1, 4))
    v[0] = x0_rate
    for i in range(n):
        j = max(i - lag, 0)
        u = -(Kp @ q[j] + Kd @ v[j]) if i >= lag else np.zeros(4)
        a = D @ v[i] + W @ u
        v[i + 1] = v[i] + dt * a
        q[i + 1] = q[i] + dt * v[i + 1]
    k = int(np.argmax(np.abs(x0_rate)))
    mag = np.abs(q[:, k])
    inside = mag <= 0.05 * mag.max()
    last_out = np.flatnonzero(~inside)[-1]
    return (last_out + 1) * dt / T, np.abs(q[-200:]).max() / max(mag.max(), 1e-300)


def test_gains_stabilize_the_linear_model_within_ten_strokes(result):
    rep, g = result["report"], result["gains"]
    D, W = np.array(rep["D"]), np.array(rep["W"])
    Kp, Kd = np.array(g["direct"]["K_position"]), np.array(g["direct"]["K_rate"])
    T = rep["t_stroke"]
    for axis in range(4):                       # z, roll, pitch, yaw rate kicks
        x0 = np.zeros(4)
        x0[axis] = 1e-3
        t_rt, tail = _restoring_strokes(D, W, Kp, Kd, T, x0)
        assert t_rt < 10.0, (axis, t_rt)
        assert tail < 0.05
    for mo in rep["modes"]:                     # restoring optimum: three poles with one real part (4.5.3)
        p = np.array(mo["poles"])
        assert np.all(p[:, 0] < 0)
        assert np.allclose(p[:3, 0], p[0, 0], rtol=1e-4)


def test_closed_loop_criterion_gives_the_triple_pole_and_restores_slower(result):
    cl = design_pd(CycleAverager.from_insect(n_samples=128), criterion="closed_loop")
    rep = cl["report"]
    for mo in rep["modes"]:
        p = np.array(mo["poles"])
        assert np.allclose(p[:3, 0], p[0, 0], rtol=1e-4) and np.allclose(p[:3, 1], 0, atol=1e-6)
    D, W, T = np.array(rep["D"]), np.array(rep["W"]), rep["t_stroke"]
    x0 = np.array([1e-3, 0, 0, 0])
    t_cl, _ = _restoring_strokes(D, W, np.array(cl["gains"]["direct"]["K_position"]),
                                 np.array(cl["gains"]["direct"]["K_rate"]), T, x0)
    t_rt, _ = _restoring_strokes(D, W, np.array(result["gains"]["direct"]["K_position"]),
                                 np.array(result["gains"]["direct"]["K_rate"]), T, x0)
    assert t_rt < t_cl


def test_shipped_gains_are_what_the_pipeline_computes(result):
    """The shipped file is `flap-ros design pd --loop sampled` tuned by `flap-ros design tune` (its
    header and source say so): the modal structure of the continuous-time design (P W K_position
    P^-1 and P W K_rate P^-1 diagonal, eq. 5.29), and the flown restoring times written in its
    header are what the nodes' loop gives, for it and for its start (config/controller_gains_sampled.yaml,
    the sampled-loop design), and better for it (re-running the seeded searches here would take an
    hour; the structure and the figures are what matter)."""
    import re

    import yaml

    from flap_ros.control import flown_tuning as ft
    from flap_ros.control import modal_design as md
    from flap_ros.control import sampled_loop as sl

    path = REPO / "config" / "controller_gains.yaml"
    shipped = load_controller_gains(path)
    assert shipped.layout == "six_dof" and shipped.state_convention == "body_flu"
    assert shipped.source.startswith("flap-ros design tune") and "design pd --loop sampled" in shipped.source
    assert shipped.limits.desired_attitude_max_deg == 15.0
    rep = result["report"]
    D, W = np.array(rep["D"]), np.array(rep["W"])
    _, P = md.diagonalise(D)
    Kp, Kd = shipped.matrices()
    for K in (Kp, Kd):
        M = P @ W @ K @ np.linalg.inv(P)
        assert np.abs(M - np.diag(np.diag(M))).max() < 2e-3 * np.abs(np.diag(M)).max()
        assert np.all(np.diag(M) > 0)
    assert shipped.indirect.latency_strokes == 3.0
    header = " ".join(path.read_text().splitlines()[:6])
    fast, slow, fast0, slow0 = (float(v) for v in re.search(
        r"z/roll/pitch/yaw ([\d.]+) strokes, of x/y ([\d.]+) strokes \(the start: ([\d.]+) strokes, ([\d.]+) strokes",
        header).groups())
    # the start its header names: the sampled-loop design, in the same modal structure
    start_file = re.search(r"design tune --gains (\S+) ", header).group(1)
    start = yaml.safe_load((REPO / start_file).read_text())
    assert start["source"].startswith("flap-ros design pd --loop sampled")
    assert start["source"] in shipped.source
    ft.modal_parameters(start["direct"]["K_position"], start["direct"]["K_rate"], W, P)
    for gains, want in ((yaml.safe_load(path.read_text()), (fast, slow)), (start, (fast0, slow0))):
        table = ft.flown_restoring(gains)
        assert sl.worst_restoring_time(table, lambda n, k: k in sl.FAST_DOFS) == pytest.approx(want[0], abs=0.1)
        assert sl.worst_restoring_time(table, lambda n, k: k in sl.SLOW_DOFS) == pytest.approx(want[1], abs=0.1)
    assert fast < fast0 and slow < slow0


def test_cli_writes_a_file_the_controller_accepts(tmp_path):
    out = tmp_path / "gains.yaml"
    p = subprocess.run([sys.executable, "-m", "flap_ros.cli.main", "design", "pd", "--samples", "64", "--out", str(out),
                        "--json"], capture_output=True, text=True, timeout=180)
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert d["out"] == str(out) and "gains" in d and len(d["report"]["modes"]) == 4
    assert load_controller_gains(out).indirect is not None
    p = subprocess.run([sys.executable, "-m", "flap_ros.cli.main", "design", "pd", "--delay-strokes", "-1"],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode != 0 and "delay" in p.stderr


def test_gains_file_bounds_the_desired_attitude_and_reports_the_sampled_loop(result):
    assert result["gains"]["limits"] == {"desired_attitude_max_deg": 15.0}
    sp = result["report"]["sampled_loop"]
    assert sp["rate_delay_strokes"] == 1 and sp["position_delay_strokes"] == 1
    assert 0 < sp["spectral_radius"] < 1
    assert set(sp["restoring_strokes"]) == {"kick_vx", "kick_vy", "kick_vz", "kick_wx", "kick_wy", "kick_wz"}
    # the continuous-time design restores within 10 strokes on its own model (test above) but not in
    # the sampled loop the nodes run: the report says so instead of promising 10
    assert sp["worst_fast_strokes"] is None or sp["worst_fast_strokes"] > 10
    unbounded = design_pd(CycleAverager.from_insect(n_samples=128), desired_attitude_max_deg=None)
    assert "limits" not in unbounded["gains"]
    with pytest.raises(ValueError, match="desired_attitude_max_deg"):
        design_pd(CycleAverager.from_insect(n_samples=128), desired_attitude_max_deg=120.0)


def test_design_pd_loop_sampled_writes_a_loadable_file(tmp_path, capsys):
    from flap_ros.cli.main import main
    from flap_ros.core.controller import load_controller_gains

    out = tmp_path / "g.yaml"
    rc = main(["design", "pd", "--loop", "sampled", "--evaluations", "30", "--samples", "128", "--out", str(out),
               "--json"])
    assert rc == 0
    import json
    r = json.loads(capsys.readouterr().out)
    sm, c = r["report"]["sampled"], r["report"]["continuous"]
    assert sm["objective"] <= sm["start_objective"]
    assert sm["settings"]["objective"] == "all" and sm["settings"]["seed"] == 1
    g = load_controller_gains(out)
    assert g.limits.desired_attitude_max_deg == 15.0
    assert "--loop sampled" in g.source and "--loop sampled" in out.read_text().splitlines()[2]
    assert set(c["restoring_strokes"]) == set(sm["restoring_strokes"])
    rc = main(["design", "pd", "--loop", "sampled", "--delay-strokes", "1.5"])
    assert rc != 0 and "whole-stroke" in capsys.readouterr().err
