"""FiLM conditioning (``agent.conditioning: film``, MO-TD3 and MO-DDPG): the networks read the
observation alone and the preference scales and shifts each hidden layer.

The actor's and the critic's forward passes against hand-worked numbers, the shapes the
agents build, a tiny run of each that trains, evaluates at two preferences and is refused
by export with nothing written, and the setting refused where it means nothing.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from morlnav import api
from morlnav.agents import make_agent, mo_td3
from morlnav.agents.base import with_preference
from morlnav.agents.networks import actor_apply, critic_apply, critic_init, is_film
from morlnav.deploy.export import ExportError, export_policy
from morlnav.runs import ConfigError, load_policy
from morlnav.sim.core import OBS_SIZE


def _layer(w, b):
    return {"w": jnp.asarray(w, jnp.float32), "b": jnp.asarray(b, jnp.float32)}


def test_a_film_actor_scales_and_shifts_its_hidden_layer_by_the_preference():
    """One observation input, a preference of two, one hidden layer of two units, one output."""
    actor = {"layers": [_layer([[1.0, -1.0]], [0.0, 0.5]), _layer([[1.0], [2.0]], [0.1])],
             # rows: the preference's two weights; columns: gamma (2 units), then beta (2 units)
             "film": [_layer([[0.5, 0.0, 0.0, 1.0], [0.0, 0.0, -1.0, 0.0]], [0.0] * 4)]}
    assert is_film(actor)
    # pre-activation [2, -1.5]; w = (1, 0): gamma [0.5, 0], beta [0, 1] -> relu([3, -0.5]) = [3, 0] -> 3.1
    a = actor_apply(actor, jnp.asarray([2.0, 1.0, 0.0]))
    np.testing.assert_allclose(np.asarray(a), [np.tanh(3.1)], rtol=1e-6)
    # w = (0, 1): gamma 0, beta [-1, 0] -> relu([1, -1.5]) = [1, 0] -> 1.1
    a = actor_apply(actor, jnp.asarray([2.0, 0.0, 1.0]))
    np.testing.assert_allclose(np.asarray(a), [np.tanh(1.1)], rtol=1e-6)
    # the preference does nothing through the layers themselves: zero modulation, the same action for any w
    still = {**actor, "film": [_layer(np.zeros((2, 4)), np.zeros(4))]}
    np.testing.assert_allclose(np.asarray(actor_apply(still, jnp.asarray([2.0, 1.0, 0.0]))),
                               np.asarray(actor_apply(still, jnp.asarray([2.0, 0.0, 1.0]))))


def test_a_film_critic_modulates_its_joined_branches_and_its_trunk():
    """State 1 + a preference of 1, action 1, hidden (2, 2), two outputs; c is the preference."""
    critic = {
        "state": _layer([[1.0]], [0.0]),
        "action": _layer([[2.0]], [0.0]),
        "trunk": [_layer(np.eye(2), [0.0, 0.0]), _layer([[1.0, 0.0], [1.0, 1.0]], [0.0, 0.0])],
        # joined [obs, 2a]: gamma [c, 0], beta [0, -c]; trunk hidden: gamma [0, c], beta [c, 0]
        "film": [_layer([[1.0, 0.0, 0.0, -1.0]], [0.0] * 4), _layer([[0.0, 1.0, 1.0, 0.0]], [0.0] * 4)],
    }
    # obs 1, a 1, c 0.5: h0 = relu([1.5 * 1, 2 - 0.5]) = [1.5, 1.5]; h1 = relu([1.5 + 0.5, 1.5 * 1.5]) = [2, 2.25]
    q = critic_apply(critic, jnp.asarray([1.0, 0.5]), jnp.asarray([1.0]))
    np.testing.assert_allclose(np.asarray(q), [4.25, 2.25], rtol=1e-6)
    # a 0.1: h0 = relu([1.5, 0.2 - 0.5]) = [1.5, 0]; h1 = [2, 0]
    q = critic_apply(critic, jnp.asarray([1.0, 0.5]), jnp.asarray([0.1]))
    np.testing.assert_allclose(np.asarray(q), [2.0, 0.0], rtol=1e-6)


def test_the_plain_critic_is_what_it_was_and_the_film_one_reads_the_state_without_the_preference():
    key = jax.random.PRNGKey(3)
    plain, film = critic_init(key, 10, 2, (8, 8), 4), critic_init(key, 10, 2, (8, 8), 4, film_dim=4)
    assert not is_film(plain) and set(plain) == {"state", "action", "trunk"}
    assert plain["state"]["w"].shape == (10, 4) and film["state"]["w"].shape == (6, 4)
    # the same keys for the shared layers: FiLM adds layers, it does not reshuffle the others
    np.testing.assert_array_equal(np.asarray(plain["action"]["w"]), np.asarray(film["action"]["w"]))
    assert [f["w"].shape for f in film["film"]] == [(4, 16), (4, 16)]
    assert all(float(jnp.abs(f["b"]).max()) == 0.0 for f in film["film"])  # 1 + gamma starts near 1, beta near 0


@pytest.mark.parametrize("algo", ["mo-td3", "mo-ddpg"])
def test_a_film_agent_builds_film_networks_of_the_observation_alone(algo):
    cfg = api.build_config(algo, "B", episodes=3, seeds=[0], settings={"agent.hidden": [8, 8],
                                                                         "agent.conditioning": "film"}).agent
    state = make_agent(algo, cfg).init(jax.random.PRNGKey(0))
    assert is_film(state.actor) and state.actor["layers"][0]["w"].shape == (OBS_SIZE, 8)
    critics = state.critics if algo == "mo-td3" else (state.critic,)
    assert all(is_film(c) and c["state"]["w"].shape == (OBS_SIZE, 4) for c in critics)
    plain = make_agent(algo, api.build_config(algo, "B", episodes=3, seeds=[0],
                                              settings={"agent.hidden": [8, 8]}).agent).init(jax.random.PRNGKey(0))
    assert isinstance(plain.actor, list) and plain.actor[0]["w"].shape == (OBS_SIZE + 4, 8)


@pytest.mark.parametrize("algo", ["mo-td3", "mo-ddpg"])
def test_a_film_run_trains_acts_by_its_preference_and_is_not_exported(algo, tmp_path):
    settings = {"agent.hidden": [8, 8], "agent.buffer_size": 200, "agent.batch_size": 8, "agent.warmup_steps": 30,
                "env.timeout": 3.0, "train.tensorboard": False, "train.pareto_every": 0,
                "agent.conditioning": "film"}
    cfg = api.build_config(algo, "empty", episodes=4, seeds=[0], settings=settings)
    run = api.train(cfg, tmp_path / "run", progress=False)
    cfg, agent, params = load_policy(run)
    assert is_film(params["net"])
    obs = jnp.linspace(0.0, 1.0, OBS_SIZE)
    acts = [np.asarray(agent.greedy(jax.tree.map(lambda x: x[0], with_preference(params, w)), obs))
            for w in ((1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))]
    assert np.all(np.isfinite(acts)) and not np.allclose(acts[0], acts[1])
    with pytest.raises(ExportError, match="agent.conditioning film"):
        export_policy(run, tmp_path / "export")
    assert not (tmp_path / "export").exists()


def test_conditioning_is_refused_where_it_means_nothing_or_is_misspelt():
    with pytest.raises(ConfigError, match="conditioning"):
        api.build_config("td3", "B", episodes=3, seeds=[0], settings={"agent.conditioning": "film"})
    with pytest.raises(ConfigError, match="conditioning"):
        api.build_config("envelope-dqn", "B", episodes=3, seeds=[0], settings={"agent.conditioning": "film"})
    with pytest.raises(ConfigError, match="film"):
        api.build_config("mo-td3", "B", episodes=3, seeds=[0], settings={"agent.conditioning": "hyper"})
    assert mo_td3.MOTD3Settings().conditioning == "concat"  # the default: the preference as inputs
