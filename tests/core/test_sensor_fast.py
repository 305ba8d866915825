"""The compiled haltere sensor and the compiled closed loop against their Python references, bit for bit.

``FastHaltereSensor`` must give the readings of ``HaltereSensor`` exactly (same floats) for every
attitude integration, with noise, bias and bias walk, delays that are and are not multiples of the
sample period, jumps (pre/post-kick sample pairs 1 ns apart) and any chunking of the samples into calls;
``run_closed_loop`` (compiled sensor, a stroke of samples per call, held signals tabulated at once)
must give the trajectory of ``run_closed_loop(reference=True)`` (the per-sample Python path) exactly,
on scenarios with kicks, gusts, turbulence, wrench pulses and sensor noise.
"""
from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from flap_ros.core.closed_loop import LoopSensor, run_closed_loop
from flap_ros.core.lockstep import HeldSignal
from flap_ros.core.scenario import load_scenario
from flap_ros.core.sensor import HaltereSensor, SensorConfig
from flap_ros.core.sensor_fast import FastHaltereSensor

T = 1.0 / 139.0
NOISY = dict(rate_noise_sigma_rad_s=(0.1, 0.2, 0.3), rate_bias_rad_s=(0.01, -0.02, 0.0),
             rate_bias_walk_rad_s_per_sqrt_s=(0.1, 0.1, 0.0), position_noise_sigma_m=(1e-3, 0.0, 2e-3),
             velocity_noise_sigma_m_s=(0.0, 1e-2, 1e-2))


def _samples(rng, n):
    t, out = 0.0, []
    for k in range(n):
        t = t + (1e-9 if k % 37 == 5 else T / 10 * rng.uniform(0.5, 1.5))    # every 37th: a jump pair
        out.append((t, rng.standard_normal(3) * 5, rng.standard_normal(3), rng.standard_normal(3),
                    rng.standard_normal(4)))
    return out


@pytest.mark.parametrize("integration,noisy,delay", list(itertools.product(
    ["increment", "quaternion", "per_axis"], [False, True], [1.0, 0.37, 0.0, 2.0])))
def test_fast_sensor_reads_exactly_as_the_reference(integration, noisy, delay):
    cfg = SensorConfig(attitude_integration=integration, rate_delay_strokes=delay,
                       position_delay_strokes=0.5 * delay + 0.1, **(NOISY if noisy else {}))
    rng = np.random.default_rng(3)
    q0 = rng.standard_normal(4)
    q0 /= np.linalg.norm(q0)
    ref = HaltereSensor(cfg, T, 7, q_WB0=q0)
    fast = FastHaltereSensor(cfg, T, 7, q_WB0=q0)
    data = _samples(rng, 500)           # > the initial history capacity: compaction and growth are exercised
    k = 0
    while k < len(data):
        m = int(rng.integers(1, 13))    # calls of 1..12 samples
        chunk = data[k:k + m]
        rows = fast.update_world([c[0] for c in chunk], [c[1] for c in chunk], [c[2] for c in chunk],
                                 [c[3] for c in chunk], [c[4] for c in chunk])
        for (t, w, p, v, q), row in zip(chunk, rows):
            a, b = ref.update(t, w, p, v, q_WB=q), fast.reading(t, row)
            for f in a._fields:
                assert np.array_equal(np.asarray(getattr(a, f)), np.asarray(getattr(b, f))), (f, t)
        k += m
    assert np.array_equal(ref.q_WB, fast.q_WB) and np.array_equal(ref.theta_B, fast.theta_B)


