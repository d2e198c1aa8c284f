"""Envelope MO-DQN (Yang, Sun and Narasimhan 2019) for the five discrete actions.

One network ``Q(s, w)`` gives a vector of the objectives per action (goal, safety, speed, smoothness).
The preference ``w`` is drawn per episode from the whole simplex; behaviour is
epsilon-greedy on ``argmax_a w . Q(s, a, w)``.

Each sampled transition is trained under ``K = relabel_weights`` fresh preferences
``W = {w_1 .. w_K}``. The **envelope target** of the copy with preference ``w_k`` takes
the best next value over actions *and* over the preferences of ``W``:
``y_k = r + gamma (1 - done) Q'(s', a*, w*)``, ``(a*, w*) = argmax_{a, w_j in W} w_k . Q'(s', a, w_j)``
(the action chosen by the online network under double DQN). The loss is a **homotopy**
between the vector loss and the scalarised one,
``(1 - lambda) |y - Q(s, a, w)|^2 + lambda |w . y - w . Q(s, a, w)|``, with ``lambda`` going
linearly from 0 to ``homotopy_final`` (the paper's 1) over ``homotopy_steps`` gradient steps:
the vector loss gives a smooth landscape early, the scalarised one the utility the policy is
judged by. ``homotopy_final = 0`` keeps the vector loss alone.

Target copies, epsilon and n-step returns as in :mod:`morlnav.agents.dqn`. With n-step
returns the actions after a transition's first were chosen for the behaviour preference;
``n_step_preferences: matched`` stops each copy's return before the first later step whose
stored action is not the greedy one of the target network under that copy's preference
(Watkins's Q(lambda) cut, per preference), so each copy bootstraps from its own next state.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import optax

from morlnav.agents.base import (
    Agent,
    Algorithm,
    MultiObjectiveSettings,
    bootstrap_discount,
    optimiser,
    regression_loss,
    vector_rewards,
)
from morlnav.agents.dqn import DQNSettings, epsilon
from morlnav.agents.networks import hard_update, mlp_apply, mlp_init, with_weights
from morlnav.agents.preferences import N_OBJECTIVES, matched_n_step, relabel, sample_weights, scalarise
from morlnav.settings import setting
from morlnav.sim.core import N_DISCRETE, OBS_SIZE, discrete_action

N_ACTIONS = N_DISCRETE


@dataclasses.dataclass(frozen=True)
class EnvelopeSettings(DQNSettings, MultiObjectiveSettings):
    """Envelope MO-DQN's settings: DQN's, the multi-objective ones and the homotopy."""

    homotopy_steps: int = setting(100_000, ge=1)  # gradient steps for lambda to go from 0 to its final value
    # lambda's final value: 1 the paper's (the scalarised loss alone at the end), 0 the vector
    # loss alone throughout (MORL-Baselines' default: its homotopy is off unless asked for).
    homotopy_final: float = setting(1.0, ge=0.0, le=1.0)
    # with n_step > 1, the preferences an n-step return is trained under: "all" (every
    # relabelled copy, biased toward the behaviour preference that chose the later actions)
    # or "matched" (each copy's return stopped before the first later step whose stored
    # action is not the target network's greedy action under the copy's preference:
    # :func:`morlnav.agents.preferences.matched_n_step`)
    n_step_preferences: str = setting("all", choices=("all", "matched"))


class EnvelopeState(NamedTuple):
    q: list
    q_target: list
    opt: optax.OptState
    updates: jax.Array  # () int32, gradient steps taken
    w: jax.Array  # (4,) this episode's preference


def q_values(q, obs, w):
    """``Q(s, ., w)``: ``(..., N_ACTIONS, N_OBJECTIVES)``."""
    out = mlp_apply(q, with_weights(obs, w))
    return out.reshape(*out.shape[:-1], N_ACTIONS, N_OBJECTIVES)


def envelope_target(cfg: EnvelopeSettings, w, q_next_eval, q_next_select, reward, done, discount=None):
    """The envelope target for one transition trained under ``K`` preferences.

    Args:
        w: ``(K, 4)`` the preferences of the transition's copies.
        q_next_eval: ``(J, A, 4)``, ``Q'(s', a, w_j)`` for each ``w_j`` of the envelope's set
            (the copies' preferences: ``J = K``; target net).
        q_next_select: the same from the network that chooses ``(a*, w*)`` (online under
            double DQN, else ``q_next_eval``).
        reward: ``(4,)`` learning-scaled reward vector; ``done``: ``()`` 0/1; ``discount``:
            an n-step row's ``gamma^m`` (default ``gamma``).
    Returns ``(K, 4)``: for copy ``k``, ``r + gamma (1 - done) q_next_eval[j*, a*]`` with
    ``(j*, a*) = argmax_{j, a} w_k . q_next_select[j, a]``.
    """
    k, (j, a) = w.shape[0], q_next_select.shape[:2]
    inv = 1.0 / jnp.asarray(cfg.component_scale, jnp.float32)
    scores = jnp.einsum("kc,jac->kja", w * inv, q_next_select).reshape(k, j * a)  # (K, J*A)
    best = jnp.argmax(scores, axis=-1)  # (K,)
    chosen = q_next_eval.reshape(j * a, N_OBJECTIVES)[best]  # (K, 4)
    return reward + bootstrap_discount(cfg, discount) * (1.0 - done) * chosen


def own_envelope_targets(cfg: EnvelopeSettings, w, q_next_eval, q_next_select, reward, done, discount):
    """The envelope targets of ``K`` copies of a transition whose returns end at different
    states (``n_step_preferences: matched``): copy ``k``'s is :func:`envelope_target` at its
    own next state, ``q_next_eval[k]`` ``(J, A, 4)`` (``Q'(s'_k, a, w_j)``), with its own
    ``reward[k]``, ``done[k]`` and ``discount[k]``. Returns ``(K, 4)``."""
    def one(wk, qe, qs, r, d, g):
        return envelope_target(cfg, wk[None], qe, qs, r, d, g)[0]
    return jax.vmap(one)(w, q_next_eval, q_next_select, reward, done, discount)


def homotopy_lambda(cfg: EnvelopeSettings, updates):
    """The weight of the scalarised loss after ``updates`` gradient steps: linearly from 0 to
    ``homotopy_final`` over ``homotopy_steps``, then constant."""
    return cfg.homotopy_final * jnp.clip(jnp.asarray(updates, jnp.float32) / cfg.homotopy_steps, 0.0, 1.0)


def make(cfg: EnvelopeSettings, obs_size: int = OBS_SIZE) -> Agent:
    in_dim = obs_size + N_OBJECTIVES  # the observation, then the preference
    tx = optimiser(cfg)
    sizes = [in_dim, *cfg.hidden, N_ACTIONS * N_OBJECTIVES]
    n_relabel = cfg.relabel_weights
    own_next_state = cfg.n_step > 1 and cfg.n_step_preferences == "matched"

    def init(key):
        k_q, k_w = jax.random.split(key)
        q = mlp_init(k_q, sizes)
        return EnvelopeState(q, q, tx.init(q), jnp.int32(0), sample_weights(k_w, alpha=cfg.preference_alpha))

    def greedy_index(q, obs, w):
        return jnp.argmax(scalarise(w[..., None, :], q_values(q, obs, w), cfg.component_scale), axis=-1)

    def greedy(policy_params, obs):
        return discrete_action(greedy_index(policy_params["net"], obs, policy_params["w"]))

    def explore(state, obs, key, step):
        k_coin, k_pick = jax.random.split(key)
        random_i = jax.random.randint(k_pick, (), 0, N_ACTIONS)
        greedy_i = greedy_index(state.q, obs, state.w)
        i = jnp.where(jax.random.uniform(k_coin) < epsilon(cfg, step), random_i, greedy_i)
        return discrete_action(i), i.astype(jnp.float32)[None], state

    def random_action(key):
        i = jax.random.randint(key, (), 0, N_ACTIONS)
        return discrete_action(i), i.astype(jnp.float32)[None]

    def episode_start(state, key):
        return state._replace(w=sample_weights(key, alpha=cfg.preference_alpha))

    def next_values(q_target, q, next_obs, w_set):
        """``Q'(s', a, w_j)`` for every ``w_j`` of the set, from the target net and from the
        selecting one: ``next_obs (..., d)`` and ``w_set (..., K, 4)`` give ``(..., K, A, 4)``."""
        obs = jnp.broadcast_to(next_obs[..., None, :], w_set.shape[:-1] + next_obs.shape[-1:])
        q_eval = q_values(q_target, obs, w_set)
        return q_eval, jax.lax.stop_gradient(q_values(q, obs, w_set)) if cfg.double_dqn else q_eval

    def targets(q, state, batch, w):
        b = batch.reward.shape[0] // n_relabel
        w_set = w.reshape(b, n_relabel, N_OBJECTIVES)
        reward = vector_rewards(cfg, batch.reward).reshape(b, n_relabel, N_OBJECTIVES)
        done = batch.done.reshape(b, n_relabel)
        discount = jnp.broadcast_to(bootstrap_discount(cfg, batch.discount), batch.done.shape).reshape(b, n_relabel)
        next_obs = batch.next_obs.reshape(b, n_relabel, -1)
        if own_next_state:  # each copy's return ends at its own state: its next values there, (B, K, K, A, 4)
            every_set = jnp.broadcast_to(w_set[:, None], (b, n_relabel) + w_set.shape[1:])  # (B, K, K, 4)
            q_eval, q_select = next_values(state.q_target, q, next_obs, every_set)
            y = jax.vmap(lambda *x: own_envelope_targets(cfg, *x))(w_set, q_eval, q_select, reward, done, discount)
        else:  # the copies share the transition's next state: its values once, (B, K, A, 4)
            q_eval, q_select = next_values(state.q_target, q, next_obs[:, 0], w_set)
            y = jax.vmap(lambda *x: envelope_target(cfg, *x))(w_set, q_eval, q_select, reward[:, 0], done[:, 0],
                                                              discount[:, 0])
        return jax.lax.stop_gradient(y.reshape(b * n_relabel, N_OBJECTIVES))

    def loss_fn(q, state, batch, w, lam):
        y = targets(q, state, batch, w)
        taken = batch.action[:, 0].astype(jnp.int32)
        pred = jnp.take_along_axis(q_values(q, batch.obs, w), taken[:, None, None], axis=-2)[:, 0]  # (B*K, 4)
        vector_loss = regression_loss(cfg.dqn_loss, pred, y)
        scalar_loss = jnp.mean(jnp.abs(scalarise(w, y, cfg.component_scale) - scalarise(w, pred, cfg.component_scale)))
        return (1.0 - lam) * vector_loss + lam * scalar_loss

    def update(state, batch, key):
        batch, w = relabel(key, batch, n_relabel, cfg.preference_alpha)
        if batch.chain is not None:  # n_step_preferences: matched
            def target_policy(obs, w):  # as the replay stores actions: the index, a float
                return greedy_index(state.q_target, obs, w).astype(jnp.float32)[..., None]
            batch = matched_n_step(batch, w, target_policy, 0.5, cfg.gamma)  # within 0.5: the same index
        lam = homotopy_lambda(cfg, state.updates)
        loss, grads = jax.value_and_grad(loss_fn)(state.q, state, batch, w, lam)
        changes, opt = tx.update(grads, state.opt, state.q)
        q = optax.apply_updates(state.q, changes)
        updates = state.updates + 1
        q_target = hard_update(state.q_target, q, updates % cfg.target_update_every == 0)
        metrics = {"critic_loss": loss, "actor_loss": jnp.float32(jnp.nan), "actor_updated": jnp.float32(0)}
        return EnvelopeState(q, q_target, opt, updates, state.w), metrics

    return Agent(
        name="envelope-dqn", discrete=True, stored_action_dim=1, init=init, explore=explore,
        random_action=random_action, episode_start=episode_start, update=update,
        policy_params=lambda s: {"net": s.q, "w": s.w}, greedy=greedy,
        objectives=N_OBJECTIVES, preference=lambda s: s.w,
        episode_state=("w",),
    )


ALGORITHM = Algorithm("envelope-dqn", make, EnvelopeSettings, extends="dqn", multi_objective=True,
                      relative_cost=2.5)
