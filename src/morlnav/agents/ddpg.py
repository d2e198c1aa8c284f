"""DDPG: deterministic actor, one critic, soft targets, Ornstein-Uhlenbeck exploration.

The reference code's settings (the ``reference`` preset): actor 44 -> 512 -> 512 -> 2
(tanh); critic with a state and an action branch of 256 units concatenated, then 512;
Huber loss; OU noise theta 0.15, sigma 0.1; tau 0.003.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import optax

from morlnav.agents import noise
from morlnav.agents.base import (
    Agent,
    Algorithm,
    actor_optimiser,
    bootstrap_discount,
    optimiser,
    regression_loss,
    scalar_rewards,
    uniform_continuous,
)
from morlnav.agents.networks import actor_apply, critic_apply, critic_init, mlp_init, soft_update
from morlnav.settings import setting
from morlnav.sim.core import OBS_SIZE

ACT_DIM = 2


@dataclasses.dataclass(frozen=True)
class DDPGSettings(noise.NoiseSettings):
    """DDPG's settings: the shared ones, the exploration noise, and these."""

    actor_lr: float = setting(0.0, ge=0.0, note="0: the same as agent.lr")
    tau: float = setting(0.003, ge=0.0, le=1.0)  # Polyak averaging of the targets
    critic_loss: str = setting("huber", choices=("huber", "mse"))
    # n-step returns: each sampled transition followed through its episode's next n - 1
    # steps (:func:`morlnav.agents.replay.n_step_rows`), the target bootstrapped n steps on
    n_step: int = setting(1, ge=1, le=20)


class DDPGState(NamedTuple):
    actor: list
    critic: dict
    actor_target: list
    critic_target: dict
    actor_opt: optax.OptState
    critic_opt: optax.OptState
    noise: jax.Array  # (2,) OU state
    updates: jax.Array  # () int32


def td_target(cfg: DDPGSettings, q_next, reward, done, discount=None):
    """``r + gamma (1 - done) Q_target(s', mu_target(s'))``; with n-step returns ``r`` is
    the discounted sum and ``discount`` (``gamma^m``) replaces gamma."""
    return reward + bootstrap_discount(cfg, discount) * (1.0 - done) * q_next


def make(cfg: DDPGSettings, obs_size: int = OBS_SIZE) -> Agent:
    tx = optimiser(cfg)
    tx_actor = actor_optimiser(cfg)

    def init(key):
        k_a, k_c = jax.random.split(key)
        actor = mlp_init(k_a, [obs_size, *cfg.hidden, ACT_DIM])
        critic = critic_init(k_c, obs_size, ACT_DIM, cfg.hidden)
        return DDPGState(actor, critic, actor, critic, tx_actor.init(actor), tx.init(critic),
                         jnp.zeros(ACT_DIM, jnp.float32), jnp.int32(0))

    def explore(state, obs, key, step):
        return noise.explore(cfg, state, obs, key)

    def critic_loss_fn(critic, state, batch):
        q_next = critic_apply(state.critic_target, batch.next_obs, actor_apply(state.actor_target, batch.next_obs))
        y = td_target(cfg, q_next[:, 0], scalar_rewards(cfg, batch.reward), batch.done, batch.discount)
        q = critic_apply(critic, batch.obs, batch.action)[:, 0]
        return regression_loss(cfg.critic_loss, q, jax.lax.stop_gradient(y))

    def actor_loss_fn(actor, critic, batch):
        return -jnp.mean(critic_apply(critic, batch.obs, actor_apply(actor, batch.obs)))

    def update(state, batch, key):
        del key
        c_loss, c_grads = jax.value_and_grad(critic_loss_fn)(state.critic, state, batch)
        c_changes, critic_opt = tx.update(c_grads, state.critic_opt, state.critic)
        critic = optax.apply_updates(state.critic, c_changes)
        a_loss, a_grads = jax.value_and_grad(actor_loss_fn)(state.actor, critic, batch)
        a_changes, actor_opt = tx_actor.update(a_grads, state.actor_opt, state.actor)
        actor = optax.apply_updates(state.actor, a_changes)
        new = DDPGState(actor, critic, soft_update(state.actor_target, actor, cfg.tau),
                        soft_update(state.critic_target, critic, cfg.tau), actor_opt, critic_opt,
                        state.noise, state.updates + 1)
        return new, {"critic_loss": c_loss, "actor_loss": a_loss, "actor_updated": jnp.float32(1)}

    return Agent(
        name="ddpg", discrete=False, stored_action_dim=ACT_DIM, init=init, explore=explore,
        random_action=uniform_continuous, episode_start=noise.restart,
        update=update, policy_params=lambda s: s.actor, greedy=actor_apply,
        episode_state=("noise",),
    )


ALGORITHM = Algorithm("ddpg", make, DDPGSettings, relative_cost=1.2)
