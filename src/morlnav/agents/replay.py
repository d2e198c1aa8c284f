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
    # (C, N_OBJECTIVES) the preference each row was collected under, or None: stored only
    # for n-step returns under the behaviour preference (:func:`morlnav.agents.preferences.relabel`)
    preference: jax.Array | None = None


class Batch(NamedTuple):
    obs: jax.Array
    action: jax.Array
    reward: jax.Array
    next_obs: jax.Array
    done: jax.Array
    # the bootstrap's discount per row (n-step returns: gamma ** steps summed); None: the
    # agent's gamma (one-step transitions)
    discount: jax.Array | None = None
    # where the replay stores preferences (n-step rows only): the one each row was
    # collected under, and the same rows as one-step transitions (discount gamma)
    preference: jax.Array | None = None
    one_step: Batch | None = None
    # n-step rows for returns truncated per preference (``n_step_preferences: matched``):
    # the row's steps one by one (:class:`Chain`)
    chain: Chain | None = None


class Chain(NamedTuple):
    """The ``n`` steps of an n-step row one by one, on axis 1: step 0 is the row itself,
    step ``k`` the same environment's ``k``-th transition after it, valid where ``going``
    (step 0 always; a step past the episode's end or the rows written holds a copy of the
    last valid one)."""

    obs: jax.Array  # (B, n, obs_dim)
    action: jax.Array  # (B, n, act_dim)
    reward: jax.Array  # (B, n, N_OBJECTIVES)
    next_obs: jax.Array  # (B, n, obs_dim)
    done: jax.Array  # (B, n)
    going: jax.Array  # (B, n) bool


def init(capacity: int, obs_dim: int, act_dim: int, preference: bool = False) -> Replay:
    """An empty buffer; ``preference``: with a column of each row's preference."""
    z = jnp.zeros
    return Replay(z((capacity, obs_dim)), z((capacity, act_dim)), z((capacity, N_OBJECTIVES)),
                  z((capacity, obs_dim)), z((capacity,)), jnp.int32(0), jnp.int32(0),
                  z((capacity, N_OBJECTIVES)) if preference else None)


ROW_FIELDS = ("obs", "action", "reward", "next_obs", "done")


def _written(buf: Replay, put, rows, n: int, active, preference=None) -> Replay:
    """``buf`` with ``put(array, new_rows)`` applied to each row field and ``n`` rows counted."""
    capacity = buf.obs.shape[0]
    arrays = {f: put(getattr(buf, f), r) for f, r in zip(ROW_FIELDS, rows, strict=True)}
    if buf.preference is not None:
        if preference is None:
            raise ValueError("this replay stores each row's preference: pass preference=")
        arrays["preference"] = put(buf.preference, preference)
    return Replay(
        **arrays,
        pos=jnp.where(active, (buf.pos + n) % capacity, buf.pos).astype(jnp.int32),
        size=jnp.where(active, jnp.minimum(buf.size + n, capacity), buf.size).astype(jnp.int32),
    )


def add(buf: Replay, obs, action, reward, next_obs, done, active=True, preference=None) -> Replay:
    """Write one transition at ``pos`` (overwriting the oldest when full), with its
    ``preference`` where the buffer stores one.

    With ``active`` false the buffer is returned unchanged; the row is still written (with
    its old contents) so that no select over the whole buffer is needed under ``vmap``.
    """
    i = buf.pos

    def put(arr, row):
        row = jnp.where(active, jnp.asarray(row, arr.dtype), arr[i])
        return jax.lax.dynamic_update_index_in_dim(arr, row, i, 0)

    return _written(buf, put, (obs, action, reward, next_obs, done), 1, active, preference)


def add_many(buf: Replay, obs, action, reward, next_obs, done, active=True, preference=None) -> Replay:
    """Write ``n`` transitions (leading axis ``n <= capacity``) at ``pos, pos + 1, ...`` (ring
    order), as ``n`` calls of :func:`add` would; inactive, the rows are written back unchanged."""
    n = obs.shape[0]
    idx = (buf.pos + jnp.arange(n, dtype=jnp.int32)) % buf.obs.shape[0]

    def put(arr, rows):
        rows = jnp.where(active, jnp.asarray(rows, arr.dtype), arr[idx])
        return arr.at[idx].set(rows, unique_indices=True)

    return _written(buf, put, (obs, action, reward, next_obs, done), n, active, preference)


def drawn_rows(key, buf: Replay, batch_size: int):
    """``batch_size`` row indices drawn uniformly, with replacement, from the valid slots."""
    return jax.random.randint(key, (batch_size,), 0, jnp.maximum(buf.size, 1))


def sample(key, buf: Replay, batch_size: int) -> Batch:
    """``batch_size`` transitions drawn uniformly, with replacement, from the valid slots."""
    idx = drawn_rows(key, buf, batch_size)
    return Batch(buf.obs[idx], buf.action[idx], buf.reward[idx], buf.next_obs[idx], buf.done[idx])