def test_fast_sensor_refuses_what_the_reference_refuses():
    fast = FastHaltereSensor(SensorConfig(), T, 0)
    fast.update(0.0, [0, 0, 0], [0, 0, 0], [0, 0, 0], q_WB=[1, 0, 0, 0])
    with pytest.raises(ValueError, match="increase"):
        fast.update(0.0, [0, 0, 0], [0, 0, 0], [0, 0, 0], q_WB=[1, 0, 0, 0])
    with pytest.raises(ValueError, match="not finite"):
        fast.update(1e-3, [np.nan, 0, 0], [0, 0, 0], [0, 0, 0], q_WB=[1, 0, 0, 0])
    with pytest.raises(ValueError, match="quaternion"):
        fast.update(1e-3, [0, 0, 0], [0, 0, 0], [0, 0, 0], q_WB=[0, 0, 0, 0])
    with pytest.raises(ValueError, match="vision channel"):
        fast.update(1e-3, [0, 0, 0], q_WB=[1, 0, 0, 0])
    with pytest.raises(ValueError, match="vision sample is not finite"):
        fast.update(1e-3, [0, 0, 0], [0, np.inf, 0], [0, 0, 0], q_WB=[1, 0, 0, 0])
    with pytest.raises(ValueError, match="vision sample is not finite"):
        fast.update(1e-3, [0, 0, 0], [0, 0, 0], [0, 0, np.nan], q_WB=[1, 0, 0, 0])
    with pytest.raises(ValueError, match="sample time must be finite"):
        fast.update(np.nan, [0, 0, 0], [0, 0, 0], [0, 0, 0], q_WB=[1, 0, 0, 0])
    with pytest.raises(ValueError, match="quaternion"):
        fast.update(1e-3, [0, 0, 0], [0, 0, 0], [0, 0, 0], q_WB=[1, np.nan, 0, 0])
    with pytest.raises(ValueError, match="increase"):            # a sample of a call before another of the same call
        fast.update_world(np.array([1e-3, 1e-3]), np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)),
                          np.array([[1.0, 0, 0, 0]] * 2))
    # nothing of a refused call was taken: the next valid sample reads as if the refused ones never came
    ref = HaltereSensor(SensorConfig(), T, 0)
    ref.update(0.0, [0, 0, 0], [0, 0, 0], [0, 0, 0], q_WB=[1, 0, 0, 0])
    a = ref.update(2e-3, [1, 2, 3], [0, 0, 1], [0, 1, 0], q_WB=[1, 0, 0, 0])
    b = fast.update(2e-3, [1, 2, 3], [0, 0, 1], [0, 1, 0], q_WB=[1, 0, 0, 0])
    assert np.array_equal(a.w_WB_B_rad_s, b.w_WB_B_rad_s) and np.array_equal(a.q_WB, b.q_WB)


def test_loop_sensor_batches_read_as_single_samples():
    rng = np.random.default_rng(5)
    X = np.zeros((40, 25))
    X[:, 3:7] = rng.standard_normal((40, 4))
    X[:, 0:3], X[:, 7:13] = rng.standard_normal((40, 3)), rng.standard_normal((40, 6))
    st = np.cumsum(rng.integers(1, 700_000, 40)).astype(np.int64)
    st[[9, 19, 29]] = [round(k * T * 1e9) for k in (1, 2, 3)]      # stroke boundaries
    st = np.maximum.accumulate(st)
    st = np.unique(st)
    X = X[: st.size]
    cfg = SensorConfig(**NOISY)
    a, b, c = LoopSensor(cfg, T, 4, reference=True), LoopSensor(cfg, T, 4), LoopSensor(cfg, T, 4)
    wa = [(k, a.on_state(int(t), x[0:3], x[3:7], x[7:10], x[10:13])) for k, (t, x) in enumerate(zip(st, X))]
    wa = [(k, w) for k, w in wa if w is not None]
    wb = b.on_states(st[:17], X[:17]) + [(k + 17, w) for k, w in b.on_states(st[17:], X[17:])]
    wc = [(k, c.on_state(int(t), x[0:3], x[3:7], x[7:10], x[10:13])) for k, (t, x) in enumerate(zip(st, X))]
    wc = [(k, w) for k, w in wc if w is not None]
    assert len(wa) >= 1 and [k for k, _ in wa] == [k for k, _ in wb] == [k for k, _ in wc]
    for (_, x), (_, y), (_, z) in zip(wa, wb, wc):
        for f in x._fields:
            assert np.array_equal(np.asarray(getattr(x, f)), np.asarray(getattr(y, f)))
            assert np.array_equal(np.asarray(getattr(x, f)), np.asarray(getattr(z, f)))


