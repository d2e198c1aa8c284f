"""Preference weights over the objectives (:data:`morlnav.sim.rewards.OBJECTIVES`: goal,
safety, speed, smoothness).

A preference ``w`` lives on the simplex: one weight ``>= 0`` per objective, summing to 1.
The scalar utility of a vector return ``R`` (raw reward units) is ``w . R``; equal weights
(``1/4`` each) rank policies exactly as the scalar reward does (its plain sum, docs/WORLD.md).

Learners may scale each component for learning (``agent.component_scale``); their
critics then estimate scaled returns ``c * R``, and every scalarisation inside a learner
uses ``(w / c) . Q`` (:func:`scalarise`) so that the preference keeps its raw-unit meaning.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from morlnav.agents.replay import truncated_n_step
from morlnav.sim.rewards import N_OBJECTIVES, OBJECTIVES

# Named preferences, in the order of OBJECTIVES (``compare`` uses the first three).
NAMED_PREFERENCES = {
    "balanced": (0.25, 0.25, 0.25, 0.25),
    "safety": (0.1, 0.7, 0.1, 0.1),
    "speed": (0.1, 0.1, 0.7, 0.1),
    "goal": (0.7, 0.1, 0.1, 0.1),
    "smooth": (0.1, 0.1, 0.1, 0.7),
}
COMPARE_PREFERENCES = ("balanced", "safety", "speed")


class PreferenceError(ValueError):
    """Bad preference weights; the message says what is allowed."""


def sample_weights(key, shape: tuple[int, ...] = (), alpha: float = 1.0) -> jax.Array:
    """Weights drawn from the whole simplex, Dirichlet(alpha, alpha, alpha, alpha) (1:
    uniform; below 1 towards the corners and edges), ``shape + (4,)``."""
    return jax.random.dirichlet(key, jnp.full(N_OBJECTIVES, alpha, jnp.float32), shape)


def scalarise(w, q, component_scale: Sequence[float]):
    """``sum_i w_i q_i / c_i`` over the last axis: the raw-unit utility of scaled values ``q``."""
    return jnp.sum(w * q / jnp.asarray(component_scale, jnp.float32), axis=-1)


def weight_grid(partitions: int) -> np.ndarray:
    """The simplex-lattice design (Das and Dennis 1998): every ``w`` with entries in
    ``{0, 1/n, ..., 1}`` summing to 1, ``n = partitions``; ``C(n + 3, 3)`` weights in a
    fixed order (lexicographic, descending in the first weight). ``n = 1`` gives the four
    corners, ``n = 2`` 10 weights, ``n = 3`` 20, ``n = 4`` 35."""
    if isinstance(partitions, bool) or not isinstance(partitions, (int, np.integer)) or partitions < 1:
        raise PreferenceError(f"the weights grid needs an integer number of partitions >= 1; got {partitions!r}")
    n = int(partitions)
    rows = [c for c in itertools.product(range(n, -1, -1), repeat=N_OBJECTIVES - 1) if sum(c) <= n]
    grid = np.array([[*c, n - sum(c)] for c in rows], np.float64) / n
    assert len(grid) == math.comb(n + N_OBJECTIVES - 1, N_OBJECTIVES - 1)
    return grid.astype(np.float32)


def safety_sweep(points: int) -> np.ndarray:
    """``points`` preferences with the safety weight from 0 to 1, equally spaced, and the
    other objectives' weights sharing the rest equally: ``(points, N_OBJECTIVES)``."""
    if isinstance(points, bool) or not isinstance(points, (int, np.integer)) or points < 2:
        raise PreferenceError(f"the safety sweep needs an integer number of points >= 2; got {points!r}")
    s = np.linspace(0.0, 1.0, int(points))
    rest = (1.0 - s) / (N_OBJECTIVES - 1)
    safety = OBJECTIVES.index("safety")
    return np.stack([s if i == safety else rest for i in range(N_OBJECTIVES)], axis=1).astype(np.float32)


def check_weights(values, what: str = "weights") -> np.ndarray:
    """``values`` as a preference on the simplex: one finite number ``>= 0`` per objective, not all
    zero; weights that do not sum to 1 are divided by their sum (normalised)."""
    try:
        w = np.asarray(values, np.float64)
    except (TypeError, ValueError) as exc:
        raise PreferenceError(f"{what} must be {N_OBJECTIVES} numbers ({', '.join(OBJECTIVES)}); "
                              f"got {values!r}") from exc
    if w.ndim != 1 or w.shape[0] != N_OBJECTIVES:
        raise PreferenceError(f"{what} must be {N_OBJECTIVES} numbers, one per objective "
                              f"({', '.join(OBJECTIVES)}); got {w.size}: {values!r}")
    if not np.all(np.isfinite(w)):
        raise PreferenceError(f"{what} must be finite numbers (no NaN or inf); got {values!r}")
    if np.any(w < 0):
        raise PreferenceError(f"{what} must be >= 0; got {values!r}")
    with np.errstate(over="ignore"):
        total = w.sum()
    if not np.isfinite(total):
        raise PreferenceError(f"{what} are too large to normalise (their sum overflows); got {values!r}")
    if not w.sum() > 0:
        raise PreferenceError(f"{what} must not all be zero (they are normalised to sum to 1); got {values!r}")
    return (w / w.sum()).astype(np.float32)


