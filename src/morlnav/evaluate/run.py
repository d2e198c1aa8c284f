"""Evaluate a training run from its directory: the greedy policy of every seed on the suite.

The policy comes from the run's newest policy file (:func:`morlnav.runs.load_policy`). A
multi-objective run's policy is evaluated at one preference (``weights``; the balanced
one by default) with :func:`evaluate_run`, or over a set of preferences, as a Pareto
front, with :func:`evaluate_front_run`.
"""

from __future__ import annotations

import dataclasses
import os
import warnings
from pathlib import Path

import jax
import numpy as np
from rich.table import Table

from morlnav.agents import multi_objective_names, with_preference
from morlnav.agents.preferences import NAMED_PREFERENCES, PreferenceError, check_weights, weight_grid
from morlnav.evaluate.pareto import evaluate_front
from morlnav.evaluate.suite import check_episodes, evaluate, format_mean_ci, write_json
from morlnav.runs import RunWarning, env_params, load_pooled_policy
from morlnav.runs.config import ConfigError, check_suite_size, current_stage_digest, env_kwargs, resolve_stage
from morlnav.runs.machine import this_machine


def pooled_dirs(run_dir) -> list[Path]:
    """``run_dir`` as a list: one run directory, or several runs of one cell whose seeds are
    evaluated as one run's (:func:`~morlnav.runs.load_pooled_policy`)."""
    return [Path(run_dir)] if isinstance(run_dir, (str, os.PathLike)) else [Path(d) for d in run_dir]


def run_meta(run_dir, cfg) -> dict:
    dirs = pooled_dirs(run_dir)
    meta = {"dir": str(dirs[0]), "algo": cfg.algo, "preset": cfg.preset, "seeds": list(cfg.seeds),
            "trained_stage": cfg.env.stage, "episodes_trained": cfg.episodes}
    if len(dirs) > 1:
        meta["pooled"] = [str(d) for d in dirs]
    return meta


def check_stage(stage: str | None) -> None:
    """Refuse a ``--stage`` that cannot be loaded, before anything runs."""
    if stage is not None:
        resolve_stage(stage)


def policy_on_stage(run_dir, stage: str | None = None):
    """``(cfg, agent, policy_params, env_params)`` of a run (or of runs pooled, see
    :func:`pooled_dirs`), on its own stage or on ``stage``; warns (a
    :class:`~morlnav.runs.RunWarning`) if its own stage has changed since training."""
    dirs = pooled_dirs(run_dir)
    cfg, agent, policy_params = load_pooled_policy(dirs)
    if stage is None and cfg.stage_sha256 is not None:
        try:
            changed = current_stage_digest(cfg) != cfg.stage_sha256
        except ConfigError:
            changed = True
        if changed:
            warnings.warn(f"the stage {cfg.env.stage} of {dirs[0]} has changed since it was trained "
                          "(or is gone); evaluating on the stage as it is now", RunWarning, stacklevel=3)
    return cfg, agent, policy_params, env_params(cfg, stage)


def policy_at(run_dir, agent, policy_params, weights):
    """The policy parameters to evaluate: a multi-objective policy set to ``weights``
    (default balanced); a single-objective one as it is (``weights`` refused)."""
    if agent.objectives == 1:
        if weights is not None:
            raise PreferenceError(f"{run_dir} is a single-objective run ({agent.name}): it takes no --weights; "
                                  f"train {', '.join(multi_objective_names())} for a preference-conditioned policy")
        return policy_params, None
    w = check_weights(NAMED_PREFERENCES["balanced"] if weights is None else weights)
    return with_preference(policy_params, w), w


def evaluate_run(run_dir: str | Path, episodes: int = 100, *, stage: str | None = None,
                 suite_seed: int | None = None, json_out: str | Path | None = None, weights=None) -> dict:
    """Evaluate the newest policy of ``run_dir`` on the fixed suite of its stage (or of
    ``stage``), no exploration noise; the summary is also written to ``json_out`` if given.

    ``weights``: the preference of a multi-objective run (one number >= 0 per objective,
    normalised to sum to 1; default equal weights); an error for a single-objective run."""
    check_episodes(episodes)
    cfg, agent, policy_params, params = policy_on_stage(run_dir, stage)
    policy_params, w = policy_at(run_dir, agent, policy_params, weights)
    summary = evaluate(params, agent.greedy, policy_params, episodes=episodes, suite_seed=suite_seed)
    summary["run"] = run_meta(run_dir, cfg)
    summary["seeds"] = list(cfg.seeds)
    summary["machine"] = this_machine()  # another CPU type rounds otherwise (morlnav.runs.machine)
    if w is not None:
        summary["preference"] = [float(x) for x in w]
    if json_out is not None:
        write_json(summary, json_out)
    return summary


# ``eval --perturb``: the sim-to-real options one at a time, then all together, on top of the
# run's own world (docs/DEPLOY.md: an LDS with 10% invalid readings, a 5 Hz scan at 10 Hz
# control, a command one step late).
PERTURBATIONS = {"lidar_dropout": 0.1, "scan_period": 2, "action_delay": 1}


def perturbations() -> list[tuple[str, dict]]:
    """``[(name, env settings)]`` of :data:`PERTURBATIONS`: none, each alone, all together."""
    return [("as trained", {}), *[(f"{k}={v}", {k: v}) for k, v in PERTURBATIONS.items()],
            ("all together", dict(PERTURBATIONS))]


