"""Hinge models (eq. 2.47-2.49, 3.1-3.4) inside the multibody model, and the power bookkeeping."""
from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp

from flap_ros.core.dynamics import SL, MassProperties, initial_state
from flap_ros.core.insect_model import params_from_insect
from flap_ros.core.dynamics_fast import integrate_fast
from flap_ros.core.hinges import HingeJoint, WingHinges, hinge_torque, minimal_elevation_1dof_rhs
from flap_ros.core.integrator import integrate, power_summary
from flap_ros.core.params import load_insect
from tests.core.test_dynamics_support import const_kinematics

T_BB = 1.0 / 139.0


def test_hinge_torque_formulas():
    j = HingeJoint.driven_spring(3.28e-5, 1.89e-5, rest=math.radians(16.8))      # eq. 3.1 values
    ht = hinge_torque(j, 0.0, [0.0, 0.5, 0.5], [1.0, -1.0, 0.0], T_BB)
    np.testing.assert_allclose(ht.elastic, -3.28e-5 * (np.array([0.0, 0.5, 0.5]) - math.radians(16.8)))
    np.testing.assert_allclose(ht.active, [1.89e-5, -1.89e-5, 0.0])              # d sgn(phi')
    np.testing.assert_allclose(ht.total, ht.elastic + ht.active)
    s = HingeJoint.spring(5.27e-6, 8.51e-10, math.radians(1.7))                 # eq. 3.2 values
    ht = hinge_torque(s, 0.0, 1.0, 100.0, T_BB)
    assert math.isclose(float(ht.total), -5.27e-6 * (1.0 - math.radians(1.7)) - 8.51e-10 * 100.0)
    m = HingeJoint.thesis_minimal_elevation()
    for phase, c, tb in ((0.2, 1.33e-8, 1.72e-5), (0.5, -0.63e-8, 1.05e-5), (0.98, 1.33e-8, 1.72e-5)):
        ht = hinge_torque(m, (7 + phase) * T_BB, 0.1, 10.0, T_BB)
        assert math.isclose(float(ht.total), -1.16e-4 * 0.1 - c * 10.0 + tb, rel_tol=1e-12)
    p = HingeJoint()
    assert math.isnan(float(hinge_torque(p, 0.0, 0.1, 1.0, T_BB).total))


def _elevation_inertia(eta):
    m = load_insect().morphology
    c = m.wing_cg_W
    I_H = m.wing_inertia_tensor_W + m.wing_mass_kg * (c @ c * np.eye(3) - np.outer(c, c))
    e = np.array([math.cos(eta), 0.0, -math.sin(eta)])
    return float(e @ I_H @ e)


def test_minimal_elevation_model_matches_standalone_eq_3_4():
    """Tethered, in vacuum, stroke and feathering held: the elevation of the multibody model obeys the
    1-DoF equation 3.4 with I the moment of inertia about the elevation axis."""
    eta = math.pi / 2
    joint = HingeJoint.thesis_minimal_elevation()
    par = params_from_insect(aerodynamics=False, hinges=WingHinges(theta=joint), kinematics=const_kinematics((0.2, 0.0, eta)),
                             period_s=T_BB, tethered=True, gravity_m_s2=0.0, steps_per_stroke=400)
    x0 = initial_state(par, angles=[0.2, 0.0, eta, 0.2, 0.0, eta])
    n_strokes = 3
    tr = integrate_fast(par, x0, 0.0, n_strokes * 400)
    I = _elevation_inertia(eta)
    sol = solve_ivp(minimal_elevation_1dof_rhs, (0.0, n_strokes * T_BB), [0.0, 0.0], args=(I, joint, T_BB),
                    method="DOP853", rtol=1e-11, atol=1e-12, t_eval=tr.t, max_step=T_BB / 4000)
    th = tr.x[:, SL.ang_L][:, 1]
    assert np.ptp(th) > 0.05                                       # it moves (T_b/k ~ 0.15 rad)
    assert np.abs(th - sol.y[0]).max() < 2e-3 * np.ptp(th), np.abs(th - sol.y[0]).max()
    np.testing.assert_array_equal(th, tr.x[:, SL.ang_R][:, 1])     # mirror wing, same elevation


