"""The running statistics of one episode, kept the same way by training and by evaluation.

:class:`EpisodeStats` is a pytree accumulated step by step with :func:`add_step` (pure,
``jit``/``vmap``-able): the raw scalar return, the raw return of each objective, the path
length and the minimum clearance. Evaluation adds the sums behind its smoothness and speed
metrics (:mod:`morlnav.evaluate.suite`); the training log has no such columns.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from morlnav.sim.rewards import N_OBJECTIVES


class EpisodeStats(NamedTuple):
    reward: jax.Array  # () raw scalar return
    components: jax.Array  # (N_OBJECTIVES,) raw return of each objective
    path_length: jax.Array  # () m, the distance moved step by step
    min_clearance: jax.Array  # () m


def start_stats(min_clearance=jnp.inf) -> EpisodeStats:
    """The statistics before the first step; ``min_clearance``: the start's clearance when it
    counts (evaluation), else infinity (the training log counts the steps only)."""
    z = jnp.float32(0.0)
    return EpisodeStats(z, jnp.zeros(N_OBJECTIVES, jnp.float32), z, jnp.asarray(min_clearance, jnp.float32))


def add_step(stats: EpisodeStats, reward, info, old_pos, new_pos) -> EpisodeStats:
    """``stats`` after one step with scalar ``reward`` and the simulator's ``info``, the robot
    moving from ``old_pos`` to ``new_pos``."""
    return EpisodeStats(
        reward=stats.reward + reward,
        components=stats.components + info["reward_components"],
        path_length=stats.path_length + jnp.linalg.norm(new_pos - old_pos),
        min_clearance=jnp.minimum(stats.min_clearance, info["min_obstacle_dist"]),
    )
