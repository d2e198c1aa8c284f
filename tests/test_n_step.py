"""n-step returns (``agent.n_step``: every algorithm): the rows followed, the targets by hand.

A hand-written replay of two environments (one episode ending in a collision, one in a
timeout and a reset, then the ring wrapping), the n-step rows against sums worked by
hand; TD3's critic loss and DQN's, DDPG's, MO-DDPG's and MO-TD3's targets with the n-step
discount; the rows the training loop's buffer yields against the episode ends the loop itself
reported; tiny runs; the setting refused outside its range.
"""

from __future__ import annotations

import csv

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import TINY

from morlnav import api
from morlnav.agents import ddpg, dqn, make_agent, mo_ddpg, mo_td3
from morlnav.agents import replay as rb
from morlnav.agents.replay import Batch
from morlnav.agents.td3 import TD3Settings
from morlnav.runs import ConfigError
from morlnav.sim.params import make_params
from morlnav.train import loop


def _vec(r):
    return [r, 0.0, 0.0, -r]  # a reward vector whose first and last components are +-r


def _hand_replay(capacity=8):
    """Two environments, rows (obs -> next_obs, reward, done) in the order a step writes them:

    step 0: env 0 10 -> 11 (1),          env 1 20 -> 21 (2)
    step 1: env 0 11 -> 12 (3),          env 1 21 -> 22 (4, a timeout: not terminal)
    step 2: env 0 12 -> 13 (5, terminal), env 1 reset: 30 -> 31 (6)
    step 3: env 0 reset: 40 -> 41 (7),   env 1 31 -> 32 (8)
    """
    buf = rb.init(capacity, 1, 2)
    steps = [((10, 11, 1, 0), (20, 21, 2, 0)), ((11, 12, 3, 0), (21, 22, 4, 0)),
             ((12, 13, 5, 1), (30, 31, 6, 0)), ((40, 41, 7, 0), (31, 32, 8, 0))]
    for rows in steps:
        buf = _write(buf, rows)
    return buf


def _write(buf, rows):
    obs, nxt, r, d = (np.asarray(c, np.float32) for c in zip(*rows, strict=True))
    return rb.add_many(buf, obs[:, None], np.zeros((len(rows), 2), np.float32),
                       np.asarray([_vec(x) for x in r], np.float32), nxt[:, None], d)


def _rows(buf, idx, n=3):
    b = jax.jit(rb.n_step_rows, static_argnums=(2, 3, 4))(buf, jnp.asarray(idx, jnp.int32), n, 0.5, 2)
    return (np.asarray(b.reward[:, 0]), np.asarray(b.reward[:, 3]), np.asarray(b.next_obs[:, 0]),
            np.asarray(b.done), np.asarray(b.discount), np.asarray(b.obs[:, 0]))


def test_n_step_rows_follow_an_episode_until_it_ends_by_hand():
    buf = _hand_replay()
    reward, last_component, next_obs, done, discount, obs = _rows(buf, [0, 1, 4, 5, 6, 2])
    # row 0: 10 -> 11 -> 12 -> 13, terminal at the third: 1 + 0.5 * 3 + 0.25 * 5 = 3.75, gamma^3
    # row 1: 20 -> 21 -> 22 (timeout); the next row of env 1 starts at 30: 2 + 0.5 * 4 = 4, gamma^2
    # row 4: terminal itself: 5, gamma
    # row 5: 30 -> 31 -> 32; its next row (9) is not written yet: 6 + 0.5 * 8 = 10, gamma^2
    # row 6: the newest step's: 7, gamma
    # row 2: 11 -> 12 -> 13 (terminal): 3 + 0.5 * 5 = 5.5, gamma^2
    np.testing.assert_allclose(reward, [3.75, 4.0, 5.0, 10.0, 7.0, 5.5])
    np.testing.assert_allclose(last_component, -reward)  # the vector summed component by component
    np.testing.assert_array_equal(next_obs, [13, 22, 13, 32, 41, 13])
    np.testing.assert_array_equal(done, [1, 0, 1, 0, 0, 1])
    np.testing.assert_allclose(discount, [0.125, 0.25, 0.5, 0.25, 0.5, 0.25])
    np.testing.assert_array_equal(obs, [10, 20, 12, 30, 40, 11])  # the first row's observation


