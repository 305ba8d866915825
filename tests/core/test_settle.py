"""A kicked run on the periodic loop stopped once it has settled (core/settle.py, the tuning's runs): the test
fires where an analytic decay says it must, never on a growing deviation, and the stopped runs give exactly the
restoring times of the full runs, on the shipped gains and on gains scaled at random as CMA-ES scales them."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from flap_ros.core.frames import euler_rpy_to_quat
from flap_ros.core.settle import OrbitSettled, RunPoses

REPO = Path(__file__).resolve().parents[2]
S = 10


def _run(dev_of_stroke, strokes, hover_pitch=-0.5, dof=0):
    """States ``(t_ns, x)`` of a synthetic run: a periodic flapping ripple plus ``dev_of_stroke(n)`` on DoF ``dof``
    (0-2 position, 3-5 roll/pitch/yaw) from stroke 2 on, the kick's 1 ns pre/post pair at stroke 2."""
    t_ns, x = [0], []
    phase = np.arange(1, S + 1) / S

    def state(n, ph):
        pose = np.array([1e-5 * math.sin(2 * math.pi * ph), 0.0, 2e-5 * math.cos(2 * math.pi * ph),
                         0.0, hover_pitch + 1e-3 * math.sin(2 * math.pi * ph), 0.3])
        if n >= 2:
            pose[dof] += dev_of_stroke(n + ph)
        s = np.zeros(7)
        s[:3] = pose[:3]
        s[3:] = euler_rpy_to_quat(*pose[3:])
        return s

    x.append(state(0, 0.0))
    for n in range(strokes):
        for ph in phase:
            t_ns.append(int(round((n + ph) * 7_000_000)))
            x.append(state(n, ph))
            if n == 1 and ph == 1.0:                       # the kick at 2 T: its post-kick sample 1 ns later
                t_ns.append(2 * 7_000_000 + 1)
                x.append(state(2, 0.0))
    return np.array(t_ns), np.array(x)


def _rule(**kw) -> OrbitSettled:
    return OrbitSettled(2, 152, (1e-9,) * 6, **kw)


def _first_settled(rule, t_ns, x, strokes):
    assert np.all(np.diff(t_ns) > 0)
    for m in range(1, strokes + 1):
        if rule.due(m):
            k = int(np.searchsorted(t_ns, m * 7_000_000, side="right"))
            if rule.settled(t_ns[:k], x[:k], m, S):
                return m
    return None


@pytest.mark.parametrize("dof", [0, 2, 3, 4, 5])
def test_an_exponential_decay_settles_where_the_window_first_falls_below_the_fraction(dof):
    """d(t) = A r^(t - 2) on one DoF: the per-stroke peak of stroke n is A r^(n - 1.9) (its first sample), the
    largest per-stroke mean that of stroke 2, P = A mean(r^0.1 ... r^1.0); the window of 20 strokes ending at m is
    within 1 % of P once A r^(m - 21.9) <= 0.01 P; the rule tests every 5 strokes from stroke 2 + 30 on, so it
    fires at the first such test stroke."""
    A, r = (3e-4 if dof < 3 else 0.03), 0.9
    rule = _rule()
    t_ns, x = _run(lambda t: A * r ** (t - 2.0), 152, dof=dof)
    P = A * np.mean(r ** (np.arange(1, S + 1) / S))
    need = 21.9 + math.log(0.01 * P / A) / math.log(r)       # 66.3
    expect = next(m for m in range(32, 153, 5) if m >= need)
    assert expect == 67
    assert _first_settled(rule, t_ns, x, 152) == expect


def test_run_poses_fed_as_the_run_grows_are_the_poses_of_the_whole_run():
    """The run's poses converted a stroke at a time (the kick's 1 ns pair arriving across a call) equal those of
    the whole run converted at once, bit for bit, and the test decides the same at every stroke either way."""
    t_ns, x = _run(lambda t: 3e-4 * 0.9 ** (t - 2.0), 80, dof=3)
    whole, grown, rule = RunPoses(), RunPoses(), _rule()
    for m in range(1, 81):
        k = int(np.searchsorted(t_ns, m * 7_000_000, side="right"))   # m = 2: ends on the pre-kick sample
        P = grown.update(list(t_ns[:k]), list(x[:k]))
        assert P.tobytes() == RunPoses().update(t_ns[:k], x[:k]).tobytes()
        if rule.due(m):
            assert rule.settled(t_ns[:k], x[:k], m, S, grown) == rule.settled(t_ns[:k], x[:k], m, S)
    assert whole.update(t_ns, x).shape == (1 + 80 * S, 6)
    with pytest.raises(ValueError, match="shrank"):
        grown.update(t_ns[:5], x[:5])