def evaluate_perturbed_run(run_dir: str | Path, episodes: int = 100, *, stage: str | None = None,
                           suite_seed: int | None = None, json_out: str | Path | None = None, weights=None) -> dict:
    """The suite of :func:`evaluate_run` under each of :func:`perturbations`: ``{"conditions":
    [{"name", "env", "summary"}], "run"}`` (the same starts, goals and mover phases in each)."""
    check_episodes(episodes)
    cfg, agent, policy_params, params = policy_on_stage(run_dir, stage)
    policy_params, w = policy_at(run_dir, agent, policy_params, weights)
    conditions = []
    for name, change in perturbations():
        p = dataclasses.replace(params, **change)
        summary = evaluate(p, agent.greedy, policy_params, episodes=episodes, suite_seed=suite_seed)
        summary["suite"].update({k: getattr(p, k) for k in PERTURBATIONS})
        conditions.append({"name": name, "env": change, "summary": summary})
    out = {"run": run_meta(run_dir, cfg), "seeds": list(cfg.seeds), "conditions": conditions}
    if w is not None:
        out["preference"] = [float(x) for x in w]
    if json_out is not None:
        write_json(out, json_out)
    return out


def format_perturbed_table(result: dict) -> Table:
    """One row per condition: success, collisions, timeouts, time to goal, return (mean ± 95% CI)."""
    first = result["conditions"][0]["summary"]["suite"]
    table = Table(title=f"Sim-to-real perturbations: stage {first['stage']}, {first['episodes']} episodes x "
                        f"{first['seeds']} seed(s)")
    keys = [("success_rate", "success", True), ("collision_rate", "collisions", True),
            ("timeout_rate", "timeouts", True), ("time_to_goal", "time to goal (s)", False),
            ("return", "return", False)]
    table.add_column("condition")
    for _, label, _ in keys:
        table.add_column(label, justify="right")
    for c in result["conditions"]:
        agg = c["summary"]["across_seeds"]
        table.add_row(c["name"], *(format_mean_ci(agg[k], percent=pct, digits=1) for k, _, pct in keys))
    return table


def front_weights(weights=None, grid: int | None = None) -> np.ndarray:
    """The preferences of a front: ``weights`` ``(k, N_OBJECTIVES)`` or the simplex grid of ``grid``
    partitions (exactly one of them)."""
    if (weights is None) == (grid is None):
        raise ValueError("give either weights or grid (the number of partitions of the weights grid)")
    return weight_grid(grid) if grid is not None else np.asarray(weights)


def evaluate_front_run(run_dir, weights=None, *, grid: int | None = None, episodes: int = 100,
                       stage: str | None = None, suite_seed: int | None = None,
                       json_out: str | Path | None = None) -> dict:
    """The Pareto evaluation (:mod:`morlnav.evaluate.pareto`) of a multi-objective run over
    the preferences ``weights`` ``(k, N_OBJECTIVES)`` or the simplex grid of ``grid`` partitions.
    ``run_dir`` may be a list of runs of one cell trained apart (:func:`pooled_dirs`): their
    seeds are evaluated together, on the same suite, as one run's."""
    w = front_weights(weights, grid)
    check_episodes(episodes)
    cfg, agent, policy_params, params = policy_on_stage(run_dir, stage)
    if agent.objectives == 1:
        raise PreferenceError(f"{pooled_dirs(run_dir)[0]} is a single-objective run ({agent.name}): it has one "
                              "policy, not a front; "
                              f"a Pareto evaluation needs {', '.join(multi_objective_names())}")
    check_suite_size(len(w), len(cfg.seeds), episodes, "the front")
    summary = evaluate_front(params, agent.greedy, policy_params, w, episodes, suite_seed)
    summary["run"] = run_meta(run_dir, cfg)
    summary["seeds"] = list(cfg.seeds)
    summary["machine"] = this_machine()
    if grid is not None:
        summary["suite"]["grid_partitions"] = int(grid)
    if json_out is not None:
        write_json(summary, json_out)
    return summary


def render_run(run_dir: str | Path, out: str | Path, episodes: int = 3, *, seed_index: int = 0,
               stage: str | None = None, fps: float = 10.0, size: int = 480, weights=None,
               engine: str = "jax") -> tuple[Path, list[dict]]:
    """Record ``episodes`` episodes of the trained greedy policy (seed ``seed_index`` of the
    run; a multi-objective one at ``weights``) to a GIF or MP4, in the kinematic world or,
    ``engine="mujoco"``, in MuJoCo."""
    if engine == "mujoco":
        from morlnav.envs.mujoco_env import MuJoCoNavEnv as NavEnv
    else:
        from morlnav.envs.nav_env import NavEnv
    from morlnav.render.video import check_video_suffix, record_episodes, write_video

    check_video_suffix(out)
    cfg, agent, policy_params, _ = policy_on_stage(run_dir, stage)
    if not 0 <= seed_index < len(cfg.seeds):
        raise ValueError(f"seed_index must be in [0, {len(cfg.seeds)}) (the run has seeds {list(cfg.seeds)}); "
                         f"got {seed_index}")
    policy_params, _ = policy_at(run_dir, agent, policy_params, weights)
    one = jax.tree.map(lambda x: x[seed_index], policy_params)
    act = jax.jit(agent.greedy)
    e = cfg.env
    env = NavEnv(stage or e.stage, **env_kwargs(e), render_mode="rgb_array")
    frames, summaries = record_episodes(env, lambda obs: np.asarray(act(one, obs)), episodes, seed=0, size=size)
    env.close()
    return write_video(frames, out, fps), summaries
