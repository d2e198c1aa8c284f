"""A replay buffer held as device arrays: a ring of fixed capacity, pure functions.

Rewards are stored as the vector of the objectives (goal, safety, speed, smoothness) so that single- and
multi-objective learners share one buffer; a single-objective learner sums it (the sum is
the scalar reward). ``done`` is the bootstrapping mask: 1 for a terminal transition.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from morlnav.sim.rewards import N_OBJECTIVES


class Replay(NamedTuple):
    obs: jax.Array  # (C, obs_dim)
    action: jax.Array  # (C, act_dim); DQN stores the action index as a float
    reward: jax.Array  # (C, N_OBJECTIVES) reward components, raw units
    next_obs: jax.Array  # (C, obs_dim)
    done: jax.Array  # (C,) float 0/1
    pos: jax.Array  # () int32, next slot to write
    size: jax.Array  # () int32, number of valid slots


class Batch(NamedTuple):
    obs: jax.Array
    action: jax.Array
    reward: jax.Array
    next_obs: jax.Array
    done: jax.Array


def init(capacity: int, obs_dim: int, act_dim: int) -> Replay:
    z = jnp.zeros
    return Replay(z((capacity, obs_dim)), z((capacity, act_dim)), z((capacity, N_OBJECTIVES)),
                  z((capacity, obs_dim)), z((capacity,)), jnp.int32(0), jnp.int32(0))


ROW_FIELDS = ("obs", "action", "reward", "next_obs", "done")


def _written(buf: Replay, put, rows, n: int, active) -> Replay:
    """``buf`` with ``put(array, new_rows)`` applied to each row field and ``n`` rows counted."""
    capacity = buf.obs.shape[0]
    arrays = {f: put(getattr(buf, f), r) for f, r in zip(ROW_FIELDS, rows, strict=True)}
    return Replay(
        **arrays,
        pos=jnp.where(active, (buf.pos + n) % capacity, buf.pos).astype(jnp.int32),
        size=jnp.where(active, jnp.minimum(buf.size + n, capacity), buf.size).astype(jnp.int32),
    )


def add(buf: Replay, obs, action, reward, next_obs, done, active=True) -> Replay:
    """Write one transition at ``pos`` (overwriting the oldest when full).

    With ``active`` false the buffer is returned unchanged; the row is still written (with
    its old contents) so that no select over the whole buffer is needed under ``vmap``.
    """
    i = buf.pos

    def put(arr, row):
        row = jnp.where(active, jnp.asarray(row, arr.dtype), arr[i])
        return jax.lax.dynamic_update_index_in_dim(arr, row, i, 0)

    return _written(buf, put, (obs, action, reward, next_obs, done), 1, active)


def add_many(buf: Replay, obs, action, reward, next_obs, done, active=True) -> Replay:
    """Write ``n`` transitions (leading axis ``n <= capacity``) at ``pos, pos + 1, ...`` (ring
    order), as ``n`` calls of :func:`add` would; inactive, the rows are written back unchanged."""
    n = obs.shape[0]
    idx = (buf.pos + jnp.arange(n, dtype=jnp.int32)) % buf.obs.shape[0]

    def put(arr, rows):
        rows = jnp.where(active, jnp.asarray(rows, arr.dtype), arr[idx])
        return arr.at[idx].set(rows, unique_indices=True)

    return _written(buf, put, (obs, action, reward, next_obs, done), n, active)


def sample(key, buf: Replay, batch_size: int) -> Batch:
    """``batch_size`` transitions drawn uniformly, with replacement, from the valid slots."""
    idx = jax.random.randint(key, (batch_size,), 0, jnp.maximum(buf.size, 1))
    return Batch(buf.obs[idx], buf.action[idx], buf.reward[idx], buf.next_obs[idx], buf.done[idx])
