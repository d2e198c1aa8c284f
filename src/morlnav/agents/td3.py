"""TD3: DDPG with twin critics, target-policy smoothing and a delayed actor.

The reference code's settings (the ``reference`` preset): the DDPG networks, two critics,
target noise N(0, 0.2) clipped to +-0.5, the actor and the targets updated every 2nd
critic update.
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
from morlnav.agents.ddpg import DDPGSettings
from morlnav.agents.networks import actor_apply, critic_apply, critic_init, mlp_init, soft_update
from morlnav.settings import setting
from morlnav.sim.core import MOVER_FEATURES, OBS_SIZE

ACT_DIM = 2


@dataclasses.dataclass(frozen=True)
class TD3Settings(DDPGSettings):
    """TD3's settings: DDPG's and these."""

    target_noise: float = setting(0.2, ge=0.0)  # target-policy smoothing: N(0, target_noise) ...
    target_noise_clip: float = setting(0.5, ge=0.0)  # ... clipped to +-target_noise_clip
    policy_delay: int = setting(2, ge=1)  # critic updates per actor (and target) update
    # A privileged critic: the critics also see every mover's position and velocity
    # (simulation only, :func:`morlnav.sim.core.mover_features`); the actor does not, so
    # the policy acts, and is exported, on the observation alone.
    critic_movers: bool = setting(False)


class TD3State(NamedTuple):
    actor: list
    critics: tuple  # (critic 1, critic 2)
    actor_target: list
    critics_target: tuple
    actor_opt: optax.OptState
    critic_opt: optax.OptState
    noise: jax.Array  # (2,) OU state
    updates: jax.Array  # () int32, critic updates taken


def smoothed_target_action(cfg: TD3Settings, target_action, key):
    """Target-policy smoothing: ``clip(mu'(s') + clip(N(0, s), -c, c), -1, 1)``."""
    eps = cfg.target_noise * jax.random.normal(key, target_action.shape)
    return jnp.clip(target_action + jnp.clip(eps, -cfg.target_noise_clip, cfg.target_noise_clip), -1.0, 1.0)


def td_target(cfg: TD3Settings, q1_next, q2_next, reward, done, discount=None):
    """Clipped double Q: ``r + gamma (1 - done) min(Q1'(s', a'), Q2'(s', a'))``; with
    n-step returns ``r`` is the discounted sum and ``discount`` (``gamma^m``) replaces gamma."""
    return reward + bootstrap_discount(cfg, discount) * (1.0 - done) * jnp.minimum(q1_next, q2_next)


def actor_due(cfg: TD3Settings, updates):
    """Whether the critic update numbered ``updates`` (1-based) also updates the actor."""
    return updates % cfg.policy_delay == 0


def delayed_actor_step(cfg: TD3Settings, tx_actor, state, loss_fn, *loss_args):
    """TD3's delayed step: the actor minimises ``loss_fn(actor, critic_1, *loss_args)``,
    then the actor and both critics' targets move by Polyak averaging. ``state`` has the
    fields ``actor, actor_opt, actor_target, critics, critics_target``."""
    a_loss, grads = jax.value_and_grad(loss_fn)(state.actor, state.critics[0], *loss_args)
    changes, actor_opt = tx_actor.update(grads, state.actor_opt, state.actor)
    actor = optax.apply_updates(state.actor, changes)
    state = state._replace(
        actor=actor, actor_opt=actor_opt,
        actor_target=soft_update(state.actor_target, actor, cfg.tau),
        critics_target=soft_update(state.critics_target, state.critics, cfg.tau),
    )
    return state, a_loss


def critic_extra(cfg: TD3Settings, n_movers: int) -> int:
    """The values a privileged critic sees beyond the observation (0 without ``critic_movers``)."""
    return MOVER_FEATURES * n_movers if cfg.critic_movers else 0


def actor_view(obs_size: int, obs):
    """What the actor sees of a stored observation: its first ``obs_size`` values (the
    observation itself, without a privileged critic's extra inputs)."""
    return obs[..., :obs_size]


def make(cfg: TD3Settings, obs_size: int = OBS_SIZE, n_movers: int = 0) -> Agent:
    tx = optimiser(cfg)
    tx_actor = actor_optimiser(cfg)
    extra = critic_extra(cfg, n_movers)
    critic_size = obs_size + extra

    def init(key):
        k_a, k_c1, k_c2 = jax.random.split(key, 3)
        actor = mlp_init(k_a, [obs_size, *cfg.hidden, ACT_DIM])
        critics = tuple(critic_init(k, critic_size, ACT_DIM, cfg.hidden) for k in (k_c1, k_c2))
        return TD3State(actor, critics, actor, critics, tx_actor.init(actor), tx.init(critics),
                        jnp.zeros(ACT_DIM, jnp.float32), jnp.int32(0))

    def explore(state, obs, key, step):
        return noise.explore(cfg, state, obs, key)

    def critic_loss_fn(critics, state, batch, key):
        a_next = smoothed_target_action(cfg, actor_apply(state.actor_target, actor_view(obs_size, batch.next_obs)),
                                        key)
        q1n = critic_apply(state.critics_target[0], batch.next_obs, a_next)[:, 0]
        q2n = critic_apply(state.critics_target[1], batch.next_obs, a_next)[:, 0]
        y = jax.lax.stop_gradient(td_target(cfg, q1n, q2n, scalar_rewards(cfg, batch.reward), batch.done,
                                            batch.discount))
        q1 = critic_apply(critics[0], batch.obs, batch.action)[:, 0]
        q2 = critic_apply(critics[1], batch.obs, batch.action)[:, 0]
        return regression_loss(cfg.critic_loss, q1, y) + regression_loss(cfg.critic_loss, q2, y)

    def actor_loss_fn(actor, critic1, batch):
        return -jnp.mean(critic_apply(critic1, batch.obs, actor_apply(actor, actor_view(obs_size, batch.obs))))

    def actor_step(state, batch):
        return delayed_actor_step(cfg, tx_actor, state, actor_loss_fn, batch)

    def update(state, batch, key):
        c_loss, grads = jax.value_and_grad(critic_loss_fn)(state.critics, state, batch, key)
        changes, critic_opt = tx.update(grads, state.critic_opt, state.critics)
        state = state._replace(critics=optax.apply_updates(state.critics, changes), critic_opt=critic_opt,
                               updates=state.updates + 1)
        due = actor_due(cfg, state.updates)
        state, a_loss = jax.lax.cond(due, actor_step, lambda s, b: (s, jnp.float32(jnp.nan)), state, batch)
        return state, {"critic_loss": c_loss, "actor_loss": a_loss, "actor_updated": due.astype(jnp.float32)}

    return Agent(
        name="td3", discrete=False, stored_action_dim=ACT_DIM, init=init, explore=explore,
        random_action=uniform_continuous, episode_start=noise.restart,
        update=update, policy_params=lambda s: s.actor, greedy=actor_apply,
        episode_state=("noise",), critic_extra=extra,
    )


ALGORITHM = Algorithm("td3", make, TD3Settings, relative_cost=1.5)
