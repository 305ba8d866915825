"""Analytic and contract tests of the CDAM wing and body models (flap_ros/core/cdam.py, aero.py)."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from flap_ros.core import aero, cdam
from flap_ros.core import frames as F

RHO = 1.225
DEG = np.pi / 180


def rect_wing(R=0.015, c=0.004, le=0.3, N=30):
    edges = np.linspace(0.1 * R, R, N + 1)
    r = 0.5 * (edges[1:] + edges[:-1])
    ones = np.ones(N)
    return SimpleNamespace(r_m=r, dr_m=np.diff(edges), chord_m=c * ones, x_le_m=le * c * ones,
                           x_te_m=-(1 - le) * c * ones)


COEF = cdam.WingCoefficients(C_T=1.5, C_R=2.2, C_D=2.5, C_rd=4.5, A_1=0.4, A_2=0.45)


def zeros(n=1):
    return np.zeros((n, 3))


def test_pure_translation_matches_closed_form():
    """Constant angle of attack, no rotation: F_N = rho S U^2 sin(a) (C_T cos^2 a + C_D/2 sin^2 a)."""
    g = rect_wing()
    S = float((g.chord_m * g.dr_m).sum())
    U = 3.0
    for alpha in np.linspace(5, 175, 9) * DEG:
        # wing moving at U along a direction alpha below the chord: v = U (cos a, 0, -sin a)
        v = np.array([[U * np.cos(alpha), 0.0, -U * np.sin(alpha)]])
        loads = cdam.wing_loads(g, COEF, v, zeros(), zeros(), zeros(), RHO)
        expect = RHO * S * U ** 2 * np.sin(alpha) * (COEF.C_T * np.cos(alpha) ** 2 + 0.5 * COEF.C_D * np.sin(alpha) ** 2)
        assert np.isclose(loads.F_W[0, 2], expect, rtol=1e-12)
        assert loads.F_W[0, 0] == 0 and loads.F_W[0, 1] == 0
        kin = cdam.element_kinematics(g, v, zeros(), zeros(), zeros())
        assert np.allclose(cdam.angle_of_attack(kin), alpha)
        # a spanwise velocity component does not count (only the velocity normal to the span)
        v2 = v + np.array([[0.0, 7.0, 0.0]])
        assert np.isclose(cdam.wing_loads(g, COEF, v2, zeros(), zeros(), zeros(), RHO).F_W[0, 2], expect, rtol=1e-12)
        # centre of pressure on the axis: moment about the hinge = (sum r dF, 0, 0)
        r_cp = (g.r_m * g.chord_m * g.dr_m).sum() / S
        assert np.isclose(loads.M_hinge_W[0, 0], r_cp * expect, rtol=1e-12)


def test_force_is_linear_in_the_six_coefficients():
    rng = np.random.default_rng(3)
    g = rect_wing()
    args = [rng.normal(size=(7, 3)) * s for s in (3.0, 50.0, 800.0, 1e5)]
    I = COEF.normal_vector
    total = cdam.wing_loads(g, COEF, *args, RHO).dF_N
    parts = sum(I[j] * cdam.wing_loads(g, cdam.WingCoefficients.from_vector(np.eye(6)[j]), *args, RHO).dF_N
                for j in range(6))
    assert np.allclose(total, parts, rtol=1e-12, atol=1e-18)
    basis = cdam.normal_force_basis(g, cdam.element_kinematics(g, *args), RHO)
    assert np.allclose(np.tensordot(I, basis, axes=1), total, rtol=1e-12, atol=1e-18)


@pytest.mark.parametrize("variant", ["thesis", "extended"])
def test_power_equals_force_times_velocity_over_elements(variant):
    """P = -sum over elements of (element force . element velocity due to the wing's rotation)."""
    rng = np.random.default_rng(4)
    g = rect_wing()
    co = cdam.WingCoefficients(**{k: getattr(COEF, k) for k in cdam.WING_TERMS}, variant=variant,
                               cp_d0=0.3, cp_d1=0.2, C_tan=0.15, C_tan_rot=0.04)
    w = rng.normal(size=(5, 3)) * 600
    v_h = rng.normal(size=(5, 3)) * 2
    loads = cdam.wing_loads(g, co, v_h, zeros(5), w, rng.normal(size=(5, 3)) * 1e5, RHO)
    P = cdam.aerodynamic_power(loads, w)
    kin = cdam.element_kinematics(g, v_h, zeros(5), w, zeros(5))
    if variant == "extended":
        e, g0, g1 = cdam.centre_of_pressure_basis(g, kin)
        x_cp = e + co.cp_d0 * g0 + co.cp_d1 * g1
    else:
        x_cp = np.zeros_like(loads.dF_N)
    r = g.r_m[None, :]
    # velocity of the point (x_cp, r, 0) due to the rotation: w x (x, r, 0)
    v_pt_z = w[:, 0:1] * r - w[:, 1:2] * x_cp
    v_pt_x = -w[:, 2:3] * r
    P_ref = -(loads.dF_N * v_pt_z + loads.dF_x * v_pt_x).sum(axis=1)
    assert np.allclose(P, P_ref, rtol=1e-12)


def _hover_motion(t, f=139.0, side_scale=1.0):
    w = 2 * np.pi * f
    phi = np.stack([-0.3 - 1.1 * np.cos(w * t), 0.05 + 0.0 * t, np.pi / 2 - 0.8 * np.tanh(2 * np.sin(w * t)) / np.tanh(2)])
    rates = np.stack([1.1 * w * np.sin(w * t), 0.0 * t,
                      -0.8 * 2 * w * np.cos(w * t) / np.cosh(2 * np.sin(w * t)) ** 2 / np.tanh(2)])
    h = 1e-8
    acc = np.gradient(rates, t, axis=1) if t.size > 2 else np.zeros_like(rates)
    return phi, rates, acc


@pytest.mark.parametrize("variant", ["thesis", "extended"])
def test_mirrored_kinematics_give_no_lateral_force_roll_or_yaw(variant):
    g = rect_wing()
    co = cdam.WingCoefficients(**{k: getattr(COEF, k) for k in cdam.WING_TERMS}, variant=variant,
                               cp_d0=0.3, cp_d1=0.2, C_tan=0.15, C_tan_rot=0.04)
    body = cdam.BodyCoefficients(0.0701, 0.0465, 0.1604, 0.3118, -0.0081)
    model = aero.InsectAeroModel(g, co, body, (0.0068, 0.0026, 0.0026), RHO, 0.0152)
    t = np.linspace(0, 1 / 139.0, 200, endpoint=False)
    m = _hover_motion(t)
    # forward/vertical body motion and wind in the symmetry plane keep the symmetry
    loads = aero.insect_loads(model, F.R_BS(45 * DEG), {F.LEFT: m, F.RIGHT: m}, v_B=(0.2, 0.0, -0.1),
                              w_B=(0.0, 3.0, 0.0), wind_B=(0.5, 0.0, 0.1))
    scale = np.abs(loads.F_B).max()
    assert np.abs(loads.F_B[:, 1]).max() < 1e-12 * scale
    mscale = np.abs(loads.M_B).max()
    assert np.abs(loads.M_B[:, 0]).max() < 1e-12 * mscale
    assert np.abs(loads.M_B[:, 2]).max() < 1e-12 * mscale
    assert np.allclose(loads.power_W[F.LEFT], loads.power_W[F.RIGHT], rtol=1e-12)
    # and the wings do produce a vertical force and a pitching moment (the test is not vacuous)
    assert abs(loads.F_B[:, 2].mean()) > 1e-4 and abs(loads.M_B[:, 1]).max() > 1e-7
    # an asymmetric stroke breaks it
    m2 = (m[0] + np.array([[0.1], [0], [0]]), m[1], m[2])
    asym = aero.insect_loads(model, F.R_BS(45 * DEG), {F.LEFT: m, F.RIGHT: m2})
    assert np.abs(asym.M_B[:, 2].mean()) > 1e-9


def test_body_model_special_cases():
    co = cdam.BodyCoefficients(c_lift=0.07, c_drag_0=0.05, c_drag_90=0.16, x_p_hat=0.3, z_p_hat=-0.01)
    R, U = 0.0152, 2.0
    k = RHO * R ** 2 * U ** 2
    Fh, Mh = cdam.body_loads(co, [[U, 0, 0]], RHO, R)          # head first: drag only
    assert np.allclose(Fh, [[-co.c_drag_0 * k, 0, 0]])
    Fv, _ = cdam.body_loads(co, [[0, 0, -U]], RHO, R)          # falling broadside: drag up
    assert np.allclose(Fv, [[0, 0, co.c_drag_90 * k]])
    # nose up relative to the motion (moving forward and a little down): lift has an upward part
    a = 20 * DEG
    Fl, Ml = cdam.body_loads(co, [[U * np.cos(a), 0, -U * np.sin(a)]], RHO, R)
    u = np.array([np.cos(a), 0, -np.sin(a)])
    drag = -(co.c_drag_0 * np.cos(a) ** 2 + co.c_drag_90 * np.sin(a) ** 2) * k * u
    lift = Fl[0] - drag
    assert abs(np.dot(lift, u)) < 1e-15 and lift[2] > 0
    # eq. 2.24 as printed: the direction u^ x (u^ x x^) has length sin(lambda)
    assert np.isclose(np.linalg.norm(lift), co.c_lift * k * np.sin(2 * a) * np.sin(a))
    assert np.allclose(Ml[0], np.cross([co.x_p_hat * R, 0, co.z_p_hat * R], Fl[0]))
    F0, M0 = cdam.body_loads(co, [[0, 0, 0]], RHO, R)
    assert not np.any(F0) and not np.any(M0)


def test_bad_coefficients_rejected():
    with pytest.raises(ValueError, match="variant"):
        cdam.WingCoefficients(variant="magic")
    with pytest.raises(ValueError, match="C_T must be finite"):
        cdam.WingCoefficients(C_T=float("nan"))
    with pytest.raises(ValueError, match=r"shape \(n, 3\)"):
        cdam.wing_loads(rect_wing(), COEF, np.zeros((2, 2)), zeros(2), zeros(2), zeros(2), RHO)


def test_shipped_coefficient_file_loads(tmp_path):
    from pathlib import Path

    from flap_ros.core.config import ConfigError

    path = Path(__file__).resolve().parents[2] / "config" / "cdam_coefficients.yaml"
    for variant in cdam.VARIANTS:
        co = cdam.load_wing_coefficients(path, variant)
        assert co.variant == variant and co.C_T > 0
    bad = tmp_path / "c.yaml"
    bad.write_text("models:\n  thesis:\n    coefficients: {C_T: 1, C_R: 1, C_D: 1, C_rd: 1, A_1: 1, A_2: x}\n")
    with pytest.raises(ConfigError, match=r"c.yaml: models.thesis.coefficients.A_2"):
        cdam.load_wing_coefficients(bad, "thesis")
    bad.write_text("models:\n  thesis:\n    coefficients: {C_T: 1, C_R: 1, C_D: 1, C_rd: 1, A_1: 1, A2: 1}\n")
    with pytest.raises(ConfigError, match=r"models.thesis.coefficients.A2: unknown"):
        cdam.load_wing_coefficients(bad, "thesis")


def test_feathering_moments_match_chordwise_strip_integrals():
    """The extended variant's two feathering-axis moments against an independent chordwise quadrature:
    the drag of each chord point moving normal to the wing at -w_y x (lever -x), and the flat plate's
    added moment of inertia about an axis off its mid-chord (pi rho b^2 (b^2/8 + a^2) per span)."""
    g = rect_wing(le=0.3)
    co = cdam.WingCoefficients(variant="extended", C_m_rd=1.7, C_m_am=0.6)
    c = g.chord_m[0]
    x = np.linspace(-(1 - 0.3) * c, 0.3 * c, 20001)
    span = float(g.dr_m.sum())
    for w_y in (-900.0, 350.0):
        loads = cdam.wing_loads(g, co, zeros(), zeros(), np.array([[0.0, w_y, 0.0]]), zeros(), RHO)
        # dF_z(x) = +1/2 rho C (w_y x)|w_y x| opposes the point's normal velocity -w_y x; M_y = -int x dF_z
        dFz = 0.5 * RHO * co.C_m_rd * (w_y * x) * np.abs(w_y * x)
        expect = -np.trapezoid(x * dFz, x) * span
        assert np.isclose(loads.M_hinge_W[0, 1], expect, rtol=1e-6)
        assert loads.M_hinge_W[0, 1] * w_y < 0            # it opposes the rotation: dissipative
    wdot = 2.0e5
    loads = cdam.wing_loads(g, co, zeros(), zeros(), zeros(), np.array([[0.0, wdot, 0.0]]), RHO)
    b, a = c / 2, (0.3 - 0.5) * c
    I_added = np.pi * RHO * b ** 2 * (b ** 2 / 8 + a ** 2) * span
    assert np.isclose(loads.M_hinge_W[0, 1], -co.C_m_am * I_added * wdot, rtol=1e-12)
    # the thesis variant has neither (force on the axis)
    th = cdam.WingCoefficients(variant="thesis")
    assert cdam.wing_loads(g, th, zeros(), zeros(), np.array([[0.0, 500.0, 0.0]]), zeros(), RHO).M_hinge_W[0, 1] == 0
    assert "C_m_rd" not in th.as_dict() and co.as_dict()["C_m_am"] == 0.6