def check_weight_set(weights) -> np.ndarray:
    """``(k, 4)`` preferences, each checked and normalised (:func:`check_weights`)."""
    try:
        w = np.asarray(weights, np.float64)
    except (TypeError, ValueError) as exc:
        raise PreferenceError(f"weights must be a (k, {N_OBJECTIVES}) array of preferences; got {weights!r}") from exc
    if w.ndim != 2 or w.shape[0] < 1:
        raise PreferenceError(f"weights must be a (k >= 1, {N_OBJECTIVES}) array of preferences; got shape {w.shape}")
    return np.stack([check_weights(row, f"weights[{i}]") for i, row in enumerate(w)])


def parse_weights(text: str) -> np.ndarray:
    """``"0.1,0.6,0.2,0.1"`` or a name of :data:`NAMED_PREFERENCES` -> a normalised preference."""
    name = text.strip().lower()
    if name in NAMED_PREFERENCES:
        return np.asarray(NAMED_PREFERENCES[name], np.float32)
    parts = [p for p in name.replace(" ", "").split(",") if p]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise PreferenceError(
            f"--weights must be {N_OBJECTIVES} comma-separated numbers ({', '.join(OBJECTIVES)}), "
            f"e.g. 0.1,0.6,0.2,0.1, or a name ({', '.join(NAMED_PREFERENCES)}); got {text!r}") from None
    return check_weights(values, "--weights")


def relabel(key, batch, k: int, alpha: float = 1.0):
    """Each of a batch's ``B`` transitions repeated ``k`` times, each copy with its own
    preference drawn from the whole simplex (:func:`sample_weights` with ``alpha``):
    ``(batch of B*k, weights (B*k, 4))``
    (transition ``i``'s copies are rows ``i*k .. i*k + k - 1``).

    An n-step batch that holds each row's preference (``batch.preference``: the replay
    stores them, ``n_step_preferences: behaviour``) keeps its n-step return for the first
    copy alone, trained under the preference it was collected under; the other ``k - 1``
    copies take fresh preferences and the one-step transition (``batch.one_step``). The
    actions after the first were chosen for the behaviour preference, so an n-step return
    is that preference's evidence only; a one-step transition is every preference's.
    """
    rows = jax.tree_util.tree_leaves(batch)[0].shape[0]
    if batch.preference is None:
        repeated = jax.tree.map(lambda x: jnp.repeat(x, k, axis=0), batch)
        return repeated, sample_weights(key, (rows * k,), alpha)
    one = batch.one_step

    def copies(n_step_field, one_step_field):  # (B, ...) twice -> (B*k, ...), copy 0 the n-step one
        rest = jnp.repeat(one_step_field[:, None], k - 1, axis=1)
        both = jnp.concatenate([n_step_field[:, None], rest], axis=1)
        return both.reshape((rows * k,) + n_step_field.shape[1:])

    mixed = type(batch)(*(copies(getattr(batch, f), getattr(one, f))
                          for f in ("obs", "action", "reward", "next_obs", "done", "discount")))
    w = sample_weights(key, (rows, k), alpha).at[:, 0].set(batch.preference)
    return mixed, w.reshape(rows * k, N_OBJECTIVES)


def matched_n_step(batch, w, target_policy, tolerance: float, gamma: float):
    """The relabelled n-step ``batch`` (rows holding their steps: ``batch.chain``) with each
    row's return stopped where its preference's policy would have acted otherwise
    (``n_step_preferences: matched``).

    Row ``i``'s step ``k >= 1`` is followed while every step up to it has a stored action
    within ``tolerance`` (each component) of ``target_policy(obs_k, w_i)``: up to there the
    return is one that the policy for ``w_i`` could have collected itself, so it is evidence
    for ``w_i``, where an uncorrected n-step return (``all``) is the behaviour's. A truncated
    return bootstraps from the state where the actions part. For a deterministic target
    policy this is Retrace's trace cut (Munos et al. 2016, ``c_k = 0`` where the behaviour's
    action is not the target's), the indicator widened to a box of ``tolerance``.
    ``target_policy(obs (R, n - 1, d), w (R, 1, N)) -> (R, n - 1, act_dim)``.
    """
    return truncated_n_step(batch.chain, policy_follows(batch.chain, w, target_policy, tolerance), gamma)


def policy_follows(chain, w, target_policy, tolerance: float):
    """``(R, n - 1)``: whether each later step's stored action of ``chain`` is, within
    ``tolerance`` in every component, what ``target_policy`` does there under the row's ``w``."""
    acted = target_policy(chain.obs[:, 1:], w[:, None, :])
    return jnp.all(jnp.abs(acted - chain.action[:, 1:]) <= tolerance, axis=-1)
