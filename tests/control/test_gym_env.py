"""The Gymnasium environment: API contract (gymnasium's checker), reproducible resets, bounds, and the
thesis PD flown through it giving run_closed_loop exactly."""
from __future__ import annotations

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

from flap_ros.control.gym_env import DIVERGENCE_REWARD, ENV_ID, HoverEnv, ThesisPDPolicy  # noqa: E402
from flap_ros.core.closed_loop import run_closed_loop  # noqa: E402
from flap_ros.core.scenario import load_scenario  # noqa: E402

SCENARIO = """
name: env_mix
description: early kicks and a gust, a noisy sensor
source: tests (issue 18)
strokes: 12
seed: 2
events:
  - {kind: angular_velocity_kick, at_stroke: 2.37, delta_w_B_rad_s: [5.0, -2.0, 1.0]}
  - {kind: gust_1cos, at_stroke: 4, duration_strokes: 4, amplitude_m_s: 0.5, direction_W: [-1.0, 0.0, 0.0]}
sensor:
  rate_noise_sigma_rad_s: [0.1, 0.2, 0.3]
  position_noise_sigma_m: [1.0e-4, 0.0, 2.0e-4]
"""


@pytest.fixture(scope="module")
def mix(tmp_path_factory):
    p = tmp_path_factory.mktemp("sc") / "env_mix.yaml"
    p.write_text(SCENARIO)
    return load_scenario(p)


def test_registered_and_passes_the_gymnasium_checker():
    env = gymnasium.make(ENV_ID, strokes=8)
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=3)
    assert env.observation_space.contains(obs) and obs.shape == (18,)
    env.close()


def test_the_thesis_pd_through_the_env_is_run_closed_loop_exactly(mix):
    env = HoverEnv(mix)
    obs, info = env.reset()
    pd = ThesisPDPolicy(env)
    total, xs, actions = 0.0, [], []
    done = False
    while not done:
        a = pd(obs)
        actions.append(a)
        obs, r, term, trunc, info = env.step(a)
        total += r
        done = term or trunc
    ref = run_closed_loop(mix)
    assert not term and env.run.n == 12
    assert np.array_equal(np.array(env.run.x), ref.x) and np.array_equal(np.array(env.run.t_ns), ref.t_ns)
    assert np.array_equal(np.array(actions), ref.commands_unlimited)
    assert np.array_equal(obs[13:], ref.commands[-1])           # the last command is observed
    assert np.isfinite(total) and total < 0


def test_reset_with_a_seed_is_reproducible_and_seeds_differ():
    env = HoverEnv("hover", strokes=10, random_kick=True, kick_stroke=1.5)
    rng = np.random.default_rng(0)
    acts = [rng.uniform(env.action_space.low, env.action_space.high) * 0.1 for _ in range(10)]

    def episode(seed):
        o, _ = env.reset(seed=seed)
        out = [o]
        for a in acts:
            o, r, term, trunc, _ = env.step(a)
            out.append(np.append(o, r))
            if term or trunc:
                break
        return out

    a, b, c = episode(7), episode(7), episode(8)
    assert all(np.array_equal(x, y) for x, y in zip(a, b)) and len(a) == len(b)
    assert not all(np.array_equal(x, y) for x, y in zip(a, c))


def test_actions_are_limited_and_divergence_terminates():
    env = HoverEnv("hover", strokes=50, max_position_deviation_m=2e-4)
    env.reset(seed=0)
    assert np.all(env.action_space.low < 0) and np.all(env.action_space.high > 0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.full(5, np.nan))
    term = False
    for _ in range(50):
        _, r, term, trunc, info = env.step(env.action_space.high)       # full amplitude, climbing away
        assert abs(env.last_command[0]) <= env.action_space.high[0] + 1e-12
        if term:
            break
    assert term and r == DIVERGENCE_REWARD and "diverged" in info["divergence"]
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(5))


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_vector_env_flies_each_insect_as_its_own_env(mode):
    kw = dict(strokes=6, kick_stroke=1.0)
    venv = gymnasium.make_vec(ENV_ID, num_envs=2, vectorization_mode=mode,
                              vector_kwargs={"context": "spawn"} if mode == "async" else {}, **kw)
    obs, _ = venv.reset(seed=[4, 5])
    single = HoverEnv("hover", random_kick=True, **kw)
    refs = [single.reset(seed=s)[0] for s in (4, 5)]
    assert np.array_equal(obs[0], refs[0]) and np.array_equal(obs[1], refs[1])
    a = np.zeros((2, 5))
    for _ in range(3):
        obs, r, term, trunc, _ = venv.step(a)
    single.reset(seed=5)
    for _ in range(3):
        o5, r5, *_ = single.step(a[1])
    assert np.array_equal(obs[1], o5) and r[1] == r5 and not np.array_equal(obs[0], obs[1])
    venv.close()
