"""Haltere-like sensor: exact delays, integrated attitude, seeded noise statistics, strict config."""
from __future__ import annotations

import math

import numpy as np
import pytest

from flap_ros.core import frames
from flap_ros.core.config import ConfigError
from flap_ros.core.sensor import (DelayLine, HaltereSensor, SensorConfig, load_sensor_config, quat_conj,
                                  quat_exp, quat_log, quat_mul)

T = 1.0 / 139.0          # bumblebee stroke period, s
N_PER_STROKE = 20
DT = T / N_PER_STROKE


def _gyro(**kw):
    """A sensor fed rates only (no true attitude): the quaternion integral of the sampled rate."""
    return SensorConfig(**{"attitude_integration": "quaternion", **kw})


def _times(n):
    return np.arange(n) * DT


def _signal(t):
    return np.stack([np.sin(2 * np.pi * 3.1 * t), np.cos(2 * np.pi * 7.3 * t) * t, 5.0 * t ** 2], -1)


def test_pure_delay_one_stroke_reproduces_input_shifted_exactly():
    s = HaltereSensor(_gyro(), T)
    t = _times(10 * N_PER_STROKE)
    w = _signal(t)
    out = np.array([s.update(tk, wk).w_WB_B_rad_s for tk, wk in zip(t, w)])
    # exact (bitwise) shift by N_PER_STROKE samples; the first stroke holds the first sample
    np.testing.assert_array_equal(out[N_PER_STROKE:], w[:-N_PER_STROKE])
    np.testing.assert_array_equal(out[:N_PER_STROKE], np.repeat(w[:1], N_PER_STROKE, 0))
    assert s.rate_delay_s == pytest.approx(T)


@pytest.mark.parametrize("cfg, n", [(_gyro(rate_delay_strokes=2.5), 50),
                                    (_gyro(rate_delay_s=3 * DT), 3),
                                    (_gyro(rate_delay_strokes=0.0), 0)])
def test_delay_in_strokes_or_seconds_multiple_of_sample(cfg, n):
    s = HaltereSensor(cfg, T)
    t = _times(200)
    w = _signal(t)
    out = np.array([s.update(tk, wk).w_WB_B_rad_s for tk, wk in zip(t, w)])
    np.testing.assert_array_equal(out[n:], w[:len(w) - n])


def test_fractional_delay_interpolates_linearly():
    """A delay of 2.3 samples: exact for a linear input, and the documented interpolation otherwise."""
    d = 2.3 * DT
    s = HaltereSensor(_gyro(rate_delay_s=d), T)
    t = _times(100)
    lin = np.stack([3.0 * t - 1.0, -2.0 * t, 0 * t + 4.0], -1)
    out = np.array([s.update(tk, wk).w_WB_B_rad_s for tk, wk in zip(t, lin)])
    k = 3
    np.testing.assert_allclose(out[k:], np.stack([3.0 * (t[k:] - d) - 1.0, -2.0 * (t[k:] - d),
                                                  0 * t[k:] + 4.0], -1), rtol=0, atol=1e-12)
    # smooth input: error bounded by dt^2 max|w''| / 8
    s2 = HaltereSensor(_gyro(rate_delay_s=d), T)
    w = _signal(t)
    out2 = np.array([s2.update(tk, wk).w_WB_B_rad_s for tk, wk in zip(t, w)])
    exact = _signal(t[k:] - d)
    wpp = np.array([(2 * np.pi * 3.1) ** 2, (2 * np.pi * 7.3) ** 2 * t[-1] + 2 * (2 * np.pi * 7.3), 10.0])
    assert np.all(np.abs(out2[k:] - exact) <= DT ** 2 * wpp / 8 + 1e-12)