def test_held_signal_table_equals_its_calls():
    h = HeldSignal(3)
    rng = np.random.default_rng(1)
    for t in rng.uniform(0, 1, 30).tolist() + [0.5, 0.5]:
        h.add(t, rng.standard_normal(3))
    ts = np.concatenate([rng.uniform(-0.1, 1.1, 200), np.array(h._t)])
    assert np.array_equal(h.table(ts), np.array([h(t) for t in ts]))
    assert h.table(ts.reshape(-1, 2)).shape == (ts.size // 2, 2, 3)
    assert np.array_equal(HeldSignal(6).table(ts), np.zeros((ts.size, 6)))


EARLY = """
name: early_mix
description: every kind of perturbation within a few strokes, and a noisy, biased sensor
source: tests (issue 18)
strokes: 16
seed: 3
events:
  - {kind: angular_velocity_kick, at_stroke: 2.37, delta_w_B_rad_s: [5.0, -2.0, 1.0]}
  - {kind: velocity_kick, at_stroke: 4, delta_v_m_s: [0.0, 0.3, 0.1], frame: world}
  - {kind: velocity_kick, at_stroke: 7.5, delta_v_m_s: [0.1, 0.0, 0.0], frame: body}
  - {kind: gust_1cos, at_stroke: 5, duration_strokes: 4, amplitude_m_s: 0.5, direction_W: [-1.0, 0.0, 0.0]}
  - {kind: wrench_pulse, at_stroke: 9.2, duration_s: 0.005, torque_B_N_m: [2.2e-6, 0.0, 0.0]}
  - {kind: dryden, sigma_m_s: [0.1, 0.1, 0.1], length_m: [0.1, 0.1, 0.1], mean_wind_W_m_s: [0.2, 0.0, 0.0],
     dt_s: 1.0e-3, at_stroke: 10}
sensor:
  rate_noise_sigma_rad_s: [0.1, 0.2, 0.3]
  rate_bias_rad_s: [0.01, -0.02, 0.0]
  rate_bias_walk_rad_s_per_sqrt_s: [0.1, 0.1, 0.0]
  position_noise_sigma_m: [1.0e-4, 0.0, 2.0e-4]
  velocity_noise_sigma_m_s: [0.0, 1.0e-3, 1.0e-3]
"""


@pytest.fixture(scope="module")
def early_mix(tmp_path_factory):
    p = tmp_path_factory.mktemp("sc") / "early_mix.yaml"
    p.write_text(EARLY)
    return load_scenario(p)


@pytest.mark.parametrize("attitude_integration", ["increment", "quaternion", "per_axis"])
def test_compiled_closed_loop_is_the_reference_loop_bit_for_bit(early_mix, attitude_integration):
    sc = dataclasses.replace(early_mix, sensor=dataclasses.replace(early_mix.sensor,
                                                                   attitude_integration=attitude_integration))
    object.__setattr__(sc, "file", early_mix.file)
    a = run_closed_loop(sc, reference=True)
    b = run_closed_loop(sc)
    assert a.x.shape == b.x.shape and a.x.shape[0] > 160        # (kicks add pre/post samples)
    assert np.array_equal(a.t_ns, b.t_ns) and np.array_equal(a.x, b.x)
    assert np.array_equal(a.commands, b.commands) and np.array_equal(a.commands_unlimited, b.commands_unlimited)
    assert np.any(a.commands != 0) and np.ptp(a.x[:, 10]) > 1.0     # it was kicked and the controller acted


def test_shipped_scenarios_loop_as_the_reference_at_their_perturbation():
    for name in ("kick_wz", "gust_1cos"):
        a = run_closed_loop(name, strokes=154, reference=True)
        b = run_closed_loop(name, strokes=154)
        assert np.array_equal(a.x, b.x) and np.array_equal(a.commands, b.commands)
