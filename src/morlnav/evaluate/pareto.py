"""Pareto evaluation of a preference-conditioned policy: the front over a fixed set of preferences.

For each preference ``w`` of a fixed set (:func:`~morlnav.agents.preferences.weight_grid`),
the policy conditioned on ``w`` runs the stage's evaluation suite (the same episodes for
every preference and seed); its **vector return** is the mean over episodes of the
undiscounted component returns, in raw reward units (docs/WORLD.md). Per seed, the vectors of all
preferences form that seed's set of points; from it:

- the **non-dominated** points (maximisation in all four objectives; moocore's filter);
- the **hypervolume** (moocore, exact) of the points after a fixed normalisation: each
  component mapped linearly from ``[REFERENCE_POINT, IDEAL_POINT]`` onto ``[0, 1]`` and
  clipped there, the reference point of the hypervolume being the origin (the normalised
  :data:`REFERENCE_POINT`). So a normalised hypervolume is a fraction of the box
  between the two points: 1 would be a policy reaching the ideal in every objective;
- the **expected utility** (Zintgraf et al. 2015, as in MORL-Baselines): the mean over the
  preferences of the set of ``max_p w . p`` over the normalised points ``p``;
- the **cardinality**: the number of distinct non-dominated points.

Metrics are per seed, then mean and 95% CI over seeds (as every evaluation metric).

The reference and ideal points are per-episode returns chosen once, for every stage and
run (so hypervolumes are comparable), documented in ``docs/MULTI_OBJECTIVE.md``:
``goal`` from -250 (500 steps receding from the goal, no success) to 2750 (success after
500 steps approaching it, the most a goal return can reach); ``safety`` from -2500 (a
collision after 25 steps inside 0.22 m of an obstacle) to 0 (no collision, never close);
``speed`` from -1500 (500 steps at 0.12 m/s: -2 ((0.22 - 0.12) 10)^2 - 1 = -3 per step)
to 0; ``smoothness`` from -3000 (500 steps at -6: spinning at 2 rad/s, -4, facing about
2 rad off the goal) to 0.
Points beyond the reference are clipped to it and add no volume.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
import moocore
import numpy as np
from rich.table import Table

from morlnav.agents.preferences import check_weight_set, weight_grid
from morlnav.evaluate.suite import (
    METRIC_KEYS,
    check_episodes,
    format_mean_ci,
    mean_ci95,
    run_suite,
    suite_meta,
    summarize,
)
from morlnav.runs.logs import FRONT_COLUMNS
from morlnav.sim.params import EnvParams
from morlnav.sim.rewards import OBJECTIVES

REFERENCE_POINT = np.array([-250.0, -2500.0, -1500.0, -3000.0])
IDEAL_POINT = np.array([2750.0, 0.0, 0.0, 0.0])
FRONT_METRICS = FRONT_COLUMNS  # hypervolume, expected utility, cardinality
RETURN_KEYS = tuple(f"return_{c}" for c in OBJECTIVES)


def normalise(returns) -> np.ndarray:
    """Raw vector returns ``(..., N_OBJECTIVES)`` mapped from [reference, ideal] onto [0, 1] and clipped."""
    r = np.asarray(returns, np.float64)
    return np.clip((r - REFERENCE_POINT) / (IDEAL_POINT - REFERENCE_POINT), 0.0, 1.0)


def _points(points) -> np.ndarray:
    p = np.asarray(points, np.float64)
    if p.ndim != 2 or p.shape[1] < 1 or p.shape[0] < 1:
        raise ValueError(f"points must be a (n >= 1, objectives) array; got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError("points must be finite")
    return p


def pareto_mask(points) -> np.ndarray:
    """Which of ``points`` ``(n, m)`` are non-dominated when every objective is maximised
    (of identical points only the first is kept)."""
    return np.asarray(moocore.is_nondominated(_points(points), maximise=True, keep_weakly=False), bool)


def hypervolume(normalised_points, reference=None) -> float:
    """The volume dominated by ``normalised_points`` (maximised) and dominating
    ``reference`` (default the origin), exact (moocore)."""
    p = _points(normalised_points)
    ref = np.zeros(p.shape[1]) if reference is None else np.asarray(reference, np.float64)
    return float(moocore.hypervolume(p, ref=ref, maximise=True))


def expected_utility(normalised_points, weights) -> float:
    """``mean_w max_p w . p`` over the preferences ``weights`` ``(k, m)`` and the points."""
    p = _points(normalised_points)
    w = np.asarray(weights, np.float64)
    return float(np.mean(np.max(w @ p.T, axis=1)))


def cardinality(points) -> int:
    """The number of distinct non-dominated points."""
    return int(pareto_mask(points).sum())


def dominance_margin(raw_front, raw_point) -> float:
    """How far the best point of ``raw_front`` is above ``raw_point`` in its *worst*
    objective, in normalised units: ``max_p min_i (p_i - q_i) / (ideal_i - reference_i)``.
    ``>= 0``: some front point weakly dominates (dominates or meets) the point; ``< 0``:
    none does, and the magnitude says by how much the closest one falls short."""
    return float(dominance_margins(_points(raw_front), np.asarray(raw_point, np.float64)))


def dominance_margins(raw_fronts, raw_points) -> np.ndarray:
    """:func:`dominance_margin` over batches: fronts ``(..., n, m)`` against points
    ``(..., m)`` (the same leading axes), unchecked (the bootstrap's inner loop)."""
    gaps = (np.asarray(raw_fronts) - np.asarray(raw_points)[..., None, :]) / (IDEAL_POINT - REFERENCE_POINT)
    return gaps.min(axis=-1).max(axis=-1)


def front_metrics(raw_points, weights) -> dict[str, float]:
    """Hypervolume and expected utility of the normalised points, and the cardinality."""
    norm = normalise(_points(raw_points))
    return {"hypervolume": hypervolume(norm), "expected_utility": expected_utility(norm, weights),
            "cardinality": float(cardinality(raw_points))}


def run_preferences(params: EnvParams, apply_fn: Callable, policy_params, weights, episodes: int = 100,
                    suite_seed: int | None = None) -> dict[str, np.ndarray]:
    """The suite for every preference of ``weights`` ``(W, 4)`` and every seed of the
    multi-objective ``policy_params`` (``{"net", "w"}``, leading seed axis ``S``), in one
    compiled run: ``{field: (W, S, episodes)}`` (the fields of :func:`run_suite`)."""
    weights = check_weight_set(weights)
    net = policy_params["net"]
    s = jax.tree_util.tree_leaves(net)[0].shape[0]
    k = len(weights)
    tiled = {"net": jax.tree.map(lambda x: jnp.concatenate([x] * k, axis=0), net),
             "w": jnp.repeat(jnp.asarray(weights, jnp.float32), s, axis=0)}
    out = run_suite(params, apply_fn, tiled, episodes, suite_seed)
    return {key: v.reshape(k, s, *v.shape[1:]) for key, v in out.items()}


def vector_returns(per_episode: dict[str, np.ndarray]) -> np.ndarray:
    """``(W, S, 4)``: per preference and seed, the mean raw return of each component."""
    return np.stack([np.asarray(per_episode[k], np.float64).mean(axis=-1) for k in RETURN_KEYS], axis=-1)


def mean_points(summary: dict) -> np.ndarray:
    """``(W, 4)``: per preference of a :func:`pareto_summary`, the mean over seeds of the vector returns."""
    return np.asarray(summary["front"]["points"], np.float64).mean(axis=0)


def pareto_summary(per_episode: dict[str, np.ndarray], weights, meta: dict | None = None) -> dict:
    """The Pareto evaluation of :func:`run_preferences`'s output, JSON-serialisable.

    Keys: ``suite`` (``meta``), ``normalisation`` (the reference and ideal points),
    ``weights`` (W x 4), ``preferences`` (per preference: ``w`` and its :func:`summarize`
    ``per_seed`` / ``across_seeds``), ``front`` (per seed: its points, their non-dominated
    mask and :data:`FRONT_METRICS`; across seeds: mean, ci95, n of each metric).
    """
    weights = check_weight_set(weights)
    vec = vector_returns(per_episode)  # (W, S, 4)
    prefs = []
    for i, w in enumerate(weights):
        s = summarize({k: v[i] for k, v in per_episode.items()})
        prefs.append({"w": w.tolist(), "per_seed": s["per_seed"], "across_seeds": s["across_seeds"]})
    return {
        "suite": {**(meta or {}), "seeds": int(vec.shape[1]), "preferences": len(weights)},
        "normalisation": {"reference_point": REFERENCE_POINT.tolist(), "ideal_point": IDEAL_POINT.tolist(),
                          "objectives": list(OBJECTIVES)},
        "weights": weights.tolist(),
        "preferences": prefs,
        "front": _front(np.swapaxes(vec, 0, 1), weights),
    }


def _front(points: np.ndarray, weights) -> dict:
    """A summary's ``front``: per seed the points ``(S, W, 4)``, their non-dominated mask and
    :data:`FRONT_METRICS`; across seeds mean, ci95 and n of each metric."""
    per_seed = {m: [] for m in FRONT_METRICS}
    for pts in points:
        for m, v in front_metrics(pts, weights).items():
            per_seed[m].append(v)
    across = {}
    for m in FRONT_METRICS:
        mean, half, n = mean_ci95(per_seed[m])
        across[m] = {"mean": mean, "ci95": half, "n": n}
    return {"points": points.tolist(), "nondominated": [pareto_mask(p).tolist() for p in points],
            "per_seed": per_seed, "across_seeds": across}


def sub_summary(summary: dict, indices) -> dict:
    """The :func:`pareto_summary` of the preferences ``indices`` of ``summary`` alone (the
    front's metrics recomputed over them; everything per preference is as it was), so that
    one compiled evaluation can serve several sets of preferences."""
    idx = [int(i) for i in indices]
    weights = np.asarray(summary["weights"], np.float64)[idx]
    points = np.asarray(summary["front"]["points"], np.float64)[:, idx]  # (S, W', 4)
    return {**summary, "suite": {**summary["suite"], "preferences": len(idx)}, "weights": weights.tolist(),
            "preferences": [summary["preferences"][i] for i in idx], "front": _front(points, weights)}


def evaluate_front(params: EnvParams, apply_fn: Callable, policy_params, weights, episodes: int = 100,
                   suite_seed: int | None = None) -> dict:
    """:func:`run_preferences` then :func:`pareto_summary` (the suite's facts under ``suite``)."""
    episodes = check_episodes(episodes)
    per_episode = run_preferences(params, apply_fn, policy_params, weights, episodes, suite_seed)
    return pareto_summary(per_episode, weights, suite_meta(params, episodes, suite_seed))


def training_front(snapshot) -> list[dict]:
    """The Pareto evaluation of a run during training (the ``front_fn`` of
    :func:`morlnav.train.train`), as ``pareto.csv`` rows: every seed's current policy over
    the weights grid of ``train.pareto_grid`` partitions, ``train.pareto_episodes`` suite
    episodes per preference; per seed its front metrics and its outcome rates (the mean
    over the preferences, which play the same episodes)."""
    cfg = snapshot.cfg
    weights = weight_grid(cfg.train.pareto_grid)
    per_episode = run_preferences(snapshot.env_params, snapshot.agent.greedy, snapshot.policy_params, weights,
                                  cfg.train.pareto_episodes)
    summary = pareto_summary(per_episode, weights)
    prefs = summary["preferences"]
    return [{"seed": seed, "episode": snapshot.episodes, "total_steps": snapshot.total_steps[i],
             **{m: summary["front"]["per_seed"][m][i] for m in FRONT_METRICS},
             **{m: float(np.mean([p["per_seed"][m][i] for p in prefs]))
                for m in ("success_rate", "collision_rate", "timeout_rate")}}
            for i, seed in enumerate(cfg.seeds)]


def format_front_table(summary: dict) -> Table:
    """A rich table: per preference its outcome rates and vector return (mean ± 95% CI over
    seeds), then the front's hypervolume, expected utility and cardinality."""
    suite = summary["suite"]
    table = Table(title=f"Pareto evaluation: stage {suite.get('stage', '?')}, {suite.get('episodes', '?')} "
                        f"episodes x {suite['seeds']} seed(s) x {suite['preferences']} preferences")
    table.add_column("w (goal/safety/speed/smooth)", no_wrap=True)
    for col in ("success", "collision", "timeout", *(f"R {c}" for c in OBJECTIVES)):
        table.add_column(col, justify="right")
    for p in summary["preferences"]:
        a = p["across_seeds"]
        table.add_row("/".join(f"{x:.3g}" for x in p["w"]),
                      *(format_mean_ci(a[k], True, 0) for k in ("success_rate", "collision_rate", "timeout_rate")),
                      *(format_mean_ci(a[k], digits=1) for k in RETURN_KEYS))
    fr = summary["front"]["across_seeds"]
    table.caption = (f"hypervolume {format_mean_ci(fr['hypervolume'], digits=3)}   "
                     f"expected utility {format_mean_ci(fr['expected_utility'], digits=3)}   "
                     f"cardinality {format_mean_ci(fr['cardinality'], digits=1)}   "
                     "(mean ± 95% CI over seeds; normalised returns)")
    return table


__all__ = ["FRONT_METRICS", "IDEAL_POINT", "METRIC_KEYS", "REFERENCE_POINT", "cardinality", "evaluate_front",
           "expected_utility", "front_metrics", "hypervolume", "normalise", "pareto_mask", "pareto_summary",
           "run_preferences", "sub_summary", "training_front", "vector_returns"]
