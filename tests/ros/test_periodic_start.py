"""Runs through the five node processes that start on the periodic hover, with either law (issue 16).

- ``hover`` over 300 strokes, measured from the bag: every DoF's stroke mean stays within 1 % of the smallest
  small-kick peak of that DoF (the kicks flown in one process, bit-identical to the nodes) of its stroke-0 value;
- ``flap-ros sim --gains config/controller_gains_predictive.yaml`` flies the predictive law through the nodes, bit
  for bit the in-process loop with those gains, and restores roll after ``kick_wx`` sooner than the thesis PD
  does (measured from the bag); the run says which gains and start it used.
About 1.5 minutes on two cores.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy")

from flap_ros.bags import reader as br  # noqa: E402
from flap_ros.bags.metrics import cycle_average, dof_metrics, pose_arrays, pose_series  # noqa: E402
from flap_ros.core.closed_loop import run_closed_loop  # noqa: E402
from flap_ros.core.dynamics import SL  # noqa: E402
from flap_ros.core.laws import load_gains  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
DOMAIN = 100 + (os.getpid() + 37) % 100
SMALL = ("kick_vx", "kick_vy", "kick_vz", "kick_wx", "kick_wy", "kick_wz")
PREDICTIVE = REPO / "config" / "controller_gains_predictive.yaml"


def _sim(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", "flap_ros.cli.main", "sim", "--json", "--domain-id", str(DOMAIN),
                           *args], capture_output=True, text=True, timeout=timeout, cwd=REPO)


def _smallest_kick_peaks() -> dict:
    """Per DoF, the smallest peak (|stroke-mean deviation| from the value before the kick) over the small kicks
    that move it (in one process: the nodes' loop, bit for bit), 40 strokes after each kick."""
    peaks: dict = {}
    for name in SMALL:
        r = run_closed_loop(name, strokes=60)
        pose = pose_arrays(r.t_ns / 1e9, r.x[:, SL.p], r.x[:, SL.q])
        met = dof_metrics(pose, t_perturbation_s=20 * r.period_s, stroke_period_s=r.period_s)
        for k, m in met.items():
            pk = abs(m.get("peak") or 0.0)
            if pk > 0:
                peaks.setdefault(k, []).append(pk)
    big = {k: max(v) for k, v in peaks.items()}
    return {k: min(p for p in v if p > 1e-3 * big[k]) for k, v in peaks.items()}


def test_hover_stays_on_the_periodic_hover_for_300_strokes(tmp_path):
    bag = tmp_path / "hover"
    r = _sim("--scenario", "hover", "--strokes", "300", "--bag", str(bag))
    assert r.returncode == 0, r.stderr[-2000:]
    rep = json.loads(r.stdout)
    assert rep["start"] == "periodic" and rep["timeouts"] == 0
    with br.open_bag(bag) as b:
        pose = pose_series(br.odometry(b, "/flap/state"))
        T = 1.0 / 139.0
    peaks = _smallest_kick_peaks()
    assert set(peaks) == {"x", "y", "z", "roll", "pitch", "yaw"}
    t = pose.t_s
    assert t[-1] == pytest.approx(300 * T, rel=1e-9)
    for k, y in pose.values.items():
        mean = cycle_average(t, y, T)                    # one-stroke moving mean, as the analysis
        sel = (t >= T) & (t <= t[-1] - T)
        dev = np.abs(mean[sel] - mean[sel][0]).max()
        assert dev < 0.01 * peaks[k], f"{k} moves {dev:.3g} over 300 strokes (1 % of its smallest kick peak: " \
                                      f"{0.01 * peaks[k]:.3g})"


def test_the_predictive_law_flies_through_the_nodes_with_gains(tmp_path):
    bag = tmp_path / "wx"
    r = _sim("--scenario", "kick_wx", "--strokes", "60", "--gains", str(PREDICTIVE), "--bag", str(bag))
    assert r.returncode == 0, r.stderr[-2000:]
    rep = json.loads(r.stdout)
    assert rep["gains_file"] == str(PREDICTIVE) and rep["start"] == "periodic" and rep["timeouts"] == 0
    ref = run_closed_loop("kick_wx", strokes=60, gains=load_gains(PREDICTIVE))
    pd = run_closed_loop("kick_wx", strokes=60)
    met_pd = dof_metrics(pose_arrays(pd.t_ns / 1e9, pd.x[:, SL.p], pd.x[:, SL.q]), t_perturbation_s=20 * pd.period_s,
                         stroke_period_s=pd.period_s)
    assert rep["dofs"]["roll"]["t_restore_strokes"] < met_pd["roll"]["t_restore_strokes"]
    with br.open_bag(bag) as b:
        s = br.odometry(b, "/flap/state")
        np.testing.assert_array_equal(np.asarray(s.position_m), ref.x[:, SL.p])    # the nodes' loop, bit for bit


def test_a_gains_file_that_does_not_fit_the_insect_is_refused_before_any_process(tmp_path):
    import yaml

    d = yaml.safe_load(PREDICTIVE.read_text())
    d["hover"]["frequency_hz"] = 120.0
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(d))
    r = _sim("--scenario", "hover", "--strokes", "5", "--gains", str(bad), "--bag", str(tmp_path / "never"), timeout=120)
    assert r.returncode == 2 and "hover.frequency_hz" in r.stderr and not (tmp_path / "never").exists()
