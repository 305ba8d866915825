"""Step-size behaviour of the fixed-step RK4 integration.

- Observed order close to 4 on a smooth case (free flight in vacuum with gravity, prescribed flapping).
- The passive-hinge case of section 2.6.2 (elevation 190 k0, feathering k0, positional 15 k0 with the
  drive d = 2.8e-5 N m of eq. 2.49, k0 = 2.61e-6 N m) gives the same wing motion at different time
  steps (the thesis' Fig. 2.15), although its drive torque d sgn(phi') switches at every reversal.
- Passive elevation in vacuum oscillates at (1/2 pi) sqrt(k_theta / I) (Fig. 3.5a), I the wing's moment
  of inertia about the elevation axis through the hinge.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from flap_ros.core.dynamics import SL, DynamicsParams, MassProperties, initial_state
from flap_ros.core.insect_model import params_from_insect
from flap_ros.core.dynamics_fast import integrate_fast
from flap_ros.core.hinges import K0_N_M, HingeJoint, WingHinges, thesis_passive_case_2_6_2
from flap_ros.core.params import load_insect
from tests.core.test_dynamics_support import const_kinematics, hover_kinematics, zero_crossing_frequency


def test_rk4_observed_order_is_four():
    kin = hover_kinematics(theta_amp_deg=5.0).wing_kinematics()
    errs = {}
    ref = None
    for steps in (400, 25, 50, 100):
        par = DynamicsParams(MassProperties.bumblebee(), kin, steps_per_stroke=steps)
        x0 = initial_state(par, v_B=(0.3, 0.05, 0.1), w_WB_B=(2.0, -1.0, 3.0))
        xe = integrate_fast(par, x0, 0.0, 2 * steps, [0.1, 0.0, 0.1, 0.05, 0.0], diagnostics=False).x[-1]
        if ref is None:
            ref = xe
            continue
        # body state only (the prescribed angles are exact at every sample)
        errs[steps] = np.abs(xe[:13] - ref[:13]).max()
    orders = [math.log2(errs[25] / errs[50]), math.log2(errs[50] / errs[100])]
    assert all(3.7 < p < 4.4 for p in orders), (orders, errs)


def _passive_case(steps, n_strokes=6):
    # The extended CDAM: the thesis variant applies the normal force on the feathering axis, so it has
    # no aerodynamic feathering moment and passive feathering is then driven by inertia alone (chaotic).
    hinges = thesis_passive_case_2_6_2()
    par = params_from_insect(hinges=hinges, tethered=True, steps_per_stroke=steps, n_elements=20,
                             variant="extended")
    x0 = initial_state(par, angles=[-math.radians(60), 0.0, math.pi / 2] * 2)
    return integrate_fast(par, x0, 0.0, n_strokes * steps), par


def test_passive_hinge_case_2_6_2_independent_of_time_step():
    runs = {s: _passive_case(s)[0] for s in (100, 200, 400, 800)}
    ang = {s: tr.x[::s // 100, SL.ang_L] for s, tr in runs.items()}   # common samples, 100 per period
    amp = np.ptp(ang[800], axis=0)
    # a self-excited flapping (with our fitted CDAM the stroke amplitude grows far beyond the thesis'
    # range and the wing feathers over; the time-step independence is what Fig. 2.15 shows)
    assert amp[0] > math.radians(60), np.degrees(amp)
    assert amp[2] > math.radians(20), np.degrees(amp)
    d100 = np.abs(ang[100] - ang[800]).max(axis=0)
    d400 = np.abs(ang[400] - ang[800]).max(axis=0)
    # Fig. 2.15: the wing motion does not depend on the time step: over six strokes the three angles at
    # 100 steps per stroke stay within 3 % of their range of the 800-step solution, and the difference
    # falls by more than 3x when the step is quartered. (The drive d sgn(phi') switches at every
    # reversal, which costs RK4 its fourth order there, and this runaway motion amplifies step errors
    # along its path: whether one halving already gains 3x depends on the trajectory, i.e. on the fitted
    # CDAM, so the check spans two halvings.)
    assert np.all(d100 < 3e-2 * amp), (d100, amp)
    assert np.all(d400 < d100 / 3.0), (d400, d100)
    # left and right wings stay mirror images
    np.testing.assert_allclose(runs[400].x[:, SL.ang_L], runs[400].x[:, SL.ang_R], rtol=0, atol=1e-9)


def _elevation_axis_inertia(insect, eta):
    """Moment of inertia of the (left) wing about its elevation axis through the hinge.

    The elevation rotates the wing about the x axis of the frame after the sweep (R_SW = Rz Rx Ry(-eta)),
    which is Ry(eta) e_x = (cos eta, 0, -sin eta) in wing coordinates; parallel-axis theorem from the
    central inertia of Table 2.1."""
    m = insect.morphology
    I_G = m.wing_inertia_tensor_W
    c = m.wing_cg_W
    I_H = I_G + m.wing_mass_kg * (c @ c * np.eye(3) - np.outer(c, c))
    e = np.array([math.cos(eta), 0.0, -math.sin(eta)])
    return float(e @ I_H @ e)


@pytest.mark.parametrize("k_ratio,eta_deg", [(190.0, 90.0), (50.0, 90.0), (190.0, 50.0)])
def test_passive_elevation_frequency_in_vacuum(k_ratio, eta_deg):
    insect = load_insect()
    eta = math.radians(eta_deg)
    k = k_ratio * K0_N_M
    hinges = WingHinges(theta=HingeJoint.spring(k, 0.0, 0.0))
    kin = const_kinematics((0.0, 0.0, eta))
    par = params_from_insect(insect, aerodynamics=False, hinges=hinges, kinematics=kin, tethered=True,
                             period_s=1.0 / 139.0, steps_per_stroke=200)
    x0 = initial_state(par, angles=[0.0, 0.02, eta, 0.0, 0.02, eta])
    tr = integrate_fast(par, x0, 0.0, 6 * 200)
    f_sim = zero_crossing_frequency(tr.t, tr.x[:, SL.ang_L][:, 1])
    f_th = math.sqrt(k / _elevation_axis_inertia(insect, eta)) / (2 * math.pi)
    assert abs(f_sim / f_th - 1.0) < 2e-3, (f_sim, f_th)
