"""MO-DDPG: one preference-conditioned DDPG for every trade-off of the four objectives.

Actor ``pi(s, w)``, one critic ``Q(s, a, w)`` in R^N_OBJECTIVES (``w`` appended to the state
input, or with ``conditioning: film`` scaling and shifting their hidden layers); ``w`` drawn per episode from the
whole simplex; each sampled transition relabelled with ``relabel_weights`` fresh
preferences; vector target ``r + gamma (1 - done) Q'(s', pi'(s', w), w)``; the actor
maximises ``w . Q`` (scaled components unscaled by :func:`~morlnav.agents.preferences.scalarise`).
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
    MultiObjectiveActorCriticSettings,
    actor_optimiser,
    bootstrap_discount,
    optimiser,
    regression_loss,
    uniform_continuous,
    vector_rewards,
)
from morlnav.agents.ddpg import DDPGSettings
from morlnav.agents.networks import (
    actor_apply,
    actor_init,
    conditioned_actor_apply,
    critic_apply,
    critic_init,
    soft_update,
    with_weights,
)
from morlnav.agents.preferences import N_OBJECTIVES, matched_n_step, relabel, sample_weights, scalarise
from morlnav.sim.core import OBS_SIZE

ACT_DIM = 2


@dataclasses.dataclass(frozen=True)
class MODDPGSettings(DDPGSettings, MultiObjectiveActorCriticSettings):
    """MO-DDPG's settings: DDPG's and the multi-objective ones."""


class MODDPGState(NamedTuple):
    actor: list
    critic: dict  # Q(s, a, w) in R^4
    actor_target: list
    critic_target: dict
    actor_opt: optax.OptState
    critic_opt: optax.OptState
    noise: jax.Array  # (2,) OU state
    updates: jax.Array  # () int32
    w: jax.Array  # (4,) this episode's preference


def td_target(cfg: MODDPGSettings, q_next, reward, done, discount=None):
    """The vector target ``r + gamma (1 - done) Q'(s', pi'(s', w), w)``, rows of N_OBJECTIVES;
    with n-step returns ``r`` is the discounted sum and ``discount`` (``gamma^m``) replaces gamma."""
    return reward + (bootstrap_discount(cfg, discount) * (1.0 - done))[..., None] * q_next


def make(cfg: MODDPGSettings, obs_size: int = OBS_SIZE) -> Agent:
    in_dim = obs_size + N_OBJECTIVES  # the observation, then the preference
    tx = optimiser(cfg)
    tx_actor = actor_optimiser(cfg)

    def init(key):
        k_a, k_c, k_w = jax.random.split(key, 3)
        actor = actor_init(k_a, in_dim, cfg.hidden, ACT_DIM, film_dim=cfg.film_dim)
        critic = critic_init(k_c, in_dim, ACT_DIM, cfg.hidden, out_dim=N_OBJECTIVES, film_dim=cfg.film_dim)
        return MODDPGState(actor, critic, actor, critic, tx_actor.init(actor), tx.init(critic),
                           jnp.zeros(ACT_DIM, jnp.float32), jnp.int32(0),
                           sample_weights(k_w, alpha=cfg.preference_alpha))

    def explore(state, obs, key, step):
        return noise.explore(cfg, state, with_weights(obs, state.w), key)

    def episode_start(state, key):
        return noise.restart_with_preference(state, key, cfg.preference_alpha)

    def critic_loss_fn(critic, state, batch, w):
        sw_next = with_weights(batch.next_obs, w)
        q_next = critic_apply(state.critic_target, sw_next, actor_apply(state.actor_target, sw_next))
        y = td_target(cfg, q_next, vector_rewards(cfg, batch.reward), batch.done, batch.discount)
        q = critic_apply(critic, with_weights(batch.obs, w), batch.action)
        return regression_loss(cfg.critic_loss, q, jax.lax.stop_gradient(y))

    def actor_loss_fn(actor, critic, batch, w):
        sw = with_weights(batch.obs, w)
        return -jnp.mean(scalarise(w, critic_apply(critic, sw, actor_apply(actor, sw)), cfg.component_scale))

    def update(state, batch, key):
        batch, w = relabel(key, batch, cfg.relabel_weights, cfg.preference_alpha)
        if batch.chain is not None:  # n_step_preferences: matched
            batch = matched_n_step(batch, w, lambda o, w: actor_apply(state.actor_target, with_weights(o, w)),
                                   cfg.n_step_tolerance, cfg.gamma)
        c_loss, c_grads = jax.value_and_grad(critic_loss_fn)(state.critic, state, batch, w)
        c_changes, critic_opt = tx.update(c_grads, state.critic_opt, state.critic)
        critic = optax.apply_updates(state.critic, c_changes)
        a_loss, a_grads = jax.value_and_grad(actor_loss_fn)(state.actor, critic, batch, w)
        a_changes, actor_opt = tx_actor.update(a_grads, state.actor_opt, state.actor)
        actor = optax.apply_updates(state.actor, a_changes)
        new = MODDPGState(actor, critic, soft_update(state.actor_target, actor, cfg.tau),
                          soft_update(state.critic_target, critic, cfg.tau), actor_opt, critic_opt,
                          state.noise, state.updates + 1, state.w)
        return new, {"critic_loss": c_loss, "actor_loss": a_loss, "actor_updated": jnp.float32(1)}

    return Agent(
        name="mo-ddpg", discrete=False, stored_action_dim=ACT_DIM, init=init, explore=explore,
        random_action=uniform_continuous, episode_start=episode_start, update=update,
        policy_params=lambda s: {"net": s.actor, "w": s.w}, greedy=conditioned_actor_apply,
        objectives=N_OBJECTIVES, preference=lambda s: s.w,
        episode_state=("noise", "w"), stores_preference=cfg.stores_preference,
    )


ALGORITHM = Algorithm("mo-ddpg", make, MODDPGSettings, extends="ddpg", multi_objective=True,
                      relative_cost=2.0)
