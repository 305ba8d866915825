"""Wing commands: offsets to the hover kinematics, the 0.1 T quintic blend (5.2.2), the limits (5.3.3)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from flap_ros.core.commands import (CommandLimits, HoverReference, apply_limits, blend_weights, commanded_angles,
                                    smoothstep)
from flap_ros.core.dynamics import SL, initial_state
from flap_ros.core.insect_model import params_from_insect
from flap_ros.core.dynamics_fast import integrate_fast
from flap_ros.core.integrator import integrate
from tests.core.test_dynamics_support import hover_kinematics

KIN = hover_kinematics(theta_amp_deg=4.0)
T = 1.0 / KIN.frequency_hz
HREF = HoverReference(KIN.phi_mean, KIN.phi_amplitude)


def _angles(t, u, sigma):
    hq, hqd, hqdd = KIN.evaluate(t)
    return commanded_angles(hq, hqd, hqdd, u, sigma, HREF, t, T)


def test_smoothstep():
    s, ds, d2s = smoothstep(np.array([0.0, 0.5, 1.0]))
    np.testing.assert_allclose(s, [0.0, 0.5, 1.0])
    np.testing.assert_allclose(ds[[0, 2]], 0.0)
    np.testing.assert_allclose(d2s[[0, 2]], 0.0)
    x = np.linspace(0, 1, 2001)
    s, ds, _ = smoothstep(x)
    np.testing.assert_allclose(np.gradient(s, x)[1:-1], ds[1:-1], atol=1e-5)
    assert np.all(np.diff(s) >= 0)


@pytest.mark.parametrize("sigma", [-1.0, 1.0])
def test_blend_is_c2_and_derivatives_consistent(sigma):
    u = np.concatenate([[0.1, -0.05, 0.08, 0.04, 0.02], [-0.2, 0.1, -0.05, -0.03, -0.04]])   # prev, new
    n = 3
    # continuity of angle, rate and acceleration at both ends of the blend window
    # (before stroke n starts, the previous stroke runs with the previous command alone)
    for tb, before in ((n * T, u[:5]), (n * T + 0.1 * T, u)):
        eps = 1e-9 * T
        a = _angles(tb - eps, before, sigma)
        b = _angles(tb + eps, u, sigma)
        for k, tol in enumerate((1e-6, 1e-3, 10.0)):
            np.testing.assert_allclose(a[k], b[k], rtol=0, atol=tol)
    # inside the window, rate and acceleration are the time derivatives (central differences)
    for frac in (0.01, 0.03, 0.05, 0.08):
        t = n * T + frac * T
        d = 1e-7 * T
        qp, qdp, _ = _angles(t + d, u, sigma)
        qm, qdm, _ = _angles(t - d, u, sigma)
        q, qd, qdd = _angles(t, u, sigma)
        np.testing.assert_allclose((qp - qm) / (2 * d), qd, rtol=1e-6, atol=1e-6 * np.abs(qd).max())
        np.testing.assert_allclose((qdp - qdm) / (2 * d), qdd, rtol=1e-5, atol=1e-5 * np.abs(qdd).max())
    # before the window ends the previous command rules, after it the new one
    q_new = _angles(n * T + 0.5 * T, u[5:], sigma)[0]
    np.testing.assert_array_equal(_angles(n * T + 0.5 * T, u, sigma)[0], q_new)
    assert blend_weights(n * T, T)[0] == 0.0 and blend_weights(n * T + 0.1 * T, T)[0] == 1.0


def test_offsets_do_what_they_say():
    """Amplitude, mean positional angle, right-left amplitude and mean-feathering differences."""
    u = np.array([0.2, -0.1, 0.3, 0.12, 0.05])
    t = np.linspace(0, T, 4001)
    L = np.array([_angles(ti, u, -1.0)[0] for ti in t])
    R = np.array([_angles(ti, u, +1.0)[0] for ti in t])
    Phi_L, Phi_R = np.ptp(L[:, 0]), np.ptp(R[:, 0])
    assert math.isclose(0.5 * (Phi_L + Phi_R) - KIN.phi_amplitude, u[0], abs_tol=1e-9)
    assert math.isclose(Phi_R - Phi_L, u[2], abs_tol=1e-9)
    assert math.isclose(0.5 * (L[:, 0].max() + L[:, 0].min()) - KIN.phi_mean, u[1], abs_tol=1e-9)
    eta_mean_L, eta_mean_R = L[:-1, 2].mean(), R[:-1, 2].mean()
    assert math.isclose(eta_mean_R - eta_mean_L, u[3], abs_tol=1e-9)
    assert math.isclose(0.5 * (eta_mean_R + eta_mean_L) - KIN.eta_mean, u[4], abs_tol=1e-9)
    np.testing.assert_array_equal(L[:, 1], R[:, 1])             # elevation untouched


def test_limits_and_saturation_report():
    Ph = math.radians(136.0)
    lim = CommandLimits()
    ua, sat = apply_limits([0.0, 0.0, 0.0, 0.0, 0.0], Ph, lim)
    assert not sat.any and np.all(ua == 0)
    ua, sat = apply_limits([0.5 * Ph, math.radians(30), 0.0, 0.1, 0.0], Ph, lim)   # 1.5 Phi_h, 30 deg
    assert sat.amplitude_left and sat.amplitude_right and sat.mean_positional
    assert math.isclose(Ph + ua[0], 1.2 * Ph) and math.isclose(ua[1], math.radians(20))
    assert ua[3] == 0.1                                           # not limited
    ua, sat = apply_limits([-0.8 * Ph, -math.radians(25), 0.3 * Ph, 0.0, 0.0], Ph, lim)
    amp_l, amp_r = Ph + ua[0] - ua[2] / 2, Ph + ua[0] + ua[2] / 2
    assert sat.amplitude_left and not sat.amplitude_right
    assert math.isclose(amp_l, 0.1 * Ph) and math.isclose(amp_r, Ph - 0.8 * Ph + 0.15 * Ph)
    assert math.isclose(ua[1], -math.radians(20))
    with pytest.raises(ValueError, match="non-finite components: mean_positional"):
        apply_limits([0.0, math.nan, 0.0, 0.0, 0.0], Ph, lim)


def test_integrator_applies_limits_and_reports_saturation():
    par = params_from_insect(aerodynamics=False, steps_per_stroke=50)
    Ph = par.hover[0].phi_amplitude
    cmds = [[0.0, 0.0, 0.0, 0.0, 0.0], [0.9 * Ph, 0.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 0.0, 0.0]]
    for integrator in (integrate, integrate_fast):
        tr = integrator(par, initial_state(par), 0.0, 150, cmds)
        assert [s.any for s in tr.saturation[:3]] == [False, True, True]
        assert tr.saturation[1].amplitude_left and tr.saturation[2].mean_positional
        phi = tr.x[:, SL.ang_L][:, 0]
        # stroke 1 (after its blend): amplitude 1.2 Phi_h, not 1.9 Phi_h
        seg = phi[55:100]
        assert np.ptp(phi[50:101]) <= 1.2 * Ph + 1e-9 and np.ptp(seg) > 1.0 * Ph


def test_optional_feathering_difference_limit():
    Ph = math.radians(120.0)
    lim = CommandLimits(feathering_rl_max_rad=math.radians(30.0))
    ua, sat = apply_limits([0.0, 0.0, 0.0, math.radians(45.0), 0.0], Ph, lim)
    assert ua[3] == pytest.approx(math.radians(30.0)) and sat.feathering_rl and sat.any
    ua, sat = apply_limits([0.0, 0.0, 0.0, -math.radians(10.0), 0.0], Ph, lim)
    assert ua[3] == pytest.approx(-math.radians(10.0)) and not sat.any
    # unbounded by default (the thesis has no such limit)
    ua, sat = apply_limits([0.0, 0.0, 0.0, math.radians(45.0), 0.0], Ph, CommandLimits())
    assert ua[3] == pytest.approx(math.radians(45.0)) and not sat.feathering_rl
