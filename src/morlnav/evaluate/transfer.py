"""The transfer gap: a trained run's suite in the kinematic world and in MuJoCo, side by side.

:func:`evaluate_transfer_run` plays the fixed suite of a run's stage (the same starts,
goals, headings, mover phases and per-step LiDAR noise) with every seed's greedy policy
twice: in the kinematic simulator (:func:`morlnav.evaluate.suite.evaluate`, batched in
JAX) and in the MuJoCo world with a wheeled TurtleBot3
(:class:`morlnav.envs.mujoco_env.MuJoCoNavEnv`, one Gymnasium step at a time, through
:func:`morlnav.evaluate.external.play_episode`, so the metrics are computed by the same
functions). The gap of each metric is MuJoCo's minus the kinematic world's, per seed, then
its mean and 95% CI over seeds (paired: the same episodes in both). A multi-objective run
is compared at each of its preferences (balanced, safety-heavy and speed-heavy by default).
"""

from __future__ import annotations

import time
from pathlib import Path

import jax
import numpy as np
from rich.table import Table

from morlnav.agents.preferences import COMPARE_PREFERENCES, NAMED_PREFERENCES
from morlnav.envs.registration import ENGINES
from morlnav.evaluate.external import episode_rows, play_episode
from morlnav.evaluate.run import policy_at, policy_on_stage, run_meta
from morlnav.evaluate.suite import (
    METRIC_KEYS,
    check_episodes,
    format_mean_ci,
    mean_ci95,
    run_suite,
    suite_keys,
    suite_meta,
    summarize,
    write_json,
)
from morlnav.physics.mujoco_world import require_mujoco
from morlnav.runs.config import env_kwargs

# The table's rows: (metric, label, percent?)
TRANSFER_ROWS = (
    ("success_rate", "success", True),
    ("collision_wall_rate", "wall collisions", True),
    ("collision_obstacle_rate", "mover collisions", True),
    ("timeout_rate", "timeouts", True),
    ("time_to_goal", "time to goal (s)", False),
    ("path_length_success", "path length, successes (m)", False),
    ("min_clearance", "min clearance (m)", False),
    ("smoothness", "mean |Δω| per step (rad/s)", False),
)


def check_engine(engine: str) -> str:
    """``engine`` if it is one of :data:`ENGINES`; for ``"mujoco"`` also that the extra is
    installed (an ``ImportError`` naming it otherwise)."""
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {', '.join(ENGINES)}; got {engine!r}")
    if engine == "mujoco":
        require_mujoco()
    return engine


def mujoco_suite(env, apply_fn, policy_params, episodes: int, suite_seed: int | None = None) -> dict[str, np.ndarray]:
    """:func:`~morlnav.evaluate.suite.run_suite`'s per-episode results, ``(S, episodes)``,
    with the suite played in ``env`` (a Gymnasium env such as
    :class:`~morlnav.envs.mujoco_env.MuJoCoNavEnv`) by each seed's ``apply_fn``."""
    act = jax.jit(apply_fn)
    keys = np.asarray(suite_keys(env.unwrapped.params, episodes, suite_seed))
    seeds = jax.tree_util.tree_leaves(policy_params)[0].shape[0]
    rows = []
    for s in range(seeds):
        one = jax.tree.map(lambda x, s=s: x[s], policy_params)
        rows.append([play_episode(env, lambda obs, one=one: np.asarray(act(one, obs)), False, keys[i], i)
                     for i in range(episodes)])
    return episode_rows(rows)


def gap(jax_summary: dict, mujoco_summary: dict) -> dict:
    """``{metric: {"mean", "ci95", "n"}}`` of MuJoCo's per-seed value minus the kinematic
    world's (seeds where either is undefined left out)."""
    out = {}
    for key in METRIC_KEYS:
        a = np.array([np.nan if x is None else x for x in jax_summary["per_seed"][key]], np.float64)
        b = np.array([np.nan if x is None else x for x in mujoco_summary["per_seed"][key]], np.float64)
        mean, half, n = mean_ci95(b - a)
        out[key] = {"mean": mean, "ci95": half, "n": n}
    return out


