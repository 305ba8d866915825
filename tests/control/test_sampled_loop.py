"""The linear sampled-data loop (flap_ros.control.sampled_loop) against independent references.

- its Jacobians against the separate linearization of eq. 5.23 / 5.21-5.22 (flight/linearize.py);
- the zero-order hold against the closed form of a double integrator;
- a single decoupled channel against a scalar recursion written out here;
- the closed-loop matrix against the step-by-step simulation;
- its restoring-time prediction against the nonlinear closed loop of the nodes (run_closed_loop,
  perturbed run minus the unperturbed hover) in the small-perturbation limit.
"""
from __future__ import annotations

import numpy as np
import pytest

from flap_ros.control import sampled_loop as sl


@pytest.fixture(scope="module")
def averager():
    from flap_ros.flight.cycle import CycleAverager
    return CycleAverager.from_insect(n_samples=128)


@pytest.fixture(scope="module")
def model(averager):
    return sl.linear_hover_model(averager)


def test_jacobians_match_the_linearization_of_eq_5_23(model, averager):
    from flap_ros.flight.linearize import linearize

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


def test_predicted_feedback_is_the_undelayed_loop_one_stroke_late():
    """With the delay compensated (``feedback="predicted"``), the one-stroke-old reading and the
    commands already sent give the present state exactly (linear model), so the loop is the
    undelayed one started one stroke after the kick, when the first reading of the kicked state
    arrives (the command of stroke 0 came from the pre-kick reading)."""
    lam, T, k, tau = -0.05, 2.0, 0.08, 2.5
    model = _toy_model(T, damping=lam)
    Gp, Ga = sl.loop_gains_matrices(np.diag([k, 0, 0, 0]), np.diag([k * tau, 0, 0, 0]))
    s0 = np.zeros(12)
    s0[8] = 1.0
    pred = sl.SampledLoop(model, feedback="predicted", substeps=4)
    X, U = pred.simulate(Gp, Ga, s0, 30)
    assert not U[0].any()
    undelayed = sl.SampledLoop(model, rate_delay_strokes=0, position_delay_strokes=0, substeps=4)
    X0, U0 = undelayed.simulate(Gp, Ga, X[4], 29)            # the state one stroke after the kick
    assert np.allclose(X[4:], X0, atol=1e-12) and np.allclose(U[1:], U0, atol=1e-12)
    M = pred.closed_loop_matrix(Gp, Ga)                      # (s_n, s_{n-1}, u_{n-1}, u_{n-2})
    aug = np.concatenate([s0, np.zeros(12), np.zeros(5), np.zeros(5)])
    assert np.allclose((np.linalg.matrix_power(M, 20) @ aug)[:12], X[80], atol=1e-12)
    # its eigenvalues: those of the undelayed loop, plus zeros from the prediction
    eig = np.linalg.eigvals(M)
    for mu in np.linalg.eigvals(undelayed.closed_loop_matrix(Gp, Ga)):
        assert np.min(np.abs(eig - mu)) < 1e-7


def test_stroke_mean_feedback_acts_on_the_mean_of_the_stroke_before(model):
    """``feedback="stroke_mean"`` (the thesis' eq. 5.27 timing): each command is the gains times the
    trapezoid mean of the sampled states of the stroke before, which the response's samples (built
    by another path, the within-stroke maps) reproduce; the matrix form agrees with the recursion."""
    from flap_ros.core.controller import load_controller_gains

    g = load_controller_gains()
    Kp, Kd = g.matrices()
    Gp, Ga = sl.loop_gains_matrices(Kp, Kd, g.indirect_gains())
    loop = sl.SampledLoop(model, feedback="stroke_mean", substeps=8)
    s0 = model.kick_state("kick_wx")
    X, U = loop.simulate(Gp, Ga, s0, 12)
    w = np.full(9, 1 / 8)
    w[0] = w[-1] = 1 / 16
    for n in range(1, 12):
        mean = w @ X[(n - 1) * 8:n * 8 + 1]
        assert np.allclose(U[n], -(Gp + Ga) @ mean, rtol=1e-10, atol=1e-14)
    M = loop.closed_loop_matrix(Gp, Ga)
    aug = np.concatenate([s0, np.zeros(12 + 10)])
    assert np.allclose((np.linalg.matrix_power(M, 12) @ aug)[:12], X[-1], rtol=1e-9, atol=1e-14)
    with pytest.raises(ValueError, match="feedback must be one of"):
        sl.SampledLoop(model, feedback="smith")
    with pytest.raises(ValueError, match="needs rate_delay_strokes = position_delay_strokes = 1"):
        sl.SampledLoop(model, rate_delay_strokes=2, feedback="predicted")


def test_bad_delays_are_rejected_with_the_name(model):
    with pytest.raises(ValueError, match="rate_delay_strokes must be a whole number"):
        sl.SampledLoop(model, rate_delay_strokes=1.5)
    with pytest.raises(ValueError, match="unknown kick"):
        model.kick_state("kick_q")


