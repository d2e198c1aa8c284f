"""A fixed, seeded evaluation suite per stage: greedy policies, batched in JAX.

**The suite.** Episode ``i`` of a stage's suite uses the key
``fold_in(PRNGKey(base), i)`` (threefry2x32), split once into a reset key (start, goal,
heading, mover phases, first LiDAR noise) and a noise key whose ``fold_in(., t)`` drives
the LiDAR noise of step ``t``. So episode ``i`` is the same episode whatever the number
of episodes asked for, and whichever policy drives it (common random numbers: policies
and seeds are compared on identical episodes). The default ``base`` is
``(SUITE_SEED_OFFSET + zlib.crc32(stage_name)) mod 2**31``: stable across Python runs and
machines (unlike ``hash``), different per stage, and far from the small integers used as
training seeds. ``suite_seed=`` overrides it.

**The run.** :func:`run_suite` evaluates ``S`` trained seeds at once (``policy_params``
leaves carry a leading seed axis) on ``E`` episodes: ``vmap`` over seeds and episodes,
``lax.scan`` over ``params.timeout_steps`` steps (every episode has ended by then: the
timeout), one ``jit``. An episode that has ended is frozen (its state and accumulators
no longer change). The policy is used as given: pass a greedy, noise-free one. Any other
policy (a callable, a Stable-Baselines3 model) plays the same episodes, one Gymnasium step at
a time, with :func:`morlnav.evaluate.external.evaluate_policy`: it reuses :func:`start_motion`,
:func:`add_motion` and :func:`episode_metrics`, the pieces of the episode below. One episode
alone is :func:`scan_episode`, which can also record a value per step (a critic's
prediction, the reward's components) for analyses that need more than the metrics.

**The summary.** :func:`summarize` gives per-seed metrics, then their mean over seeds and
a 95% Student-t confidence interval of that mean. SPL follows Anderson et al. (2018),
"On Evaluation of Embodied Navigation Agents": ``mean_i S_i * l_i / max(p_i, l_i)`` with
``l_i`` the shortest distance that counts as a success: the straight start-goal line less
``goal_threshold`` (0.2 m), since the episode succeeds on entering that circle (with the
plain straight line a good path is *shorter* than ``l_i`` and SPL saturates at 1). The
straight line ignores boxes and movers, so on obstacle stages SPL here is optimistic (an
upper bound on the SPL with geodesic distances); on ``empty`` the two agree.
"""

from __future__ import annotations

import functools
import math
import zlib
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from rich.table import Table

from morlnav.files import format_number, write_json
from morlnav.runs.config import check_suite_size
from morlnav.sim import core
from morlnav.sim.core import PRNG_IMPL
from morlnav.sim.episode import add_step, start_stats
from morlnav.sim.outcomes import COLLISION_OBSTACLE, COLLISION_WALL, SUCCESS, TIMEOUT
from morlnav.sim.params import EnvParams
from morlnav.sim.rewards import OBJECTIVES

SUITE_SEED_OFFSET = 7_340_033  # any fixed constant; moves the suite away from seeds 0, 1, 2...

# Per-episode arrays returned by run_suite, each (S, E).
EPISODE_FIELDS = (
    "outcome", "steps", "time", "return", *(f"return_{c}" for c in OBJECTIVES),
    "path_length", "straight_line_distance", "shortest_path", "min_clearance", "smoothness", "mean_speed",
)

# Summary metrics: (key, label, unit), in table order.
METRICS = (
    ("success_rate", "success rate", ""),
    ("collision_wall_rate", "wall collision rate", ""),
    ("collision_obstacle_rate", "obstacle collision rate", ""),
    ("timeout_rate", "timeout rate", ""),
    ("collision_rate", "collision rate (wall + obstacle)", ""),
    ("time_to_goal", "time to goal (successes)", "s"),
    ("path_length_success", "path length (successes)", "m"),
    ("path_length_all", "path length (all)", "m"),
    ("spl", "SPL (l = start-goal distance - 0.2 m)", ""),
    ("min_clearance", "min clearance", "m"),
    ("smoothness", "mean |Δω| per step", "rad/s"),
    ("mean_speed", "mean linear speed", "m/s"),
    ("return", "return", ""),
    *((f"return_{c}", f"return: {c}", "") for c in OBJECTIVES),
)
METRIC_KEYS = tuple(m[0] for m in METRICS)