@pytest.mark.parametrize("offset_ns", [-1.0, -0.4, 0.0, 0.4, 0.99])
def test_delay_line_reads_a_jump_right_continuously(offset_ns):
    """A pre/post pair one stamp tick apart is an instantaneous jump: a query at it (stamps rounded to
    the nanosecond land up to 1 ns off) reads the value after it, or before it with side="left";
    away from the jump the line interpolates as before."""
    t_k = 3.0 * T

    def line(t_now):
        d = DelayLine(T, 1, snap_s=1e-9 * T, jump_s=1.5e-9)
        for t, v in [(2.9 * T, 0.0), (t_k, 0.0), (t_k + 1e-9, 5.0), (3.1 * T, 4.0), (3.5 * T, 4.0), (t_now, 3.0)]:
            d.push(t, [v])
        return d

    t_now = t_k + T + offset_ns * 1e-9
    d = line(t_now)
    assert d.delayed(t_now)[0] == 5.0 and d.delayed(t_now, "left")[0] == 0.0
    d = line(4.05 * T)                             # away from the jump: interpolation, both sides alike
    assert d.delayed(4.05 * T)[0] == pytest.approx(4.5) and d.delayed(4.05 * T, "left")[0] == pytest.approx(4.5)
    plain = DelayLine(T, 1)                        # jump_s = 0: plain interpolation, 40 % of the jump
    for t, v in [(t_k, 0.0), (t_k + 1e-9, 5.0)]:
        plain.push(t, [v])
    assert plain.at(t_k + 0.4e-9)[0] == pytest.approx(2.0)
    with pytest.raises(ValueError, match="side"):
        d.at(3.05 * T, "middle")
    with pytest.raises(ValueError, match="jump_s"):
        DelayLine(T, 1, jump_s=-1.0)


def test_delay_line_memory_is_bounded():
    dl = DelayLine(T, 1, snap_s=1e-9 * T)
    for k in range(5000):
        dl.push(k * DT, [k])
    assert len(dl) <= N_PER_STROKE + 2
    assert dl.delayed(4999 * DT)[0] == 4999 - N_PER_STROKE


def test_integrated_attitude_of_constant_rate_is_linear_in_time():
    w = np.array([0.3, -5.0, 1.2])
    for mode in ("per_axis", "quaternion"):
        s = HaltereSensor(SensorConfig(attitude_integration=mode), T)
        t = _times(200)
        theta = np.array([s.update(tk, w).theta_B_rad for tk in t])
        # the attitude at t - T of a rate constant from t0 = 0: w (t - T)+, linear once the delay
        # has passed, zero before (nothing is integrated before the start)
        np.testing.assert_allclose(theta, np.outer(np.maximum(t - T, 0.0), w), rtol=1e-12, atol=1e-14)
        assert np.all(theta[:N_PER_STROKE + 1] == 0.0)
        # the quaternion integral of a constant body rate is exp(w t / 2) exactly
        q = s.q_WB
        np.testing.assert_allclose(q, quat_exp(w * (t[-1] - T)), atol=1e-12)


def test_attitude_is_integral_of_delayed_rate_and_per_axis_matches_quaternion_for_small_angles():
    """Integral of a ramp (trapezoid is exact), and the two integrations agree to second order."""
    s = HaltereSensor(_gyro(attitude_integration="per_axis"), T)
    s_q = HaltereSensor(SensorConfig(attitude_integration="quaternion"), T)
    t = _times(400)
    a = np.array([20.0, -10.0, 5.0])       # rad/s^2
    for tk in t:
        r = s.update(tk, a * tk)
        rq = s_q.update(tk, a * tk)
    td = t[-1] - T                          # the integral lags by the delay
    np.testing.assert_allclose(r.theta_B_rad, 0.5 * a * td ** 2, rtol=0, atol=1e-12)
    ang = np.linalg.norm(r.theta_B_rad)
    assert 0.01 < ang < 0.3
    assert np.max(np.abs(rq.attitude_B_rad - r.theta_B_rad)) < ang ** 2


