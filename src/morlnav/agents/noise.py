"""Exploration noise for the continuous agents: Ornstein-Uhlenbeck or Gaussian."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from morlnav.agents.base import AgentSettings
from morlnav.agents.networks import actor_apply
from morlnav.agents.preferences import sample_weights
from morlnav.settings import setting


@dataclasses.dataclass(frozen=True)
class NoiseSettings(AgentSettings):
    """The exploration settings of a deterministic actor (DDPG, TD3 and their MO variants)."""

    exploration: str = setting("ou", choices=("ou", "gaussian"))
    ou_theta: float = setting(0.15, ge=0.0)
    ou_sigma: float = setting(0.1, ge=0.0)
    noise_sigma: float = setting(0.1, ge=0.0)  # gaussian exploration


def ou_step(cfg: NoiseSettings, x, key):
    """One Ornstein-Uhlenbeck step toward 0 (unit time step): ``x + theta (0 - x) + sigma N(0, 1)``."""
    return x - cfg.ou_theta * x + cfg.ou_sigma * jax.random.normal(key, x.shape)


def noisy_action(cfg: NoiseSettings, mean_action, noise_state, key):
    """The behaviour action, clipped to [-1, 1], and the new noise state (unchanged for Gaussian)."""
    if cfg.exploration == "ou":
        noise_state = ou_step(cfg, noise_state, key)
        noise = noise_state
    else:
        noise = cfg.noise_sigma * jax.random.normal(key, mean_action.shape)
    return jnp.clip(mean_action + noise, -1.0, 1.0), noise_state


def explore(cfg: NoiseSettings, state, obs, key):
    """The behaviour policy of an actor-critic state with ``actor`` and ``noise`` fields:
    ``(env_action, stored_action, state)`` (``obs`` is the actor's input: a
    preference-conditioned actor gets it with the weights appended)."""
    a, noise = noisy_action(cfg, actor_apply(state.actor, obs), state.noise, key)
    return a, a, state._replace(noise=noise)


def restart(state, key=None):
    """A new episode: the OU process starts again from 0."""
    del key
    return state._replace(noise=jnp.zeros_like(state.noise))


def restart_with_preference(state, key, alpha: float = 1.0):
    """A new episode of a preference-conditioned learner: OU restarted, a new preference
    ``w`` drawn from the whole simplex (Dirichlet ``alpha``)."""
    return restart(state)._replace(w=sample_weights(key, alpha=alpha))
