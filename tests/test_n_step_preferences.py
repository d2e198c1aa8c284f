"""n-step returns under the behaviour preference (``agent.n_step_preferences: behaviour``,
MO-TD3 and MO-DDPG): the replay keeps each row's preference; of a sampled row's relabelled
copies the first keeps the n-step return under that preference, the others take the
one-step transition under fresh ones.

The rows and the relabelled batch against hand-written values, MO-TD3's critic loss by
hand on such a batch, the preferences the loop's buffer holds against the episodes' own
records, the setting refused where it means nothing (the run that resumes is
tests/test_n_step.py's).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from morlnav import api
from morlnav.agents import make_agent, mo_td3
from morlnav.agents import replay as rb
from morlnav.agents.preferences import relabel, sample_weights
from morlnav.agents.replay import Batch
from morlnav.runs import ConfigError
from morlnav.sim.params import make_params
from morlnav.train import loop

P0 = [0.1, 0.7, 0.1, 0.1]  # environment 0's episode preference
P1 = [0.4, 0.2, 0.2, 0.2]  # environment 1's


def _hand_replay():
    """Two environments, rows ``(obs -> next_obs, reward, done)`` as a step writes them:
    step 0: env 0 10 -> 11 (1), env 1 20 -> 21 (2); step 1: 11 -> 12 (3), 21 -> 22 (4, terminal)."""
    buf = rb.init(8, 1, 2, preference=True)
    for rows in (((10, 11, 1, 0), (20, 21, 2, 0)), ((11, 12, 3, 0), (21, 22, 4, 1))):
        obs, nxt, r, d = (np.asarray(c, np.float32) for c in zip(*rows, strict=True))
        reward = np.zeros((2, 4), np.float32)
        reward[:, 0] = r
        buf = rb.add_many(buf, obs[:, None], np.zeros((2, 2), np.float32), reward, nxt[:, None], d,
                          preference=np.asarray([P0, P1], np.float32))
    return buf


def test_n_step_rows_carry_each_rows_preference_and_its_one_step_transition():
    b = rb.n_step_rows(_hand_replay(), jnp.asarray([0, 1, 2]), 3, 0.5, 2)
    np.testing.assert_allclose(np.asarray(b.reward[:, 0]), [1 + 0.5 * 3, 2 + 0.5 * 4, 3])  # n-step, as before
    np.testing.assert_allclose(np.asarray(b.discount), [0.25, 0.25, 0.5])
    np.testing.assert_allclose(np.asarray(b.preference), [P0, P1, P0])
    one = b.one_step
    np.testing.assert_allclose(np.asarray(one.reward[:, 0]), [1, 2, 3])  # the rows themselves
    np.testing.assert_array_equal(np.asarray(one.next_obs[:, 0]), [11, 21, 12])
    np.testing.assert_array_equal(np.asarray(one.done), [0, 0, 0])
    np.testing.assert_allclose(np.asarray(one.discount), 0.5)
    np.testing.assert_array_equal(np.asarray(one.obs), np.asarray(b.obs))
    # a replay without the column: no preference, no one-step copy (the format of old runs)
    plain = rb.n_step_rows(rb.init(8, 1, 2), jnp.asarray([0]), 3, 0.5, 2)
    assert plain.preference is None and plain.one_step is None and rb.init(8, 1, 2).preference is None


def test_a_replay_with_the_column_refuses_rows_without_a_preference():
    with pytest.raises(ValueError, match="preference"):
        rb.add(rb.init(4, 1, 2, preference=True), jnp.ones(1), jnp.ones(2), jnp.ones(4), jnp.ones(1), 0.0)


def test_relabel_keeps_the_n_step_return_for_the_behaviour_preference_alone():
    b = rb.n_step_rows(_hand_replay(), jnp.asarray([0, 1]), 3, 0.5, 2)
    key = jax.random.PRNGKey(7)
    mixed, w = relabel(key, b, 3, 1.0)
    # rows 0 and 3: the n-step transitions under P0 and P1; rows 1, 2, 4, 5: one-step, fresh preferences
    np.testing.assert_allclose(np.asarray(mixed.reward[:, 0]), [2.5, 1, 1, 4, 2, 2])
    np.testing.assert_allclose(np.asarray(mixed.discount), [0.25, 0.5, 0.5, 0.25, 0.5, 0.5])
    np.testing.assert_array_equal(np.asarray(mixed.next_obs[:, 0]), [12, 11, 11, 22, 21, 21])
    np.testing.assert_array_equal(np.asarray(mixed.done), [0, 0, 0, 1, 0, 0])
    np.testing.assert_array_equal(np.asarray(mixed.obs[:, 0]), [10, 10, 10, 20, 20, 20])
    fresh = np.asarray(sample_weights(key, (2, 3)))
    np.testing.assert_allclose(np.asarray(w), [P0, *fresh[0, 1:], P1, *fresh[1, 1:]], rtol=1e-6)
    assert mixed.preference is None and mixed.one_step is None
    alone, w1 = relabel(key, b, 1, 1.0)  # one copy: the n-step transition under its own preference
    np.testing.assert_allclose(np.asarray(alone.reward[:, 0]), [2.5, 4])
    np.testing.assert_allclose(np.asarray(w1), [P0, P1])


def _constant_critic(c, value):
    c = jax.tree.map(np.zeros_like, c)
    c["trunk"][-1]["b"] = jnp.full_like(c["trunk"][-1]["b"], value)
    return c


def test_mo_td3_critic_loss_under_the_behaviour_preference_by_hand():
    cfg = mo_td3.MOTD3Settings(hidden=(8, 8), batch_size=1, buffer_size=16, warmup_steps=0, gamma=0.5,
                               critic_loss="mse", n_step=3, n_step_preferences="behaviour", relabel_weights=2)
    agent = make_agent("mo-td3", cfg)
    state = agent.init(jax.random.PRNGKey(0))
    c = state.critics[0]
    state = state._replace(critics=(_constant_critic(c, 1.0), _constant_critic(c, 2.0)),
                           critics_target=(_constant_critic(c, 4.0), _constant_critic(c, 2.0)))
    one = Batch(jnp.zeros((1, 44)), jnp.zeros((1, 2)), jnp.asarray([[1.0, 0, 0, 0]]), jnp.zeros((1, 44)),
                jnp.zeros(1), jnp.full(1, 0.5))
    batch = Batch(one.obs, one.action, jnp.asarray([[3.0, 0, 0, 0]]), one.next_obs, jnp.zeros(1), jnp.full(1, 0.25),
                  jnp.asarray([[0.25] * 4]), one)
    _, m = jax.jit(agent.update)(state, batch, jax.random.PRNGKey(1))
    # the pessimistic twin by w . Q is Q2' = 2 in every component, whatever w (positive)
    # copy 0 (n-step, behaviour w): y = [3, 0, 0, 0] + 0.25 * 2 = [3.5, .5, .5, .5]
    # copy 1 (one-step, fresh w):   y = [1, 0, 0, 0] + 0.5 * 2  = [2, 1, 1, 1]
    # critic 1 (Q = 1): squares [6.25, .25, .25, .25] and [1, 0, 0, 0]: 8 / 8
    # critic 2 (Q = 2): squares [2.25] * 4 and [0, 1, 1, 1]: 12 / 8
    assert float(m["critic_loss"]) == pytest.approx((8 + 12) / 8, rel=1e-5)
    _, m_all = jax.jit(agent.update)(state, batch._replace(preference=None, one_step=None), jax.random.PRNGKey(1))
    # every copy on the n-step target: 2 * (7 + 9) / 8
    assert float(m_all["critic_loss"]) == pytest.approx(2 * (7 + 9) / 8, rel=1e-5)


def test_the_loops_replay_holds_each_episodes_preference():
    """E = 2 on `empty` with a 3 s timeout: every row's stored preference is the one the
    episode it belongs to was recorded with."""
    E, steps = 2, 80
    cfg = mo_td3.MOTD3Settings(hidden=(8, 8), batch_size=8, buffer_size=1000, warmup_steps=10_000, n_step=3,
                               n_step_preferences="behaviour")
    params = make_params("empty", timeout=3.0)
    agent = make_agent("mo-td3", cfg)
    carries = jax.jit(jax.vmap(lambda s: loop.init_carry(agent, cfg, params, s, num_envs=E)))(jnp.arange(1))
    carries, records = loop.make_chunk(agent, cfg, params, steps, num_envs=E)(carries, 10_000)
    buf = jax.tree.map(lambda x: x[0], carries.run.replay)
    ended, weights = np.asarray(records.valid[0, 1:]), np.asarray(records.weights[0, 1:])
    stored = np.asarray(buf.preference)
    checked = 0
    for e in range(E):
        ends = np.flatnonzero(ended[:, e])
        assert len(ends) >= 2  # several episodes, several preferences
        for t in range(steps):
            later = ends[ends >= t]
            if len(later):  # the row's episode ended within the chunk: its record has its preference
                np.testing.assert_allclose(stored[t * E + e], weights[later[0], e])
                checked += 1
    assert checked > steps
    assert len({tuple(np.round(w, 6)) for w in stored[:steps * E]}) > 2


def test_n_step_preferences_is_refused_where_it_means_nothing_or_is_misspelt():
    with pytest.raises(ConfigError, match="n_step_preferences"):
        api.build_config("envelope-dqn", "B", episodes=3, seeds=[0], settings={"agent.n_step_preferences": "all"})
    with pytest.raises(ConfigError, match="n_step_preferences"):
        api.build_config("td3", "B", episodes=3, seeds=[0], settings={"agent.n_step_preferences": "behaviour"})
    with pytest.raises(ConfigError, match="behaviour"):
        api.build_config("mo-td3", "B", episodes=3, seeds=[0], settings={"agent.n_step_preferences": "own"})