# Two-sided 95% Student-t quantiles t_{0.975, df}, df = 1..30 (computed with scipy.stats once).
_T975 = (
    12.706205, 4.302653, 3.182446, 2.776445, 2.570582, 2.446912, 2.364624, 2.306004, 2.262157, 2.228139,
    2.200985, 2.178813, 2.160369, 2.144787, 2.131450, 2.119905, 2.109816, 2.100922, 2.093024, 2.085963,
    2.079614, 2.073873, 2.068658, 2.063899, 2.059539, 2.055529, 2.051831, 2.048407, 2.045230, 2.042272,
)
_Z975 = 1.959963984540054


# ----------------------------------------------------------------------------- keys


def check_episodes(episodes) -> int:
    if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or episodes < 1:
        raise ValueError(f"episodes must be an integer >= 1; got {episodes!r}")
    return int(episodes)


def default_suite_seed(stage_name: str) -> int:
    """The default base seed of a stage's suite: ``(SUITE_SEED_OFFSET + crc32(name)) mod 2**31``."""
    return (SUITE_SEED_OFFSET + zlib.crc32(str(stage_name).encode("utf-8"))) % 2**31


def _base_seed(params: EnvParams, suite_seed) -> int:
    if suite_seed is None:
        return default_suite_seed(params.stage_name)
    if isinstance(suite_seed, bool) or not isinstance(suite_seed, (int, np.integer)) or not 0 <= suite_seed < 2**31:
        raise ValueError(f"suite_seed must be None or an integer in [0, 2**31); got {suite_seed!r}")
    return int(suite_seed)


def suite_keys(params: EnvParams, episodes: int, suite_seed: int | None = None) -> jax.Array:
    """The suite's episode keys, ``(episodes, 2)`` uint32: row ``i`` is ``fold_in(PRNGKey(base), i)``.

    Row ``i`` does not depend on ``episodes``. ``base`` is ``suite_seed`` or, by default,
    :func:`default_suite_seed` of ``params.stage_name``.
    """
    episodes = check_episodes(episodes)
    root = jax.random.PRNGKey(_base_seed(params, suite_seed), impl=PRNG_IMPL)
    return jax.vmap(lambda i: jax.random.fold_in(root, i))(jnp.arange(episodes, dtype=jnp.uint32))


# ----------------------------------------------------------------------------- run


class Motion(NamedTuple):
    """What the suite adds to :class:`~morlnav.sim.episode.EpisodeStats`: the sums behind its
    smoothness (mean ``|Δω|`` per step, the first step against ``ω = 0``: the robot starts at
    rest) and its mean speed."""

    abs_dw_sum: jax.Array
    prev_omega: jax.Array
    speed_sum: jax.Array


def start_motion() -> Motion:
    """The motion sums before the first step (the robot at rest: ``ω = 0``)."""
    zero = jnp.float32(0.0)
    return Motion(zero, zero, zero)


def add_motion(motion: Motion, info) -> Motion:
    """``motion`` after one step whose simulator ``info`` has its commanded ``linear_velocity``
    and ``angular_velocity``."""
    omega = info["angular_velocity"]
    return Motion(motion.abs_dw_sum + jnp.abs(omega - motion.prev_omega), jnp.asarray(omega, jnp.float32),
                  motion.speed_sum + info["linear_velocity"])


def episode_metrics(params: EnvParams, state: core.EnvState, stats, motion: Motion, outcome) -> dict:
    """An episode's ``EPISODE_FIELDS`` from its final state, its
    :class:`~morlnav.sim.episode.EpisodeStats` (the start's clearance counted), its
    :class:`Motion` and the outcome code of its last step."""
    n = jnp.maximum(state.steps, 1).astype(jnp.float32)
    out = {
        "outcome": outcome, "steps": state.steps, "time": state.time, "return": stats.reward,
        "path_length": stats.path_length, "straight_line_distance": state.initial_goal_distance,
        "shortest_path": jnp.maximum(state.initial_goal_distance - params.goal_threshold, 0.0),
        "min_clearance": stats.min_clearance, "smoothness": motion.abs_dw_sum / n, "mean_speed": motion.speed_sum / n,
    }
    for j, c in enumerate(OBJECTIVES):
        out[f"return_{c}"] = stats.components[j]
    return out


