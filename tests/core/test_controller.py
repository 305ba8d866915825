"""Hierarchical PD controller (section 5.3): zero error, signs, saturation, units, loader, determinism.

No gains file ships yet (the design tool writes config/controller_gains.yaml): every test writes its
own gains file in tmp_path. The model used to build gains here is the thesis' eq. 5.23 (D, W) mapped to
our axes: states by THESIS_STATE_SIGNS, inputs with the mean positional angle flipped (the thesis'
dM_y/d dphi_mean = -7.36e-4 with M_y nose-up positive means its phi is positive toward the tail; ours is
positive toward the head). Only the signs matter for these tests.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from flap_ros.core import frames
from flap_ros.core.config import ConfigError
from flap_ros.core.controller import (THESIS_STATE_SIGNS, HierarchicalPD, NondimUnits,
                                      load_controller_gains)
from flap_ros.core.params import load_insect
from flap_ros.core.sensor import HaltereSensor, SensorConfig, SensorReading

D_TH = np.array([[-2.39, 1.43, -0.688, 1.56], [0, -249, 0, -38], [3.62, 0.803, -31.2, 0.428],
                 [0, -32.0, 0, -80.7]]) * 1e-4
W_TH = np.array([[7.74, 0, 0.0916, -0.243], [0, 0, 17.5, 31.3], [1.66, -7.36, 0.0655, -0.0495],
                 [0, 0, 4.29, -6.76]]) * 1e-4
S = np.diag(THESIS_STATE_SIGNS["six_dof"])
C_IN = np.diag([1.0, -1.0, 1.0, 1.0])          # thesis inputs = C_IN @ our inputs
D_OURS = S @ D_TH @ S                           # q'' = D q' + W u in our axes
W_OURS = S @ W_TH @ C_IN

UNITS = NondimUnits(4.1e-3, 10.05)              # c_m, U_ref of Table 2.1
T_S = 1.0 / 139.0                               # stroke period, s
T_ND = T_S / UNITS.time_s                       # ~17.6 time units per stroke
PHI_H = math.radians(116.0)


def _modal(D):
    lam, V = np.linalg.eig(D)
    order = np.argsort(-lam.real)
    V = V[:, order].real
    P = np.linalg.inv(V)
    return lam.real[order], P


def _gains_dict(layout="six_dof", convention="body_flu", k=None, tau=None, kx=-0.02, ky=-0.02, form="modal",
                D=D_OURS, W=W_OURS):
    n = D.shape[0]
    lam, P = _modal(D)
    k = [0.1 / T_ND ** 2] * n if k is None else k      # a stable low-gain choice for a
    # one-stroke delay plus the per-stroke hold (checked by the closed-loop test), not the optimum
    tau = [4.0 * T_ND] * n if tau is None else tau
    if form == "modal":
        direct = {"modal": {"W": W.tolist(), "P": P.tolist(), "k": list(k), "tau": list(tau)}}
    else:
        WiPi = np.linalg.solve(W, np.linalg.inv(P))
        Kp = WiPi @ np.diag(k) @ P
        Kd = WiPi @ np.diag(k) @ np.diag(tau) @ P
        direct = {"K_position": Kp.tolist(), "K_rate": Kd.tolist()}
    d = {"layout": layout, "state_convention": convention, "units": "thesis_nondimensional",
         "source": "tests/core/test_controller.py synthetic gains", "direct": direct}
    if layout == "six_dof":
        d["indirect"] = {"x": {"k": kx, "tau": 2.0 * T_ND}, "y": {"k": ky, "tau": 2.0 * T_ND}}
    return d


def _write(tmp_path, d, name="gains.yaml"):
    f = tmp_path / name
    f.write_text(yaml.safe_dump(d))
    return f


def _reading(att=(0, 0, 0), w=(0, 0, 0), p=(0, 0, 0), v=(0, 0, 0), heading=0.0):
    z3 = np.zeros(3)
    return SensorReading(0.0, np.array(w, float), np.array(att, float), np.array([1.0, 0, 0, 0]),
                         np.array(att, float), heading, np.array(p, float), np.array(v, float), z3, T_S, T_S)


def _ctrl(tmp_path, **kw):
    g = load_controller_gains(_write(tmp_path, _gains_dict(**kw)))
    return HierarchicalPD(g, UNITS, PHI_H, period_s=T_S)


def test_zero_error_gives_zero_command(tmp_path):
    for layout in ("six_dof", "longitudinal"):
        kw = {"layout": layout}
        if layout == "longitudinal":
            kw.update(D=np.diag([-4.47e-4, -9.37e-4, -31.2e-4]),
                      W=np.array([[0.29, -0.45, 6.55], [7.71, 0.0, -1.24], [1.66, 7.36, 9.84]]) * 1e-4)
        c = _ctrl(tmp_path, **kw)
        out = c.update(_reading(), stroke=0)
        assert out.valid and not out.saturated
        np.testing.assert_array_equal(out.command, np.zeros(5))


def test_pd_law_units_and_modal_identity(tmp_path):
    """SI in -> nondimensional law: W u = -P^-1 K (P e + T P q') with e, q' in c_m, U_ref, c_m/U_ref."""
    d = _gains_dict()
    c = HierarchicalPD(load_controller_gains(_write(tmp_path, d)), UNITS, PHI_H)
    P = np.array(d["direct"]["modal"]["P"])
    K, Tau = np.diag(d["direct"]["modal"]["k"]), np.diag(d["direct"]["modal"]["tau"])
    p = np.array([0.0, 0.0, 2e-4])        # 0.2 mm above the reference
    vz, w = 1e-3, np.array([0.01, -0.02, 0.03])
    att = np.array([1e-3, -2e-3, 5e-4])
    out = c.update(_reading(att=att, w=w, p=p, v=(0, 0, vz)))
    e = np.array([p[2] / UNITS.length_m, *att])
    qd = np.array([vz / UNITS.velocity_m_s, *(w * UNITS.time_s)])
    np.testing.assert_allclose(out.error, e, rtol=1e-12)
    np.testing.assert_allclose(out.error_rate, qd, rtol=1e-12)
    lhs = W_OURS @ out.command[:4]
    rhs = -np.linalg.inv(P) @ K @ (P @ e + Tau @ P @ qd)
    np.testing.assert_allclose(lhs, rhs, rtol=1e-9, atol=1e-14)
    assert out.command[4] == 0.0


def test_explicit_and_modal_forms_agree(tmp_path):
    a = _ctrl(tmp_path, form="modal")
    b = _ctrl(tmp_path, form="explicit")
    np.testing.assert_allclose(a.K_position, b.K_position, rtol=1e-10)
    np.testing.assert_allclose(a.K_rate, b.K_rate, rtol=1e-10)


def test_positive_pitch_error_pitches_the_body_back(tmp_path):
    """A nose-up pitch error (chi above its reference, theta_y < 0 about our body y since
    R_WB = Ry(-chi), frames.py) gives a command whose pitch acceleration W u is nose-down
    (theta_y'' > 0), mainly by moving the wings toward the tail (dphi_mean < 0), because
    dM_y/d dphi_mean < 0 in our axes (lift ahead of the CoM pitches nose-up)."""
    assert W_OURS[2, 1] < 0
    c = _ctrl(tmp_path)
    out = c.update(_reading(att=(0.0, -math.radians(5.0), 0.0)))
    acc = W_OURS @ out.command[:4]
    assert acc[2] > 0
    assert out.command[1] < 0
    # and a nose-up pitch *rate* (w_y < 0) is damped the same way
    out_r = c.update(_reading(w=(0.0, -5.0, 0.0)))
    assert (W_OURS @ out_r.command[:4])[2] > 0
    # z: too high -> less amplitude (less lift)
    out_z = c.update(_reading(p=(0, 0, 1e-3)))
    assert out_z.command[0] < 0 and (W_OURS @ out_z.command[:4])[0] < 0


def test_each_mode_is_driven_back(tmp_path):
    """In modal coordinates xi = P e every mode's input opposes its own error (eq. 5.27)."""
    d = _gains_dict()
    P = np.array(d["direct"]["modal"]["P"])
    c = HierarchicalPD(load_controller_gains(_write(tmp_path, d)), UNITS, PHI_H)
    rng = np.random.default_rng(1)
    for _ in range(10):
        xi = np.zeros(4)
        i = rng.integers(4)
        xi[i] = rng.choice([-1, 1]) * 1e-3
        e = np.linalg.solve(P, xi)
        out = c.update(_reading(att=e[1:], p=(0, 0, e[0] * UNITS.length_m)))
        dp = P @ W_OURS @ out.command[:4]
        assert np.sign(dp[i]) == -np.sign(xi[i])
        np.testing.assert_allclose(np.delete(dp, i), 0.0, atol=1e-12 * abs(dp[i]) / 1e-3 + 1e-15)


def test_indirect_loop_forward_error_tilts_force_backward(tmp_path):
    """+x position error -> chi_des > 0 (nose up; k_x < 0 because nose-up tilts the force backward,
    da_x/dchi < 0, Fig. 5.5a), i.e. a theta_y reference -chi_des < 0 whose thrust tilt Ry(theta_y) e_z
    points to -x; +y error -> a roll about +x that tilts the force to -y."""
    c = _ctrl(tmp_path, kx=-0.02, ky=-0.02)
    out = c.update(_reading(p=(1e-3, 0, 0)))
    assert out.chi_des_rad > 0 and out.roll_des_B_rad == 0
    theta_y_ref = -out.chi_des_rad
    thrust = frames.rot_y(theta_y_ref) @ np.array([0, 0, 1.0])
    assert thrust[0] < 0
    # nose-up in the world: the body x axis of Ry(-chi0) Ry(theta_y_ref) points higher than at hover
    chi0 = math.radians(45)
    nose = frames.R_WB_pitch(chi0) @ frames.rot_y(theta_y_ref) @ np.array([1.0, 0, 0])
    assert math.degrees(math.asin(nose[2])) > 45
    # the direct loop then sees a pitch error theta_y - theta_y_ref = +chi_des (a nose-down demand)
    assert out.error[2] == pytest.approx(out.chi_des_rad)
    out_y = c.update(_reading(p=(0, 1e-3, 0)))
    assert out_y.roll_des_B_rad > 0
    thrust_y = frames.rot_x(out_y.roll_des_B_rad) @ np.array([0, 0, 1.0])
    assert thrust_y[1] < 0
    # a velocity toward +x acts like a position error (the tau term)
    assert c.update(_reading(v=(0.01, 0, 0))).chi_des_rad > 0


def test_indirect_loop_uses_the_heading_frame(tmp_path):
    c = _ctrl(tmp_path)
    out = c.update(_reading(p=(0, 1e-3, 0), heading=math.pi / 2))   # facing +y: a forward error
    assert out.chi_des_rad > 0
    assert abs(out.roll_des_B_rad) < 1e-15


def test_saturation_engages_and_is_reported(tmp_path):
    c = _ctrl(tmp_path)
    # insect far too low: amplitude command beyond 1.2 Phi_h
    out = c.update(_reading(p=(0, 0, -0.05)), stroke=0)
    assert out.command_unlimited[0] > 0.2 * PHI_H
    assert out.saturated and out.saturation.amplitude_left and out.saturation.amplitude_right
    assert out.command[0] == pytest.approx(0.2 * PHI_H)
    assert out.consecutive_saturated == 1
    out = c.update(_reading(p=(0, 0, -0.05)), stroke=1)
    assert out.consecutive_saturated == 2
    # a large pitch error: mean positional angle clipped at 20 deg
    out = c.update(_reading(att=(0, -2.0, 0)), stroke=2)
    assert out.saturation.mean_positional
    assert abs(out.command[1]) == pytest.approx(math.radians(20.0))
    out = c.update(_reading(), stroke=3)
    assert not out.saturated and out.consecutive_saturated == 0
    # the minimum amplitude: 0.1 Phi_h
    out = c.update(_reading(p=(0, 0, 0.05)), stroke=4)
    assert out.command[0] == pytest.approx(-0.9 * PHI_H)


def test_desired_attitude_limit_optional(tmp_path):
    d = _gains_dict()
    d["limits"] = {"desired_attitude_max_deg": 10.0}
    c = HierarchicalPD(load_controller_gains(_write(tmp_path, d)), UNITS, PHI_H)
    out = c.update(_reading(p=(1.0, 0, 0)))
    assert out.chi_des_rad == pytest.approx(math.radians(10.0)) and out.saturated


def test_thesis_state_convention_is_mapped(tmp_path):
    """A gains file in the thesis' axes (K_thesis = K_ours S, k_x,thesis = -k_x) gives the same commands."""
    ours = _ctrl(tmp_path, form="explicit")
    d = _gains_dict(form="explicit")
    d["state_convention"] = "thesis"
    d["direct"]["K_position"] = (np.array(d["direct"]["K_position"]) @ S).tolist()
    d["direct"]["K_rate"] = (np.array(d["direct"]["K_rate"]) @ S).tolist()
    d["indirect"]["x"]["k"] = -d["indirect"]["x"]["k"]        # chi_x = -k_x,th (x_th + ...), x_th = -x
    th = HierarchicalPD(load_controller_gains(_write(tmp_path, d, "th.yaml")), UNITS, PHI_H)
    r = _reading(att=(1e-3, -2e-3, 3e-3), w=(1, 2, -3), p=(1e-4, -2e-4, 3e-4), v=(1e-3, 2e-3, -1e-3))
    np.testing.assert_allclose(th.update(r).command, ours.update(r).command, rtol=1e-12)


def test_determinism_and_stroke_order(tmp_path):
    r = _reading(att=(1e-3, -2e-3, 3e-3), w=(1, 2, -3), p=(1e-4, -2e-4, 3e-4), v=(1e-3, 2e-3, -1e-3))
    a, b = _ctrl(tmp_path), _ctrl(tmp_path)
    oa = [a.update(r, stroke=k).command for k in range(3)]
    ob = [b.update(r, stroke=k).command for k in range(3)]
    np.testing.assert_array_equal(np.array(oa), np.array(ob))
    with pytest.raises(ValueError, match="twice"):
        a.update(r, stroke=2)


def test_bad_reading_holds_last_command(tmp_path):
    c = _ctrl(tmp_path)
    good = c.update(_reading(p=(0, 0, 1e-3)))
    bad = c.update(_reading(att=(float("nan"), 0, 0)))
    assert not bad.valid and "non-finite" in bad.reason
    np.testing.assert_array_equal(bad.command, good.command)
    r = _reading()._replace(p_WB_W_m=None)
    out = c.update(r)
    assert not out.valid and "vision" in out.reason


def test_delay_mismatch_is_noted(tmp_path):
    c = _ctrl(tmp_path)
    c.update(_reading()._replace(rate_delay_s=2 * T_S))
    assert any("rate delay 2 strokes" in n for n in c.notes)


def test_from_insect_uses_morphology_units(tmp_path):
    insect = load_insect()
    g = load_controller_gains(_write(tmp_path, _gains_dict()))
    c = HierarchicalPD.from_insect(g, insect)
    assert c.units.length_m == insect.morphology.mean_chord_m
    assert c.units.velocity_m_s == insect.morphology.reference_velocity_m_s
    # the limits act on the trimmed hover's amplitude (the kinematics the commands offset)
    assert c.hover_amplitude_rad == insect.hover().phi_amplitude
    assert c.period_s == pytest.approx(1.0 / insect.hover_kinematics.frequency_hz)


def test_closed_loop_with_sensor_on_linear_model_restores(tmp_path):
    """End to end: linear cycle-averaged model q'' = D q' + W u (eq. 5.23, our axes), the sensor's
    one-stroke delay and per-axis integral, a per-stroke controller. A 5 rad/s pitch-rate kick
    decays (signs, units and delays consistent). Gains: a low-gain stable choice, not the optimum."""
    g = load_controller_gains(_write(tmp_path, _gains_dict(kx=0.0, ky=0.0)))
    c = HierarchicalPD(g, UNITS, PHI_H, period_s=T_S)
    sensor = HaltereSensor(SensorConfig(attitude_integration="per_axis"), T_S)
    n_sub = 10
    dt = T_S / n_sub
    L, U, Tu = UNITS.length_m, UNITS.velocity_m_s, UNITS.time_s
    q = np.zeros(4)                     # (z [c_m], theta_x, theta_y, theta_z)
    qd = np.array([0.0, 0.0, -5.0 * Tu, 0.0])   # nose-up kick of 5 rad/s
    u = np.zeros(5)
    peak, hist = 0.0, []
    for stroke in range(60):
        for j in range(n_sub):
            t = (stroke * n_sub + j) * dt
            r = sensor.update(t, qd[1:] / Tu, [0, 0, q[0] * L], [0, 0, qd[0] * U])
            if j == 0:
                u = c.update(r, stroke).command
            # explicit Euler for the rates, trapezoid for the positions (as the sensor integrates)
            qd_new = qd + (D_OURS @ qd + W_OURS @ u[:4]) * (dt / Tu)
            q = q + 0.5 * (qd + qd_new) * (dt / Tu)
            qd = qd_new
        peak = max(peak, abs(q[2]))
        hist.append(abs(q[2]))
    assert peak > 1e-3
    assert hist[-1] < 0.01 * peak


def _mod(path, value):
    def f(d):
        node = d
        for k in path[:-1]:
            node = node[k]
        if value is KeyError:
            del node[path[-1]]
        else:
            node[path[-1]] = value
        return d
    return f


@pytest.mark.parametrize("change, key", [
    (_mod(["layuot"], "six_dof"), "layuot"),
    (_mod(["source"], KeyError), "source"),
    (_mod(["source"], "  "), "source"),
    (_mod(["state_convention"], "ned"), "state_convention"),
    (_mod(["units"], "si"), "units"),
    (_mod(["direct", "modal", "k"], [1.0, 2.0]), "direct.modal.k"),
    (_mod(["direct", "modal", "tau"], [1.0, -2.0, 1.0, 1.0]), "direct.modal.tau[1]"),
    (_mod(["direct", "modal", "W"], [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 0]]), "direct.modal.W"),
    (_mod(["direct", "modal", "P"], [[1, 0], [0, 1]]), "direct.modal.P"),
    (_mod(["direct", "K_position"], [[0.0] * 4] * 4), "direct.modal"),
    (_mod(["direct"], {}), "direct"),
    (_mod(["direct"], {"K_position": [[0.0] * 4] * 4}), "direct.K_rate"),
    (_mod(["direct"], {"K_position": [[float("nan")] * 4] * 4, "K_rate": [[0.0] * 4] * 4}),
     "direct.K_position[0][0]"),
    (_mod(["indirect"], KeyError), "indirect"),
    (_mod(["indirect", "x", "kk"], 1.0), "indirect.x.kk"),
    (_mod(["limits"], {"amplitude_max_ratio": 0.05}), "limits.amplitude_min_ratio"),
    (_mod(["limits"], {"mean_positional_max_deg": -1.0}), "limits.mean_positional_max_deg"),
    (_mod(["layout"], "longitudinal"), "direct.modal.W"),
])
def test_gains_file_errors_name_file_and_key(tmp_path, change, key):
    f = _write(tmp_path, change(_gains_dict()))
    with pytest.raises(ConfigError) as e:
        load_controller_gains(f)
    assert e.value.key == key, str(e.value)
    assert str(f) in str(e.value)


