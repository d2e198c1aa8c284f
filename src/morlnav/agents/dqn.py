"""DQN for the five discrete actions: Q-network, hard-copied target, epsilon-greedy.

The reference code's settings (the ``reference`` preset): MLP 44 -> 512 -> 512 -> 5, MSE
loss, target copied every 1000 gradient steps, epsilon from 1.0 multiplied by 0.9995 per
environment step (counted from the end of warm-up) down to 0.05.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import optax

from morlnav.agents.base import (
    Agent,
    AgentSettings,
    Algorithm,
    bootstrap_discount,
    optimiser,
    regression_loss,
    restart_nothing,
    scalar_rewards,
)
from morlnav.agents.networks import hard_update, mlp_apply, mlp_init
from morlnav.settings import setting
from morlnav.sim.core import N_DISCRETE, OBS_SIZE, discrete_action

N_ACTIONS = N_DISCRETE


@dataclasses.dataclass(frozen=True)
class DQNSettings(AgentSettings):
    """DQN's settings: the shared ones and these."""

    target_update_every: int = setting(1000, ge=1)  # gradient steps between hard target copies
    eps_start: float = setting(1.0, ge=0.0, le=1.0)
    eps_decay: float = setting(0.9995, ge=0.0, le=1.0)  # per environment step after warm-up
    eps_end: float = setting(0.05, ge=0.0, le=1.0)
    dqn_loss: str = setting("mse", choices=("mse", "huber"))
    double_dqn: bool = setting(False)
    # n-step returns (Rainbow's): each sampled transition followed through its episode's next
    # n - 1 steps (:func:`morlnav.agents.replay.n_step_rows`), the target bootstrapped n steps on
    n_step: int = setting(1, ge=1, le=20)


class DQNState(NamedTuple):
    q: list
    q_target: list
    opt: optax.OptState
    updates: jax.Array  # () int32, gradient steps taken


def epsilon(cfg: DQNSettings, step):
    """Exploration rate at global environment ``step`` (warm-up steps do not decay it)."""
    t = jnp.maximum(jnp.asarray(step, jnp.float32) - cfg.warmup_steps, 0.0)
    return jnp.maximum(cfg.eps_end, cfg.eps_start * jnp.power(cfg.eps_decay, t))


def td_target(cfg: DQNSettings, q_target_next, q_online_next, reward, done, discount=None):
    """``r + gamma (1 - done) max_a Q_target(s', a)`` (double DQN: the online argmax); an
    n-step batch's own ``discount`` (``gamma^m`` per row) in place of ``gamma``."""
    if cfg.double_dqn:
        best = jnp.take_along_axis(q_target_next, jnp.argmax(q_online_next, -1)[..., None], -1)[..., 0]
    else:
        best = jnp.max(q_target_next, axis=-1)
    return reward + bootstrap_discount(cfg, discount) * (1.0 - done) * best


def make(cfg: DQNSettings, obs_size: int = OBS_SIZE) -> Agent:
    tx = optimiser(cfg)
    sizes = [obs_size, *cfg.hidden, N_ACTIONS]

    def init(key):
        q = mlp_init(key, sizes)
        return DQNState(q, q, tx.init(q), jnp.int32(0))

    def greedy_index(q, obs):
        return jnp.argmax(mlp_apply(q, obs), axis=-1)

    def greedy(q, obs):
        return discrete_action(greedy_index(q, obs))

    def explore(state, obs, key, step):
        k_coin, k_pick = jax.random.split(key)
        random_i = jax.random.randint(k_pick, (), 0, N_ACTIONS)
        i = jnp.where(jax.random.uniform(k_coin) < epsilon(cfg, step), random_i, greedy_index(state.q, obs))
        return discrete_action(i), i.astype(jnp.float32)[None], state

    def random_action(key):
        i = jax.random.randint(key, (), 0, N_ACTIONS)
        return discrete_action(i), i.astype(jnp.float32)[None]

    def loss_fn(q, q_target, batch):
        reward = scalar_rewards(cfg, batch.reward)
        y = td_target(cfg, mlp_apply(q_target, batch.next_obs), mlp_apply(q, batch.next_obs),
                      reward, batch.done, batch.discount)
        taken = batch.action[:, 0].astype(jnp.int32)
        pred = jnp.take_along_axis(mlp_apply(q, batch.obs), taken[:, None], -1)[:, 0]
        return regression_loss(cfg.dqn_loss, pred, jax.lax.stop_gradient(y))

    def update(state, batch, key):
        del key  # DQN's update is deterministic
        loss, grads = jax.value_and_grad(loss_fn)(state.q, state.q_target, batch)
        changes, opt = tx.update(grads, state.opt, state.q)
        q = optax.apply_updates(state.q, changes)
        updates = state.updates + 1
        # Hard copy every target_update_every gradient steps.
        q_target = hard_update(state.q_target, q, updates % cfg.target_update_every == 0)
        metrics = {"critic_loss": loss, "actor_loss": jnp.float32(jnp.nan), "actor_updated": jnp.float32(0)}
        return DQNState(q, q_target, opt, updates), metrics

    return Agent(
        name="dqn", discrete=True, stored_action_dim=1, init=init, explore=explore,
        random_action=random_action, episode_start=restart_nothing, update=update,
        policy_params=lambda s: s.q, greedy=greedy,
    )


ALGORITHM = Algorithm("dqn", make, DQNSettings)
