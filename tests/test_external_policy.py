"""Any policy on the fixed suite through the Gymnasium env: the suite's own episodes (the
``episode_key`` reset option) and numbers, for plain callables and SB3-style ``predict``
models, and one-line errors for bad policies and actions."""

from __future__ import annotations

import dataclasses
import json
import pickle

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from rich.console import Console

from morlnav import api
from morlnav.agents import make_agent, settings_for
from morlnav.envs.nav_env import DISCRETE_ACTIONS, NavEnv
from morlnav.evaluate import evaluate_policy, run_policy_suite, suite
from morlnav.runs.config import ConfigError
from morlnav.sim import core
from morlnav.sim.outcomes import SUCCESS, TIMEOUT
from morlnav.sim.params import make_params

EPISODES = 6
INT_FIELDS = ("outcome", "steps")
# The batched suite (one vmap-ed program) and the step-by-step env are compiled apart, and
# XLA's vectorised and scalar code round differently: the episodes are the same (outcomes and
# step counts exact) but the trajectories drift by float32 rounding over up to 500 steps. On an
# AMD EPYC (2026-12-17) the largest drifts were 9e-4 m of clearance, 1.4e-3 rad/s of
# smoothness and 9e-4 of a return's relative size; where the test was written, under 1e-4.
FLOAT_TOL = {"rtol": 2e-3, "atol": 5e-3}


def small_policy(algo: str, seed: int):
    """A randomly initialised small agent and its policy parameters (no seed axis)."""
    agent = make_agent(algo, dataclasses.replace(settings_for(algo), hidden=(16, 16)))
    return agent, agent.policy_params(agent.init(jax.random.PRNGKey(seed)))


def with_seed_axis(policy_params):
    return jax.tree.map(lambda x: x[None], policy_params)


def continuous_callable(agent, policy_params):
    act = jax.jit(agent.greedy)
    return lambda obs: np.asarray(act(policy_params, obs))


def index_callable(agent, policy_params):
    """A DQN policy as the discrete env wants it: the index of its greedy action."""
    act = jax.jit(agent.greedy)
    return lambda obs: int(np.flatnonzero((DISCRETE_ACTIONS == np.asarray(act(policy_params, obs))).all(axis=1))[0])


def assert_same_episodes(got: dict, ref: dict) -> None:
    assert set(got) == set(suite.EPISODE_FIELDS) == set(ref)
    for k in suite.EPISODE_FIELDS:
        assert got[k].shape == ref[k].shape == (1, EPISODES), k
        if k in INT_FIELDS:
            np.testing.assert_array_equal(got[k], ref[k], err_msg=k)
        else:  # compiled apart: float32 rounding (FLOAT_TOL)
            np.testing.assert_allclose(got[k], ref[k], **FLOAT_TOL, err_msg=k)


class Model:
    """An SB3-like model: ``predict(obs, deterministic=...) -> (action, state)`` and an
    ``action_space``; it records the ``deterministic`` flags it was given."""

    def __init__(self, fn, action_space):
        self.fn, self.action_space, self.flags = fn, action_space, set()

    def predict(self, obs, state=None, episode_start=None, deterministic=False):
        self.flags.add(deterministic)
        return np.asarray(self.fn(obs)), state


@pytest.fixture(scope="module")
def td3_b():
    """A random TD3 actor on stage B (movers): the suite's episodes and the env's."""
    agent, pp = small_policy("td3", 3)
    params = make_params("B")
    ref = suite.run_suite(params, agent.greedy, with_seed_axis(pp), episodes=EPISODES)
    return agent, pp, params, ref


def test_a_callable_scores_on_stage_b_what_the_suite_scores(td3_b):
    agent, pp, _, ref = td3_b
    got = run_policy_suite(continuous_callable(agent, pp), "B", EPISODES)
    assert_same_episodes(got, ref)
    # Not a degenerate check: the episodes differ, and some of them end early.
    assert len(set(ref["straight_line_distance"][0].tolist())) == EPISODES
    assert len(set(ref["steps"][0].tolist())) > 1 and (ref["outcome"] != TIMEOUT).any()