def test_longitudinal_layout_rejects_indirect_section(tmp_path):
    d = _gains_dict(layout="longitudinal", D=np.diag([-4.47e-4, -9.37e-4, -31.2e-4]), W=np.eye(3) * 1e-3)
    d["indirect"] = {"x": {"k": 1.0, "tau": 1.0}, "y": {"k": 1.0, "tau": 1.0}}
    with pytest.raises(ConfigError) as e:
        load_controller_gains(_write(tmp_path, d))
    assert e.value.key == "indirect"


def test_longitudinal_layout_drives_x_z_pitch_with_mean_feathering(tmp_path):
    """Eq. 5.15: inputs (dPhi, dphi_mean, deta_mean) = command indices 0, 1, 4; rl entries stay 0."""
    W = np.array([[0.29, -0.45, 6.55], [7.71, 0.0, -1.24], [1.66, 7.36, 9.84]]) * 1e-4
    d = _gains_dict(layout="longitudinal", D=np.diag([-4.47e-4, -9.37e-4, -31.2e-4]), W=W)
    c = HierarchicalPD(load_controller_gains(_write(tmp_path, d)), UNITS, PHI_H)
    out = c.update(_reading(p=(1e-4, 0, 0)))
    assert out.command[2] == 0 and out.command[3] == 0 and out.command[4] != 0
    acc = W @ out.command[[0, 1, 4]]
    assert acc[0] < 0           # pushed back toward x_ref


