"""The paper's multi-objective claims, checked on one trained front.

A multi-objective learner is worth its cost if its one model, steered by a preference,

- is **safe when asked**: at the safety-heavy preference ``(0.1, 0.7, 0.1, 0.1)`` at most
  :data:`SAFETY_MAX_COLLISIONS` collisions with at least :data:`SAFETY_MIN_SUCCESS` success;
- **obeys the preference**: over the safety sweep (the safety weight from 0 to 1, the other
  weights sharing the rest) the collision rate falls, Spearman's rank correlation between
  weight and collision rate at most :data:`SPEARMAN_MAX` (its interval, as the margin's below,
  from the bootstrap over seeds: :func:`sweep_spearman_ci`);
- **is no worse than a scalar-reward agent**: some point of its front dominates or meets
  each single-objective agent, the dominance margin
  (:func:`morlnav.evaluate.pareto.dominance_margin`) at least 0. Its interval comes from
  the bootstrap over seeds (the front's seeds and the agent's resampled independently, the
  percentile interval), as the scores' intervals elsewhere
  (:mod:`morlnav.evaluate.statistics`).

The front is evaluated at :func:`claim_weights`: the simplex grid (its hypervolume and
expected utility are the front's quality), then the safety sweep, then the named
preferences, all in one compiled suite (:func:`morlnav.evaluate.run.evaluate_front_run`).
"""

from __future__ import annotations

import numpy as np
from scipy.stats import rankdata, spearmanr

from morlnav.agents.preferences import NAMED_PREFERENCES, safety_sweep, weight_grid
from morlnav.evaluate.pareto import FRONT_METRICS, dominance_margins, front_metrics
from morlnav.evaluate.statistics import percentile_interval
from morlnav.evaluate.suite import mean_ci95
from morlnav.sim.rewards import OBJECTIVES

CLAIM_GRID = 3  # 20 preferences: the front whose hypervolume and EU are reported
CLAIM_SWEEP = 6  # safety weight 0, 0.2, ..., 1
SAFETY_MAX_COLLISIONS = 0.02
SAFETY_MIN_SUCCESS = 0.90
SPEARMAN_MAX = -0.9
RESAMPLES = 2000
# Collision rates are counts over episodes, so two distinct rates differ by at least one
# episode in the suite's 200,000 (MAX_SUITE_EPISODES); rounding to 9 decimals before ranking
# makes equal counts tie, which a mean summed in another order would split by its last bit.
RATE_DECIMALS = 9

__all__ = ["CLAIM_GRID", "CLAIM_SWEEP", "SAFETY_MAX_COLLISIONS", "SAFETY_MIN_SUCCESS", "SPEARMAN_MAX",
           "claim_weights", "dominance_margin_ci", "front_claims", "per_seed_vector_return", "sweep_spearman",
           "sweep_spearman_ci"]


def claim_weights(grid: int = CLAIM_GRID, sweep: int = CLAIM_SWEEP) -> np.ndarray:
    """The preferences a front is evaluated at: the weights grid of ``grid`` partitions,
    the safety sweep of ``sweep`` points, the named preferences (in that order)."""
    named = np.array(list(NAMED_PREFERENCES.values()), np.float32)
    return np.concatenate([weight_grid(grid), safety_sweep(sweep), named]).astype(np.float32)


def per_seed_vector_return(summary: dict) -> np.ndarray:
    """``(S, 4)``: per seed the mean raw return of each objective, from an evaluation
    summary (:func:`morlnav.evaluate.suite.summarize`)."""
    return np.array([summary["per_seed"][f"return_{c}"] for c in OBJECTIVES], np.float64).T


def dominance_margin_ci(front_points, agent_points, resamples: int = RESAMPLES, level: float = 0.95,
                        seed: int = 0) -> dict[str, float]:
    """The dominance margin of the seed-mean front over the seed-mean agent, and its
    percentile bootstrap interval: each resample draws the front's seeds and the agent's
    seeds with replacement (independently: they are different runs).

    ``front_points``: ``(S, W, 4)`` raw vector returns per seed and preference;
    ``agent_points``: ``(S', 4)`` per seed. Returns ``{"margin", "low", "high"}``."""
    front = np.asarray(front_points, np.float64)
    agent = np.asarray(agent_points, np.float64)
    if front.ndim != 3 or front.shape[-1] != len(OBJECTIVES) or front.shape[0] < 1:
        raise ValueError(f"front_points must be (seeds, preferences, {len(OBJECTIVES)}); got shape {front.shape}")
    if agent.ndim != 2 or agent.shape[-1] != len(OBJECTIVES) or agent.shape[0] < 1:
        raise ValueError(f"agent_points must be (seeds, {len(OBJECTIVES)}); got shape {agent.shape}")
    if not 0 < level < 1:
        raise ValueError(f"level must be in (0, 1); got {level}")
    rng = np.random.default_rng(seed)
    f_idx = rng.integers(0, front.shape[0], (resamples, front.shape[0]))
    a_idx = rng.integers(0, agent.shape[0], (resamples, agent.shape[0]))
    boot = dominance_margins(front[f_idx].mean(axis=1), agent[a_idx].mean(axis=1))
    low, high = percentile_interval(boot, level)
    return {"margin": float(dominance_margins(front.mean(axis=0), agent.mean(axis=0))), "low": low, "high": high}