def test_a_predict_model_gets_the_same_numbers_and_the_same_summary(td3_b, tmp_path):
    agent, pp, params, ref = td3_b
    model = Model(continuous_callable(agent, pp), gym.spaces.Box(-1.0, 1.0, (2,), np.float32))
    out = tmp_path / "ext.json"
    summary = evaluate_policy(model, "B", EPISODES, json_out=out)
    assert model.flags == {True}  # deterministic=True, always
    expected = suite.summarize(ref, suite.suite_meta(params, EPISODES))
    assert summary["suite"] == expected["suite"]
    assert summary["metrics"] == expected["metrics"]
    for key in suite.METRIC_KEYS:
        a, b = summary["across_seeds"][key], expected["across_seeds"][key]
        assert a["n"] == b["n"] and a["ci95"] is None and b["ci95"] is None, key
        assert (a["mean"] is None) == (b["mean"] is None), key
        if a["mean"] is not None:
            assert a["mean"] == pytest.approx(b["mean"], rel=FLOAT_TOL["rtol"], abs=FLOAT_TOL["atol"]), key
    assert summary["policy"] == {"kind": "predict", "type": f"{Model.__module__}.Model", "env_id": "morlnav/StageB-v0",
                                 "discrete": False, "engine": "jax"}
    assert json.loads(out.read_text()) == json.loads(json.dumps(summary))  # NaN-free, as written
    text = Console(width=200, record=True)
    text.print(suite.format_table(summary))
    assert "Evaluation: stage B, 6 episodes x 1 seed(s)" in text.export_text()
    assert api.evaluate_policy is evaluate_policy


def test_a_static_stage_with_its_own_env_settings():
    agent, pp = small_policy("td3", 5)
    params = make_params("static", timeout=20.0, lidar_noise=0.03)
    ref = suite.run_suite(params, agent.greedy, with_seed_axis(pp), episodes=EPISODES, suite_seed=11)
    got = run_policy_suite(continuous_callable(agent, pp), "static", EPISODES, suite_seed=11,
                           env_kwargs={"timeout": 20.0, "lidar_noise": 0.03})
    assert_same_episodes(got, ref)
    assert ref["steps"].max() <= 200  # the 20 s timeout was the suite's


def test_a_discrete_policy_plays_the_discrete_env():
    agent, q = small_policy("dqn", 1)
    params = make_params("B")
    ref = suite.run_suite(params, agent.greedy, with_seed_axis(q), episodes=EPISODES)
    fn = index_callable(agent, q)
    got = run_policy_suite(fn, "B", EPISODES, discrete=True)
    assert_same_episodes(got, ref)
    # An SB3 DQN's predict returns a 0-d int64 array; its Discrete action_space says "discrete".
    model = Model(lambda obs: np.int64(fn(obs)), gym.spaces.Discrete(5))
    summary = evaluate_policy(model, "B", EPISODES)
    assert summary["policy"]["env_id"] == "morlnav/StageB-Discrete-v0" and summary["policy"]["discrete"]
    assert summary["across_seeds"]["success_rate"]["mean"] == pytest.approx(float((ref["outcome"] == SUCCESS).mean()))


# ----------------------------------------------------------------------------- the env's episode_key option


def test_the_episode_key_option_replays_the_suite_episode_in_the_env():
    params = make_params("B")
    key = suite.suite_keys(params, 3)[2]
    k_reset, k_noise = jax.random.split(key)
    obs_ref, state = jax.jit(core.reset)(k_reset, params)
    env = NavEnv("B")
    obs, info = env.reset(options={"episode_key": np.asarray(key)})
    np.testing.assert_allclose(obs, np.asarray(obs_ref), atol=1e-6)
    np.testing.assert_allclose(env.state_dict()["goal"], np.asarray(state.goal), atol=1e-6)
    np.testing.assert_allclose(env.state_dict()["mover_phase"], np.asarray(state.mover_phase), atol=1e-5)
    action = jnp.array([0.5, 0.2], jnp.float32)
    step = jax.jit(core.step)
    for t in range(3):
        obs_ref, state, *_ = step(jax.random.fold_in(k_noise, t), state, action, params)
        obs, *_ = env.step(np.asarray(action))
        np.testing.assert_allclose(obs, np.asarray(obs_ref), atol=1e-5)
    # A typed key gives the same episode; a pickled env goes on with the same noise.
    env2 = NavEnv("B")
    env2.reset(options={"episode_key": jax.random.wrap_key_data(key)})
    for _ in range(3):
        env2.step(np.asarray(action))
    clone = pickle.loads(pickle.dumps(env))
    step4 = env.step(np.asarray(action))[0]
    ref4, *_ = step(jax.random.fold_in(k_noise, 3), state, action, params)
    other, *_ = step(jax.random.fold_in(k_noise, 7), state, action, params)  # another step's noise
    np.testing.assert_allclose(step4, np.asarray(ref4), atol=1e-5)
    assert np.abs(step4 - np.asarray(other))[:40].max() > 1e-3
    np.testing.assert_array_equal(env2.step(np.asarray(action))[0], step4)
    np.testing.assert_array_equal(clone.step(np.asarray(action))[0], step4)