def test_indirect_latency_note(tmp_path):
    """Gains designed for an indirect latency of 2 strokes, vision delayed by 1: noted (2 + 1 = 3)."""
    c = _ctrl(tmp_path)
    c.update(_reading())
    assert any("indirect gains designed for a latency of 2 strokes" in n and "= 3 strokes" in n for n in c.notes)
    d = _gains_dict()
    d["indirect"]["latency_strokes"] = 3.0
    c = HierarchicalPD(load_controller_gains(_write(tmp_path, d)), UNITS, PHI_H, period_s=T_S)
    c.update(_reading())
    assert c.notes == []


def test_feathering_difference_limit_from_the_gains_file(tmp_path):
    d = _gains_dict()
    d["limits"] = {"feathering_rl_max_deg": 1e-3}
    c = HierarchicalPD(load_controller_gains(_write(tmp_path, d)), UNITS, PHI_H)
    out = c.update(_reading(att=(0.05, 0.0, 0.05), w=(0.0, 0.0, 0.0)))
    assert abs(out.command[3]) == pytest.approx(math.radians(1e-3))
    assert abs(out.command_unlimited[3]) > math.radians(1e-3) and out.saturation.feathering_rl and out.saturated
    d["limits"] = {"feathering_rl_max_deg": -1.0}
    with pytest.raises(ConfigError, match="feathering_rl_max_deg"):
        load_controller_gains(_write(tmp_path, d, "bad.yaml"))


def test_a_gains_file_with_the_old_delay_key_still_loads_with_a_deprecation_warning(tmp_path):
    import warnings

    from flap_ros.core.controller import default_gains_path

    data = yaml.safe_load(default_gains_path().read_text())
    old = dict(data, direct=dict(data["direct"]))
    old["direct"]["delay_strokes"] = old["direct"].pop("rate_delay_strokes")
    (tmp_path / "old.yaml").write_text(yaml.safe_dump(old))
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        g = load_controller_gains(tmp_path / "old.yaml")
    assert any(issubclass(x.category, DeprecationWarning) and "direct.delay_strokes" in str(x.message) for x in w)
    assert g.direct == load_controller_gains().direct
    both = dict(data, direct=dict(data["direct"], delay_strokes=1.0))
    (tmp_path / "both.yaml").write_text(yaml.safe_dump(both))
    with pytest.raises(ConfigError, match="direct.delay_strokes"):
        load_controller_gains(tmp_path / "both.yaml")