def _tumble(n_strokes=6, fine=200):
    """A rate w(t) with a flapping-like harmonic on top of a slow 3-axis tumble and its attitude
    integrated finely (RK4 on q' = q (x) (0, w) / 2 with 200 steps per sample): the truth."""
    def w(t):
        f = 1.0 / T
        return np.array([3.0 + 40.0 * math.sin(2 * math.pi * 10 * f * t), -2.0 * t / T + 60.0 * math.cos(2 * math.pi * 2 * f * t),
                         1.5 + 25.0 * math.sin(2 * math.pi * 4 * f * t + 0.3)])

    def qdot(q, t):
        return 0.5 * quat_mul(q, np.concatenate([[0.0], w(t)]))

    t = _times(n_strokes * N_PER_STROKE)
    q = np.array([1.0, 0.0, 0.0, 0.0])
    qs = [q]
    h = DT / fine
    for k in range(1, len(t)):
        tk = t[k - 1]
        for j in range(fine):
            tj = tk + j * h
            k1 = qdot(q, tj)
            k2 = qdot(q + 0.5 * h * k1, tj + 0.5 * h)
            k3 = qdot(q + 0.5 * h * k2, tj + 0.5 * h)
            k4 = qdot(q + h * k3, tj + h)
            q = q + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            q = q / np.linalg.norm(q)
        qs.append(q)
    return t, np.array([w(tk) for tk in t]), np.array(qs)