def _nonlinear_runs(names, gains):
    """``{kick: (t_s, deviation from the unperturbed hover per DoF, period_s)}`` of the nodes' closed
    loop (run_closed_loop)."""
    from flap_ros.bags.metrics import pose_arrays
    from flap_ros.core.closed_loop import run_closed_loop

    def pose(name, n=None):
        r = run_closed_loop(name, strokes=n, gains=gains)
        ps = pose_arrays(r.t_ns / 1e9, r.x[:, 0:3], r.x[:, 3:7])
        return r, ps.t_s, ps.values

    out = {}
    for name in names:
        r, t, v = pose(name)
        _, tb, vb = pose("hover", len(r.commands))
        out[name] = (t, v, tb, vb, r.period_s)
    return out


def _nonlinear_restoring(names, gains):
    """Restoring times of the nodes' closed loop (run_closed_loop), perturbed run minus hover."""
    return _restoring_of(_nonlinear_runs(names, gains))


def _restoring_of(runs):
    """Restoring times of :func:`_nonlinear_runs`' runs."""
    from flap_ros.bags.metrics import PoseSeries, dof_metrics
    from flap_ros.core.scenario import load_scenario

    out = {}
    for name, (t, v, tb, vb, T) in runs.items():
        t_kick = load_scenario(name).events[0].at_stroke * T
        m = dof_metrics(PoseSeries(t, v), t_perturbation_s=t_kick, stroke_period_s=T, baseline=PoseSeries(tb, vb))
        out[name] = {k: m[k]["t_restore_strokes"] for k in m}
    return out


def test_prediction_matches_the_nonlinear_loop_for_small_kicks(model, averager):
    """The linear sampled loop is the small-perturbation limit of the nodes' loop: for the gains of the
    continuous-time design its restoring times of the kicked DoF agree with the nonlinear simulation
    (measured: z after kick_vz 42.1 predicted vs 43.7, pitch after kick_wy 34.6 vs 36.6 strokes), and it
    sees what that design's own model misses: in the loop the nodes run it is far slower than the 8-10
    strokes the design promised."""
    from flap_ros.control.design_pd import design_pd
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
    from flap_ros.control import modal_design as md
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
    # every entry of the two 2 x 2 blocks: a larger search space than the modal one (same start), the
    # longitudinal and lateral blocks stay decoupled, and the margin band is what it minimises
    blk = sl.design_sampled(model, W, P, k0=k0, tau0=tau0, indirect0=ind, maxfevals=120, seed=3, structure="block")
    assert blk.k is None and blk.objective < start and blk.settings["structure"] == "block"
    for K in (blk.K_position, blk.K_rate):
        assert not K[np.ix_([0, 1], [1, 3])].any() and not K[np.ix_([2, 3], [0, 2])].any()
        assert not np.allclose(K, (Kp if K is blk.K_position else Kd))
    tight = sl.design_sampled(model, W, P, k0=k0, tau0=tau0, indirect0=ind, maxfevals=1, seed=3, structure="block",
                              restore_fraction=0.02)
    Gp0, Ga0 = sl.loop_gains_matrices(*sl.modal_matrices(W, P, k0, tau0), ind)
    assert tight.start_objective == pytest.approx(sl.evaluate_gains([loop], Gp0, Ga0, kicks, 150,
                                                                    restore_fraction=0.02)[0])
    assert tight.start_objective > start
    for bad, word in (({"structure": "full"}, "structure must be one of"),
                      ({"restore_fraction": 1.5}, "restore_fraction")):
        with pytest.raises(ValueError, match=word):
            sl.design_sampled(model, W, P, k0=k0, tau0=tau0, indirect0=ind, **bad)


