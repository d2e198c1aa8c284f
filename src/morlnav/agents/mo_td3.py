"""MO-TD3: one preference-conditioned TD3 for every trade-off of the four objectives.

- actor ``pi(s, w) -> a`` and twin critics ``Q_k(s, a, w)`` in R^N_OBJECTIVES (goal, safety, speed,
  smoothness): the TD3 networks with the preference ``w`` appended to the state input
  (``conditioning: film``: ``w`` scales and shifts their hidden layers instead);
- ``w`` is drawn per episode from the whole simplex (Dirichlet(1)) and steers exploration;
- each sampled transition is relabelled with ``relabel_weights`` fresh preferences (the
  replay stores no weight: a transition is valid evidence under every preference);
- the target is TD3's, with the pessimistic twin chosen by ``w . Q``: the *whole vector*
  of the twin whose scalarised value is smaller, not an elementwise minimum (which mixes
  the two critics into a vector neither of them predicts);
- the actor maximises ``w . Q_1(s, pi(s, w), w)``, delayed and smoothed as in TD3.

Scalarisations use ``w / component_scale`` (:func:`morlnav.agents.preferences.scalarise`)
so that ``w`` keeps its raw-unit meaning when components are scaled for learning.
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
from morlnav.agents.networks import (
    actor_apply,
    actor_init,
    conditioned_actor_apply,
    critic_apply,
    critic_init,
    with_weights,
)
from morlnav.agents.preferences import N_OBJECTIVES, matched_n_step, relabel, sample_weights, scalarise
from morlnav.agents.td3 import (
    TD3Settings,
    actor_due,
    actor_view,
    critic_extra,
    delayed_actor_step,
    smoothed_target_action,
)
from morlnav.sim.core import OBS_SIZE

ACT_DIM = 2


@dataclasses.dataclass(frozen=True)
class MOTD3Settings(TD3Settings, MultiObjectiveActorCriticSettings):
    """MO-TD3's settings: TD3's and the multi-objective ones."""


class MOTD3State(NamedTuple):
    actor: list
    critics: tuple  # (critic 1, critic 2), each Q(s, a, w) in R^4
    actor_target: list
    critics_target: tuple
    actor_opt: optax.OptState
    critic_opt: optax.OptState
    noise: jax.Array  # (2,) OU state
    updates: jax.Array  # () int32, critic updates taken
    w: jax.Array  # (4,) this episode's preference


def pessimistic_twin(w, q1, q2, component_scale):
    """Per row, the whole vector ``q1`` or ``q2`` whose ``w . Q`` is smaller (``q1`` on ties)."""
    first = scalarise(w, q1, component_scale) <= scalarise(w, q2, component_scale)
    return jnp.where(first[..., None], q1, q2)


def td_target(cfg: MOTD3Settings, w, q1_next, q2_next, reward, done, discount=None):
    """``r + gamma (1 - done) Q_k'(s', a', w)``, ``k`` the pessimistic twin by ``w . Q``; ``r`` (.., N_OBJECTIVES).
    With n-step returns ``r`` is the discounted sum and ``discount`` (``gamma^m``) replaces gamma."""
    bootstrap = bootstrap_discount(cfg, discount) * (1.0 - done)
    return reward + bootstrap[..., None] * pessimistic_twin(w, q1_next, q2_next, cfg.component_scale)


def make(cfg: MOTD3Settings, obs_size: int = OBS_SIZE, n_movers: int = 0) -> Agent:
    in_dim = obs_size + N_OBJECTIVES  # the observation, then the preference
    extra = critic_extra(cfg, n_movers)  # a privileged critic's inputs, after the observation
    tx = optimiser(cfg)
    tx_actor = actor_optimiser(cfg)
    n_relabel = cfg.relabel_weights

    def init(key):
        k_a, k_c1, k_c2, k_w = jax.random.split(key, 4)
        actor = actor_init(k_a, in_dim, cfg.hidden, ACT_DIM, film_dim=cfg.film_dim)
        critics = tuple(critic_init(k, in_dim + extra, ACT_DIM, cfg.hidden, out_dim=N_OBJECTIVES,
                                    film_dim=cfg.film_dim)
                        for k in (k_c1, k_c2))
        return MOTD3State(actor, critics, actor, critics, tx_actor.init(actor), tx.init(critics),
                          jnp.zeros(ACT_DIM, jnp.float32), jnp.int32(0),
                          sample_weights(k_w, alpha=cfg.preference_alpha))

    def explore(state, obs, key, step):
        return noise.explore(cfg, state, with_weights(obs, state.w), key)

    def episode_start(state, key):
        return noise.restart_with_preference(state, key, cfg.preference_alpha)

    def actor_input(obs, w):
        return with_weights(actor_view(obs_size, obs), w)

    def critic_loss_fn(critics, state, batch, w, key):
        sw_next = with_weights(batch.next_obs, w)
        a_next = smoothed_target_action(cfg, actor_apply(state.actor_target, actor_input(batch.next_obs, w)), key)
        q1n = critic_apply(state.critics_target[0], sw_next, a_next)
        q2n = critic_apply(state.critics_target[1], sw_next, a_next)
        y = jax.lax.stop_gradient(td_target(cfg, w, q1n, q2n, vector_rewards(cfg, batch.reward), batch.done,
                                            batch.discount))
        sw = with_weights(batch.obs, w)
        return sum(regression_loss(cfg.critic_loss, critic_apply(c, sw, batch.action), y) for c in critics)

    def actor_loss_fn(actor, critic1, batch, w):
        a = actor_apply(actor, actor_input(batch.obs, w))
        return -jnp.mean(scalarise(w, critic_apply(critic1, with_weights(batch.obs, w), a), cfg.component_scale))

    def actor_step(state, batch, w):
        return delayed_actor_step(cfg, tx_actor, state, actor_loss_fn, batch, w)

    def update(state, batch, key):
        k_w, k_noise = jax.random.split(key)
        batch, w = relabel(k_w, batch, n_relabel, cfg.preference_alpha)
        if batch.chain is not None:  # n_step_preferences: matched
            batch = matched_n_step(batch, w, lambda o, w: actor_apply(state.actor_target, actor_input(o, w)),
                                   cfg.n_step_tolerance, cfg.gamma)
        c_loss, grads = jax.value_and_grad(critic_loss_fn)(state.critics, state, batch, w, k_noise)
        changes, critic_opt = tx.update(grads, state.critic_opt, state.critics)
        state = state._replace(critics=optax.apply_updates(state.critics, changes), critic_opt=critic_opt,
                               updates=state.updates + 1)
        due = actor_due(cfg, state.updates)
        state, a_loss = jax.lax.cond(due, actor_step, lambda s, b, w: (s, jnp.float32(jnp.nan)), state, batch, w)
        return state, {"critic_loss": c_loss, "actor_loss": a_loss, "actor_updated": due.astype(jnp.float32)}

    return Agent(
        name="mo-td3", discrete=False, stored_action_dim=ACT_DIM, init=init, explore=explore,
        random_action=uniform_continuous, episode_start=episode_start, update=update,
        policy_params=lambda s: {"net": s.actor, "w": s.w}, greedy=conditioned_actor_apply,
        objectives=N_OBJECTIVES, preference=lambda s: s.w,
        episode_state=("noise", "w"), stores_preference=cfg.stores_preference, critic_extra=extra,
    )


ALGORITHM = Algorithm("mo-td3", make, MOTD3Settings, extends="td3", multi_objective=True,
                      relative_cost=5.0)
