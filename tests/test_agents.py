"""The learning agents against hand-worked tiny examples.

Every expected number below is written out as a literal, with the arithmetic that gives it
in a comment; no expectation is produced by calling the function under test a second time.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from morlnav.agents import AgentSettings, ddpg, dqn, make_agent, replay, td3
from morlnav.agents.base import regression_loss, scalar_rewards
from morlnav.agents.ddpg import DDPGSettings
from morlnav.agents.dqn import DQNSettings
from morlnav.agents.networks import critic_apply, critic_init, mlp_apply, mlp_init, soft_update
from morlnav.agents.noise import noisy_action, ou_step
from morlnav.agents.replay import Batch
from morlnav.agents.td3 import TD3Settings
from morlnav.sim.core import DISCRETE_ACTIONS, OBS_SIZE

TINY = AgentSettings(hidden=(8, 8), batch_size=4, buffer_size=16, warmup_steps=0)
SHARED = dataclasses.asdict(TINY)
# One config per algorithm shared by the tests below, so each jitted update/explore compiles once.
TD3_CFG = TD3Settings(**{**SHARED, "gamma": 0.5}, tau=0.25, policy_delay=2, critic_loss="mse")
DDPG_CFG = DDPGSettings(**{**SHARED, "gamma": 0.5}, tau=0.25, critic_loss="huber")
DQN_CFG = DQNSettings(**{**SHARED, "gamma": 0.5}, dqn_loss="mse", target_update_every=3, eps_decay=0.5, eps_end=0.0)
CFGS = {"dqn": DQN_CFG, "ddpg": DDPG_CFG, "td3": TD3_CFG}

ADD = jax.jit(replay.add)
N_KEYS = 32  # exploration draws per vmapped call (one shape, so one compile per agent)


@functools.cache
def compiled(name: str, cfg: AgentSettings):
    """The agent with jitted ``explore``, ``random_action`` and ``update``, built once per (algorithm, config).

    ``explore`` is vmapped over keys and steps, ``explore(state, obs, keys (N_KEYS,), steps (N_KEYS,))``, and
    ``random_action`` over keys. ``init`` stays eager: its small ops compile once each and every agent shares them.
    """
    agent = make_agent(name, cfg)
    agent = agent._replace(
        explore=jax.jit(jax.vmap(agent.explore, in_axes=(None, None, 0, 0))),
        random_action=jax.jit(jax.vmap(agent.random_action)),
        update=jax.jit(agent.update),
    )
    return agent, agent.update


def leaves(tree):
    return [np.asarray(x) for x in jax.tree.leaves(tree)]


def tree_equal(a, b) -> bool:
    la, lb = leaves(a), leaves(b)
    return len(la) == len(lb) and all(x.shape == y.shape and np.array_equal(x, y) for x, y in zip(la, lb, strict=True))


def tree_allclose(a, b, rtol=1e-6, atol=1e-7) -> bool:
    la, lb = leaves(a), leaves(b)
    return len(la) == len(lb) and all(np.allclose(x, y, rtol=rtol, atol=atol) for x, y in zip(la, lb, strict=True))


def soft_expected(old_target, new_online, tau):
    """The Polyak average computed here in NumPy, leaf by leaf."""
    return [(1.0 - tau) * t + tau * o for t, o in zip(leaves(old_target), leaves(new_online), strict=True)]


def hand_batch(act_dim: int, discrete: bool = False) -> Batch:
    """A batch of 4 distinct, deterministic transitions."""
    obs = np.linspace(-1.0, 1.0, 4 * OBS_SIZE, dtype=np.float32).reshape(4, OBS_SIZE)
    next_obs = np.roll(obs, 7, axis=1) * 0.9
    if discrete:
        action = np.array([[0.0], [2.0], [4.0], [1.0]], np.float32)
    else:
        action = np.array([[0.5, -0.5], [-0.9, 0.2], [0.0, 1.0], [0.7, 0.7]], np.float32)[:, :act_dim]
    reward = np.array(
        [[1.0, 0.0, 0.0, 0.0], [0.0, 0.5, 0.0, 0.0], [-1.0, 0.0, 0.0, 0.0], [0.5, 0.5, 0.5, 0.5]], np.float32
    )
    done = np.array([0.0, 0.0, 1.0, 0.0], np.float32)
    return Batch(jnp.asarray(obs), jnp.asarray(action), jnp.asarray(reward), jnp.asarray(next_obs), jnp.asarray(done))


# ----------------------------------------------------------------------------- base


def test_regression_loss_huber_and_mse_by_hand():
    pred = jnp.zeros(4)
    target = jnp.array([0.5, -1.0, 2.0, -3.0])  # errors |e| = 0.5, 1, 2, 3
    # huber (delta 1): 0.5*0.25=0.125, 0.5*1=0.5, 2-0.5=1.5, 3-0.5=2.5 -> sum 4.625 -> mean 1.15625
    assert float(regression_loss("huber", pred, target)) == pytest.approx(1.15625, rel=1e-6)
    # mse: 0.25 + 1 + 4 + 9 = 14.25 -> mean 3.5625
    assert float(regression_loss("mse", pred, target)) == pytest.approx(3.5625, rel=1e-6)


def test_scalar_rewards_sum_components_times_scale():
    cfg = AgentSettings(reward_scale=2.0)
    r = jnp.array([[1.0, 2.0, 3.0, 4.0], [-1.0, 0.5, 0.0, 0.25]])
    # 2*(1+2+3+4) = 20 ; 2*(-1+0.5+0+0.25) = -0.5
    np.testing.assert_allclose(np.asarray(scalar_rewards(cfg, r)), [20.0, -0.5], rtol=1e-6)
    # one transition (no batch axis): 1*(0.1+0.2+0.3+0.4) = 1.0
    assert float(scalar_rewards(AgentSettings(), jnp.array([0.1, 0.2, 0.3, 0.4]))) == pytest.approx(1.0, rel=1e-6)


# ----------------------------------------------------------------------------- noise


def test_ou_step_with_zero_sigma_decays_by_one_minus_theta():
    cfg = DDPGSettings(ou_theta=0.15, ou_sigma=0.0)
    step = jax.jit(lambda x, k: ou_step(cfg, x, k))
    x = jnp.array([1.0, -2.0])
    for k in jax.random.split(jax.random.key(0), 3):
        x = step(x, k)
    # 0.85^3 = 0.614125 ; -2 * 0.614125 = -1.22825
    np.testing.assert_allclose(np.asarray(x), [0.614125, -1.22825], rtol=1e-6)


def test_ou_noisy_action_adds_state_and_clips():
    cfg = DDPGSettings(exploration="ou", ou_theta=0.5, ou_sigma=0.0)
    a, state = noisy_action(cfg, jnp.array([0.2, 0.9]), jnp.array([0.4, 0.6]), jax.random.key(1))
    # new state = 0.5 * [0.4, 0.6] = [0.2, 0.3]; action = clip([0.2+0.2, 0.9+0.3]) = [0.4, 1.0]
    np.testing.assert_allclose(np.asarray(state), [0.2, 0.3], rtol=1e-6)
    np.testing.assert_allclose(np.asarray(a), [0.4, 1.0], rtol=1e-6)


def test_gaussian_noisy_action_is_clipped_and_keeps_the_noise_state():
    cfg = DDPGSettings(exploration="gaussian", noise_sigma=100.0)
    mean = jnp.array([0.3, -0.3])
    zeros = jnp.zeros(2)
    keys = jax.random.split(jax.random.key(2), 64)
    acts, states = jax.jit(jax.vmap(lambda k: noisy_action(cfg, mean, zeros, k)))(keys)
    acts = np.asarray(acts)
    assert acts.shape == (64, 2) and np.all(np.asarray(states) == 0.0)
    assert np.all(acts >= -1.0) and np.all(acts <= 1.0)
    assert np.mean(np.abs(acts) == 1.0) > 0.9  # sigma 100: the clip binds nearly always
    cfg0 = dataclasses.replace(cfg, noise_sigma=0.0)
    a, _ = noisy_action(cfg0, jnp.array([1.5, -0.4]), zeros, jax.random.key(3))
    np.testing.assert_allclose(np.asarray(a), [1.0, -0.4])  # clip(1.5) = 1


# ----------------------------------------------------------------------------- networks


def test_critic_init_shapes():
    p = jax.eval_shape(lambda k: critic_init(k, OBS_SIZE, 2, (8, 6)), jax.random.key(0))
    # branches of 8 // 2 = 4 units; trunk 2*4=8 -> 6 -> 1
    assert p["state"]["w"].shape == (OBS_SIZE, 4) and p["state"]["b"].shape == (4,)
    assert p["action"]["w"].shape == (2, 4) and p["action"]["b"].shape == (4,)
    assert [layer["w"].shape for layer in p["trunk"]] == [(8, 6), (6, 1)]
    assert [layer["b"].shape for layer in p["trunk"]] == [(6,), (1,)]
    odd = jax.eval_shape(lambda k: critic_init(k, 3, 2, (9,)), jax.random.key(0))  # 9 // 2 = 4 per branch; trunk 8 -> 1
    assert odd["state"]["w"].shape == (3, 4) and [layer["w"].shape for layer in odd["trunk"]] == [(8, 1)]
    out = jax.eval_shape(critic_apply, p, jnp.zeros((5, OBS_SIZE)), jnp.zeros((5, 2)))
    assert out.shape == (5, 1)
    # values: the TD3 critics are critic_init(.., hidden (8, 8)); every bias starts at 0.01
    c = compiled("td3", TD3_CFG)[0].init(jax.random.key(0)).critics[0]
    assert c["state"]["w"].shape == (OBS_SIZE, 4) and c["action"]["w"].shape == (2, 4)
    assert all(np.all(np.asarray(b) == np.float32(0.01)) for b in (c["state"]["b"], c["action"]["b"]))
    assert all(np.all(np.asarray(layer["b"]) == np.float32(0.01)) for layer in c["trunk"])


def test_mlp_init_shapes_and_xavier_limit():
    layers = compiled("dqn", DQN_CFG)[0].init(jax.random.key(0)).q  # mlp_init [44, 8, 8, 5]
    assert jax.eval_shape(lambda k: mlp_init(k, [44, 8, 5]), jax.random.key(0))[1]["w"].shape == (8, 5)
    assert [layer["w"].shape for layer in layers] == [(44, 8), (8, 8), (8, 5)]
    # Xavier-uniform limit sqrt(6 / (44 + 8)) = sqrt(0.11538) = 0.33968
    assert np.abs(np.asarray(layers[0]["w"])).max() <= 0.33968


def test_soft_update_formula():
    target = {"a": jnp.array([1.0, 2.0]), "b": [jnp.array(-4.0)]}
    online = {"a": jnp.array([3.0, 6.0]), "b": [jnp.array(4.0)]}
    out = soft_update(target, online, 0.25)
    # 0.75*1 + 0.25*3 = 1.5 ; 0.75*2 + 0.25*6 = 3.0 ; 0.75*-4 + 0.25*4 = -2.0
    np.testing.assert_allclose(np.asarray(out["a"]), [1.5, 3.0])
    np.testing.assert_allclose(np.asarray(out["b"][0]), -2.0)


def test_mlp_apply_with_hand_set_weights():
    layers = [
        {"w": jnp.array([[1.0, -1.0], [2.0, 0.0]]), "b": jnp.array([0.0, 1.0])},
        {"w": jnp.array([[1.0], [2.0]]), "b": jnp.array([0.5])},
    ]
    x = jnp.array([[1.0, 1.0], [-1.0, 0.0]])
    # row 1: h = [1+2+0, -1+0+1] = [3, 0] -> relu [3, 0] -> 3*1 + 0*2 + 0.5 = 3.5
    # row 2: h = [-1+0+0, 1+0+1] = [-1, 2] -> relu [0, 2] -> 0*1 + 2*2 + 0.5 = 4.5
    np.testing.assert_allclose(np.asarray(mlp_apply(layers, x)), [[3.5], [4.5]], rtol=1e-6)
    np.testing.assert_allclose(
        np.asarray(mlp_apply(layers, x, final=jnp.tanh)), [[np.tanh(3.5)], [np.tanh(4.5)]], rtol=1e-6
    )


def test_critic_apply_with_hand_set_weights():
    p = {
        "state": {"w": jnp.array([[2.0]]), "b": jnp.array([0.0])},
        "action": {"w": jnp.array([[-1.0]]), "b": jnp.array([0.5])},
        "trunk": [{"w": jnp.array([[1.0], [3.0]]), "b": jnp.array([0.0])}],
    }
    # s = relu(2*1) = 2 ; a = relu(-0.2 + 0.5) = 0.3 ; q = 1*2 + 3*0.3 = 2.9
    # s = relu(2*-1) = 0 ; a = relu(-1 + 0.5) = 0 ; q = 0
    q = critic_apply(p, jnp.array([[1.0], [-1.0]]), jnp.array([[0.2], [1.0]]))
    np.testing.assert_allclose(np.asarray(q), [[2.9], [0.0]], rtol=1e-6, atol=1e-7)


# ----------------------------------------------------------------------------- TD3


def test_td3_td_target_takes_min_of_twins():
    cfg = TD3Settings(gamma=0.5)
    y = td3.td_target(cfg, jnp.array([3.0, 1.0]), jnp.array([2.0, 5.0]), jnp.array([1.0, 1.0]), jnp.array([0.0, 1.0]))
    # min = [2, 1]; y = [1 + 0.5*1*2, 1 + 0.5*0*1] = [2, 1]
    np.testing.assert_allclose(np.asarray(y), [2.0, 1.0])


def test_td3_smoothed_target_action_clips_noise_and_action():
    cfg = TD3Settings(target_noise=100.0, target_noise_clip=0.5)
    a = jnp.asarray(np.linspace(-0.9, 0.9, 128, dtype=np.float32).reshape(64, 2))
    out = np.asarray(td3.smoothed_target_action(cfg, a, jax.random.key(0)))
    an = np.asarray(a)
    assert out.shape == (64, 2)
    assert np.all(np.abs(out - an) <= 0.5 + 1e-6)
    assert np.all(out >= -1.0) and np.all(out <= 1.0)
    # sigma 100: the noise clip binds almost always, so where [-1, 1] cannot bind (|a| <= 0.5) the
    # offset is exactly +-0.5; near the edges (a = 0.9 + 0.5 = 1.4) the action clip gives exactly +-1
    inner = np.abs(an) <= 0.5
    assert np.mean(np.isclose(np.abs(out - an)[inner], 0.5)) > 0.9
    assert np.any(out == 1.0) and np.any(out == -1.0)
    cfg0 = dataclasses.replace(cfg, target_noise=0.0)
    raw = jnp.array([[1.5, -2.0], [0.3, -0.7]])
    out0 = td3.smoothed_target_action(cfg0, raw, jax.random.key(1))
    np.testing.assert_allclose(np.asarray(out0), [[1.0, -1.0], [0.3, -0.7]])  # clip(raw, -1, 1)


def test_td3_actor_due_every_policy_delay():
    cfg = TD3Settings(policy_delay=2)
    due = [bool(td3.actor_due(cfg, jnp.int32(n))) for n in range(1, 7)]
    assert due == [False, True, False, True, False, True]  # updates 2, 4, 6
    cfg3 = TD3Settings(policy_delay=3)
    assert [bool(td3.actor_due(cfg3, jnp.int32(n))) for n in range(1, 7)] == [False, False, True, False, False, True]


def test_td3_update_delays_actor_and_targets():
    tau = TD3_CFG.tau  # 0.25
    agent, update = compiled("td3", TD3_CFG)
    batch = hand_batch(2)
    state = agent.init(jax.random.key(0))
    flags, actor_losses = [], []
    for n, k in enumerate(jax.random.split(jax.random.key(1), 4), start=1):
        new, m = update(state, batch, k)
        flags.append(float(m["actor_updated"]))
        actor_losses.append(float(m["actor_loss"]))
        assert np.isfinite(float(m["critic_loss"]))
        assert int(new.updates) == n
        assert not tree_equal(new.critics[0], state.critics[0]), f"critic 1 unchanged on update {n}"
        assert not tree_equal(new.critics[1], state.critics[1]), f"critic 2 unchanged on update {n}"
        if n % 2 == 0:
            assert not tree_equal(new.actor, state.actor), f"actor unchanged on update {n}"
            assert not tree_equal(new.actor_target, state.actor_target)
            assert not tree_equal(new.critics_target, state.critics_target)
            # Polyak: target <- (1 - tau) old target + tau new online (the critics just updated)
            assert tree_allclose(new.actor_target, soft_expected(state.actor_target, new.actor, tau))
            assert tree_allclose(new.critics_target, soft_expected(state.critics_target, new.critics, tau))
            assert not tree_equal(new.actor_opt, state.actor_opt)
        else:
            assert tree_equal(new.actor, state.actor), f"actor changed on update {n}"
            assert tree_equal(new.actor_target, state.actor_target)
            assert tree_equal(new.critics_target, state.critics_target)
            assert tree_equal(new.actor_opt, state.actor_opt)
        state = new
    assert flags == [0.0, 1.0, 0.0, 1.0]
    assert np.isnan(actor_losses[0]) and np.isnan(actor_losses[2])
    assert np.isfinite(actor_losses[1]) and np.isfinite(actor_losses[3])


def test_td3_critic_loss_by_hand():
    """Zero weights, hand-set output biases: every Q is its output bias, so the loss is by hand."""
    agent, update = compiled("td3", TD3_CFG)  # gamma 0.5, mse
    state = agent.init(jax.random.key(0))

    def constant_critic(c, value):
        c = jax.tree.map(np.zeros_like, c)
        c["trunk"][-1]["b"] = jnp.array([value], jnp.float32)
        return c

    critics = (constant_critic(state.critics[0], 1.0), constant_critic(state.critics[1], 2.0))
    targets = (constant_critic(state.critics[0], 3.0), constant_critic(state.critics[1], 1.0))
    state = state._replace(critics=critics, critics_target=targets)
    _, m = update(state, hand_batch(2), jax.random.key(5))
    # r = [1, 0.5, -1, 2], done = [0, 0, 1, 0], min(Q1', Q2') = min(3, 1) = 1
    # y = [1 + 0.5, 0.5 + 0.5, -1, 2 + 0.5] = [1.5, 1, -1, 2.5]
    # critic 1 (Q=1): errors [-0.5, 0, 2, -1.5] -> sq [0.25, 0, 4, 2.25] -> mean 1.625
    # critic 2 (Q=2): errors [0.5, 1, 3, -0.5] -> sq [0.25, 1, 9, 0.25] -> mean 2.625 ; sum 4.25
    assert float(m["critic_loss"]) == pytest.approx(4.25, rel=1e-5)


# ----------------------------------------------------------------------------- DDPG


def test_ddpg_td_target_by_hand():
    cfg = DDPGSettings(gamma=0.5)
    y = ddpg.td_target(cfg, jnp.array([2.0, 4.0, -2.0]), jnp.array([1.0, -1.0, 0.0]), jnp.array([0.0, 1.0, 0.0]))
    # [1 + 0.5*2, -1 + 0, 0 + 0.5*-2] = [2, -1, -1]
    np.testing.assert_allclose(np.asarray(y), [2.0, -1.0, -1.0])


def test_ddpg_update_changes_actor_every_step_and_soft_updates_targets():
    tau = DDPG_CFG.tau  # 0.25
    agent, update = compiled("ddpg", DDPG_CFG)
    batch = hand_batch(2)
    state = agent.init(jax.random.key(0))
    for n, k in enumerate(jax.random.split(jax.random.key(1), 3), start=1):
        new, m = update(state, batch, k)
        assert float(m["actor_updated"]) == 1.0
        assert np.isfinite(float(m["actor_loss"])) and np.isfinite(float(m["critic_loss"]))
        assert int(new.updates) == n
        assert not tree_equal(new.actor, state.actor), f"actor unchanged on update {n}"
        assert not tree_equal(new.critic, state.critic), f"critic unchanged on update {n}"
        assert tree_allclose(new.actor_target, soft_expected(state.actor_target, new.actor, tau))
        assert tree_allclose(new.critic_target, soft_expected(state.critic_target, new.critic, tau))
        state = new


def test_ddpg_critic_loss_by_hand():
    agent, update = compiled("ddpg", DDPG_CFG)  # gamma 0.5, huber
    state = agent.init(jax.random.key(0))

    def constant_critic(value):
        c = jax.tree.map(np.zeros_like, state.critic)
        c["trunk"][-1]["b"] = jnp.array([value], jnp.float32)
        return c

    state = state._replace(critic=constant_critic(0.0), critic_target=constant_critic(2.0))
    _, m = update(state, hand_batch(2), jax.random.key(0))
    # r = [1, 0.5, -1, 2], done = [0, 0, 1, 0], Q'(s', mu'(s')) = 2 -> y = [2, 1.5, -1, 3]; Q = 0
    # huber of |e| = [2, 1.5, 1, 3]: [1.5, 1.0, 0.5, 2.5] -> mean 5.5 / 4 = 1.375
    assert float(m["critic_loss"]) == pytest.approx(1.375, rel=1e-5)


# ----------------------------------------------------------------------------- DQN


def test_dqn_epsilon_schedule():
    cfg = DQNSettings(warmup_steps=100, eps_start=1.0, eps_decay=0.5, eps_end=0.05)
    eps = {s: float(dqn.epsilon(cfg, s)) for s in (0, 50, 100, 101, 102, 103, 110, 10_000)}
    assert eps[0] == 1.0 and eps[50] == 1.0 and eps[100] == 1.0  # no decay during warm-up
    assert eps[101] == pytest.approx(0.5)  # 1 * 0.5^1
    assert eps[102] == pytest.approx(0.25)  # 1 * 0.5^2
    assert eps[103] == pytest.approx(0.125)  # 1 * 0.5^3
    assert eps[110] == pytest.approx(0.05)  # 0.5^10 = 0.000977 < 0.05 -> the floor
    assert eps[10_000] == pytest.approx(0.05)


def test_dqn_td_target_plain_and_double():
    q_target_next = jnp.array([[1.0, 5.0, 2.0], [3.0, 0.0, 4.0]])
    q_online_next = jnp.array([[4.0, 0.0, 1.0], [0.0, 2.0, 1.0]])
    r, done = jnp.array([1.0, 2.0]), jnp.array([0.0, 0.0])
    cfg = DQNSettings(gamma=0.5)
    # plain: max target = [5, 4] -> [1 + 2.5, 2 + 2] = [3.5, 4]
    np.testing.assert_allclose(np.asarray(dqn.td_target(cfg, q_target_next, q_online_next, r, done)), [3.5, 4.0])
    # double: online argmax = [0, 1] -> target there = [1, 0] -> [1 + 0.5, 2 + 0] = [1.5, 2]
    dbl = dataclasses.replace(cfg, double_dqn=True)
    np.testing.assert_allclose(np.asarray(dqn.td_target(dbl, q_target_next, q_online_next, r, done)), [1.5, 2.0])
    # terminal rows do not bootstrap: [1 + 2.5, 2 + 0] = [3.5, 2]
    np.testing.assert_allclose(
        np.asarray(dqn.td_target(cfg, q_target_next, q_online_next, r, jnp.array([0.0, 1.0]))), [3.5, 2.0]
    )


def constant_q(params, bias):
    """A Q-network whose weights are all zero and whose output bias is ``bias``: Q(s, .) = bias."""
    q = jax.tree.map(np.zeros_like, params)
    q[-1]["b"] = jnp.asarray(bias, jnp.float32)
    return q


@pytest.mark.parametrize(
    ("loss", "double", "expected"),
    [
        # Q(s, .) = [1, 2, 3, 4, 5]; Q_target(s', .) = [0.5, 1, -1, 2, 0]; gamma 0.5
        # r = [1, 0.5, -1, 2]; done = [0, 0, 1, 0]; actions [0, 2, 4, 1] -> pred = [1, 3, 5, 2]
        # plain: max target 2 -> y = [1 + 1, 0.5 + 1, -1, 2 + 1] = [2, 1.5, -1, 3]
        #   errors [-1, 1.5, 6, -1] -> mse (1 + 2.25 + 36 + 1) / 4 = 10.0625
        ("mse", False, 10.0625),
        #   huber [0.5, 1.0, 5.5, 0.5] -> 7.5 / 4 = 1.875
        ("huber", False, 1.875),
        # double: online argmax 4 -> target 0 -> y = r = [1, 0.5, -1, 2]
        #   errors [0, 2.5, 6, 0] -> mse (0 + 6.25 + 36 + 0) / 4 = 10.5625
        ("mse", True, 10.5625),
    ],
)
def test_dqn_loss_by_hand(loss, double, expected):
    agent, update = compiled("dqn", dataclasses.replace(DQN_CFG, dqn_loss=loss, double_dqn=double))
    state = agent.init(jax.random.key(0))
    q = constant_q(state.q, [1.0, 2.0, 3.0, 4.0, 5.0])
    q_target = constant_q(state.q, [0.5, 1.0, -1.0, 2.0, 0.0])
    state = state._replace(q=q, q_target=q_target)
    batch = hand_batch(1, discrete=True)
    np.testing.assert_allclose(np.asarray(mlp_apply(q, batch.obs)), np.tile([1.0, 2.0, 3.0, 4.0, 5.0], (4, 1)))
    new, m = update(state, batch, jax.random.key(0))
    assert float(m["critic_loss"]) == pytest.approx(expected, rel=1e-5)
    assert float(m["actor_updated"]) == 0.0 and np.isnan(float(m["actor_loss"]))
    assert not tree_equal(new.q, q)


def test_dqn_reward_scale_enters_the_loss():
    agent, update = compiled("dqn", dataclasses.replace(DQN_CFG, reward_scale=2.0))  # gamma 0.5, mse
    state = agent.init(jax.random.key(0))
    state = state._replace(q=constant_q(state.q, [0.0] * 5), q_target=constant_q(state.q, [0.0] * 5))
    _, m = update(state, hand_batch(1, discrete=True), jax.random.key(0))
    # Q = 0 everywhere -> y = 2 * r = [2, 1, -2, 4] -> mse (4 + 1 + 4 + 16) / 4 = 6.25
    assert float(m["critic_loss"]) == pytest.approx(6.25, rel=1e-5)


def test_dqn_hard_target_update_every_n():
    agent, update = compiled("dqn", DQN_CFG)  # target_update_every 3
    batch = hand_batch(1, discrete=True)
    state = agent.init(jax.random.key(0))
    initial = state.q
    assert tree_equal(state.q_target, initial)
    for n in range(1, 5):
        new, _ = update(state, batch, jax.random.key(n))
        assert int(new.updates) == n
        assert not tree_equal(new.q, state.q), f"online unchanged on update {n}"
        if n in (1, 2):
            assert tree_equal(new.q_target, initial), f"target moved on update {n}"
        elif n == 3:
            assert tree_equal(new.q_target, new.q)
            assert not tree_equal(new.q_target, initial)
        else:
            assert not tree_equal(new.q_target, new.q)
            assert tree_equal(new.q_target, state.q_target)  # still the copy from update 3
        state = new


# ----------------------------------------------------------------------------- every agent


@pytest.fixture(scope="module", params=["dqn", "ddpg", "td3"])
def built(request):
    agent, _ = compiled(request.param, CFGS[request.param])
    return agent, agent.init(jax.random.key(0))


def test_explore_returns_a_valid_env_action(built):
    agent, state = built
    obs = jnp.asarray(np.linspace(-1.0, 1.0, OBS_SIZE, dtype=np.float32))
    keys = jax.random.split(jax.random.key(3), N_KEYS)
    steps = jnp.arange(N_KEYS, dtype=jnp.int32) * 500  # early (random) and late (mostly greedy) steps
    a, stored, _ = agent.explore(state, obs, keys, steps)
    a, stored = np.asarray(a), np.asarray(stored)
    assert a.shape == (32, 2) and np.all(a >= -1.0) and np.all(a <= 1.0)
    assert stored.shape == (32, agent.stored_action_dim) and stored.dtype == np.float32
    if agent.discrete:
        idx = stored[:, 0].astype(int)
        assert np.array_equal(stored[:, 0], idx) and np.all((idx >= 0) & (idx < DISCRETE_ACTIONS.shape[0]))
        np.testing.assert_array_equal(a, np.asarray(DISCRETE_ACTIONS)[idx])
    else:
        np.testing.assert_array_equal(stored, a)
    ra, rs = agent.random_action(keys)
    ra, rs = np.asarray(ra), np.asarray(rs)
    assert ra.shape == (32, 2) and np.all(np.abs(ra) <= 1.0)
    assert rs.shape == (32, agent.stored_action_dim)
    if agent.discrete:
        np.testing.assert_array_equal(ra, np.asarray(DISCRETE_ACTIONS)[rs[:, 0].astype(int)])


def test_dqn_explore_is_greedy_at_zero_epsilon_and_random_at_one():
    agent, _ = compiled("dqn", DQN_CFG)  # warm-up 0, eps 1.0 * 0.5^t down to 0
    state = agent.init(jax.random.key(0))
    state = state._replace(q=constant_q(state.q, [0.0, 0.0, 0.0, 9.0, 0.0]))  # argmax 3
    obs = jnp.zeros(OBS_SIZE)
    keys = jax.random.split(jax.random.key(1), N_KEYS)
    # step 200: eps = max(0, 0.5^200) = 0 (underflows in float32) -> always index 3
    assert float(dqn.epsilon(DQN_CFG, 200)) == 0.0
    late = set(np.asarray(agent.explore(state, obs, keys, jnp.full(N_KEYS, 200))[1])[:, 0].astype(int).tolist())
    assert late == {3}
    # step 0: eps = 1 * 0.5^0 = 1 -> uniform over the 5 actions
    early = set(np.asarray(agent.explore(state, obs, keys, jnp.zeros(N_KEYS, jnp.int32))[1])[:, 0].astype(int).tolist())
    assert len(early) >= 3


def test_greedy_is_deterministic(built):
    agent, state = built
    params = agent.policy_params(state)
    obs = jnp.asarray(np.linspace(-1.0, 1.0, 3 * OBS_SIZE, dtype=np.float32).reshape(3, OBS_SIZE))
    a1, a2 = np.asarray(agent.greedy(params, obs)), np.asarray(agent.greedy(params, obs))
    a3 = np.asarray(jax.jit(agent.greedy)(params, obs))
    assert a1.shape == (3, 2) and np.array_equal(a1, a2)
    np.testing.assert_allclose(a1, a3, rtol=1e-6, atol=1e-6)
    assert np.all(np.abs(a1) <= 1.0)
    if agent.discrete:
        assert all(any(np.array_equal(row, d) for d in np.asarray(DISCRETE_ACTIONS)) for row in a1)


def test_episode_start_zeroes_ou_noise(built):
    agent, state = built
    if agent.discrete:
        assert agent.episode_start(state, jax.random.key(0)) is state
        return
    keys = jax.random.split(jax.random.key(4), N_KEYS)
    _, _, states = agent.explore(state, jnp.zeros(OBS_SIZE), keys, jnp.zeros(N_KEYS, jnp.int32))
    state = jax.tree.map(lambda x: x[0], states)  # the state after one OU step
    assert np.any(np.asarray(state.noise) != 0.0)
    fresh = agent.episode_start(state, jax.random.key(0))
    assert np.array_equal(np.asarray(fresh.noise), [0.0, 0.0])
    assert tree_equal(fresh.actor, state.actor)


def test_init_is_deterministic_per_key(built):
    agent, _ = built
    a, b, c = agent.init(jax.random.key(7)), agent.init(jax.random.key(7)), agent.init(jax.random.key(8))
    assert tree_equal(a, b)
    assert not tree_equal(agent.policy_params(a), agent.policy_params(c))
    if not agent.discrete:
        # online and target start equal; the critic(s) differ from the actor's key
        assert tree_equal(a.actor, a.actor_target)


def test_td3_twin_critics_are_initialised_differently():
    s = compiled("td3", TD3_CFG)[0].init(jax.random.key(0))
    assert not tree_equal(s.critics[0], s.critics[1])
    assert tree_equal(s.critics, s.critics_target)


def test_make_agent_rejects_unknown_names():
    with pytest.raises(ValueError, match="unknown algorithm"):
        make_agent("ppo", TINY)


# ----------------------------------------------------------------------------- replay


def test_replay_ring_wraps_around():
    buf = replay.init(3, 1, 1)
    for i in range(5):
        # transition i: obs i, action 10 i, reward [i, 0, 0, 0], next obs i + 0.5, done i % 2
        buf = ADD(
            buf,
            jnp.array([float(i)]),
            jnp.array([10.0 * i]),
            jnp.array([float(i), 0, 0, 0]),
            jnp.array([i + 0.5]),
            float(i % 2),
            jnp.bool_(True),
        )
    # slots: 0 <- 0, 1 <- 1, 2 <- 2, then 0 <- 3, 1 <- 4 (0 and 1 overwritten); pos = 5 % 3 = 2
    assert int(buf.size) == 3 and int(buf.pos) == 2
    np.testing.assert_array_equal(np.asarray(buf.obs)[:, 0], [3.0, 4.0, 2.0])
    np.testing.assert_array_equal(np.asarray(buf.action)[:, 0], [30.0, 40.0, 20.0])
    np.testing.assert_array_equal(np.asarray(buf.reward)[:, 0], [3.0, 4.0, 2.0])
    np.testing.assert_array_equal(np.asarray(buf.next_obs)[:, 0], [3.5, 4.5, 2.5])
    np.testing.assert_array_equal(np.asarray(buf.done), [1.0, 0.0, 0.0])


def test_replay_inactive_add_leaves_the_buffer_unchanged():
    buf = ADD(replay.init(3, 1, 1), jnp.ones(1), jnp.ones(1), jnp.ones(4), jnp.ones(1), 1.0, jnp.bool_(True))
    args = (jnp.full(1, 7.0), jnp.full(1, 7.0), jnp.full(4, 7.0), jnp.full(1, 7.0), 0.0)
    same = ADD(buf, *args, jnp.bool_(False))
    assert tree_equal(same, buf)
    assert int(same.pos) == 1 and int(same.size) == 1
    moved = ADD(buf, *args, jnp.bool_(True))
    assert int(moved.pos) == 2 and int(moved.size) == 2
    np.testing.assert_array_equal(np.asarray(moved.obs)[:, 0], [1.0, 7.0, 0.0])


def test_replay_sample_only_valid_rows():
    buf = replay.init(10, 3, 2)
    for v in (7.0, 9.0):
        buf = ADD(buf, jnp.full(3, v), jnp.full(2, 10 * v), jnp.full(4, -v), jnp.full(3, v + 1), 1.0, jnp.bool_(True))
    b = jax.jit(replay.sample, static_argnums=2)(jax.random.key(0), buf, 256)
    obs = np.asarray(b.obs)
    assert obs.shape == (256, 3) and np.asarray(b.action).shape == (256, 2) and np.asarray(b.done).shape == (256,)
    assert set(np.unique(obs)) == {7.0, 9.0}  # never an empty (zero) slot, and both rows drawn
    # the fields of a sampled row belong to the same transition
    np.testing.assert_array_equal(np.asarray(b.action), 10 * obs[:, :2])
    np.testing.assert_array_equal(np.asarray(b.reward), -np.repeat(obs[:, :1], 4, axis=1))
    np.testing.assert_array_equal(np.asarray(b.next_obs), obs + 1)
    np.testing.assert_array_equal(np.asarray(b.done), np.ones(256))
