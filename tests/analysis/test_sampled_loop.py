"""The linear sampled-data loop (flap_ros.analysis.sampled_loop) against independent references.

- its Jacobians against the separate linearization of eq. 5.23 / 5.21-5.22 (analysis/linearize.py);
- the zero-order hold against the closed form of a double integrator;
- a single decoupled channel against a scalar recursion written out here;
- the closed-loop matrix against the step-by-step simulation;
- its restoring-time prediction against the nonlinear closed loop of the nodes (run_closed_loop,
  perturbed run minus the unperturbed hover) in the small-perturbation limit.
"""
from __future__ import annotations

import numpy as np
import pytest

from flap_ros.analysis import sampled_loop as sl


@pytest.fixture(scope="module")
def averager():
    from flap_ros.analysis.cycle import CycleAverager
    return CycleAverager.from_insect(n_samples=128)


@pytest.fixture(scope="module")
def model(averager):
    return sl.linear_hover_model(averager)


def test_jacobians_match_the_linearization_of_eq_5_23(model, averager):
    from flap_ros.analysis.linearize import linearize

    L = linearize(averager)
    assert model.rel_change < 1e-3
    rows = [8, 9, 10, 11]                      # a_z, alpha_x, alpha_y, alpha_z
    D = model.A[np.ix_(rows, rows)]
    W = model.B[np.ix_(rows, [0, 1, 2, 3])]
    D_ref, W_ref = np.array(L["six_dof"]["D"]), np.array(L["six_dof"]["W"])
    assert np.allclose(D, D_ref, rtol=1e-3, atol=1e-3 * np.abs(D_ref).max())
    assert np.allclose(W, W_ref, rtol=1e-3, atol=1e-3 * np.abs(W_ref).max())
    xy = L["xy"]
    assert model.A[6, 6] == pytest.approx(xy["dax_dvx"], rel=1e-3)
    assert model.A[7, 7] == pytest.approx(xy["day_dvy"], rel=1e-3)
    # linearize's pitch is a nose-UP change chi = -theta_y; its roll a rotation about body x
    assert -model.A[6, 4] == pytest.approx(xy["dax_dpitch"], rel=1e-3)
    assert model.A[7, 3] == pytest.approx(xy["day_droll"], rel=1e-3)
    # symmetric hover: longitudinal and lateral blocks decouple
    lon, lat = [0, 2, 4, 6, 8, 10], [1, 3, 5, 7, 9, 11]
    scale = np.abs(model.A).max()
    assert np.abs(model.A[np.ix_(lon, lat)]).max() < 1e-8 * scale
    assert np.abs(model.A[np.ix_(lat, lon)]).max() < 1e-8 * scale


def _toy_model(T=2.0, damping=0.0):
    """z channel only: z'' = damping z' + u_0 (everything else inert)."""
    A = np.zeros((12, 12))
    A[0:3, 6:9] = np.eye(3)
    A[3:6, 9:12] = np.eye(3)
    A[8, 8] = damping
    B = np.zeros((12, 5))
    B[8, 0] = 1.0
    return sl.LinearHover(A=A, B=B, t_stroke=T, length_m=1.0, velocity_m_s=1.0, R_WB0=np.eye(3), rel_change=0.0)


def test_zero_order_hold_of_a_double_integrator_is_exact():
    T = 2.0
    loop = sl.SampledLoop(_toy_model(T), substeps=4)
    assert loop.Ad[2, 8] == pytest.approx(T, abs=1e-12)
    assert loop.Bd[2, 0] == pytest.approx(T * T / 2, abs=1e-12)
    assert loop.Bd[8, 0] == pytest.approx(T, abs=1e-12)
    Phi, Gam, Gam_prev = loop._sub[1]             # a quarter stroke
    assert not Gam_prev.any()                     # the continuous model: a command acts from its stroke's start
    assert Gam[2, 0] == pytest.approx((T / 4) ** 2 / 2, abs=1e-12)