def sweep_spearman(safety_weights, collision_rates) -> float:
    """Spearman's rank correlation between the safety weight and the collision rate (NaN
    when either is constant: a flat sweep shows no trade-off)."""
    w = np.asarray(safety_weights, np.float64)
    c = np.round(np.asarray(collision_rates, np.float64), RATE_DECIMALS)
    if np.ptp(w) == 0 or np.ptp(c) == 0:
        return float("nan")
    return float(spearmanr(w, c).statistic)


def sweep_spearman_ci(safety_weights, per_seed_collisions, resamples: int = RESAMPLES, level: float = 0.95,
                      seed: int = 0) -> dict[str, float]:
    """The sweep's Spearman (:func:`sweep_spearman` of the seed-mean collision rates) and its
    percentile bootstrap interval: each resample draws the seeds with replacement and
    correlates the weights with that resample's mean collision rates.

    ``per_seed_collisions``: ``(S, P)``, per seed the collision rate at each of the ``P``
    weights. A resample whose collision rates are all equal has no rank correlation and is
    left out of the interval; NaN bounds if every resample is."""
    w = np.asarray(safety_weights, np.float64)
    per_seed = np.asarray(per_seed_collisions, np.float64)
    if per_seed.ndim != 2 or per_seed.shape[1] != len(w) or per_seed.shape[0] < 1:
        raise ValueError(f"per_seed_collisions must be (seeds, {len(w)} weights); got shape {per_seed.shape}")
    if not 0 < level < 1:
        raise ValueError(f"level must be in (0, 1); got {level}")
    rho = sweep_spearman(w, per_seed.mean(axis=0))
    idx = np.random.default_rng(seed).integers(0, per_seed.shape[0], (resamples, per_seed.shape[0]))
    boot = np.round(per_seed[idx].mean(axis=1), RATE_DECIMALS)  # (resamples, P)
    # Spearman = Pearson of the ranks (ties at their mean rank, as spearmanr), for every resample at once
    rw = rankdata(w) - (len(w) + 1) / 2
    rc = rankdata(boot, axis=1)
    rc -= rc.mean(axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        r = (rc @ rw) / np.sqrt((rc ** 2).sum(axis=1) * (rw ** 2).sum())
    r = r[np.isfinite(r) & (np.ptp(boot, axis=1) > 0)]
    if np.ptp(w) == 0 or r.size == 0:
        return {"spearman": rho, "low": float("nan"), "high": float("nan")}
    low, high = percentile_interval(r, level)
    return {"spearman": rho, "low": low, "high": high}


def front_claims(front: dict, against: dict[str, np.ndarray], grid: int = CLAIM_GRID,
                 sweep: int = CLAIM_SWEEP) -> dict:
    """Every claim of the module docstring for one Pareto evaluation ``front`` (made at
    :func:`claim_weights` ``(grid, sweep)``) against the single-objective agents
    ``against`` (``{name: (S', 4) per-seed vector returns}``, see
    :func:`per_seed_vector_return`). JSON-serialisable; ``met`` is every claim together."""
    weights = claim_weights(grid, sweep)
    given = np.asarray(front["weights"], np.float64)
    if given.shape != weights.shape or not np.allclose(given, weights, atol=1e-6):
        raise ValueError(f"the front was not evaluated at claim_weights({grid}, {sweep}) "
                         f"({len(front['weights'])} preferences, expected {len(weights)})")
    n_grid, n_sweep = len(weight_grid(grid)), sweep
    prefs = front["preferences"]
    safety = prefs[n_grid + n_sweep + list(NAMED_PREFERENCES).index("safety")]["across_seeds"]
    safe = {"success_rate": safety["success_rate"], "collision_rate": safety["collision_rate"],
            "timeout_rate": safety["timeout_rate"],
            "met": bool(safety["success_rate"]["mean"] >= SAFETY_MIN_SUCCESS
                        and safety["collision_rate"]["mean"] <= SAFETY_MAX_COLLISIONS)}
    swept = prefs[n_grid:n_grid + n_sweep]
    w_safety = [float(p["w"][1]) for p in swept]
    collisions = [float(p["across_seeds"]["collision_rate"]["mean"]) for p in swept]
    rho = sweep_spearman_ci(w_safety, np.array([p["per_seed"]["collision_rate"] for p in swept]).T)
    points = np.asarray(front["front"]["points"], np.float64)  # (S, W, 4)
    per_seed = {m: [] for m in FRONT_METRICS}
    for seed_points in points[:, :n_grid]:
        for m, v in front_metrics(seed_points, weights[:n_grid]).items():
            per_seed[m].append(v)
    quality = {}
    for m, values in per_seed.items():
        mean, half, n = mean_ci95(values)
        quality[m] = {"mean": mean, "ci95": half, "n": n}
    dominance = {}
    for name, agent in against.items():
        d = dominance_margin_ci(points, agent)
        dominance[name] = {**d, "met": d["margin"] >= 0}
    out = {"safety_heavy": safe,
           "sweep": {"w_safety": w_safety, "collision_rate": collisions, "spearman": rho["spearman"],
                     "spearman_low": rho["low"], "spearman_high": rho["high"],
                     "met": bool(np.isfinite(rho["spearman"]) and rho["spearman"] <= SPEARMAN_MAX)},
           "grid": quality, "dominance": dominance}
    out["met"] = bool(safe["met"] and out["sweep"]["met"] and all(d["met"] for d in dominance.values()))
    return out
