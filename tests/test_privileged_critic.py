"""The privileged critic (``agent.critic_movers``): the critics see the movers, the actor does not.

The movers' features against a hand-worked pose, the networks' input sizes, TD3's critic
loss by hand with a critic that reads the extra inputs, the replay rows the training loop
stores, and a tiny run whose exported policy takes the observation alone.
"""

from __future__ import annotations

import dataclasses
import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import TINY

from morlnav import api
from morlnav.agents import make_agent
from morlnav.agents.replay import Batch
from morlnav.agents.td3 import TD3Settings
from morlnav.deploy.export import export_policy
from morlnav.runs import ConfigError
from morlnav.runs.policy import agent_states_from_checkpoint, load_policy
from morlnav.sim import core
from morlnav.sim.params import make_params
from morlnav.sim.stage import Mover, Stage
from morlnav.train import loop

# One mover on a closed loop: (1, 0) -> (2, 0) in 10 s, back in 10 s: 0.1 m/s along +x, then -x.
SHUTTLE = Stage(name="shuttle", movers=(Mover("m", 0.1, 20.0, ((0.0, 1.0, 0.0), (10.0, 2.0, 0.0),
                                                                (20.0, 1.0, 0.0))),))
TD3_CFG = TD3Settings(hidden=(8, 8), batch_size=4, buffer_size=16, warmup_steps=0, gamma=0.5, tau=0.25,
                      critic_loss="mse", critic_movers=True)


def _state(params, pos, heading, time):
    _, state = core.reset(jax.random.PRNGKey(0), params)
    return state._replace(pos=jnp.asarray(pos, jnp.float32), heading=jnp.float32(heading),
                          mover_phase=jnp.zeros(1, jnp.float32), time=jnp.float32(time))


def test_the_movers_features_are_their_position_and_velocity_in_the_robot_frame():
    params = make_params(SHUTTLE, random_mover_phase=False)
    # The robot at the origin facing +y (ahead = world +y, left = world -x). At t = 0 the
    # mover is at (1, 0), going +x at 0.1 m/s: 1 m to the robot's right, moving to its right.
    # position (0, -1) / 3.5 = (0, -0.285714); velocity (0, -0.1) / 0.5 = (0, -0.2).
    f = np.asarray(core.mover_features(params, _state(params, (0.0, 0.0), math.pi / 2, 0.0)))
    np.testing.assert_allclose(f, [0.0, -1 / 3.5, 0.0, -0.2], atol=1e-5)
    # At t = 15 s it is at (1.5, 0) on its way back (-x); the robot at (1, 1) facing +x:
    # position (0.5, -1) / 3.5; velocity (-0.1, 0) / 0.5 = (-0.2, 0).
    f = np.asarray(core.mover_features(params, _state(params, (1.0, 1.0), 0.0, 15.0)))
    np.testing.assert_allclose(f, [0.5 / 3.5, -1 / 3.5, -0.2, 0.0], atol=1e-5)
    # Beyond 3.5 m the position is clipped: at t = 10 s the mover is at (2, 0), turning back
    # (the velocity is that of the step ahead, -x); the robot at (-2.3, 0) facing +x sees it
    # 4.3 m ahead: 4.3 / 3.5 -> 1.
    f = np.asarray(core.mover_features(params, _state(params, (-2.3, 0.0), 0.0, 10.0)))
    np.testing.assert_allclose(f, [1.0, 0.0, -0.2, 0.0], atol=1e-5)
    empty = make_params("empty")
    assert core.mover_features(empty, _state(empty, (0.0, 0.0), 0.0, 0.0)).shape == (0,)


@pytest.mark.parametrize("algo, actor_in, critic_in", [("td3", 44, 44 + 24), ("mo-td3", 48, 48 + 24)])
def test_the_critics_take_the_movers_and_the_actor_the_observation_alone(algo, actor_in, critic_in):
    agent = make_agent(algo, TD3_CFG, n_movers=6)  # stage B's six movers, four values each
    assert agent.critic_extra == 24
    state = agent.init(jax.random.PRNGKey(0))
    assert state.actor[0]["w"].shape[0] == actor_in
    assert all(c["state"]["w"].shape[0] == critic_in for c in state.critics)
    plain = make_agent(algo, dataclasses.replace(TD3_CFG, critic_movers=False), n_movers=6)
    assert plain.critic_extra == 0 and plain.init(jax.random.PRNGKey(0)).critics[0]["state"]["w"].shape[0] == actor_in


