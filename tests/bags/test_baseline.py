"""Metrics against a baseline flight (bag_metrics.subtract_baseline, `flap-ros analyze --baseline`).

A perturbed flight is built as an unperturbed one (slow drift of the position loop plus the flapping
ripple) plus the closed-form response of test_analyze_synthetic; measured against the unperturbed
flight, the metrics are those of the closed form alone, while measured from the pre-perturbation
value the drift hides the return.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from flap_ros.bags.metrics import PoseSeries, dof_metrics, subtract_baseline
from tests.bags.test_analyze_synthetic import T_S, deviation, reference, ripple

DOFS = ("x", "z", "roll", "pitch")
DRIFT = {"x": 2e-3 / (100 * T_S), "z": -5e-4 / (100 * T_S), "roll": 0.0, "pitch": 0.02 / (100 * T_S)}


def _flights(strokes=80, per_stroke=20, kick_stroke=10, offset_s=0.0):
    t = np.arange(strokes * per_stroke + 1) * (T_S / per_stroke)
    t_p = kick_stroke * T_S
    base = {d: DRIFT[d] * t + ripple(d, t) for d in DOFS}
    flight = {d: base[d] + deviation(d, t - t_p) for d in DOFS}
    tb = t + offset_s
    base_shifted = {d: DRIFT[d] * tb + ripple(d, tb) for d in DOFS}
    return t, t_p, PoseSeries(t, flight), PoseSeries(tb, base_shifted)


def test_against_the_baseline_the_metrics_are_those_of_the_response_alone():
    t, t_p, flight, base = _flights()
    with_base = dof_metrics(flight, t_perturbation_s=t_p, stroke_period_s=T_S, baseline=base)
    without = dof_metrics(flight, t_perturbation_s=t_p, stroke_period_s=T_S)
    alone = dof_metrics(PoseSeries(t, {d: deviation(d, t - t_p) for d in DOFS}), t_perturbation_s=t_p,
                        stroke_period_s=T_S)
    raw = dof_metrics(flight, t_perturbation_s=t_p, stroke_period_s=T_S, baseline=base, cycle_average=False)
    for dof in DOFS:
        for key in ("peak", "t_peak", "t_restore_s", "overshoot"):
            assert with_base[dof][key] == pytest.approx(alone[dof][key], rel=1e-9, abs=1e-12), (dof, key)
        ref = reference(dof, t[-1] - t_p)             # the closed form on a fine grid
        assert raw[dof]["peak"] == pytest.approx(ref.peak, rel=0.01), dof
        assert raw[dof]["t_restore_s"] == pytest.approx(ref.t_restore_s, abs=T_S / 20), dof
    # the drift alone keeps x and pitch outside their 5 % bands without the baseline
    assert without["x"]["t_restore_s"] is None and without["pitch"]["t_restore_s"] is None


def test_baseline_is_interpolated_onto_the_flight_samples_and_cut_to_the_overlap():
    t, t_p, flight, _ = _flights()
    # a baseline sampled on another grid (every other sample, shifted by half a sample) and shorter
    tb = t[1:-40:2] + 0.5 * (t[1] - t[0])
    base = PoseSeries(tb, {d: DRIFT[d] * tb for d in DOFS})
    d = subtract_baseline(flight, base)
    assert d.t_s[0] >= tb[0] and d.t_s[-1] <= tb[-1]
    expect = deviation("x", d.t_s - t_p) + ripple("x", d.t_s)
    assert np.allclose(d.values["x"], expect, atol=1e-12)


def test_bad_baselines_are_rejected_with_a_reason():
    t, t_p, flight, _ = _flights()
    late = PoseSeries(t + 10.0, {d: np.zeros_like(t) for d in DOFS})
    with pytest.raises(ValueError, match="does not overlap"):
        subtract_baseline(flight, late)
    partial = PoseSeries(t, {"x": np.zeros_like(t)})
    with pytest.raises(ValueError, match="lacks z, roll, pitch"):
        subtract_baseline(flight, partial)


def test_euler_angles_stay_continuous_through_the_pitch_singularity():
    """A pure nose-up rotation of the 45 deg nose-up body past the vertical and back: REP-103 folds
    pitch back at -90 deg and flips roll and yaw by pi; the continued angles do not."""
    from flap_ros.bags.metrics import continuous_euler
    from flap_ros.core import frames

    pitch = -np.radians(45.0) - np.radians(70.0) * np.sin(np.linspace(0.0, np.pi, 401))   # to -115 deg
    R = np.stack([frames.rot_z(0.01) @ frames.rot_y(p) @ frames.rot_x(0.02) for p in pitch])
    raw = frames.quat_to_euler_rpy(np.stack([frames.R_to_quat(r) for r in R]))
    assert np.abs(raw[:, 0]).max() > 3.0                          # the folded representation flips
    c = continuous_euler(raw)
    assert np.allclose(c[:, 1], pitch, atol=1e-9)
    assert np.allclose(c[:, 0], 0.02, atol=1e-9) and np.allclose(c[:, 2], 0.01, atol=1e-9)
    # the same attitudes: each continued triple gives the original rotation
    for k in (0, 150, 200, 400):
        q = frames.euler_rpy_to_quat(*c[k])
        assert np.allclose(frames.quat_to_R(q), R[k], atol=1e-9)