def scan_episode(params: EnvParams, apply_fn, policy_params, key, trace: Callable | None = None):
    """One greedy episode from ``key``, scanned for ``timeout_steps`` steps; returns its metrics.

    With ``trace(obs, action, info, state)`` it returns ``(metrics, (per_step, played))``: what
    ``trace`` gave at every step (``state`` is the one ``action`` was taken in, ``info`` the
    simulator's of that step), stacked on a leading time axis, and whether the episode was
    still running at that step (the steps after its end are frozen copies, not played)."""
    k_reset, k_noise = jax.random.split(key)
    obs, state = core.reset(k_reset, params)
    stats = start_stats(core.reset_info(params, state)["min_obstacle_dist"])  # the start counts

    def body(carry, t):
        obs, state, stats, motion, done, outcome = carry
        action = apply_fn(policy_params, obs)
        obs2, state2, reward, terminated, truncated, info = core.step(
            jax.random.fold_in(k_noise, t), state, action, params)
        new = (obs2, state2, add_step(stats, reward, info, state.pos, state2.pos), add_motion(motion, info),
               done | terminated | truncated, info["outcome"])
        recorded = None if trace is None else (trace(obs, action, info, state), ~done)
        # Freeze finished episodes: stepping past the end is undefined.
        return jax.tree.map(lambda n, o: jnp.where(~done, n, o), new, carry), recorded

    init = (obs, state, stats, start_motion(), jnp.array(False), jnp.int32(0))
    (_, state, stats, motion, _, outcome), recorded = jax.lax.scan(
        body, init, jnp.arange(params.timeout_steps, dtype=jnp.uint32))
    metrics = episode_metrics(params, state, stats, motion, outcome)
    return metrics if trace is None else (metrics, recorded)


@functools.partial(jax.jit, static_argnames=("apply_fn",))
def _run_batch(params: EnvParams, policy_params, keys, apply_fn):
    per_episode = jax.vmap(lambda pp, k: scan_episode(params, apply_fn, pp, k), in_axes=(None, 0))
    return jax.vmap(per_episode, in_axes=(0, None))(policy_params, keys)


def n_seeds(policy_params) -> int:
    """The length of the leading seed axis shared by every leaf of ``policy_params``."""
    leaves = jax.tree_util.tree_leaves(policy_params)
    if not leaves:
        raise ValueError("policy_params has no array leaves, so no seed axis; give each leaf a leading seed axis")
    sizes = {np.shape(leaf)[0] if np.ndim(leaf) else None for leaf in leaves}
    if None in sizes or len(sizes) != 1:
        shapes = sorted(map(str, sizes))
        raise ValueError(f"every policy_params leaf needs the same leading seed axis; got sizes {shapes}")
    return int(sizes.pop())


def run_suite(params: EnvParams, apply_fn: Callable, policy_params, episodes: int = 100,
              suite_seed: int | None = None) -> dict[str, np.ndarray]:
    """Run the stage's suite for every seed of ``policy_params``.

    Args:
        params: simulator parameters (:func:`morlnav.make_params`); the stage, timeout and
            noise of the suite.
        apply_fn: ``apply_fn(policy_params_of_one_seed, obs (44,)) -> action (2,)``, a pure,
            greedy JAX policy returning the normalised continuous action. It is a static jit
            argument: reuse the same function object to reuse the compiled suite.
        policy_params: a pytree whose leaves have a leading seed axis ``S``.
        episodes: the first ``episodes`` episodes of the suite (int >= 1).
        suite_seed: the suite's base seed; ``None`` for the stage's default (see module doc).

    Returns:
        ``{field: (S, episodes) array}`` for ``EPISODE_FIELDS``: ``outcome`` (codes of
        :mod:`morlnav.sim.outcomes`), ``steps``, ``time`` (sim seconds to the end),
        ``return`` and ``return_<component>`` (raw reward units), ``path_length`` (sum of
        the distances moved per step, m), ``straight_line_distance`` (start to goal, m),
        ``min_clearance`` (m, start included), ``smoothness`` (mean ``|Δω|`` per step, rad/s,
        the first step against ``ω = 0``), ``mean_speed`` (mean commanded linear speed, m/s).
    """
    episodes = check_episodes(episodes)
    check_suite_size(1, n_seeds(policy_params), episodes, "the evaluation")
    keys = suite_keys(params, episodes, suite_seed)
    out = _run_batch(params, policy_params, keys, apply_fn=apply_fn)
    return {k: np.asarray(out[k]) for k in EPISODE_FIELDS}