def sample_n_step(key, buf: Replay, batch_size: int, n: int, gamma: float, stride: int = 1,
                  chain: bool = False) -> Batch:
    """``batch_size`` n-step transitions (:func:`n_step_rows`) from rows drawn as :func:`sample` draws them."""
    return n_step_rows(buf, drawn_rows(key, buf, batch_size), n, gamma, stride, chain)


def n_step_rows(buf: Replay, idx, n: int, gamma: float, stride: int = 1, chain: bool = False) -> Batch:
    """The n-step transitions that start at the rows ``idx``: each followed through its
    environment's next ``n - 1`` steps.

    A step of ``stride`` environments writes ``stride`` consecutive rows (:func:`add_many`),
    so the same environment's next transition is ``stride`` rows on (in ring order). A row
    is followed while its episode goes on: not terminal, the next row written after it
    (not yet overwritten, not beyond ``pos``), and starting where it ended (its ``obs`` is
    this row's ``next_obs``; a reset after a timeout starts elsewhere). The ``m <= n`` rows
    taken give ``reward = sum_k gamma^k r_k`` (the vector), the last row's ``next_obs`` and
    ``done``, and ``discount = gamma^m``: the target is ``reward + discount (1 - done) Q'``.
    Uncorrected for the behaviour policy, as in Rainbow and D4PG. Where the buffer stores
    preferences, the batch also holds each row's and the rows as one-step transitions;
    with ``chain`` it holds the ``n`` steps one by one (:class:`Chain`), for returns that
    stop earlier for some preferences (:func:`truncated_n_step`).
    """
    capacity = buf.obs.shape[0]
    age = (buf.pos - 1 - idx) % capacity  # 0: the newest row
    going = jnp.ones(idx.shape, bool)
    steps = jnp.ones(idx.shape, jnp.int32)
    reward = buf.reward[idx]
    last = idx
    lasts, goings = [idx], [going]
    for k in range(1, n):
        nxt = (idx + k * stride) % capacity
        going = (going & (buf.done[last] == 0) & (age >= k * stride)
                 & jnp.all(buf.obs[nxt] == buf.next_obs[last], axis=-1))
        reward = reward + jnp.where(going, gamma ** k, 0.0)[:, None] * buf.reward[nxt]
        steps = steps + going.astype(jnp.int32)
        last = jnp.where(going, nxt, last)
        lasts.append(last)
        goings.append(going)
    batch = Batch(buf.obs[idx], buf.action[idx], reward, buf.next_obs[last], buf.done[last],
                  jnp.power(jnp.float32(gamma), steps.astype(jnp.float32)))
    if chain:
        rows = jnp.stack(lasts, axis=1)  # (B, n): a step past the end repeats the last valid row
        batch = batch._replace(chain=Chain(buf.obs[rows], buf.action[rows], buf.reward[rows], buf.next_obs[rows],
                                           buf.done[rows], jnp.stack(goings, axis=1)))
    if buf.preference is None:
        return batch
    one_step = Batch(batch.obs, batch.action, buf.reward[idx], buf.next_obs[idx], buf.done[idx],
                     jnp.full(idx.shape, gamma, jnp.float32))
    return batch._replace(preference=buf.preference[idx], one_step=one_step)


def steps_taken(chain: Chain, follow):
    """``(B, n)`` float mask of the steps each of ``chain``'s rows takes: step 0 always, then
    each step ``k >= 1`` until the first that ``follow`` (``(B, n - 1)`` bool) refuses or that
    is not ``going``."""
    taken = jnp.cumprod((chain.going[:, 1:] & follow).astype(jnp.int32), axis=1)  # (B, n - 1)
    return jnp.concatenate([jnp.ones_like(taken[:, :1]), taken], axis=1).astype(jnp.float32)


def truncated_n_step(chain: Chain, follow, gamma: float) -> Batch:
    """The n-step transitions of ``chain``'s rows, each stopped before its first step ``k >= 1``
    that ``follow`` (``(B, n - 1)`` bool, for steps ``1 .. n - 1``) refuses or that is not
    ``going``: ``m`` steps taken give ``reward = sum_{k < m} gamma^k r_k``, step ``m - 1``'s
    ``next_obs`` and ``done``, and ``discount = gamma^m``. With ``follow`` all true it is
    :func:`n_step_rows`' transition; all false, the row's one-step transition."""
    taken = steps_taken(chain, follow)
    n = chain.going.shape[1]
    powers = jnp.power(jnp.float32(gamma), jnp.arange(n, dtype=jnp.float32))
    reward = jnp.sum((taken * powers)[..., None] * chain.reward, axis=1)
    steps = jnp.sum(taken, axis=1)
    last = (steps - 1).astype(jnp.int32)
    at_last = jnp.take_along_axis(chain.next_obs, last[:, None, None], axis=1)[:, 0]
    done = jnp.take_along_axis(chain.done, last[:, None], axis=1)[:, 0]
    return Batch(chain.obs[:, 0], chain.action[:, 0], reward, at_last, done, jnp.power(jnp.float32(gamma), steps))
