"""Test-wide settings: headless rendering (no display on CI machines)."""

import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
os.environ.setdefault("MPLBACKEND", "Agg")


import pytest  # noqa: E402

DEPLOY_ALGOS = ("dqn", "ddpg", "td3", "mo-td3", "mo-ddpg", "envelope-dqn")
# Tiny runs on stage B with 10-second episodes (100 steps): enough for policies that act,
# short enough for a free-running ROS episode in real time.
DEPLOY_TINY = {"agent.hidden": [8, 8], "agent.buffer_size": 200, "agent.batch_size": 8, "agent.warmup_steps": 30,
               "env.timeout": 10.0, "train.tensorboard": False, "train.checkpoint_every": 2,
               "train.chunk_steps": 32, "train.pareto_every": 0}


@pytest.fixture(scope="session")
def deploy_runs(tmp_path_factory):
    """Every algorithm trained 2 episodes x 2 seeds on stage B: ``{algo: run_dir}`` (the
    export and ROS tests share them)."""
    from morlnav import api

    root = tmp_path_factory.mktemp("deploy_runs")
    runs = {}
    for algo in DEPLOY_ALGOS:
        cfg = api.build_config(algo, "B", episodes=2, seeds=[0, 1], settings=DEPLOY_TINY)
        runs[algo] = api.train(cfg, root / algo, progress=False)
    return runs