def _scalar_recursion(lam, T, k, tau, n):
    """z_{n+1}, z'_{n+1} of z'' = lam z' + u with u_n = -k (z_{n-1} + tau z'_{n-1}); z'(0) = 1."""
    e = np.exp(lam * T)
    g = (e - 1) / lam
    h = (g - T) / lam
    z, zd, zp, zdp = 0.0, 1.0, 0.0, 0.0
    out = [z]
    for _ in range(n):
        u = -k * (zp + tau * zdp)
        zp, zdp = z, zd
        z, zd = z + g * zd + h * u, e * zd + g * u
        out.append(z)
    return np.array(out)


def test_one_channel_equals_the_scalar_recursion_and_the_matrix_power():
    lam, T, k, tau = -0.05, 2.0, 0.08, 2.5
    model = _toy_model(T, damping=lam)
    loop = sl.SampledLoop(model, substeps=1)
    Kp = np.diag([k, 0.0, 0.0, 0.0])
    Kd = np.diag([k * tau, 0.0, 0.0, 0.0])
    Gp, Ga = sl.loop_gains_matrices(Kp, Kd)
    s0 = np.zeros(12)
    s0[8] = 1.0
    X, U = loop.simulate(Gp, Ga, s0, 40)
    ref = _scalar_recursion(lam, T, k, tau, 40)
    assert np.allclose(X[:, 2], ref, atol=1e-12)
    M = loop.closed_loop_matrix(Gp, Ga)
    aug = np.concatenate([s0, np.zeros(12), np.zeros(5)])     # (s_n, s_{n-1}, u_{n-1})
    assert np.allclose((np.linalg.matrix_power(M, 25) @ aug)[:12], X[25], atol=1e-12)
    # the channel's own four-state recursion (z, z', and their delayed copies) has its eigenvalues
    # among those of the full closed-loop matrix
    e = np.exp(lam * T)
    g = (e - 1) / lam
    h = (g - T) / lam
    Mz = np.array([[1, g, -h * k, -h * k * tau], [0, e, -g * k, -g * k * tau], [1, 0, 0, 0], [0, 1, 0, 0]])
    eig = np.linalg.eigvals(M)
    for mu in np.linalg.eigvals(Mz):
        assert np.min(np.abs(eig - mu)) < 1e-9


def test_bad_delays_are_rejected_with_the_name(model):
    with pytest.raises(ValueError, match="rate_delay_strokes must be a whole number"):
        sl.SampledLoop(model, rate_delay_strokes=1.5)
    with pytest.raises(ValueError, match="unknown kick"):
        model.kick_state("kick_q")


def _nonlinear_restoring(names, gains, strokes=150):
    """Restoring times of the nodes' closed loop (run_closed_loop), perturbed run minus hover."""
    from flap_ros.analysis.bag_metrics import PoseSeries, dof_metrics
    from flap_ros.core.closed_loop import run_closed_loop
    from flap_ros.core.frames import quat_to_euler_rpy

    def pose(name, n=None):
        r = run_closed_loop(name, strokes=n, gains=gains)
        t = r.t_ns / 1e9
        keep = np.concatenate([[True], np.diff(t) > 0])
        x = r.x[keep]
        rpy = quat_to_euler_rpy(x[:, 3:7])
        vals = {"x": x[:, 0], "y": x[:, 1], "z": x[:, 2], "roll": rpy[:, 0], "pitch": rpy[:, 1], "yaw": rpy[:, 2]}
        return r, t[keep], vals

    out = {}
    for name in names:
        r, t, v = pose(name)
        _, tb, vb = pose("hover", len(r.commands))
        m = dof_metrics(PoseSeries(t, v), t_perturbation_s=60 * r.period_s, stroke_period_s=r.period_s,
                        baseline=PoseSeries(tb, vb))
        out[name] = {k: m[k]["t_restore_strokes"] for k in m}
    return out


