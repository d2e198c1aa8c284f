"""Evaluate a training run from its directory: the greedy policy of every seed on the suite."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import jax
import numpy as np

from morlnav.evaluate.suite import evaluate, write_json
from morlnav.train.runner import env_params, load_policy


def evaluate_run(run_dir: str | Path, episodes: int = 100, *, stage: str | None = None,
                 suite_seed: int | None = None, json_out: str | Path | None = None) -> dict:
    """Evaluate the newest checkpoint of ``run_dir`` on the fixed suite of its stage (or of
    ``stage``), no exploration noise; the summary is also written to ``json_out`` if given."""
    cfg, agent, policy_params = load_policy(run_dir)
    if stage is not None:
        cfg = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, stage=stage))
    params = env_params(cfg)
    summary = evaluate(params, agent.greedy, policy_params, episodes=episodes, suite_seed=suite_seed)
    summary["run"] = {"dir": str(run_dir), "algo": cfg.algo, "preset": cfg.preset, "seeds": list(cfg.seeds),
                      "trained_stage": cfg.env.stage, "episodes_trained": cfg.episodes}
    if json_out is not None:
        write_json(summary, json_out)
    return summary


def render_run(run_dir: str | Path, out: str | Path, episodes: int = 3, *, seed_index: int = 0,
               stage: str | None = None, fps: float = 10.0, size: int = 480) -> tuple[Path, list[dict]]:
    """Record ``episodes`` episodes of the trained greedy policy (seed ``seed_index`` of the
    run) to a GIF or MP4."""
    from morlnav.envs.nav_env import NavEnv
    from morlnav.render.video import check_video_suffix, record_episodes, write_video

    check_video_suffix(out)
    cfg, agent, policy_params = load_policy(run_dir)
    one = jax.tree.map(lambda x: x[seed_index], policy_params)
    act = jax.jit(agent.greedy)
    e = cfg.env
    env = NavEnv(stage or e.stage, reward=e.reward, dt=e.dt, timeout=e.timeout, lidar_noise=e.lidar_noise,
                 random_mover_phase=e.random_mover_phase, render_mode="rgb_array")
    frames, summaries = record_episodes(env, lambda obs: np.asarray(act(one, obs)), episodes, seed=0, size=size)
    env.close()
    return write_video(frames, out, fps), summaries
