"""What every agent offers the training loop, and the settings they share.

An agent is a bundle of pure functions built from its algorithm's settings (see
:func:`morlnav.agents.make_agent`); its state is a pytree. The loop never looks inside it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax

from morlnav.settings import setting
from morlnav.sim.rewards import N_OBJECTIVES, OBJECTIVES


@dataclasses.dataclass(frozen=True)
class AgentSettings:
    """The learning settings every algorithm has (the ``agent:`` section of a run's config).

    Each algorithm extends it with its own (:class:`morlnav.agents.dqn.DQNSettings`, ...);
    the defaults are the reference code's (docs/TRAINING.md).
    """

    hidden: tuple[int, ...] = setting((512, 512), item_ge=2, note="layer widths")
    batch_size: int = setting(128, ge=1)
    buffer_size: int = setting(1_000_000, ge=1)
    gamma: float = setting(0.99, ge=0.0, le=1.0)
    lr: float = setting(0.003, gt=0.0)  # AdamW; the critic's (and the actor's, unless actor_lr is set)
    weight_decay: float = setting(0.01, ge=0.0)  # AdamW's decoupled decay (PyTorch's default)
    max_grad_norm: float = setting(0.0, ge=0.0, note="0: no clipping")
    warmup_steps: int = setting(25_000, ge=0)  # uniform random actions, no updates
    train_every: int = setting(1, ge=1)  # environment steps between rounds of updates
    gradient_steps: int = setting(1, ge=1)  # updates per round
    reward_scale: float = setting(1.0, gt=0.0)  # learning only; every logged return is in raw units


@dataclasses.dataclass(frozen=True)
class MultiObjectiveSettings(AgentSettings):
    """The settings a preference-conditioned learner adds."""

    # per objective, on top of reward_scale (learning only)
    component_scale: tuple[float, ...] = setting((1.0,) * N_OBJECTIVES, length=N_OBJECTIVES, item_gt=0.0,
                                                 note=", ".join(OBJECTIVES))
    relabel_weights: int = setting(2, ge=1)  # preferences each sampled transition is trained under (batch x this)
    # Dirichlet concentration of the preferences drawn for episodes and relabelling: 1 is
    # uniform on the simplex; below 1 the draws crowd its corners and edges (the extreme
    # preferences, which uniform draws rarely reach), above 1 its centre.
    preference_alpha: float = setting(1.0, gt=0.0)


@dataclasses.dataclass(frozen=True)
class MultiObjectiveActorCriticSettings(MultiObjectiveSettings):
    """What the preference-conditioned actor-critics (MO-TD3, MO-DDPG) add: how the
    preference enters their networks, and which preferences an n-step return trains."""

    # "concat": the preference is four more inputs of the actor and the critics; "film": the
    # networks read the observation alone and the preference scales and shifts each hidden
    # layer (:mod:`morlnav.agents.networks`). An exported policy is a plain MLP, so a FiLM
    # actor trains and evaluates but does not export.
    conditioning: str = setting("concat", choices=("concat", "film"))

    # with n_step > 1, the preferences an n-step return is trained under: "all" (every
    # relabelled copy; the actions after the first were chosen for the behaviour preference,
    # so the return is biased toward them) or "behaviour" (the preference the transition was
    # collected under, stored in the replay; the relabelled copies take one-step targets:
    # :func:`morlnav.agents.preferences.relabel`) or "matched" (every relabelled copy, each
    # return stopped before the first later step whose stored action is not, within
    # n_step_tolerance in every component, what the target actor does under that copy's
    # preference: :func:`morlnav.agents.preferences.matched_n_step`)
    n_step_preferences: str = setting("all", choices=("all", "behaviour", "matched"))
    # "matched": how far (each normalised action component) a stored action may be from the
    # target actor's and still count as its own. 0.5 is TD3's target-noise clip: the smoothed
    # target already treats actions that near as the policy's.
    n_step_tolerance: float = setting(0.5, gt=0.0, le=2.0)

    @property
    def stores_preference(self) -> bool:
        """Whether the replay keeps each row's preference (n-step under the behaviour's)."""
        return getattr(self, "n_step", 1) > 1 and self.n_step_preferences == "behaviour"

    @property
    def film_dim(self) -> int:
        """The preference inputs a FiLM network conditions on (0: concatenated instead)."""
        return N_OBJECTIVES if self.conditioning == "film" else 0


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
      policy parameters are ``{"net": ..., "w": (N_OBJECTIVES,)}``: set ``w`` to choose
      the preference (:func:`with_preference`).
    - ``objectives``: 1 (scalar reward) or ``N_OBJECTIVES`` (vector reward,
      preference-conditioned); ``preference(state) -> (N_OBJECTIVES,)``: the preference of
      the current episode (multi-objective).
    - ``episode_state``: the names of the state's fields that belong to one episode of one
      environment (exploration noise, the episode's preference). With several environments
      per learner the loop keeps one copy of them per environment; ``update`` must not
      read them.
    - ``critic_extra``: values the loop appends to each stored observation for the critics
      alone (a privileged critic: :func:`morlnav.sim.core.mover_features`); 0 for none.
      ``update``'s batches then hold them after the observation; the actor, ``explore`` and
      ``greedy`` never see them.
    - ``stores_preference``: the replay keeps each row's ``preference(state)``, and
      ``update``'s n-step batches hold it (:func:`morlnav.agents.replay.n_step_rows`).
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
    episode_state: tuple[str, ...] = ()
    critic_extra: int = 0
    stores_preference: bool = False


def max_updates_per_step(cfg: AgentSettings, num_envs: int) -> int:
    """The most updates one step of ``num_envs`` transitions can make: a round of
    ``gradient_steps`` at every multiple of ``train_every`` it crosses."""
    return -(-num_envs // cfg.train_every) * cfg.gradient_steps


def first_env_state(agent: Agent, state, axis: int = 0):
    """``state`` with its ``episode_state`` fields as the first environment has them (index 0
    of the environment axis ``axis``)."""
    if not agent.episode_state:
        return state
    return state._replace(**{f: jnp.take(getattr(state, f), 0, axis=axis) for f in agent.episode_state})


def optimiser(cfg: AgentSettings, lr: float | None = None) -> optax.GradientTransformation:
    """AdamW at ``lr`` (default ``cfg.lr``), with global-norm clipping first when ``max_grad_norm > 0``."""
    adam = optax.adamw(cfg.lr if lr is None else lr, weight_decay=cfg.weight_decay)
    if cfg.max_grad_norm > 0:
        return optax.chain(optax.clip_by_global_norm(cfg.max_grad_norm), adam)
    return adam


def actor_optimiser(cfg) -> optax.GradientTransformation:
    """The actor's optimiser: as the critic's, at ``actor_lr`` when that is set."""
    return optimiser(cfg, cfg.actor_lr if cfg.actor_lr > 0 else cfg.lr)


def regression_loss(kind: str, pred, target):
    """Mean Huber (delta 1, PyTorch's smooth L1) or mean squared error."""
    if kind == "huber":
        return jnp.mean(optax.huber_loss(pred, target, delta=1.0))
    return jnp.mean(jnp.square(pred - target))


def bootstrap_discount(cfg: AgentSettings, discount=None):
    """The discount of a target's bootstrap: the batch's own (n-step returns: ``gamma^m``
    per row, :func:`morlnav.agents.replay.sample_n_step`), else ``gamma``."""
    return cfg.gamma if discount is None else discount


def scalar_rewards(cfg: AgentSettings, reward_vectors):
    """The learning reward: the plain sum of the components (the scalar reward), scaled."""
    return cfg.reward_scale * jnp.sum(reward_vectors, axis=-1)


def with_preference(policy_params, w):
    """Multi-objective policy parameters (leading seed axis ``S``) set to the preference
    ``w`` (``(N_OBJECTIVES,)``, the same for every seed, or ``(S, N_OBJECTIVES)``)."""
    net = policy_params["net"]
    n = jax.tree_util.tree_leaves(net)[0].shape[0]
    w = jnp.broadcast_to(jnp.asarray(w, jnp.float32), (n, N_OBJECTIVES))
    return {"net": net, "w": w}


def restart_nothing(state, key):
    """``episode_start`` of an agent without per-episode state."""
    del key
    return state


def vector_rewards(cfg: MultiObjectiveSettings, reward_vectors):
    """The multi-objective learning reward: each component scaled by ``reward_scale`` times
    its ``component_scale``."""
    return cfg.reward_scale * jnp.asarray(cfg.component_scale, jnp.float32) * reward_vectors


def uniform_continuous(key) -> tuple[Any, Any]:
    a = jax.random.uniform(key, (2,), jnp.float32, -1.0, 1.0)
    return a, a


@dataclasses.dataclass(frozen=True)
class Algorithm:
    """A learning algorithm as the rest of morlnav sees it: one registry entry
    (:func:`morlnav.agents.register`).

    - ``name``: what ``--algo`` takes;
    - ``make(settings, obs_size=44) -> Agent``: builds the agent from an instance of
      ``settings`` for observations of ``obs_size`` values (passed only when it is not 44);
      an algorithm with a privileged critic also takes ``n_movers`` (passed only with
      ``critic_movers`` set and a stage with movers);
    - ``settings``: its settings dataclass (an :class:`AgentSettings` subclass, fields made
      with :func:`morlnav.settings.setting`);
    - ``extends``: the algorithm whose preset sections apply first (``td3`` for ``mo-td3``);
    - ``multi_objective``: learns the vector reward with one preference-conditioned model;
    - ``relative_cost``: a seed-episode's training time relative to DQN's, measured under
      ``tuned`` (docs/BENCHMARKS.md); the experiment runner starts a grid's costliest cells
      first with it, and nothing else reads it.
    """

    name: str
    make: Callable[[Any], Agent]
    settings: type = AgentSettings
    extends: str | None = None
    multi_objective: bool = False
    relative_cost: float = 1.0