def test_n_step_rows_across_the_ring_and_not_into_overwritten_rows():
    # step 4 overwrites rows 0 and 1: env 0 41 -> 42 (9), env 1 32 -> 33 (10); pos = 2
    buf = _write(_hand_replay(), [(41, 42, 9, 0), (32, 33, 10, 0)])
    assert int(buf.pos) == 2
    reward, _, next_obs, done, discount, _ = _rows(buf, [6, 7, 2, 3, 0])
    # row 6: 40 -> 41 -> 42 (row 0, across the wrap), nothing after: 7 + 0.5 * 9 = 11.5
    # row 7: 31 -> 32 -> 33 (row 1): 8 + 0.5 * 10 = 13
    # row 2 (the oldest): 11 -> 12 -> 13, terminal: 3 + 0.5 * 5 = 5.5
    # row 3: 21 -> 22, then row 5 starts at 30 (a reset): 4
    # row 0 (the newest): 9 alone; row 2 beyond it is older, not its next step
    np.testing.assert_allclose(reward, [11.5, 13.0, 5.5, 4.0, 9.0])
    np.testing.assert_array_equal(next_obs, [42, 33, 13, 22, 42])
    np.testing.assert_array_equal(done, [0, 0, 1, 0, 0])
    np.testing.assert_allclose(discount, [0.25, 0.25, 0.25, 0.5, 0.5])


def test_one_step_rows_are_the_plain_sample():
    buf = _hand_replay()
    key = jax.random.PRNGKey(3)
    one, n1 = rb.sample(key, buf, 16), rb.sample_n_step(key, buf, 16, 1, 0.9, stride=2)
    for field in rb.ROW_FIELDS:
        np.testing.assert_array_equal(np.asarray(getattr(one, field)), np.asarray(getattr(n1, field)))
    np.testing.assert_allclose(np.asarray(n1.discount), 0.9)
    assert one.discount is None


def _constant_critic(c, value):
    c = jax.tree.map(np.zeros_like, c)
    c["trunk"][-1]["b"] = jnp.full_like(c["trunk"][-1]["b"], value)
    return c


def test_td3_critic_loss_with_n_step_discounts_by_hand():
    cfg = TD3Settings(hidden=(8, 8), batch_size=3, buffer_size=16, warmup_steps=0, gamma=0.5, critic_loss="mse",
                      n_step=3)
    agent = make_agent("td3", cfg)
    state = agent.init(jax.random.PRNGKey(0))
    state = state._replace(critics=(_constant_critic(state.critics[0], 1.0), _constant_critic(state.critics[1], 2.0)),
                           critics_target=(_constant_critic(state.critics[0], 4.0),
                                           _constant_critic(state.critics[1], 2.0)))
    reward = jnp.asarray([[3.75, 0, 0, 0], [4.0, 0, 0, 0], [1.0, 0, 0, 0]], jnp.float32)  # summed: the scalar reward
    batch = Batch(jnp.zeros((3, 44)), jnp.zeros((3, 2)), reward, jnp.zeros((3, 44)), jnp.asarray([1.0, 0.0, 0.0]),
                  jnp.asarray([0.125, 0.25, 0.5]))
    _, m = jax.jit(agent.update)(state, batch, jax.random.PRNGKey(1))
    # min(Q1', Q2') = 2; y = [3.75 (terminal), 4 + 0.25 * 2, 1 + 0.5 * 2] = [3.75, 4.5, 2]
    # critic 1 (Q = 1): errors [2.75, 3.5, 1] -> sq [7.5625, 12.25, 1] -> mean 6.9375
    # critic 2 (Q = 2): errors [1.75, 2.5, 0] -> sq [3.0625, 6.25, 0] -> mean 3.104167
    assert float(m["critic_loss"]) == pytest.approx(6.9375 + 9.3125 / 3, rel=1e-5)


