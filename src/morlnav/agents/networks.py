"""Plain multilayer perceptrons as parameter pytrees (no framework: a list of layers).

A layer is ``{"w": (fan_in, fan_out), "b": (fan_out,)}``. Initialisation follows the
reference code: Xavier-uniform weights and biases of 0.01.

A preference-conditioned network's input is the observation with the preference appended
(:func:`with_weights`). By default the preference is simply more inputs (concatenation);
a FiLM network (feature-wise linear modulation, Perez et al. 2018; ``agent.conditioning
film``) instead reads the observation alone and lets the preference scale and shift every
hidden layer: ``h = relu((1 + gamma(w)) * (W h_prev + b) + beta(w))``, ``gamma`` and ``beta``
linear in ``w``. Its parameters are a dict ``{"layers", "film"}`` rather than a list, and
:func:`actor_apply` and :func:`critic_apply` take either.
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


def film_mlp_init(key, sizes: Sequence[int], cond_dim: int):
    """A FiLM network ``sizes[0] -> ... -> sizes[-1]`` whose last ``cond_dim`` inputs are the
    preference: the layers read the other ``sizes[0] - cond_dim``, and one linear map of the
    preference per hidden layer gives that layer's scales and shifts (:func:`film_generators`:
    zero biases, so ``1 + gamma`` starts near 1 and ``beta`` near 0)."""
    k_layers, k_film = jax.random.split(key)
    return {"layers": mlp_init(k_layers, [sizes[0] - cond_dim, *sizes[1:]]),
            "film": film_generators(k_film, cond_dim, sizes[1:-1])}


def film_generators(key, cond_dim: int, widths: Sequence[int]):
    """One linear map of the preference per modulated layer of ``widths``: its scales and
    shifts (``2 x width`` outputs), Xavier weights and zero biases."""
    keys = jax.random.split(key, len(widths))
    return [dense_init(k, cond_dim, 2 * width, bias=0.0) for k, width in zip(keys, widths, strict=True)]


def film_layer(film, w, pre):
    """``relu((1 + gamma) * pre + beta)`` with ``[gamma, beta] = film(w)``."""
    gamma, beta = jnp.split(dense(film, w), 2, axis=-1)
    return jax.nn.relu((1.0 + gamma) * pre + beta)


def _film_hidden(layers, films, w, h):
    """``h`` through dense ``layers``, each modulated by its generator of ``films``."""
    for layer, film in zip(layers, films, strict=True):
        h = film_layer(film, w, dense(layer, h))
    return h


def _split_preference(film, x):
    cond_dim = film[0]["w"].shape[0]  # a static shape: the preference's size
    return x[..., :-cond_dim], x[..., -cond_dim:]


def film_mlp_apply(params, x, final=None):
    """A FiLM network (:func:`film_mlp_init`) on ``x`` = the inputs, then the preference."""
    h, w = _split_preference(params["film"], x)
    layers = params["layers"]
    h = dense(layers[-1], _film_hidden(layers[:-1], params["film"], w, h))
    return final(h) if final is not None else h


def is_film(params) -> bool:
    """Whether ``params`` are a FiLM network's (a dict with ``"film"``), not a plain one's."""
    return isinstance(params, dict) and "film" in params


def actor_init(key, in_dim: int, hidden: Sequence[int], act_dim: int, film_dim: int = 0):
    """The actor's layers; with ``film_dim > 0``, a FiLM actor whose last ``film_dim`` inputs
    are the preference (:func:`film_mlp_init`)."""
    sizes = [in_dim, *hidden, act_dim]
    return film_mlp_init(key, sizes, film_dim) if film_dim else mlp_init(key, sizes)


def actor_apply(actor, obs):
    """The deterministic actor of DDPG and TD3: an MLP (or a FiLM network) with tanh outputs in [-1, 1]."""
    if is_film(actor):
        return film_mlp_apply(actor, obs, final=jnp.tanh)
    return mlp_apply(actor, obs, final=jnp.tanh)


def with_weights(obs, w):
    """The input of a preference-conditioned network: ``obs`` with the weights appended
    (``w`` broadcast over ``obs``'s leading axes)."""
    w = jnp.broadcast_to(w, (*obs.shape[:-1], w.shape[-1]))
    return jnp.concatenate([obs, w.astype(obs.dtype)], axis=-1)


def conditioned_actor_apply(policy_params, obs):
    """The greedy action of a preference-conditioned actor: ``policy_params = {"net", "w"}``."""
    return actor_apply(policy_params["net"], with_weights(obs, policy_params["w"]))


def critic_init(key, obs_dim: int, act_dim: int, hidden: Sequence[int], out_dim: int = 1, film_dim: int = 0):
    """The reference critic: a state branch and an action branch of ``hidden[0] // 2``
    units each, concatenated, then the remaining hidden layers and the output.

    With ``film_dim > 0`` the last ``film_dim`` of the ``obs_dim`` state inputs are the
    preference: the state branch reads the others, and the preference scales and shifts the
    joined branches and every hidden layer of the trunk (``"film"``, as :func:`film_mlp_init`)."""
    k_s, k_a, k_rest = jax.random.split(key, 3)  # as before FiLM existed: the same plain critics
    branch = hidden[0] // 2
    params = {
        "state": dense_init(k_s, obs_dim - film_dim, branch),
        "action": dense_init(k_a, act_dim, branch),
        "trunk": mlp_init(k_rest, [2 * branch, *hidden[1:], out_dim]),
    }
    if film_dim:
        params["film"] = film_generators(jax.random.fold_in(key, 1), film_dim, [2 * branch, *hidden[1:]])
    return params


def critic_apply(params, obs, action):
    if is_film(params):
        return _film_critic_apply(params, obs, action)
    s = jax.nn.relu(dense(params["state"], obs))
    a = jax.nn.relu(dense(params["action"], action))
    return mlp_apply(params["trunk"], jnp.concatenate([s, a], axis=-1))


def _film_critic_apply(params, obs, action):
    obs, w = _split_preference(params["film"], obs)
    joined = jnp.concatenate([dense(params["state"], obs), dense(params["action"], action)], axis=-1)
    h = film_layer(params["film"][0], w, joined)
    trunk = params["trunk"]
    return dense(trunk[-1], _film_hidden(trunk[:-1], params["film"][1:], w, h))


def soft_update(target, online, tau: float):
    """Polyak averaging: ``target <- (1 - tau) * target + tau * online``."""
    return jax.tree.map(lambda t, o: (1.0 - tau) * t + tau * o, target, online)


def hard_update(target, online, due):
    """A periodic hard copy: ``online`` where ``due`` (a traced bool), else ``target``."""
    return jax.tree.map(lambda new, old: jnp.where(due, new, old), online, target)