def test_stroke_deviations_kept_as_the_run_grows_are_those_of_the_whole_run():
    """The per-stroke peaks and means the test keeps between calls equal, bit for bit, the deviation of the whole
    run computed at once (the formula written out here), at every stroke, when kicks at later stroke starts turn
    the newest stroke's last sample into a pre-kick one after it was first seen."""
    t_ns, x = _run(lambda t: 3e-4 * 0.93 ** (t - 2.0) * math.cos(0.4 * t), 70, dof=4)
    kicks = (9, 31, 32, 50)                                # more 1 ns pairs, at these stroke starts
    T = 7_000_000
    for n in kicks:
        i = int(np.searchsorted(t_ns, n * T, side="right"))
        post = x[i - 1].copy()
        post[:3] += 1e-6
        t_ns, x = np.insert(t_ns, i, n * T + 1), np.insert(x, i, post, axis=0)
    grown = RunPoses()
    for m in range(1, 71):
        k = int(np.searchsorted(t_ns, m * T, side="right"))
        P = grown.update(t_ns[:k], x[:k])
        peaks, means = grown.stroke_deviations(P, m, S, 2)
        pose = RunPoses().update(t_ns[:k], x[:k])[1:].reshape(m, S, 6)
        d = pose[2:] - pose[0]
        d[..., 3:] = (d[..., 3:] + math.pi) % (2.0 * math.pi) - math.pi
        assert peaks.tobytes() == np.abs(d).max(axis=1).tobytes(), m
        assert means.tobytes() == d.mean(axis=1).tobytes(), m


def test_a_growing_or_oscillating_deviation_never_settles():
    """Nor does a DoF still below the resolution but growing so that it would leave it before the run's end (a
    mode growing from round-off: the full run would see it)."""
    rule = _rule()
    t_ns, x = _run(lambda t: 1e-14 * 1.15 ** t, 152)          # below 1e-9 until stroke 82, 1.6e-5 at the end
    assert _first_settled(rule, t_ns, x, 152) is None
    t_ns, x = _run(lambda t: 1e-14 * 1.01 ** t, 152)          # grows, but stays below the resolution: settled
    assert _first_settled(rule, t_ns, x, 152) == 32
    t_ns, x = _run(lambda t: 1e-6 * 1.01 ** t, 152)           # slowly growing
    assert _first_settled(rule, t_ns, x, 152) is None
    t_ns, x = _run(lambda t: 1e-4 * (1.0 if t < 40 else 0.02) * math.sin(2 * math.pi * t / 7.3), 152)
    assert _first_settled(rule, t_ns, x, 152) is None        # 2 % of its peak for ever: inside the band, not settled
    t_ns, x = _run(lambda t: 0.0, 60)                        # nothing moves: settled at the first test
    assert _first_settled(rule, t_ns, x, 60) == 32


@pytest.mark.parametrize("kw, msg", [
    ({"perturbation_stroke": 0}, "first stroke unperturbed"), ({"fraction": 0.05}, "5 %"),
    ({"window_strokes": 7}, "even"), ({"every_strokes": 0}, ">= 1"), ({"perturbation_stroke": 2.5}, "integer"),
    ({"run_strokes": -1}, "integer"), ({"resolution": (1e-9,) * 5}, "6 finite"),
    ({"resolution": (math.nan,) * 6}, "6 finite"),
])
def test_bad_settings_are_rejected(kw, msg):
    args = {"perturbation_stroke": 2, "run_strokes": 152, "resolution": (1e-9,) * 6, **kw}
    with pytest.raises(ValueError, match=msg):
        OrbitSettled(**args)


def test_a_run_that_does_not_start_on_its_orbit_is_refused():
    from flap_ros.core.closed_loop import run_closed_loop

    with pytest.raises(ValueError, match="periodic start"):
        run_closed_loop("kick_wx", strokes=3, start="rest", settle=_rule())
    rule = _rule()
    with pytest.raises(ValueError, match="states for"):
        rule.settled(np.arange(12), np.zeros((12, 7)), 2, S)


def test_stopped_runs_give_the_restoring_times_of_the_full_runs():
    """The tuning's protocol (kicks after 2 strokes of the periodic hover, 150 after) with and without the stop, on
    the shipped gains and two candidates scaled at random in the tuning's coordinates (log k, log tau, log of the
    indirect gains; sigma 0.15, CMA-ES's start): every restoring time the same to the last bit, and the stopped runs
    shorter."""
    from flap_ros.control import flown_tuning as ft
    from flap_ros.control.design_pd import design_pd, modal_structure
    from flap_ros.core.batch import BatchMember, run_batch
    from flap_ros.core.params import load_insect
    from flap_ros.flight.cycle import CycleAverager

    start = yaml.safe_load((REPO / "config" / "controller_gains.yaml").read_text())
    W, P = modal_structure(design_pd(CycleAverager.from_insect(load_insect(None), n_samples=256),
                                     sampled_report=False)["report"])
    k0, tau0 = ft.modal_parameters(start["direct"]["K_position"], start["direct"]["K_rate"], W, P)
    ind0 = np.array([start["indirect"][a][b] for a in "xy" for b in ("k", "tau")], float)
    rng = np.random.default_rng(7)
    gl = [start]
    for _ in range(2):
        z = rng.normal(0.0, 0.15, 12)
        gl.append(ft.modal_gains(start, W, P, k0 * np.exp(z[:4]), tau0 * np.exp(z[4:8]), ind0 * np.exp(z[8:])))
    kicks = ("kick_wx", "kick_vz")
    full = ft.flown_restoring_many(gl, kicks)
    stopped = ft.flown_restoring_many(gl, kicks, settle=True)
    assert all(t is not None for t in full)
    assert stopped == full
    r = run_batch([BatchMember(ft._shifted("kick_vz", 2, 150), gains=dict(start),
                               options={"periodic_solver": "linearised", "settle": _rule()})])[0]
    assert r.divergence is None and len(r.commands) < 120