def test_power_identity_and_periodic_means():
    par = params_from_insect(n_elements=12, tethered=True, steps_per_stroke=100,
                             hinges=WingHinges(phi=HingeJoint("prescribed", stiffness=2e-5, rest=0.0),
                                               eta=HingeJoint.spring(5.27e-6, 8.51e-10, math.pi / 2)))
    x0 = initial_state(par)
    for integrator in (integrate, integrate_fast):
        n = 100 if integrator is integrate else 300
        tr = integrator(par, x0, 0.0, n)
        P = tr.power
        lhs = P["actuator"]
        rhs = P["inertial"] + P["aero"] + P["gravity"] + P["elastic"] + P["damping"]
        assert np.abs(lhs - rhs).max() <= 1e-10 * np.abs(P["inertial"]).max()
        # hinge torque split: total = elastic + damping + active, for every joint
        np.testing.assert_allclose(tr.tau, tr.tau_elastic + tr.tau_damping + tr.tau_active, rtol=0,
                                   atol=1e-14 * np.abs(tr.tau).max())
        # passive feathering: no actuator torque on that joint
        assert np.all(tr.tau_active[:, [2, 5]] == 0.0)
    # over the last (periodic) stroke the wings' kinetic energy returns: mean inertial power ~ 0
    last = slice(200, 300)
    s = power_summary(tr.truncated(301))
    assert abs(P["inertial"][last].mean()) < 2e-3 * np.abs(P["inertial"][last]).mean()
    assert np.all(s["mean_aero"] > 0)                              # the wings work on the air
    assert np.all(s["mean_positive_power"] >= s["mean_actuator"] - 1e-15)
    assert s["n_strokes"] == 3


def test_parallel_spring_stores_energy():
    """A spring in parallel with the prescribed stroke (section 3.2, Fig. 3.4): the motion and the total
    hinge torque are unchanged, the actuator torque is reduced and so is the mean positive power."""
    base = params_from_insect(n_elements=12, tethered=True)
    x0 = initial_state(base)
    rigid = integrate_fast(base, x0, 0.0, 200)
    # stiffness of the order of the wing's stroke inertia times (2 pi f)^2: resonant storage
    k = 9e-11 * (2 * math.pi * 139.0) ** 2
    elastic = integrate_fast(base.replace(hinges=WingHinges(phi=HingeJoint("prescribed", stiffness=k,
                                                                        rest=base.hover[0].phi_mean))), x0, 0.0, 200)
    np.testing.assert_array_equal(rigid.x, elastic.x)
    np.testing.assert_allclose(rigid.tau, elastic.tau, rtol=0, atol=1e-15)
    s_r, s_e = power_summary(rigid), power_summary(elastic)
    np.testing.assert_allclose(s_r["mean_actuator"], s_e["mean_actuator"], rtol=1e-6)
    assert np.all(s_e["mean_positive_power"] < 0.9 * s_r["mean_positive_power"])
    np.testing.assert_allclose(s_e["mean_positive_power_rigid"], s_r["mean_positive_power"], rtol=1e-12)


def test_morphology_from_config_is_table_2_1():
    a = MassProperties.from_insect(load_insect())
    b = MassProperties.bumblebee()
    np.testing.assert_allclose(a.wing_inertia_hinge_W_kg_m2, b.wing_inertia_hinge_W_kg_m2, rtol=1e-12)
    np.testing.assert_allclose(a.hinge_left_B_m, b.hinge_left_B_m)
    assert math.isclose(a.stroke_plane_B_rad, math.pi / 4)
    assert math.isclose(a.total_mass_kg, 390.99e-6 + 2 * 0.76e-6)


def test_dynamics_settings_from_yaml(tmp_path):
    from flap_ros.core.config import ConfigError
    from flap_ros.core.dynamics import load_dynamics_settings
    p = tmp_path / "dyn.yaml"
    p.write_text("""
dynamics:
  steps_per_stroke: 120
  tethered: true
  mean_positional_max_deg: 15.0
  hinges:
    left:
      phi: {mode: driven_spring, stiffness_N_m_per_rad: 3.915e-5, drive_N_m: 2.8e-5}
      theta: {mode: spring, stiffness_N_m_per_rad: 4.959e-4}
      eta: {mode: spring, stiffness_N_m_per_rad: 2.61e-6, rest_deg: 90.0}
""")
    s = load_dynamics_settings(p)
    par = params_from_insect(settings=s, aerodynamics=False)
    assert par.steps_per_stroke == 120 and par.tethered
    assert par.hinges[0] == par.hinges[1] and par.hinges[1].phi.mode == "driven_spring"
    assert math.isclose(par.hinges[0].eta.rest, math.pi / 2)
    assert math.isclose(par.limits.mean_positional_max_rad, math.radians(15.0))
    assert not par.prescribed_mask.any()
    p.write_text("dynamics:\n  hinges:\n    left:\n      eta: {mode: spring, stifness_N_m_per_rad: 1.0}\n")
    try:
        load_dynamics_settings(p)
    except ConfigError as e:
        assert "dynamics.hinges.left.eta.stifness_N_m_per_rad" in str(e) and str(p) in str(e)
    else:
        raise AssertionError("misspelt key accepted")
    p.write_text("dynamics:\n  hinges:\n    left:\n      phi: {mode: wobbly}\n")
    try:
        load_dynamics_settings(p)
    except ConfigError as e:
        assert "dynamics.hinges.left.phi.mode" in str(e)
    else:
        raise AssertionError("unknown mode accepted")