def test_identified_stroke_map_predicts_the_lateral_response_of_the_nonlinear_loop(model):
    """The per-stroke map identified from the nodes' integrator (wing inertia, within-stroke forces,
    command blending) is linear at this step size and predicts the lateral restoring times of the
    nonlinear loop better than the cycle-averaged model, for the gains designed on it
    (config/controller_gains_sampled.yaml, the start of the shipped tuned gains; measured, identified
    / averaged / flown: roll after kick_wx 19.6 / 22.3 / 18.6, yaw after kick_wz 20.2 / 9.8 / 20.3, z
    after kick_vz 19.3 / 19.0 / 19.8, pitch after kick_wy 17.9 / 25.2 / 18.0). (The shipped gains,
    tuned on the flown loop, put the yaw tail after kick_wz just under the 5 % band: 9.3 strokes
    flown, 11.8 predicted; a restoring time on the band is not what this compares.)"""
    from pathlib import Path

    from flap_ros.core.controller import load_controller_gains

    g = load_controller_gains(Path(__file__).resolve().parents[2] / "config" / "controller_gains_sampled.yaml")
    smap = sl.identified_stroke_map(gains=g)
    assert smap.rel_change < 1e-4 and len(smap.sub) == 11
    assert np.allclose(smap.sub[0][0], np.eye(12)) and not smap.sub[0][1].any()
    Kp, Kd = g.matrices()
    ident = sl.predict(smap, Kp, Kd, g.indirect_gains())["restoring_strokes"]
    avg = sl.predict(model, Kp, Kd, g.indirect_gains())["restoring_strokes"]
    kicked = (("kick_wx", "roll"), ("kick_wz", "yaw"), ("kick_vz", "z"), ("kick_wy", "pitch"))
    runs = _nonlinear_runs([k for k, _ in kicked], g)
    flown = _restoring_of(runs)
    for k, d in kicked:
        assert ident[k][d] == pytest.approx(flown[k][d], rel=0.1), (k, d, ident[k][d], flown[k][d])
    assert (sum(abs(ident[k][d] - flown[k][d]) for k, d in kicked)
            < 0.3 * sum(abs(avg[k][d] - flown[k][d]) for k, d in kicked))
    with pytest.raises(ValueError, match="reference_stroke"):
        sl.identified_stroke_map(reference_stroke=0)
    # the whole response, stroke by stroke (one-stroke means), not only the restoring time: the
    # haltere reads the kick as the linear loop assumes (the state at the kick time is the kicked one;
    # before, the reading one stroke later carried 40 % of it and the flown peaks were 26-43 % higher).
    # Measured (these gains): peaks flown / predicted 1.027 (roll), 1.001 (yaw), 0.984 (pitch);
    # largest difference 6.0 %, 4.2 %, 6.4 % of the peak (with the previous gains and the old
    # reading: 20 %, 16 %, 30 %).
    from flap_ros.bags.metrics import cycle_average
    from flap_ros.core.scenario import load_scenario

    Gp, Ga = sl.loop_gains_matrices(Kp, Kd, g.indirect_gains())
    loop = sl.SampledLoop(smap)
    for kick, dof in (("kick_wx", "roll"), ("kick_wx", "yaw"), ("kick_wy", "pitch")):
        t, v, tb, vb, T = runs[kick]
        n = min(len(t), len(tb))
        flown = cycle_average(t[:n], v[dof][:n] - vb[dof][:n], T)
        ks = np.arange(1, 40)
        n_kick = load_scenario(kick).events[0].at_stroke
        f = flown[np.searchsorted(t[:n], (n_kick + ks) * T - 1e-12)]
        resp = loop.response(Gp, Ga, smap.kick_state(kick), 60)
        lin = cycle_average(resp.t_strokes, resp.dofs[dof], 1.0)[np.searchsorted(resp.t_strokes, ks - 1e-9)]
        peak_f, peak_l = np.abs(f).max(), np.abs(lin).max()
        assert peak_f == pytest.approx(peak_l, rel=0.1), (kick, dof, peak_f, peak_l)
        assert np.abs(f - lin).max() < 0.1 * peak_l, (kick, dof, np.abs(f - lin).max() / peak_l)


def test_static_feedback_bound_searches_every_entry_of_the_two_blocks(model):
    """The bound's feedback is what it reports: its restoring times come back from the loop, position
    states stay in G_pos and attitude/rate states in G_att, only the two blocks are searched, and it
    is no worse than the PD law it starts from (which is one such feedback)."""
    from flap_ros.core.controller import load_controller_gains

    g = load_controller_gains()
    Kp, Kd = g.matrices()
    Gp0, Ga0 = (0.5 * G for G in sl.loop_gains_matrices(Kp, Kd, g.indirect_gains()))   # a slack start
    r = sl.static_feedback_bound(model, Gp0, Ga0, maxfevals=40, restarts=2, seed=2)
    Gp, Ga = np.array(r["G_pos"]), np.array(r["G_att"])
    pos = [0, 1, 2, 6, 7, 8]
    att = [3, 4, 5, 9, 10, 11]
    assert not Gp[:, att].any() and not Ga[:, pos].any()
    G, G0 = Gp + Ga, Gp0 + Ga0
    cross = (np.ix_([0, 1], [1, 3, 5, 7, 9, 11]), np.ix_([2, 3], [0, 2, 4, 6, 8, 10]), (4,))
    for ix in cross:                                  # searched only within the blocks
        assert np.array_equal(G[ix], G0[ix])
    assert not np.allclose(G, G0)
    loop = sl.SampledLoop(model)
    for name, table in r["restoring_strokes"].items():
        assert sl.restoring_times(loop.response(Gp, Ga, model.kick_state(name), 150).metrics) == table
    assert r["objective"] < r["start_objective"]
    with pytest.raises(ValueError, match="5 x 12"):
        sl.static_feedback_bound(model, Gp0[:4], Ga0)
    with pytest.raises(ValueError, match="restarts"):
        sl.static_feedback_bound(model, Gp0, Ga0, restarts=0)