def test_mo_td3_target_with_n_step_discounts_by_hand():
    cfg = mo_td3.MOTD3Settings(gamma=0.5, n_step=2)
    w = jnp.asarray([[0.25, 0.25, 0.25, 0.25]] * 2)
    q1 = jnp.asarray([[1.0, 2.0, 0.0, 0.0]] * 2)  # w.q1 = 0.75: the pessimistic twin
    q2 = jnp.asarray([[2.0, 2.0, 0.0, 0.0]] * 2)
    r = jnp.asarray([[1.0, 0.0, -1.0, 0.5], [0.0, 1.0, 0.0, 0.0]])
    y = mo_td3.td_target(cfg, w, q1, q2, r, jnp.asarray([0.0, 0.0]), jnp.asarray([0.25, 0.5]))
    # row 0: r + 0.25 * [1, 2, 0, 0]; row 1: r + 0.5 * [1, 2, 0, 0]
    np.testing.assert_allclose(np.asarray(y), [[1.25, 0.5, -1.0, 0.5], [0.5, 2.0, 0.0, 0.0]])
    # without a discount of its own, gamma: r + 0.5 Q
    np.testing.assert_allclose(np.asarray(mo_td3.td_target(cfg, w, q1, q2, r, jnp.zeros(2)))[0], [1.5, 1.0, -1.0, 0.5])


def test_ddpg_and_mo_ddpg_targets_with_n_step_discounts_by_hand():
    r = jnp.asarray([3.75, 4.0, 1.0])
    y = ddpg.td_target(ddpg.DDPGSettings(gamma=0.5, n_step=3), jnp.full(3, 2.0), r, jnp.asarray([1.0, 0.0, 0.0]),
                       jnp.asarray([0.125, 0.25, 0.5]))
    np.testing.assert_allclose(np.asarray(y), [3.75, 4.5, 2.0])  # terminal; 4 + 0.25 * 2; 1 + 0.5 * 2
    q_next = jnp.asarray([[1.0, 2.0, 0.0, -4.0]] * 2)
    y = mo_ddpg.td_target(mo_ddpg.MODDPGSettings(gamma=0.5, n_step=2), q_next, jnp.zeros((2, 4)),
                          jnp.asarray([0.0, 1.0]), jnp.asarray([0.25, 0.25]))
    np.testing.assert_allclose(np.asarray(y), [[0.25, 0.5, 0.0, -1.0], [0.0, 0.0, 0.0, 0.0]])


def test_dqn_target_with_n_step_discounts_by_hand():
    cfg = dqn.DQNSettings(gamma=0.5, n_step=3)
    q_next = jnp.asarray([[1.0, 2.0, 0.0], [3.0, 0.0, 1.0], [0.0, 0.0, 4.0]])
    y = dqn.td_target(cfg, q_next, q_next, jnp.asarray([3.75, 4.0, 1.0]), jnp.asarray([1.0, 0.0, 0.0]),
                      jnp.asarray([0.125, 0.25, 0.5]))
    np.testing.assert_allclose(np.asarray(y), [3.75, 4.75, 3.0])  # terminal; 4 + 0.25 * 3; 1 + 0.5 * 4
    # double DQN: the online net's argmax (action 0 in every row), the target's value of it
    online = jnp.asarray([[9.0, 0.0, 0.0]] * 3)
    y = dqn.td_target(dqn.DQNSettings(gamma=0.5, n_step=3, double_dqn=True), q_next, online, jnp.zeros(3),
                      jnp.zeros(3), jnp.asarray([0.125, 0.25, 0.5]))
    np.testing.assert_allclose(np.asarray(y), [0.125, 0.75, 0.0])
    np.testing.assert_allclose(np.asarray(dqn.td_target(cfg, q_next, q_next, jnp.zeros(3), jnp.zeros(3))),
                               [1.0, 1.5, 2.0])  # without a discount of its own, gamma


