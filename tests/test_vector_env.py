"""The native vector env: make_vec, equivalence with single envs through episode ends
(NEXT_STEP autoreset), autoreset semantics, action validation and the MO face."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from morlnav import MONavVectorEnv, NavEnv, NavVectorEnv
from morlnav.envs.nav_env import DISCRETE_ACTIONS

N = 4
TIMEOUT = 3.0  # 30 steps: truncations happen within the test
KW = {"num_envs": N, "vectorization_mode": "vector_entry_point", "timeout": TIMEOUT}
SEED_1, STEPS_1 = 2, 250  # a one-env run with timeouts, a wall and a mover collision
FLOAT_INFO = ("goal_distance", "goal_angle", "initial_goal_distance", "min_obstacle_dist",
              "linear_velocity", "angular_velocity")


def _make(env_id, **kw):
    return gym.make_vec(env_id, **{**KW, **kw})


@pytest.fixture(scope="module")
def vec():
    return _make("morlnav/StageB-v0")


@pytest.fixture(scope="module")
def vec2():
    return _make("morlnav/StageB-v0")


@pytest.fixture(scope="module")
def vec_discrete():
    return _make("morlnav/StageB-Discrete-v0")


@pytest.fixture(scope="module")
def vec_mo():
    return _make("morlnav/MO-StageB-v0")


@pytest.fixture(scope="module")
def singles():
    return [NavEnv("B", timeout=TIMEOUT) for _ in range(N)]


def _forward_actions(rng):
    """Mostly full speed ahead: walls and movers get hit within 30 steps now and then."""
    return np.stack([np.ones(N), rng.uniform(-0.2, 0.2, N)], axis=1).astype(np.float32)


# ----------------------------------------------------------------------------- make_vec


@pytest.mark.parametrize("env_id,cls,discrete", [
    ("morlnav/StageB-v0", NavVectorEnv, False),
    ("morlnav/StageB-Discrete-v0", NavVectorEnv, True),
    ("morlnav/MO-StageB-v0", MONavVectorEnv, False),
])
def test_make_vec(env_id, cls, discrete, request):
    fixture = {"morlnav/StageB-v0": "vec", "morlnav/StageB-Discrete-v0": "vec_discrete",
               "morlnav/MO-StageB-v0": "vec_mo"}[env_id]
    env = request.getfixturevalue(fixture)
    assert type(env) is cls
    assert env.num_envs == N
    assert env.params.timeout_steps == 30 and env.params.stage_name == "B"
    assert env.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert env.observation_space.shape == (N, 44)
    assert env.single_observation_space.shape == (44,)
    if discrete:
        assert env.single_action_space == gym.spaces.Discrete(5)
        assert env.action_space == gym.spaces.MultiDiscrete([5] * N)
    else:
        assert env.single_action_space.shape == (2,)
        assert env.action_space.shape == (N, 2)
    obs, info = env.reset(seed=0)
    assert obs.shape == (N, 44) and obs.dtype == np.float32
    assert env.observation_space.contains(obs)
    env.action_space.seed(0)
    for _ in range(5):
        obs, rew, term, trunc, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs)
        assert rew.shape == ((N, 4) if cls is MONavVectorEnv else (N,))
        assert term.shape == trunc.shape == (N,) and term.dtype == trunc.dtype == np.bool_
        assert info["outcome"].shape == (N,)


def test_reset_seed_list_equals_int_seed(vec, vec2):
    a, _ = vec.reset(seed=50)
    b, _ = vec2.reset(seed=[50 + i for i in range(N)])
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a[0], a[1])
    with pytest.raises(ValueError, match="seeds"):
        vec.reset(seed=[1, 2])
    with pytest.raises(ValueError):
        vec.reset(seed=0, options={"start": (0, 0)})


# ----------------------------------------------------------------------------- equivalence


def _compare(i, vec_out, single_out, where):
    obs, rew, term, trunc, info = vec_out
    s_obs, s_rew, s_term, s_trunc, s_info = single_out
    np.testing.assert_allclose(obs[i], s_obs, atol=1e-5, rtol=1e-5, err_msg=where)
    assert rew[i] == pytest.approx(s_rew, abs=1e-5, rel=1e-5), where
    assert (bool(term[i]), bool(trunc[i])) == (s_term, s_trunc), where
    assert info["outcome"][i] == s_info["outcome"], where
    assert bool(info["is_success"][i]) == s_info["is_success"], where
    for k in FLOAT_INFO:
        assert info[k][i] == pytest.approx(s_info[k], abs=1e-5, rel=1e-5), (where, k)
    np.testing.assert_allclose(info["reward_components"][i], s_info["reward_components"], atol=1e-5, rtol=1e-5)


def _run_equivalence(vec, singles, seed, steps):
    n = vec.num_envs
    assert len(singles) == n
    assert vec.params.lidar_noise > 0
    obs, info = vec.reset(seed=seed)
    done = np.zeros(n, bool)
    for i, env in enumerate(singles):
        s_obs, s_info = env.reset(seed=seed + i)
        _compare(i, (obs, np.zeros(n), np.zeros(n, bool), np.zeros(n, bool), info),
                 (s_obs, 0.0, False, False, s_info), f"reset env {i}")
    rng = np.random.default_rng(seed)
    outcomes, autoresets = [], 0
    for t in range(steps):
        actions = np.stack([np.ones(n), rng.uniform(-0.2, 0.2, n)], axis=1).astype(np.float32)
        out = vec.step(actions)
        for i, env in enumerate(singles):
            if done[i]:
                s_obs, s_info = env.reset()  # no seed: the key chain continues
                single_out = (s_obs, 0.0, False, False, s_info)
                autoresets += 1
            else:
                single_out = env.step(actions[i])
            _compare(i, out, single_out, f"step {t} env {i}")
        done = out[2] | out[3]
        outcomes += list(out[4]["outcome"][done])
    return outcomes, autoresets


def test_vector_equals_single_envs_through_episode_ends(vec, singles):
    outcomes, autoresets = _run_equivalence(vec, singles, seed=2, steps=200)
    assert autoresets >= 10
    assert "TIMEOUT" in outcomes
    assert any(o.startswith("COLLISION") for o in outcomes), outcomes


def test_one_env_vector_equals_single_env_through_episode_ends(singles):
    vec1 = gym.make_vec("morlnav/StageB-v0", **{**KW, "num_envs": 1})
    outcomes, autoresets = _run_equivalence(vec1, singles[:1], seed=SEED_1, steps=STEPS_1)
    assert autoresets >= 5
    assert "TIMEOUT" in outcomes
    assert any(o.startswith("COLLISION") for o in outcomes), outcomes


def test_autoreset_step_ignores_the_action(vec, vec2):
    vec.reset(seed=7)
    vec2.reset(seed=7)
    rng = np.random.default_rng(1)
    for _ in range(100):
        a = _forward_actions(rng)
        out1, out2 = vec.step(a), vec2.step(a)
        done = out1[2] | out1[3]
        if done.any():
            break
    else:
        pytest.fail("no episode ended in 100 steps")
    np.testing.assert_array_equal(done, out2[2] | out2[3])
    a1 = _forward_actions(rng)
    a2 = a1.copy()
    a2[done] = [-1.0, 1.0]  # something else entirely for the envs being reset
    r1, r2 = vec.step(a1), vec2.step(a2)
    for k in range(4):
        np.testing.assert_array_equal(r1[k], r2[k])
    for key in r1[4]:
        np.testing.assert_array_equal(r1[4][key], r2[4][key])
    obs, rew, term, trunc, info = r1
    assert (rew[done] == 0).all()
    assert not term[done].any() and not trunc[done].any()
    assert (info["outcome"][done] == "NONE").all()
    np.testing.assert_array_equal(obs[done][:, -2:], np.tile([-1.0, 0.0], (int(done.sum()), 1)))  # at rest
    assert (info["linear_velocity"][done] == 0).all()
    # the others really stepped with their actions
    np.testing.assert_allclose(obs[~done][:, -2:], np.clip(a1[~done], -1, 1))
    # and the two envs stay identical afterwards
    a = _forward_actions(rng)
    np.testing.assert_array_equal(vec.step(a)[0], vec2.step(a)[0])


def test_discrete_vector_matches_continuous_vector(vec, vec_discrete):
    vec.reset(seed=31)
    vec_discrete.reset(seed=31)
    rng = np.random.default_rng(3)
    for _ in range(40):
        idx = rng.integers(0, 5, N)
        a, b = vec.step(DISCRETE_ACTIONS[idx]), vec_discrete.step(idx)
        for k in range(4):
            np.testing.assert_array_equal(a[k], b[k])


# ----------------------------------------------------------------------------- bad actions


@pytest.mark.parametrize("bad,match", [
    (np.full((N, 2), np.nan, np.float32), "NaN"),
    (np.array([[0, 0], [0, 0], [0, np.nan], [0, 0]], np.float32), "NaN"),
    (np.zeros(N, np.float32), "shape"),
    (np.zeros((N - 1, 2), np.float32), "shape"),
    (np.zeros((N, 3), np.float32), "shape"),
])
def test_bad_continuous_actions_raise(vec, bad, match):
    vec.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        vec.step(bad)


@pytest.mark.parametrize("bad", [
    np.array([0, 1, 2, 5]),
    np.array([-1, 0, 0, 0]),
    np.array([0, 1, 2, 1.5]),
    np.array([0, 1, 2]),
    np.zeros((N, 2), np.int64),
])
def test_bad_discrete_actions_raise(vec_discrete, bad):
    vec_discrete.reset(seed=0)
    with pytest.raises(ValueError, match=r"\[0, 5\)"):
        vec_discrete.step(bad)


def test_step_before_reset_raises():
    env = NavVectorEnv(2, "empty", timeout=TIMEOUT)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros((2, 2), np.float32))


# ----------------------------------------------------------------------------- multi-objective


def test_mo_vector_rewards(vec, vec_mo):
    assert vec_mo.reward_dim == 4
    assert vec_mo.reward_space.shape == (4,)
    vec.reset(seed=12)
    vec_mo.reset(seed=12)
    rng = np.random.default_rng(12)
    ends = 0
    autoreset = np.zeros(N, bool)
    for _ in range(80):
        a = _forward_actions(rng)
        o, r, term, trunc, info = vec_mo.step(a)
        so, sr, sterm, strunc, _ = vec.step(a)
        assert r.shape == (N, 4) and r.dtype == np.float32
        for i, row in enumerate(r):
            if autoreset[i]:  # NEXT_STEP autoreset: reward 0, still inside reward_space
                np.testing.assert_array_equal(row, np.zeros(4, np.float32))
            assert vec_mo.reward_space.contains(row), row
        autoreset = term | trunc
        np.testing.assert_array_equal(r, info["reward_components"])
        np.testing.assert_allclose(r.astype(np.float64).sum(axis=1), sr, rtol=1e-6, atol=1e-3)
        np.testing.assert_array_equal(o, so)
        np.testing.assert_array_equal(term, sterm)
        np.testing.assert_array_equal(trunc, strunc)
        ends += int((term | trunc).sum())
    assert ends >= 4
