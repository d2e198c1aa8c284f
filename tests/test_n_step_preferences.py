"""n-step returns under the behaviour preference (``agent.n_step_preferences: behaviour``,
MO-TD3 and MO-DDPG): the replay keeps each row's preference; of a sampled row's relabelled
copies the first keeps the n-step return under that preference, the others take the
one-step transition under fresh ones.

The rows and the relabelled batch against hand-written values, MO-TD3's critic loss by
hand on such a batch, the preferences the loop's buffer holds against the episodes' own
records, the setting refused where it means nothing (the run that resumes is
tests/test_n_step.py's).

Then ``matched``: every copy keeps an n-step return, cut at the first later step whose
stored action is not what the target actor does under the copy's preference: the rows'
steps one by one, the cut return, MO-TD3's critic loss by hand, the loop training on it.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from morlnav import api
from morlnav.agents import envelope_dqn, make_agent, mo_ddpg, mo_td3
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
        api.build_config("dqn", "B", episodes=3, seeds=[0], settings={"agent.n_step_preferences": "all"})
    with pytest.raises(ConfigError, match="all, matched"):  # Envelope's replay stores no preferences
        api.build_config("envelope-dqn", "B", episodes=3, seeds=[0], settings={"agent.n_step_preferences": "behaviour"})
    with pytest.raises(ConfigError, match="n_step_preferences"):
        api.build_config("td3", "B", episodes=3, seeds=[0], settings={"agent.n_step_preferences": "behaviour"})
    with pytest.raises(ConfigError, match="all, behaviour, matched"):
        api.build_config("mo-td3", "B", episodes=3, seeds=[0], settings={"agent.n_step_preferences": "own"})
    with pytest.raises(ConfigError, match=r"agent\.n_step_tolerance.*> 0"):
        api.build_config("mo-td3", "B", episodes=3, seeds=[0], settings={"agent.n_step_tolerance": 0})
    with pytest.raises(ConfigError, match=r"'agent\.n_step_tolerance' is not a setting of td3"):
        api.build_config("td3", "B", episodes=3, seeds=[0], settings={"agent.n_step_tolerance": 0.3})


# ----------------------------------------------------------------------------- matched


def test_n_step_rows_hold_their_steps_one_by_one():
    b = rb.n_step_rows(_hand_replay(), jnp.asarray([0, 1, 2]), 3, 0.5, 2, chain=True)
    c = b.chain
    # row 0: 10 -> 11 -> 12 (row 2), then nothing written: step 2 repeats step 1
    # row 1: 20 -> 21 -> 22 (row 3, terminal); row 2: 11 -> 12 alone
    np.testing.assert_array_equal(np.asarray(c.obs[:, :, 0]), [[10, 11, 11], [20, 21, 21], [11, 11, 11]])
    np.testing.assert_array_equal(np.asarray(c.next_obs[:, :, 0]), [[11, 12, 12], [21, 22, 22], [12, 12, 12]])
    np.testing.assert_array_equal(np.asarray(c.reward[:, :, 0]), [[1, 3, 3], [2, 4, 4], [3, 3, 3]])
    np.testing.assert_array_equal(np.asarray(c.done), [[0, 0, 0], [0, 1, 1], [0, 0, 0]])
    np.testing.assert_array_equal(np.asarray(c.going), [[1, 1, 0], [1, 1, 0], [1, 0, 0]])
    assert rb.n_step_rows(_hand_replay(), jnp.asarray([0]), 3, 0.5, 2).chain is None


def _chain_replay():
    """One environment, one episode of four steps 0 -> 1 -> 2 -> 3 -> 4 (the last terminal),
    rewards 1, 2, 4, 8 (goal) and -1, -2, -4, -8 (smoothness); actions (0, 0), (0.1, 0),
    (0.9, 0), (0, 0)."""
    buf = rb.init(8, 1, 2)
    for t, (r, a) in enumerate(zip((1, 2, 4, 8), ((0, 0), (0.1, 0), (0.9, 0), (0, 0)), strict=True)):
        reward = np.asarray([r, 0, 0, -r], np.float32)
        buf = rb.add(buf, jnp.asarray([t], jnp.float32), jnp.asarray(a, jnp.float32), reward,
                     jnp.asarray([t + 1], jnp.float32), float(t == 3))
    return buf


def test_truncated_n_step_stops_before_the_first_step_not_followed():
    chain = rb.n_step_rows(_chain_replay(), jnp.asarray([0, 0, 0, 2]), 4, 0.5, 1, chain=True).chain
    follow = jnp.asarray([[True, True, True], [True, False, True], [False, True, True], [True, True, True]])
    b = rb.truncated_n_step(chain, follow, 0.5)
    # row 0, every step: 1 + 0.5 * 2 + 0.25 * 4 + 0.125 * 8 = 4, to 4 (terminal), gamma^4
    # row 0, step 2 refused: 1 + 0.5 * 2 = 2, to 2, gamma^2 (step 3, followed, comes after it)
    # row 0, step 1 refused: the one-step transition, 1, to 1, gamma
    # row 2: 4 + 0.5 * 8 = 8, to 4 (terminal): the episode's end stops it, not follow
    np.testing.assert_allclose(np.asarray(b.reward[:, 0]), [4, 2, 1, 8])
    np.testing.assert_allclose(np.asarray(b.reward[:, 3]), [-4, -2, -1, -8])
    np.testing.assert_array_equal(np.asarray(b.next_obs[:, 0]), [4, 2, 1, 4])
    np.testing.assert_array_equal(np.asarray(b.done), [1, 0, 0, 1])
    np.testing.assert_allclose(np.asarray(b.discount), [0.0625, 0.25, 0.5, 0.25])
    np.testing.assert_array_equal(np.asarray(b.obs[:, 0]), [0, 0, 0, 2])
    # the steps each row takes (row 2 from step 2: steps 2, 3, then the episode is over)
    np.testing.assert_array_equal(np.asarray(rb.steps_taken(chain, follow)),
                                  [[1, 1, 1, 1], [1, 1, 0, 0], [1, 0, 0, 0], [1, 1, 0, 0]])
    full = rb.n_step_rows(_chain_replay(), jnp.asarray([0, 2]), 4, 0.5, 1)  # all followed: n_step_rows' own
    np.testing.assert_allclose(np.asarray(full.reward[:, 0]), np.asarray(b.reward)[[0, 3], 0])
    np.testing.assert_allclose(np.asarray(full.discount), np.asarray(b.discount)[[0, 3]])


def test_matched_n_step_follows_while_the_stored_actions_are_the_preferences_own():
    from morlnav.agents.preferences import matched_n_step

    batch = rb.n_step_rows(_chain_replay(), jnp.asarray([0, 0]), 4, 0.5, 1, chain=True)
    w = jnp.asarray([[1.0, 0, 0, 0], [0.0, 1, 0, 0]])

    def policy(obs, w):  # preference 0 drives at 0.5 wherever it is, preference 1 at 0.2
        return jnp.broadcast_to(jnp.stack([0.5 - 0.3 * w[..., 1], 0 * w[..., 1]], axis=-1), obs.shape[:-1] + (2,))

    b = matched_n_step(batch, w, policy, 0.45, 0.5)
    # preference 0 (0.5): step 1's 0.1 (0.4 off) and step 2's 0.9 (0.4) are within 0.45, step 3's 0 is not
    #   1 + 0.5 * 2 + 0.25 * 4 = 3, to 3, gamma^3
    # preference 1 (0.2): step 1's 0.1 is, step 2's 0.9 (0.7 off) is not: 1 + 0.5 * 2 = 2, to 2, gamma^2
    np.testing.assert_allclose(np.asarray(b.reward[:, 0]), [3, 2])
    np.testing.assert_array_equal(np.asarray(b.next_obs[:, 0]), [3, 2])
    np.testing.assert_allclose(np.asarray(b.discount), [0.125, 0.25])
    assert b.chain is None


def test_mo_td3_critic_loss_with_matched_returns_by_hand():
    cfg = mo_td3.MOTD3Settings(hidden=(8, 8), batch_size=1, buffer_size=16, warmup_steps=0, gamma=0.5,
                               critic_loss="mse", n_step=4, n_step_preferences="matched", n_step_tolerance=0.45,
                               relabel_weights=1)
    agent = make_agent("mo-td3", cfg)
    state = agent.init(jax.random.PRNGKey(0))
    c, a = state.critics[0], state.actor_target
    state = state._replace(critics=(_constant_critic(c, 1.0), _constant_critic(c, 1.0)),
                           critics_target=(_constant_critic(c, 2.0), _constant_critic(c, 2.0)))
    buf = _chain_replay()
    buf = buf._replace(obs=jnp.pad(buf.obs, ((0, 0), (0, 43))), next_obs=jnp.pad(buf.next_obs, ((0, 0), (0, 43))))
    batch = rb.n_step_rows(buf, jnp.asarray([0]), 4, 0.5, 1, chain=True)

    def losses(actor_bias):  # the target actor acts (tanh(b), 0) everywhere: its last bias b, nothing else
        net = jax.tree.map(np.zeros_like, a)
        net[-1]["b"] = jnp.asarray([np.arctanh(actor_bias), 0.0], jnp.float32)
        _, m = jax.jit(agent.update)(state._replace(actor_target=net), batch, jax.random.PRNGKey(1))
        return float(m["critic_loss"])

    # target actor at 0.5 (steps 1 and 2 matched, 3 not): y = [3, 0, 0, -3] + 0.125 * 2 = [3.25, .25, .25, -2.75]
    # each critic (Q = 1): squares [5.0625, .5625, .5625, 14.0625] / 4; two critics
    assert losses(0.5) == pytest.approx(2 * (5.0625 + 0.5625 + 0.5625 + 14.0625) / 4, rel=1e-5)
    # at 0.05 (step 1 matched, step 2's 0.9 not): y = [2, 0, 0, -2] + 0.25 * 2 = [2.5, .5, .5, -1.5]
    assert losses(0.05) == pytest.approx(2 * (2.25 + 0.25 + 0.25 + 6.25) / 4, rel=1e-5)


def test_envelope_targets_of_copies_at_their_own_next_states_by_hand():
    cfg = envelope_dqn.EnvelopeSettings(gamma=0.5)
    w = jnp.asarray([[1.0, 0, 0, 0], [0.0, 1, 0, 0]])
    q = jnp.asarray([  # (copy, preference j of the set, action, objective)
        [[[1.0, 0, 0, 0], [0, 3, 0, 0]], [[2, 0, 0, 0], [0, 0, 0, 0]]],  # copy 0's next state
        [[[5.0, 0, 0, 0], [0, 1, 0, 0]], [[0, 0, 0, 0], [0, 4, 0, 0]]],  # copy 1's
    ])
    r = jnp.asarray([[1.0, 0, 0, 0], [0, 1, 0, 0]])
    y = envelope_dqn.own_envelope_targets(cfg, w, q, q, r, jnp.zeros(2), jnp.asarray([0.5, 0.25]))
    # copy 0 (goal): best of 1, 0, 2, 0 is (j 1, a 0) -> [2, 0, 0, 0]; [1, 0, 0, 0] + 0.5 * it
    # copy 1 (safety): best of 0, 1, 0, 4 is (j 1, a 1) -> [0, 4, 0, 0]; [0, 1, 0, 0] + 0.25 * it
    np.testing.assert_allclose(np.asarray(y), [[2, 0, 0, 0], [0, 2, 0, 0]])
    y = envelope_dqn.own_envelope_targets(cfg, w, q, q, r, jnp.asarray([0.0, 1.0]), jnp.asarray([0.5, 0.25]))
    np.testing.assert_allclose(np.asarray(y[1]), [0, 1, 0, 0])  # terminal: the reward alone
    # copies sharing one next state: envelope_target's, at each copy's discount
    shared = jnp.stack([q[0], q[0]])
    y = envelope_dqn.own_envelope_targets(cfg, w, shared, shared, jnp.zeros((2, 4)), jnp.zeros(2), jnp.full(2, 0.5))
    np.testing.assert_allclose(np.asarray(y), np.asarray(envelope_dqn.envelope_target(cfg, w, q[0], q[0],
                                                                                       jnp.zeros(4), 0.0)))


def _index_chain_replay():
    """:func:`_chain_replay`'s episode with Envelope's stored actions, indices 1, 2, 0, 2,
    and 44-value observations (the step in the first)."""
    buf = rb.init(8, 44, 1)
    for t, (r, a) in enumerate(zip((1, 2, 4, 8), (1, 2, 0, 2), strict=True)):
        obs = np.zeros(44, np.float32)
        nxt = obs.copy()
        obs[0], nxt[0] = t, t + 1
        buf = rb.add(buf, jnp.asarray(obs), jnp.asarray([a], jnp.float32), np.asarray([r, 0, 0, -r], np.float32),
                     jnp.asarray(nxt), float(t == 3))
    return buf


def test_envelope_loss_with_matched_returns_by_hand():
    """Constant networks: the online one values every action at [1, 1, 1, 1], the target one
    action 2 at [2, 2, 2, 2] and the others at 0, so the target's greedy action is 2 under
    every preference. Stored actions 1, 2, 0, 2: a matched return follows step 1 and stops
    before step 2. Two relabelled copies; at 0 updates the homotopy's loss is the vector one."""
    def loss(**changed):
        cfg = envelope_dqn.EnvelopeSettings(hidden=(8, 8), batch_size=1, buffer_size=16, warmup_steps=0, gamma=0.5,
                                            dqn_loss="mse", relabel_weights=2, **changed)
        agent = make_agent("envelope-dqn", cfg)
        state = agent.init(jax.random.PRNGKey(0))
        online, target = (jax.tree.map(np.zeros_like, state.q) for _ in range(2))
        online[-1]["b"] = jnp.ones(20, jnp.float32)
        target[-1]["b"] = jnp.zeros(20, jnp.float32).at[8:12].set(2.0)  # action 2's four objectives
        batch = rb.n_step_rows(_index_chain_replay(), jnp.asarray([0]), cfg.n_step, 0.5, 1,
                               chain=cfg.n_step_preferences == "matched")
        _, m = jax.jit(agent.update)(state._replace(q=online, q_target=target), batch, jax.random.PRNGKey(1))
        return float(m["critic_loss"])

    # matched: 1 + 0.5 * 2 = 2 (goal), -2 (smoothness), to step 2, gamma^2: y = [2.5, .5, .5, -1.5] - Q [1, 1, 1, 1]
    assert loss(n_step=4, n_step_preferences="matched") == pytest.approx((2.25 + 0.25 + 0.25 + 6.25) / 4, rel=1e-5)
    # all three steps: 1 + 1 + 1 = 3, gamma^3: y = [3.25, .25, .25, -2.75]
    assert loss(n_step=3) == pytest.approx((5.0625 + 0.5625 + 0.5625 + 14.0625) / 4, rel=1e-5)
    # one step: 1 + 0.5 * 2: y = [2, 1, 1, 0]
    assert loss() == pytest.approx((1 + 0 + 0 + 1) / 4, rel=1e-5)


def test_the_loop_trains_the_multi_objective_agents_on_matched_returns():
    """The loop's batches carry their steps (``chain``) and each agent's update cuts them:
    updates on `empty` give finite critic losses."""
    params = make_params("empty", timeout=3.0)
    for name, settings in (("mo-td3", mo_td3.MOTD3Settings), ("mo-ddpg", mo_ddpg.MODDPGSettings),
                           ("envelope-dqn", envelope_dqn.EnvelopeSettings)):
        cfg = settings(hidden=(8, 8), batch_size=8, buffer_size=1000, warmup_steps=20, n_step=3,
                       n_step_preferences="matched")
        agent = make_agent(name, cfg)
        carries = jax.jit(jax.vmap(lambda s, a=agent, c=cfg: loop.init_carry(a, c, params, s, num_envs=2)))(
            jnp.arange(1))
        _, records = loop.make_chunk(agent, cfg, params, 60, num_envs=2)(carries, 10_000)
        ended = np.asarray(records.valid[0])
        losses = np.asarray(records.critic_loss[0])[ended]
        assert ended.sum() >= 2 and np.all(np.isfinite(losses[-1:])), name