def test_the_loops_buffer_yields_rows_that_end_where_its_episodes_ended():
    """E = 4 environments on `empty` with a 3 s timeout: the n-step rows of every slot of the
    buffer the loop filled, against a reference that follows each environment's rows and
    stops where the loop's own episode records say an episode ended."""
    E, n, gamma, steps = 4, 4, 0.9, 80
    cfg = TD3Settings(hidden=(8, 8), batch_size=8, buffer_size=1000, warmup_steps=10_000, gamma=gamma, n_step=n)
    params = make_params("empty", timeout=3.0)
    agent = make_agent("td3", cfg)
    carries = jax.jit(jax.vmap(lambda s: loop.init_carry(agent, cfg, params, s, num_envs=E)))(jnp.arange(1))
    carries, records = loop.make_chunk(agent, cfg, params, steps, num_envs=E)(carries, 10_000)
    buf = jax.tree.map(lambda x: x[0], carries.run.replay)
    ended = np.asarray(records.valid[0, 1:])  # (steps, E): the step's episode ended (the first slot: pending)
    assert ended.sum() >= E  # every environment timed out at least once (30 steps)
    size = steps * E
    assert int(buf.size) == size
    got = rb.n_step_rows(buf, jnp.arange(size), n, gamma, E)
    reward, done = np.asarray(buf.reward), np.asarray(buf.done)
    want_reward, want_steps, want_last = np.zeros((size, 4)), np.zeros(size), np.zeros(size, int)
    for i in range(size):
        t, e = divmod(i, E)
        m, total = 0, np.zeros(4)
        while m < n and t + m < steps:
            total += gamma ** m * reward[(t + m) * E + e]
            m += 1
            if ended[t + m - 1, e]:
                break
        want_reward[i], want_steps[i], want_last[i] = total, m, (t + m - 1) * E + e
    np.testing.assert_allclose(np.asarray(got.reward), want_reward, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(np.asarray(got.discount), gamma ** want_steps, rtol=1e-6)
    np.testing.assert_array_equal(np.asarray(got.next_obs), np.asarray(buf.next_obs)[want_last])
    np.testing.assert_array_equal(np.asarray(got.done), done[want_last])
    assert (want_steps == n).mean() > 0.5 and (want_steps < n).any()


@pytest.mark.parametrize(("algo", "own", "other"), [
    ("td3", {}, {"agent.n_step": 1}),  # against one-step targets
    ("dqn", {}, {"agent.n_step": 1}),
    # under the behaviour preference (the replay stores it), against n-step for every copy
    ("mo-td3", {"agent.n_step_preferences": "behaviour"}, {"agent.n_step_preferences": "all"}),
])
def test_a_run_with_n_step_returns_resumes_to_the_run_that_never_stopped(tmp_path, algo, own, other):
    def cfg(episodes, changed=None):
        return api.build_config(algo, "B", episodes=episodes, seeds=[0], settings={
            **TINY, "agent.n_step": 3, "train.checkpoint_every": 2, "train.num_envs": 2, **own, **(changed or {})})

    def rows(run):
        with open(run / "episodes.csv", newline="") as f:
            return [{k: v for k, v in r.items() if k != "wall_seconds"} for r in csv.DictReader(f)]

    straight = api.train(cfg(4), tmp_path / "straight", progress=False)
    half = api.train(cfg(2), tmp_path / "half", progress=False)
    api.train(cfg(4), half, resume=True, progress=False)
    assert rows(half) == rows(straight)
    changed = api.train(cfg(4, other), tmp_path / "other", progress=False)
    losses = [[r["critic_loss"] for r in rows(run)] for run in (straight, changed)]
    assert any(x != "" for x in losses[0]) and losses[0] != losses[1]  # it updated, on other targets


def test_n_step_outside_its_range_is_refused():
    with pytest.raises(ConfigError, match=r"agent\.n_step.*>= 1"):
        api.build_config("dqn", "B", episodes=3, seeds=[0], settings={"agent.n_step": 0})
    with pytest.raises(ConfigError, match=r"agent\.n_step.*<= 20"):
        api.build_config("envelope-dqn", "B", episodes=3, seeds=[0], settings={"agent.n_step": 21})
    with pytest.raises(ConfigError, match="n_step"):
        api.build_config("td3", "B", episodes=3, seeds=[0], settings={"agent.n_step": 0})