def test_an_episode_key_episode_leaves_the_seeded_chain_alone():
    plain, mixed = NavEnv("B"), NavEnv("B")
    plain.reset(seed=5)
    mixed.reset(seed=5)
    mixed.reset(options={"episode_key": np.array([1, 2], np.uint32)})
    mixed.step(np.zeros(2, np.float32))
    np.testing.assert_array_equal(mixed.reset()[0], plain.reset()[0])  # the chain goes on where it was
    a = np.array([0.3, -0.2], np.float32)
    np.testing.assert_array_equal(mixed.step(a)[0], plain.step(a)[0])  # and steps with the chain again


def test_a_bad_episode_key_or_a_mixed_one_is_refused():
    env = NavEnv("static")
    for bad in ([1, 2, 3], [-1, 2], [1.5, 2.0], "key", 2**33):
        with pytest.raises(ValueError, match="episode_key") as exc:
            env.reset(options={"episode_key": bad})
        assert "\n" not in str(exc.value)
    with pytest.raises(ValueError, match="cannot be combined with 'start'"):
        env.reset(options={"episode_key": np.array([1, 2], np.uint32), "start": (0.5, 0.5)})


# ----------------------------------------------------------------------------- bad input


def still(obs):
    return np.array([-1.0, 0.0], np.float32)


def bad_at(call: int, value, good=still):
    """A policy that returns ``value`` on its ``call``-th call (0-based), ``good`` before."""
    calls = []

    def policy(obs):
        calls.append(None)
        return value if len(calls) - 1 == call else good(obs)

    return policy


def one_line(exc) -> str:
    text = str(exc.value)
    assert "\n" not in text
    return text


def test_a_policy_that_is_neither_callable_nor_a_model_is_refused():
    for bad in (42, "ppo.zip", object()):
        with pytest.raises(TypeError, match="callable obs -> action or an object with") as exc:
            run_policy_suite(bad, "static", 1)
        assert type(bad).__name__ in one_line(exc)


def test_bad_actions_name_the_episode_and_step():
    with pytest.raises(ValueError, match=r"episode 0, step 4: the continuous env takes 2 numbers.*shape \(3,\)") as e:
        run_policy_suite(bad_at(4, np.zeros(3)), "static", 1)
    one_line(e)
    for value in (np.array([np.nan, 0.0]), np.array([0.0, np.inf]), [1e39, 0.0]):
        with pytest.raises(ValueError, match="episode 0, step 2 is not finite") as e:
            run_policy_suite(bad_at(2, value), "static", 1)
        one_line(e)
    with pytest.raises(ValueError, match="episode 0, step 0: the continuous env") as e:
        run_policy_suite(lambda obs: "forward", "static", 1)
    with pytest.raises(ValueError, match=r"episode 0, step 3: the discrete env takes an integer index in \[0, 5\)"):
        run_policy_suite(bad_at(3, 7, good=lambda obs: 2), "static", 1, discrete=True)
    with pytest.raises(ValueError, match="episode 0, step 0: the discrete env"):
        run_policy_suite(lambda obs: 2.0, "static", 1, discrete=True)
    with pytest.raises(ValueError, match="episode 0, step 0: the discrete env"):
        run_policy_suite(still, "static", 1, discrete=True)  # a continuous policy in the discrete env
    # A model whose predict returns the bare action instead of (action, state).
    bare = Model(still, None)
    bare.predict = lambda obs, deterministic=False: still(obs)
    with pytest.raises(TypeError, match=r"must return \(action, state\).*episode 0, step 0") as e:
        run_policy_suite(bare, "static", 1)
    one_line(e)


def test_bad_stage_episodes_and_settings_are_refused():
    with pytest.raises(ConfigError, match="unknown stage 'nowhere'"):
        run_policy_suite(still, "nowhere", 1)
    for episodes in (0, -3, 2.5, True):
        with pytest.raises(ValueError, match="episodes must be an integer >= 1"):
            evaluate_policy(still, "static", episodes)
    with pytest.raises(ValueError, match="suite_seed"):
        run_policy_suite(still, "static", 1, suite_seed=-1)
    with pytest.raises(ValueError, match="unknown env setting 'render_mode'; allowed: reward"):
        run_policy_suite(still, "static", 1, env_kwargs={"render_mode": "human"})
    with pytest.raises(ValueError, match=r"discrete=False but the policy's action_space is Discrete\(5\)"):
        run_policy_suite(Model(still, gym.spaces.Discrete(5)), "static", 1, discrete=False)
    with pytest.raises(ValueError, match="does not fit the env"):
        run_policy_suite(Model(still, gym.spaces.Box(-1, 1, (3,))), "static", 1)
    with pytest.raises(TypeError, match="discrete must be True, False or None"):
        run_policy_suite(still, "static", 1, discrete="yes")
