"""Chapter-5 modal PD design, with the damping/effect matrices printed in the thesis as inputs.

Eq. 5.7 (longitudinal) and eq. 5.23 (direct 6-DoF loop) print D and W; they are inputs (the
eigenvalues, P and gains derived from them are outputs and are computed here, never stored).
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from flap_ros.control import delayed_pd as dpd
from flap_ros.control import modal_design as md
from flap_ros.core.config import ConfigError

# thesis eq. 5.7
D_LONG = np.array([[-4.47, 2.28, -5.99], [-0.15, -9.37, -0.69], [-10.7, 3.62, -31.2]]) * 1e-4
W_LONG = np.array([[0.29, -0.45, 6.55], [7.71, 0.00, -1.24], [1.66, -7.36, 9.84]]) * 1e-4
# thesis eq. 5.23 and the indirect derivatives printed with it
D_6DOF = np.array([[-2.39, 1.43, -0.688, 1.56], [0, -249, 0, -38], [3.62, 0.803, -31.2, 0.428],
                   [0, -32.0, 0, -80.7]]) * 1e-4
W_6DOF = np.array([[7.74, 0, 0.0916, -0.243], [0, 0, 17.5, 31.3], [1.66, -7.36, 0.0655, -0.0495],
                   [0, 0, 4.29, -6.76]]) * 1e-4
INDIRECT = {"x": (22.8e-4, -4.48e-4), "y": (-16.1e-4, -5.08e-4)}
# Table 2.1 (bumblebee): f = 139 Hz, c_m = 4.1 mm, U_ref = 10.05 m/s
BEE = {"frequency_hz": 139.0, "chord_m": 4.1e-3, "u_ref_m_s": 10.05}


@pytest.mark.parametrize("D", [D_LONG, D_6DOF], ids=["eq5.7", "eq5.23"])
def test_eigendecomposition_diagonalises_D_to_round_off(D):
    lam, P = md.diagonalise(D)
    L = P @ D @ np.linalg.inv(P)
    scale = np.abs(lam).max()
    np.testing.assert_allclose(L, np.diag(lam), atol=1e-13 * scale)
    # independent: the eigenvalues are those of D (characteristic polynomial roots)
    np.testing.assert_allclose(np.sort(lam), np.sort(np.roots(np.poly(D)).real), rtol=1e-9)
    assert np.all(np.diff(lam) < 0)  # least damped first
    np.testing.assert_allclose(np.linalg.norm(P, axis=1), 1.0, rtol=1e-14)


def test_stroke_time_units():
    assert md.stroke_time(139.0, 4.1e-3, 10.05) == pytest.approx(10.05 / (139.0 * 4.1e-3), rel=1e-15)


@pytest.mark.parametrize("D,W", [(D_LONG, W_LONG), (D_6DOF, W_6DOF)], ids=["eq5.15", "eq5.29"])
def test_each_mode_has_the_triple_pole_structure(D, W):
    res = md.modal_design(D, W, **BEE)
    T = res.t_stroke
    for mode in res.modes:
        # independent re-computation of the loop's Pade poles from the returned gains (time units)
        p = dpd.poles(-mode.eigenvalue, T, mode.k, mode.tau)
        assert np.all(np.abs(p[:3] - p[0]) < 1e-4 * abs(p[0]))
        assert p[3].real < 1.5 * p[0].real
        np.testing.assert_allclose(np.sort_complex(p), np.sort_complex(mode.poles), rtol=1e-4)
        assert mode.t_cl == pytest.approx(1 / -p[0].real, rel=1e-4)
        # the same optimum in stroke units (chapter 4 variables), numeric minimax as the reference
        ref = dpd.closed_loop_optimum(-mode.eigenvalue * T, 1.0, method="numeric")
        assert mode.k * T ** 2 == pytest.approx(ref.kp, rel=1e-5)
        assert mode.tau / T == pytest.approx(ref.lam, rel=1e-5)
        assert mode.t_cl / T == pytest.approx(ref.t_cl, rel=1e-6)


def test_assembled_controller_decouples_into_the_modal_loops():
    res = md.modal_design(D_LONG, W_LONG, **BEE)
    P, W = res.P, W_LONG
    K = np.diag([m.k for m in res.modes])
    Tau = np.diag([m.tau for m in res.modes])
    Pi = np.linalg.inv(P)
    np.testing.assert_allclose(P @ W @ res.K_position @ Pi, K, atol=1e-12 * K.max())
    np.testing.assert_allclose(P @ W @ res.K_rate @ Pi, K @ Tau, atol=1e-12 * (K @ Tau).max())


def test_mimo_closed_loop_simulation_equals_the_modal_siso_responses():
    """q'' = D q' + W u(t - T), u = -(K_position q + K_rate q'): projected on P it is the SISO loops."""
    res = md.modal_design(D_6DOF, W_6DOF, **BEE)
    n, T = 4, res.t_stroke
    A = np.block([[np.zeros((n, n)), np.eye(n)], [np.zeros((n, n)), D_6DOF]])
    Ad = np.block([[np.zeros((n, n)), np.zeros((n, n))],
                   [-W_6DOF @ res.K_position, -W_6DOF @ res.K_rate]])
    qd0 = np.array([0.025, 0.01, -0.02, 0.015])  # a velocity / angular-velocity kick
    x0 = np.concatenate([np.zeros(n), qd0])
    xh = np.zeros(2 * n)
    t, x = dpd.integrate_linear_dde(A, [(Ad, T)], x0, xh, 6 * T, step=T / 40)
    xi = x[:, :n] @ res.P.T
    xi0_dot = res.P @ qd0
    for i, mode in enumerate(res.modes):
        ts, xs = dpd.simulate_delayed_pd(-mode.eigenvalue, T, mode.k, mode.tau, 6 * T, "rate", step=T / 40)
        np.testing.assert_allclose(xi[:, i], xi0_dot[i] * xs[:, 0], atol=1e-9 * abs(xi0_dot[i]) * T)
    # and the perturbation is corrected: positions settle (all modes stable)
    long_t, long_x = dpd.integrate_linear_dde(A, [(Ad, T)], x0, xh, 40 * T, step=T / 20)
    assert np.abs(long_x[-1]).max() < 0.05 * np.abs(long_x).max()


def test_indirect_loop_with_two_stroke_latency():
    res = md.modal_design(D_6DOF, W_6DOF, **BEE, indirect=INDIRECT)
    T = res.t_stroke
    for axis, (damping, effect) in INDIRECT.items():
        ax = res.indirect[axis]
        assert ax.latency_strokes == 2.0
        # x'' = d x' - e k [x(t - 2T) + tau x'(t - 2T)]: the Pade loop has the optimal triple pole
        p = dpd.poles(-damping, 2 * T, effect * ax.k, ax.tau)
        assert np.all(np.abs(p[:3] - p[0]) < 1e-4 * abs(p[0]))
        assert np.all(p.real < 0)
        assert ax.t_cl == pytest.approx(1 / -p[0].real, rel=1e-4)
        assert np.sign(ax.k) == np.sign(effect)  # the gain's sign follows the attitude's effect
    # a longer latency gives a slower loop (section 5.2.3: t_CL grows with the delay)
    slow = md.modal_design(D_6DOF, W_6DOF, **BEE, indirect=INDIRECT, indirect_latency_strokes=3.0)
    assert slow.indirect["x"].t_cl > res.indirect["x"].t_cl


def test_delay_is_configurable_in_strokes():
    one = md.modal_design(D_LONG, W_LONG, **BEE)
    two = md.modal_design(D_LONG, W_LONG, **BEE, rate_delay_strokes=2.0)
    for a, b in zip(one.modes, two.modes):
        assert b.t_cl > a.t_cl and b.k < a.k  # longer delay: slower loop, smaller gain (Fig. 5.4)
        p = dpd.poles(-b.eigenvalue, 2 * two.t_stroke, b.k, b.tau)
        assert np.all(np.abs(p[:3] - p[0]) < 1e-4 * abs(p[0]))


def test_without_W_modes_only():
    res = md.modal_design(D_LONG, None, **BEE)
    assert res.K_position is None and res.to_dict()["controller"] is None
    with pytest.raises(ValueError, match="W"):
        res.control(np.zeros(3), np.zeros(3))


@pytest.mark.parametrize("D,match", [
    (np.ones((2, 3)) * -1e-4, "square"),
    (np.array([[-1e-4, 0], [0, 0]]), "singular"),
    (np.array([[-1e-3, 2e-3], [-2e-3, -1e-3]]), "complex"),
    (np.array([[-1e-3, 1e-3], [0, -1e-3]]), "diagonalisable"),
    (np.array([[np.nan, 0], [0, -1e-3]]), "non-finite"),
], ids=["non-square", "singular", "complex", "defective", "nan"])
def test_bad_damping_matrix_is_rejected(D, match):
    with pytest.raises(ValueError, match=match):
        md.modal_design(D, None, **BEE)


def test_bad_effect_matrix_and_scales_are_rejected():
    with pytest.raises(ValueError, match="W is singular"):
        md.modal_design(D_LONG, np.ones((3, 3)), **BEE)
    with pytest.raises(ValueError, match="3x3"):
        md.modal_design(D_LONG, np.eye(2), **BEE)
    with pytest.raises(ValueError, match="frequency"):
        md.modal_design(D_LONG, W_LONG, frequency_hz=-139.0, chord_m=4.1e-3, u_ref_m_s=10.05)
    with pytest.raises(ValueError, match="delay"):
        md.modal_design(D_LONG, W_LONG, **BEE, rate_delay_strokes=-1.0)


def test_input_files(tmp_path):
    both = tmp_path / "long.yaml"
    both.write_text("scale: 1.0e-4\nD: " + json.dumps((D_LONG * 1e4).tolist()) + "\nW: "
                    + json.dumps((W_LONG * 1e4).tolist()) + "\n")
    D, W, ind = md.load_modal_inputs(both)
    np.testing.assert_allclose(D, D_LONG, rtol=1e-14)
    np.testing.assert_allclose(W, W_LONG, rtol=1e-14)
    assert ind == {}
    dfile, wfile = tmp_path / "d.json", tmp_path / "w.json"
    dfile.write_text(json.dumps({"D": D_6DOF.tolist(),
                                 "indirect": {"x": {"damping": 22.8e-4, "effect": -4.48e-4}}}))
    wfile.write_text(json.dumps({"W": W_6DOF.tolist()}))
    D, W, ind = md.load_modal_inputs(dfile, wfile)
    np.testing.assert_allclose(W, W_6DOF)
    assert ind == {"x": (22.8e-4, -4.48e-4)}
    with pytest.raises(ConfigError, match="W is given in both"):
        md.load_modal_inputs(both, _w_only(tmp_path))
    ragged = tmp_path / "ragged.yaml"
    ragged.write_text("D: [[1, 2], [3]]\n")
    with pytest.raises(ConfigError) as err:
        md.load_modal_inputs(ragged)
    assert str(ragged) in str(err.value) and "D" in str(err.value)
    typo = tmp_path / "typo.yaml"
    typo.write_text("D: [[-1.0e-4]]\nWW: [[1.0]]\n")
    with pytest.raises(ConfigError) as err:
        md.load_modal_inputs(typo)
    assert str(typo) in str(err.value) and "WW" in str(err.value)


def _w_only(tmp_path):
    p = tmp_path / "w_only.yaml"
    p.write_text("W: " + json.dumps(W_LONG.tolist()) + "\n")
    return p