def test_prediction_matches_the_nonlinear_loop_for_small_kicks(model, averager):
    """The linear sampled loop is the small-perturbation limit of the nodes' loop: for the gains of the
    continuous-time design its restoring times of the kicked DoF agree with the nonlinear simulation
    (measured: z after kick_vz 42.1 predicted vs 43.7, pitch after kick_wy 34.6 vs 36.6 strokes), and it
    sees what that design's own model misses: in the loop the nodes run it is far slower than the 8-10
    strokes the design promised."""
    from flap_ros.analysis.design_pd import design_pd
    from flap_ros.core.config import from_mapping
    from flap_ros.core.controller import ControllerGains

    g = from_mapping(ControllerGains, design_pd(averager)["gains"], source="design_pd")
    Kp, Kd = g.matrices()
    pred = sl.predict(model, Kp, Kd, g.indirect_gains())
    nl = _nonlinear_restoring(["kick_vz", "kick_wy"], g)
    for kick, dof in (("kick_vz", "z"), ("kick_wy", "pitch")):
        p, n = pred["restoring_strokes"][kick][dof], nl[kick][dof]
        assert p is not None and n is not None
        assert p == pytest.approx(n, rel=0.15), (kick, dof, p, n)
    assert pred["worst_fast_strokes"] > 30


def test_design_sampled_improves_its_objective(model):
    from flap_ros.analysis import modal_design as md
    from flap_ros.core.controller import load_controller_gains

    D = model.A[np.ix_([8, 9, 10, 11], [8, 9, 10, 11])]
    W = model.B[np.ix_([8, 9, 10, 11], [0, 1, 2, 3])]
    lam, P = md.diagonalise(D)
    T = model.t_stroke
    des = md.modal_design(D, W, frequency_hz=1.0, chord_m=1.0, u_ref_m_s=T, criterion="restoring")
    g = load_controller_gains()
    ind = g.indirect_gains()
    k0 = [m.k for m in des.modes]
    tau0 = [m.tau for m in des.modes]
    loop = sl.SampledLoop(model, substeps=5)
    kicks = {n: model.kick_state(n) for n in sl.KICKS}
    Gp, Ga = sl.loop_gains_matrices(des.K_position, des.K_rate, ind)
    start = sl.evaluate_gains([loop], Gp, Ga, kicks, 150)[0]
    res = sl.design_sampled(model, W, P, k0=k0, tau0=tau0, indirect0=ind, maxfevals=120, seed=3)
    assert res.objective < start and res.start_objective == pytest.approx(start)
    assert res.prediction["spectral_radius"] < 1
    Kp, Kd = res.K_position, res.K_rate
    assert np.allclose(np.linalg.solve(W, np.linalg.inv(P)) @ np.diag(res.k) @ P, Kp)
    # seeded: the same arguments give the same gains
    again = sl.design_sampled(model, W, P, k0=k0, tau0=tau0, indirect0=ind, maxfevals=120, seed=3)
    assert np.array_equal(again.K_position, res.K_position)
    with pytest.raises(ValueError, match="objective must be one of"):
        sl.design_sampled(model, W, P, k0=k0, tau0=tau0, indirect0=ind, objective="best")


def test_identified_stroke_map_predicts_the_lateral_response_of_the_nonlinear_loop(model):
    """The per-stroke map identified from the nodes' integrator (wing inertia, within-stroke forces,
    command blending) is linear at this step size and predicts the lateral restoring times of the
    nonlinear loop with the shipped gains better than the cycle-averaged model (measured: roll after
    kick_wx 27.5 identified, 19.6 averaged, 28.5 flown; yaw after kick_wz 12.0 / 13.9 / 12.6)."""
    from flap_ros.core.controller import load_controller_gains

    smap = sl.identified_stroke_map()
    assert smap.rel_change < 1e-4 and len(smap.sub) == 11
    assert np.allclose(smap.sub[0][0], np.eye(12)) and not smap.sub[0][1].any()
    g = load_controller_gains()
    Kp, Kd = g.matrices()
    ident = sl.predict(smap, Kp, Kd, g.indirect_gains())["restoring_strokes"]
    avg = sl.predict(model, Kp, Kd, g.indirect_gains())["restoring_strokes"]
    flown = _nonlinear_restoring(["kick_wx"], g)["kick_wx"]
    assert ident["kick_wx"]["roll"] == pytest.approx(flown["roll"], rel=0.1)
    assert abs(ident["kick_wx"]["roll"] - flown["roll"]) < abs(avg["kick_wx"]["roll"] - flown["roll"])
    with pytest.raises(ValueError, match="reference_stroke"):
        sl.identified_stroke_map(reference_stroke=0)
