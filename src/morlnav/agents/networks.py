"""Plain multilayer perceptrons as parameter pytrees (no framework: a list of layers).

A layer is ``{"w": (fan_in, fan_out), "b": (fan_out,)}``. Initialisation follows the
reference code: Xavier-uniform weights and biases of 0.01.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp


def dense_init(key, fan_in: int, fan_out: int, bias: float = 0.01):
    """One Xavier-uniform layer."""
    limit = jnp.sqrt(6.0 / (fan_in + fan_out))
    w = jax.random.uniform(key, (fan_in, fan_out), jnp.float32, -limit, limit)
    return {"w": w, "b": jnp.full((fan_out,), bias, jnp.float32)}


def mlp_init(key, sizes: Sequence[int]):
    """Layers ``sizes[0] -> sizes[1] -> ... -> sizes[-1]``."""
    keys = jax.random.split(key, len(sizes) - 1)
    return [dense_init(k, a, b) for k, a, b in zip(keys, sizes[:-1], sizes[1:], strict=True)]


def dense(layer, x):
    return x @ layer["w"] + layer["b"]


def mlp_apply(layers, x, final=None):
    """ReLU between layers; ``final`` (e.g. ``jnp.tanh``) on the output, if given."""
    for layer in layers[:-1]:
        x = jax.nn.relu(dense(layer, x))
    x = dense(layers[-1], x)
    return final(x) if final is not None else x


def actor_apply(actor, obs):
    """The deterministic actor of DDPG and TD3: an MLP with tanh outputs in [-1, 1]."""
    return mlp_apply(actor, obs, final=jnp.tanh)


def with_weights(obs, w):
    """The input of a preference-conditioned network: ``obs`` with the weights appended
    (``w`` broadcast over ``obs``'s leading axes)."""
    w = jnp.broadcast_to(w, (*obs.shape[:-1], w.shape[-1]))
    return jnp.concatenate([obs, w.astype(obs.dtype)], axis=-1)


def conditioned_actor_apply(policy_params, obs):
    """The greedy action of a preference-conditioned actor: ``policy_params = {"net", "w"}``."""
    return actor_apply(policy_params["net"], with_weights(obs, policy_params["w"]))


def critic_init(key, obs_dim: int, act_dim: int, hidden: Sequence[int], out_dim: int = 1):
    """The reference critic: a state branch and an action branch of ``hidden[0] // 2``
    units each, concatenated, then the remaining hidden layers and the output."""
    k_s, k_a, k_rest = jax.random.split(key, 3)
    branch = hidden[0] // 2
    return {
        "state": dense_init(k_s, obs_dim, branch),
        "action": dense_init(k_a, act_dim, branch),
        "trunk": mlp_init(k_rest, [2 * branch, *hidden[1:], out_dim]),
    }


def critic_apply(params, obs, action):
    s = jax.nn.relu(dense(params["state"], obs))
    a = jax.nn.relu(dense(params["action"], action))
    return mlp_apply(params["trunk"], jnp.concatenate([s, a], axis=-1))


def soft_update(target, online, tau: float):
    """Polyak averaging: ``target <- (1 - tau) * target + tau * online``."""
    return jax.tree.map(lambda t, o: (1.0 - tau) * t + tau * o, target, online)


def hard_update(target, online, due):
    """A periodic hard copy: ``online`` where ``due`` (a traced bool), else ``target``."""
    return jax.tree.map(lambda new, old: jnp.where(due, new, old), online, target)