def test_increment_integration_follows_the_true_attitude_and_integrates_only_the_rate_error():
    """``increment`` (default): the estimate is the delayed true attitude exactly when the rate is
    noise-free (the flapping harmonic the samples alias does not drift it, where the trapezoid of the
    sampled rate does), and a constant bias tilts it by exactly the integral of the bias."""
    t, w, q = _tumble()
    n = N_PER_STROKE
    inc = HaltereSensor(SensorConfig(), T, q_WB0=q[0])
    trap = HaltereSensor(_gyro(), T, q_WB0=q[0])
    for tk, wk, qk in zip(t, w, q):
        r = inc.update(tk, wk, q_WB=qk)
        rt = trap.update(tk, wk)
    err_inc = quat_log(quat_mul(quat_conj(q[-1 - n]), r.q_WB))
    err_trap = quat_log(quat_mul(quat_conj(q[-1 - n]), rt.q_WB))
    assert np.linalg.norm(err_inc) < 1e-12
    assert np.linalg.norm(err_trap) > 1e-3                 # aliasing of the 10th harmonic at 20 samples/stroke
    np.testing.assert_allclose(r.attitude_B_rad, quat_log(quat_mul(quat_conj(q[0]), q[-1 - n])), atol=1e-12)
    # bias on a body at rest: exp(b (t - d)) exactly, as the rate integral
    b = np.array([0.2, -0.1, 0.05])
    s = HaltereSensor(SensorConfig(rate_bias_rad_s=tuple(b)), T)
    for tk in t:
        r = s.update(tk, np.zeros(3), q_WB=[1.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(r.q_WB, quat_exp(b * (t[-1] - T)), atol=1e-12)
    with pytest.raises(ValueError, match="needs the true attitude"):
        HaltereSensor(SensorConfig(), T).update(0.0, np.zeros(3))
    with pytest.raises(ValueError, match="quaternion"):
        HaltereSensor(SensorConfig(), T).update(0.0, np.zeros(3), q_WB=[0.0, 0.0, float("nan"), 0.0])


def test_heading_and_reference_attitude():
    """Starting from the hover attitude (nose up 45 deg), a yaw rotation about world z appears as
    (sin chi, 0, cos chi) psi' in body rates (eq. 5.16 in our axes) and the heading follows it."""
    chi = math.radians(45.0)
    q0 = frames.R_to_quat(frames.R_WB_pitch(chi))
    psi_dot = 2.0
    w_B = psi_dot * np.array([math.sin(chi), 0.0, math.cos(chi)])
    for mode in ("per_axis", "quaternion"):
        s = HaltereSensor(SensorConfig(rate_delay_strokes=0.0, attitude_integration=mode), T, q_WB0=q0)
        t = _times(50)
        for tk in t:
            r = s.update(tk, w_B)
        assert r.heading_W_rad == pytest.approx(psi_dot * t[-1], rel=1e-9)
        # quaternion estimate equals the true attitude exp(psi e_z) R0
        q_true = quat_mul(frames.euler_rpy_to_quat(0.0, 0.0, psi_dot * t[-1]), q0)
        np.testing.assert_allclose(np.abs(np.dot(r.q_WB, q_true)), 1.0, atol=1e-12)


def test_noise_statistics_and_seed_reproducibility():
    sigma = (0.5, 1.0, 2.0)
    cfg = _gyro(rate_noise_sigma_rad_s=sigma, rate_delay_strokes=0.0)
    n = 8000
    t = _times(n)

    def run(seed):
        s = HaltereSensor(cfg, T, seed=seed)
        return np.array([s.update(tk, np.zeros(3)).w_WB_B_rad_s for tk in t])

    a, b, c = run(7), run(7), run(8)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    # sample std within 4 standard errors (std error of sigma_hat ~ sigma / sqrt(2n))
    for i, sg in enumerate(sigma):
        assert abs(a[:, i].std() - sg) < 4 * sg / math.sqrt(2 * n)
        assert abs(a[:, i].mean()) < 4 * sg / math.sqrt(n)
    # white: lag-1 autocorrelation ~ 0, axes uncorrelated
    for i in range(3):
        r1 = np.corrcoef(a[:-1, i], a[1:, i])[0, 1]
        assert abs(r1) < 4 / math.sqrt(n)
    assert abs(np.corrcoef(a[:, 0], a[:, 1])[0, 1]) < 4 / math.sqrt(n)


def test_bias_constant_and_random_walk():
    b0 = (0.1, -0.2, 0.3)
    s = HaltereSensor(_gyro(rate_bias_rad_s=b0), T)
    t = _times(100)
    for tk in t:
        r = s.update(tk, np.zeros(3))
    np.testing.assert_allclose(r.w_WB_B_rad_s, b0)
    np.testing.assert_allclose(r.theta_B_rad, np.array(b0) * (t[-1] - T), rtol=1e-12)   # drift
    # random walk: variance of the bias after time t is q^2 t (many seeds)
    q = 0.5
    cfg = _gyro(rate_bias_walk_rad_s_per_sqrt_s=(q, q, q))
    finals = []
    for seed in range(200):
        s = HaltereSensor(cfg, T, seed=seed)
        for tk in t[:50]:
            r = s.update(tk, np.zeros(3))
        finals.append(r.bias_rad_s)
    finals = np.array(finals)
    var = finals.var(axis=0).mean()
    n_eff = finals.size
    assert abs(var / (q * q * t[49]) - 1.0) < 4 * math.sqrt(2.0 / n_eff)


def test_noise_streams_are_independent():
    """Adding position noise does not change the rate noise of the same seed."""
    t = _times(50)
    base = _gyro(rate_noise_sigma_rad_s=(1.0, 1.0, 1.0))
    more = _gyro(rate_noise_sigma_rad_s=(1.0, 1.0, 1.0), position_noise_sigma_m=(0.01, 0.01, 0.01))
    s1, s2 = HaltereSensor(base, T, seed=3), HaltereSensor(more, T, seed=3)
    for tk in t:
        r1 = s1.update(tk, np.zeros(3), np.zeros(3), np.zeros(3))
        r2 = s2.update(tk, np.zeros(3), np.zeros(3), np.zeros(3))
        np.testing.assert_array_equal(r1.w_WB_B_rad_s, r2.w_WB_B_rad_s)
    assert not np.array_equal(r1.p_WB_W_m, r2.p_WB_W_m)


def test_vision_channel_delay_default_one_stroke_and_configurable():
    t = _times(120)
    p = np.stack([t, 2 * t, -t], -1)
    v = np.stack([0 * t + 1, 0 * t + 2, 0 * t - 1], -1)
    for cfg, n in ((_gyro(), N_PER_STROKE), (_gyro(position_delay_strokes=2.0), 2 * N_PER_STROKE)):
        s = HaltereSensor(cfg, T)
        out = [s.update(tk, np.zeros(3), pk, vk) for tk, pk, vk in zip(t, p, v)]
        P = np.array([r.p_WB_W_m for r in out])
        np.testing.assert_array_equal(P[n:], p[:-n])
        assert out[-1].position_delay_s == pytest.approx(n * DT)


@pytest.mark.parametrize("kwargs, word", [
    ({"rate_delay_strokes": -1.0}, "rate_delay_strokes"),
    ({"rate_delay_s": float("nan")}, "rate_delay_s"),
    ({"rate_delay_strokes": 1.0, "rate_delay_s": 0.01}, "at most one"),
    ({"rate_noise_sigma_rad_s": (0.0, -1.0, 0.0)}, "rate_noise_sigma_rad_s"),
    ({"rate_bias_rad_s": (0.0, float("inf"), 0.0)}, "rate_bias_rad_s"),
    ({"position_delay_s": -0.001}, "position_delay_s"),
])
def test_bad_config_rejected_in_python(kwargs, word):
    with pytest.raises(ValueError, match=word):
        SensorConfig(**kwargs)


@pytest.mark.parametrize("text, key", [
    ("sensor:\n  rate_delay_strokes: -1\n", "sensor.rate_delay_strokes"),
    ("sensor:\n  rate_delay_s: .nan\n", "sensor.rate_delay_s"),
    ("sensor:\n  rate_delay_strokez: 1\n", "sensor.rate_delay_strokez"),
    ("sensor:\n  rate_noise_sigma_rad_s: [0, 0]\n", "sensor.rate_noise_sigma_rad_s"),
    ("sensor:\n  attitude_integration: euler\n", "sensor.attitude_integration"),
    ("sensor:\n  rate_delay_strokes: 1\n  rate_delay_s: 0.007\n", "sensor"),
])
def test_bad_yaml_names_file_and_key(tmp_path, text, key):
    f = tmp_path / "sensor.yaml"
    f.write_text(text)
    with pytest.raises(ConfigError) as e:
        load_sensor_config(f, "sensor")
    assert e.value.key == key
    assert str(f) in str(e.value)


def test_yaml_roundtrip(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text("rate_delay_s: 7.0e-3\nrate_noise_sigma_rad_s: [0.1, 0.1, 0.2]\n"
                 "attitude_integration: quaternion\n")
    cfg = load_sensor_config(f)
    assert cfg.rate_delay(T) == 7.0e-3 and cfg.position_delay(T) == pytest.approx(T)
    assert cfg.attitude_integration == "quaternion"
    assert SensorConfig().attitude_integration == "increment"


def test_bad_samples_rejected():
    s = HaltereSensor(_gyro(), T)
    s.update(0.0, np.zeros(3))
    with pytest.raises(ValueError, match="increase"):
        s.update(0.0, np.zeros(3))
    with pytest.raises(ValueError, match="finite"):
        s.update(DT, [0.0, float("nan"), 0.0])
    with pytest.raises(ValueError):
        HaltereSensor(_gyro(), -1.0)
    with pytest.raises(ValueError, match="unit quaternion"):
        HaltereSensor(_gyro(), T, q_WB0=[2.0, 0, 0, 0])


def test_quaternion_helpers_roundtrip():
    rng = np.random.default_rng(0)
    for _ in range(20):
        v = rng.normal(size=3)
        v *= min(1.0, 3.0 / np.linalg.norm(v))
        np.testing.assert_allclose(quat_log(quat_exp(v)), v, atol=1e-12)
        # quat_exp agrees with frames.quat_to_R (Rodrigues)
        R = frames.quat_to_R(quat_exp(v))
        a = np.linalg.norm(v)
        K = frames.skew(v / a)
        np.testing.assert_allclose(R, np.eye(3) + math.sin(a) * K + (1 - math.cos(a)) * K @ K, atol=1e-12)