# ----------------------------------------------------------------------------- summary


def t_quantile_975(df: int) -> float:
    """Two-sided 95% Student-t quantile ``t_{0.975, df}``.

    A table for ``df <= 30``; beyond, the Cornish-Fisher expansion of the t quantile in the
    normal one (Abramowitz & Stegun 26.7.5), within 1e-7 of the exact value there.
    """
    if df < 1:
        raise ValueError(f"df must be >= 1; got {df!r}")
    if df <= len(_T975):
        return _T975[df - 1]
    z, n = _Z975, float(df)
    return (z + (z**3 + z) / (4 * n) + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * n**2)
            + (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / (384 * n**3)
            + (79 * z**9 + 776 * z**7 + 1482 * z**5 - 1920 * z**3 - 945 * z) / (92160 * n**4))


def _json_float(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def _mean_or_nan(values, mask) -> np.ndarray:
    """Row means over the entries where ``mask``; NaN for a row with none."""
    count = mask.sum(axis=1)
    total = np.where(mask, values, 0.0).sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def _per_seed(ep: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    outcome = np.asarray(ep["outcome"])
    f = {k: np.asarray(ep[k], np.float64) for k in EPISODE_FIELDS if k != "outcome"}
    success = outcome == SUCCESS
    path, line = f["path_length"], f["shortest_path"]
    with np.errstate(invalid="ignore", divide="ignore"):
        spl_terms = np.where(success, line / np.maximum(np.maximum(path, line), 1e-12), 0.0)
    per = {
        "success_rate": success.mean(axis=1),
        "collision_wall_rate": (outcome == COLLISION_WALL).mean(axis=1),
        "collision_obstacle_rate": (outcome == COLLISION_OBSTACLE).mean(axis=1),
        "timeout_rate": (outcome == TIMEOUT).mean(axis=1),
        "collision_rate": ((outcome == COLLISION_WALL) | (outcome == COLLISION_OBSTACLE)).mean(axis=1),
        "time_to_goal": _mean_or_nan(f["time"], success),
        "path_length_success": _mean_or_nan(path, success),
        "path_length_all": path.mean(axis=1),
        "spl": spl_terms.mean(axis=1),
        "min_clearance": f["min_clearance"].mean(axis=1),
        "smoothness": f["smoothness"].mean(axis=1),
        "mean_speed": f["mean_speed"].mean(axis=1),
        "return": f["return"].mean(axis=1),
    }
    for c in OBJECTIVES:
        per[f"return_{c}"] = f[f"return_{c}"].mean(axis=1)
    return per


def mean_ci95(values) -> tuple[float | None, float | None, int]:
    """Mean, 95% CI half-width (Student t, ``t_{0.975, n-1} * s / sqrt(n)``) and ``n``.

    Non-finite values (a seed with no success has no time to goal) are left out; ``n``
    counts the rest. The mean is ``None`` when ``n == 0``, the half-width when ``n < 2``.
    """
    v = np.asarray(values, np.float64)
    v = v[np.isfinite(v)]
    n = int(v.size)
    if n == 0:
        return None, None, 0
    mean = float(v.mean())
    if n < 2:
        return mean, None, n
    half = t_quantile_975(n - 1) * float(v.std(ddof=1)) / math.sqrt(n)
    return mean, half, n


def summarize(per_episode: dict[str, np.ndarray], meta: dict | None = None) -> dict:
    """Per-seed metrics and their mean and 95% CI across seeds, JSON-serialisable.

    Args:
        per_episode: :func:`run_suite`'s output (``(S, E)`` arrays).
        meta: optional JSON-serialisable facts about the run, stored under ``"suite"``.

    Returns a dict with keys:
        ``suite``: ``meta`` plus ``seeds`` (S) and ``episodes`` (E);
        ``metrics``: ``[{"key", "label", "unit"}]`` in table order;
        ``per_seed``: ``{metric: [S values]}``;
        ``across_seeds``: ``{metric: {"mean", "ci95", "n"}}`` (``ci95`` the half-width).
    Metrics (``METRIC_KEYS``): ``success_rate``, ``collision_wall_rate``,
    ``collision_obstacle_rate``, ``timeout_rate`` (fractions of episodes, summing to 1),
    ``collision_rate`` (wall + obstacle),
    ``time_to_goal`` (mean sim seconds over successes), ``path_length_success`` and
    ``path_length_all`` (m), ``spl``, ``min_clearance`` (mean over episodes of each
    episode's minimum, m), ``smoothness`` (rad/s), ``mean_speed`` (m/s), ``return`` and
    ``return_<component>`` (mean over episodes). Undefined values (no success) are ``None``.
    """
    outcome = np.asarray(per_episode["outcome"])
    if outcome.ndim != 2:
        raise ValueError(f"per_episode arrays must be (seeds, episodes); got outcome shape {outcome.shape}")
    per = _per_seed(per_episode)
    across = {}
    for key in METRIC_KEYS:
        mean, half, n = mean_ci95(per[key])
        across[key] = {"mean": mean, "ci95": half, "n": n}
    return {
        "suite": {**(meta or {}), "seeds": int(outcome.shape[0]), "episodes": int(outcome.shape[1])},
        "metrics": [{"key": k, "label": label, "unit": unit} for k, label, unit in METRICS],
        "per_seed": {k: [_json_float(x) for x in per[k]] for k in METRIC_KEYS},
        "across_seeds": across,
    }


def suite_meta(params: EnvParams, episodes: int, suite_seed: int | None = None) -> dict:
    """The JSON facts that identify a suite: stage, base seed, episodes, dt, timeout, noise, reward."""
    return {
        "stage": params.stage_name,
        "suite_seed": _base_seed(params, suite_seed),
        "episodes": check_episodes(episodes),
        "dt": params.dt,
        "timeout_steps": params.timeout_steps,
        "lidar_noise": params.lidar_noise,
        "reward": params.reward_variant,
    }


def evaluate(params: EnvParams, apply_fn: Callable, policy_params, episodes: int = 100,
             suite_seed: int | None = None) -> dict:
    """:func:`run_suite` then :func:`summarize` (with :func:`suite_meta` under ``"suite"``)."""
    episodes = check_episodes(episodes)
    per_episode = run_suite(params, apply_fn, policy_params, episodes, suite_seed)
    return summarize(per_episode, suite_meta(params, episodes, suite_seed))


# ----------------------------------------------------------------------------- output


def format_mean_ci(agg: dict, percent: bool = False, digits: int = 2) -> str:
    """``{"mean", "ci95"}`` as ``"m ± h"`` (``"—"`` when undefined), fixed-point or percent."""
    m, h = agg["mean"], agg["ci95"]
    if m is None:
        return "—"
    return format_number(m, digits, percent) + ("" if h is None else " ± " + format_number(h, digits, percent))


def format_table(summary: dict) -> Table:
    """A rich table: one row per metric; mean, 95% CI half-width, then one column per seed."""
    suite = summary.get("suite", {})
    seeds = int(suite.get("seeds", len(next(iter(summary["per_seed"].values()), []))))
    title = f"Evaluation: stage {suite.get('stage', '?')}, {suite.get('episodes', '?')} episodes x {seeds} seed(s)"
    table = Table(title=title)
    table.add_column("metric")
    table.add_column("unit")
    table.add_column("mean", justify="right")
    table.add_column("± 95% CI", justify="right")
    labels = summary.get("seeds") or list(range(seeds))  # a run's seeds by their values
    for s in labels:
        table.add_column(f"seed {s}", justify="right")
    for m in summary["metrics"]:
        agg = summary["across_seeds"][m["key"]]
        table.add_row(m["label"], m["unit"], format_number(agg["mean"]), format_number(agg["ci95"]),
                      *(format_number(v) for v in summary["per_seed"][m["key"]]))
    return table


__all__ = ["EPISODE_FIELDS", "METRICS", "METRIC_KEYS", "Motion", "add_motion", "check_episodes", "default_suite_seed",
           "episode_metrics", "evaluate", "format_mean_ci", "format_table", "mean_ci95", "n_seeds", "run_suite",
           "start_motion", "suite_keys", "suite_meta", "summarize", "t_quantile_975", "write_json"]