def evaluate_transfer_run(run_dir: str | Path, episodes: int = 100, *, stage: str | None = None,
                          suite_seed: int | None = None, weights=None, robot: str = "burger",
                          json_out: str | Path | None = None) -> dict:
    """The suite of ``run_dir``'s stage (or ``stage``) in both engines, with the run's own
    world settings (noise, reward, the sim-to-real options it trained with).

    ``weights``: one preference of a multi-objective run (default: balanced, safety- and
    speed-heavy, each compared); an error for a single-objective run. ``robot``:
    ``"burger"`` (the TurtleBot3 Burger's motors) or ``"idealised"``.

    Returns ``{"run", "seeds", "robot", "comparisons": [{"preference", "weights", "jax",
    "mujoco", "gap", "seconds", "steps"}]}``: ``jax`` and ``mujoco`` are suite summaries
    (:func:`~morlnav.evaluate.suite.summarize`) with ``per_episode["outcome"]`` ``(S, E)``
    added, ``gap`` as :func:`gap`, ``seconds`` the wall-clock of each engine, ``steps`` the
    MuJoCo steps played."""
    check_engine("mujoco")
    check_episodes(episodes)
    from morlnav.envs.mujoco_env import MuJoCoNavEnv, robot_model

    robot_model(robot)
    cfg, agent, policy_params, params = policy_on_stage(run_dir, stage)
    if agent.objectives == 1 or weights is not None:
        named = [(None if weights is None else "given", weights)]
    else:
        named = [(p, NAMED_PREFERENCES[p]) for p in COMPARE_PREFERENCES]
    prepared = [(name, *policy_at(run_dir, agent, policy_params, w)) for name, w in named]
    env = MuJoCoNavEnv(stage or cfg.env.stage, robot=robot, **env_kwargs(cfg.env))
    comparisons = []
    try:
        for name, pp, w in prepared:
            t0 = time.perf_counter()
            kinematic_rows = run_suite(params, agent.greedy, pp, episodes, suite_seed)
            kinematic = summarize(kinematic_rows, suite_meta(params, episodes, suite_seed))
            kinematic["per_episode"] = {"outcome": kinematic_rows["outcome"].tolist()}
            t1 = time.perf_counter()
            rows = mujoco_suite(env, agent.greedy, pp, episodes, suite_seed)
            t2 = time.perf_counter()
            mujoco = summarize(rows, {**suite_meta(params, episodes, suite_seed), "engine": "mujoco", "robot": robot})
            mujoco["per_episode"] = {"outcome": rows["outcome"].tolist()}
            comparisons.append({"preference": name, "weights": None if w is None else [float(x) for x in w],
                                "jax": kinematic, "mujoco": mujoco, "gap": gap(kinematic, mujoco),
                                "seconds": {"jax": t1 - t0, "mujoco": t2 - t1},
                                "steps": {"mujoco": int(rows["steps"].sum())}})
    finally:
        env.close()
    out = {"run": run_meta(run_dir, cfg), "seeds": list(cfg.seeds), "robot": robot, "comparisons": comparisons}
    if json_out is not None:
        write_json(out, json_out)
    return out


def format_transfer_table(result: dict) -> Table:
    """One row per metric (and preference): the kinematic world, MuJoCo, and the gap."""
    first = result["comparisons"][0]["jax"]["suite"]
    table = Table(title=f"Transfer to MuJoCo ({result['robot']} robot): stage {first['stage']}, "
                        f"{first['episodes']} episodes x {first['seeds']} seed(s)")
    for col in ("preference", "metric", "kinematic", "MuJoCo", "gap (MuJoCo − kinematic)"):
        table.add_column(col, justify="left" if col in ("preference", "metric") else "right")
    for c in result["comparisons"]:
        for key, label, pct in TRANSFER_ROWS:
            cells = [format_mean_ci(c[e]["across_seeds"][key], pct, 1 if pct else 2) for e in ENGINES]
            table.add_row(c["preference"] or "—", label, *cells, format_mean_ci(c["gap"][key], pct, 1 if pct else 2))
    return table