def test_td3_critic_loss_by_hand_with_a_critic_that_reads_the_movers():
    """Critic 2's target reads the first extra input; the actor target takes the first 44
    values (it would not even accept the 68)."""
    agent = make_agent("td3", TD3_CFG, n_movers=6)
    state = agent.init(jax.random.PRNGKey(0))

    def critic(c, bias, reads_extra=False):
        c = jax.tree.map(np.zeros_like, c)
        if reads_extra:  # Q = bias + relu(relu(x[44])): the state branch's unit 0 passed through the trunk
            c["state"]["w"][44, 0] = 1.0
            c["trunk"][0]["w"][0, 0] = 1.0
            c["trunk"][1]["w"][0, 0] = 1.0
        c["trunk"][-1]["b"] = np.array([bias], np.float32)
        return jax.tree.map(jnp.asarray, c)

    template = jax.tree.map(np.asarray, state.critics[0])
    state = state._replace(critics=(critic(template, 1.0), critic(template, 2.0)),
                           critics_target=(critic(template, 3.0), critic(template, 1.0, reads_extra=True)))
    obs = np.linspace(-1.0, 1.0, 4 * 68, dtype=np.float32).reshape(4, 68)
    next_obs = np.roll(obs, 7, axis=1) * 0.9
    next_obs[:, 44] = [0.5, 1.0, 0.0, 4.0]  # the first mover value of each next state
    batch = Batch(jnp.asarray(obs), jnp.asarray([[0.5, -0.5], [-0.9, 0.2], [0.0, 1.0], [0.7, 0.7]], jnp.float32),
                  jnp.asarray([[1.0, 0, 0, 0], [0, 0.5, 0, 0], [-1.0, 0, 0, 0], [0.5, 0.5, 0.5, 0.5]], jnp.float32),
                  jnp.asarray(next_obs), jnp.asarray([0.0, 0.0, 1.0, 0.0], jnp.float32))
    _, m = jax.jit(agent.update)(state, batch, jax.random.PRNGKey(5))
    # Q1' = 3, Q2' = 1 + [0.5, 1, 0, 4] = [1.5, 2, 1, 5] -> min [1.5, 2, 1, 3]
    # r = [1, 0.5, -1, 2], done [0, 0, 1, 0], gamma 0.5: y = [1.75, 1.5, -1, 3.5]
    # critic 1 (Q = 1): errors [0.75, 0.5, -2, 2.5] -> sq [0.5625, 0.25, 4, 6.25] -> mean 2.765625
    # critic 2 (Q = 2): errors [-0.25, -0.5, -3, 1.5] -> sq [0.0625, 0.25, 9, 2.25] -> mean 2.890625
    assert float(m["critic_loss"]) == pytest.approx(5.65625, rel=1e-5)


def test_the_loop_stores_each_observation_with_the_movers_of_its_state():
    params = make_params("B")
    agent = make_agent("td3", TD3_CFG, n_movers=params.n_movers)
    carries = jax.vmap(lambda s: loop.init_carry(agent, TD3_CFG, params, s))(jnp.arange(1))
    assert carries.run.replay.obs.shape[-1] == 44 + 24
    before = jax.tree.map(lambda x: x[0], carries.run)
    after, _ = jax.jit(loop.make_step(agent, TD3_CFG, params))(carries, 10)
    after = jax.tree.map(lambda x: x[0], after.run)
    stored, stored_next = np.asarray(after.replay.obs[0]), np.asarray(after.replay.next_obs[0])
    np.testing.assert_array_equal(stored[:44], np.asarray(before.obs))
    np.testing.assert_allclose(stored[44:], np.asarray(core.mover_features(params, before.env_state)), atol=1e-6)
    np.testing.assert_array_equal(stored_next[:44], np.asarray(after.obs))  # the episode goes on
    np.testing.assert_allclose(stored_next[44:], np.asarray(core.mover_features(params, after.env_state)),
                               atol=1e-6)
    assert not np.allclose(stored[44:], stored_next[44:])  # the movers moved


def test_a_run_with_a_privileged_critic_exports_a_policy_of_the_observation_alone(tmp_path):
    cfg = api.build_config("mo-td3", "B", episodes=3, seeds=[0], settings={**TINY, "agent.critic_movers": True})
    run = api.train(cfg, tmp_path / "run", progress=False)
    _, agent, states = agent_states_from_checkpoint(run)
    assert agent.critic_extra == 24 and states.critics[0]["state"]["w"].shape[1:] == (44 + 4 + 24, 4)
    _, _, params = load_policy(run)
    assert params["net"][0]["w"].shape[1:] == (44 + 4, 8)
    out = export_policy(run, tmp_path / "export")
    assert json.loads((out / "policy.json").read_text())["observation"]["size"] == 44


def test_critic_movers_is_refused_where_the_critic_is_the_policy():
    with pytest.raises(ConfigError, match="critic_movers"):
        api.build_config("dqn", "B", episodes=3, seeds=[0], settings={"agent.critic_movers": True})
