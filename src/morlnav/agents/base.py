"""What every agent offers the training loop, and the settings they share.

An agent is a bundle of pure functions built from an :class:`AgentConfig` (see
:func:`morlnav.agents.make_agent`); its state is a pytree. The loop never looks inside it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax


@dataclasses.dataclass(frozen=True)
class AgentConfig:
    """Learning settings (the ``agent:`` section of a run's config).

    Keys that an algorithm does not use are ignored by it (DQN has no actor; DDPG and TD3
    have no epsilon). The defaults are the reference code's (SPEC §4).
    """

    hidden: tuple[int, ...] = (512, 512)
    batch_size: int = 128
    buffer_size: int = 1_000_000
    gamma: float = 0.99
    lr: float = 0.003  # critic (and actor, unless actor_lr is set); AdamW
    actor_lr: float = 0.0  # 0: the same as lr
    weight_decay: float = 0.01  # AdamW's decoupled decay (PyTorch's default)
    max_grad_norm: float = 0.0  # 0: no clipping
    tau: float = 0.003
    warmup_steps: int = 25_000  # uniform random actions, no updates
    train_every: int = 1  # environment steps between rounds of updates
    gradient_steps: int = 1  # updates per round
    reward_scale: float = 1.0  # learning only; every logged return is in raw units
    # Multi-objective (MO-TD3, MO-DDPG, Envelope MO-DQN)
    component_scale: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0)  # per objective, on top of reward_scale
    relabel_weights: int = 2  # preferences each sampled transition is trained under (batch x this)
    homotopy_steps: int = 100_000  # Envelope: gradient steps for lambda to go from 0 to 1
    # DQN
    target_update_every: int = 1000  # gradient steps between hard target copies
    eps_start: float = 1.0
    eps_decay: float = 0.9995  # per environment step after warm-up
    eps_end: float = 0.05
    dqn_loss: str = "mse"  # mse | huber
    double_dqn: bool = False
    # DDPG and TD3
    critic_loss: str = "huber"  # huber | mse
    exploration: str = "ou"  # ou | gaussian
    ou_theta: float = 0.15
    ou_sigma: float = 0.1
    noise_sigma: float = 0.1  # gaussian exploration
    # TD3
    target_noise: float = 0.2
    target_noise_clip: float = 0.5
    policy_delay: int = 2


class Agent(NamedTuple):
    """The functions of one algorithm, closed over its config. All pure, jit-able.

    - ``init(key) -> state``
    - ``explore(state, obs, key, step) -> (env_action (2,), stored_action, state)``: the
      behaviour policy at global environment step ``step`` (after warm-up).
    - ``random_action(key) -> (env_action, stored_action)``: a warm-up action.
    - ``episode_start(state, key) -> state``: per-episode exploration state (OU noise
      restarted; a multi-objective agent draws the episode's preference).
    - ``update(state, batch, key) -> (state, metrics)``; metrics has ``critic_loss``,
      ``actor_loss`` and ``actor_updated`` (0/1).
    - ``policy_params(state)`` and ``greedy(policy_params, obs) -> env_action``: the
      deterministic policy, for evaluation and deployment. A multi-objective agent's
      policy parameters are ``{"net": ..., "w": (4,)}``: set ``w`` to choose the
      preference (:func:`with_preference`).
    - ``objectives``: 1 (scalar reward) or 4 (vector reward, preference-conditioned);
      ``preference(state) -> (4,)``: the preference of the current episode (multi-objective).
    """

    name: str
    discrete: bool
    stored_action_dim: int
    init: Callable
    explore: Callable
    random_action: Callable
    episode_start: Callable
    update: Callable
    policy_params: Callable
    greedy: Callable
    objectives: int = 1
    preference: Callable | None = None


def optimiser(cfg: AgentConfig, lr: float | None = None) -> optax.GradientTransformation:
    """AdamW at ``lr`` (default ``cfg.lr``), with global-norm clipping first when ``max_grad_norm > 0``."""
    adam = optax.adamw(cfg.lr if lr is None else lr, weight_decay=cfg.weight_decay)
    if cfg.max_grad_norm > 0:
        return optax.chain(optax.clip_by_global_norm(cfg.max_grad_norm), adam)
    return adam


def actor_optimiser(cfg: AgentConfig) -> optax.GradientTransformation:
    """The actor's optimiser: as the critic's, at ``actor_lr`` when that is set."""
    return optimiser(cfg, cfg.actor_lr if cfg.actor_lr > 0 else cfg.lr)


def regression_loss(kind: str, pred, target):
    """Mean Huber (delta 1, PyTorch's smooth L1) or mean squared error."""
    if kind == "huber":
        return jnp.mean(optax.huber_loss(pred, target, delta=1.0))
    return jnp.mean(jnp.square(pred - target))


def scalar_rewards(cfg: AgentConfig, reward_vectors):
    """The learning reward: the plain sum of the components (the scalar reward), scaled."""
    return cfg.reward_scale * jnp.sum(reward_vectors, axis=-1)


def with_preference(policy_params, w):
    """Multi-objective policy parameters (leading seed axis ``S``) set to the preference
    ``w`` (``(4,)``, the same for every seed, or ``(S, 4)``)."""
    net = policy_params["net"]
    n = jax.tree_util.tree_leaves(net)[0].shape[0]
    w = jnp.broadcast_to(jnp.asarray(w, jnp.float32), (n, 4))
    return {"net": net, "w": w}


def restart_nothing(state, key):
    """``episode_start`` of an agent without per-episode state."""
    del key
    return state


def vector_rewards(cfg: AgentConfig, reward_vectors):
    """The multi-objective learning reward: each component scaled by ``reward_scale`` times
    its ``component_scale``."""
    return cfg.reward_scale * jnp.asarray(cfg.component_scale, jnp.float32) * reward_vectors


def uniform_continuous(key) -> tuple[Any, Any]:
    a = jax.random.uniform(key, (2,), jnp.float32, -1.0, 1.0)
    return a, a
