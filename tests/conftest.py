"""Test-wide settings: headless rendering (no display on CI machines), and one XLA
compilation cache for the whole session and the processes it starts (the CLI, a grid's
workers, a study's trials): the tests train the same tiny configurations many times, each
process compiling the same programs again otherwise. Under pytest-xdist the controller
sets it before its workers start, so they share it (`-n auto --dist loadfile`: a file's
tests stay in one worker, with its module fixtures, its Ray and its ROS graph)."""

import atexit
import os
import shutil
import tempfile

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
os.environ.setdefault("MPLBACKEND", "Agg")
# The CLI's tables as a pipe gets them (200 wide): not wrapped at a terminal's width, nor at
# the 80 columns pytest-xdist gives its workers.
for variable in ("COLUMNS", "LINES"):
    os.environ.pop(variable, None)
if not os.environ.get("JAX_COMPILATION_CACHE_DIR"):  # set before JAX is imported, inherited by subprocesses
    os.environ["JAX_COMPILATION_CACHE_DIR"] = tempfile.mkdtemp(prefix="morlnav-tests-jax-cache-")
    atexit.register(shutil.rmtree, os.environ["JAX_COMPILATION_CACHE_DIR"], ignore_errors=True)

import pytest  # noqa: E402

TINY_ALGOS = ("dqn", "ddpg", "td3", "mo-td3", "mo-ddpg", "envelope-dqn")
TINY = {"agent.hidden": [8, 8], "agent.buffer_size": 200, "agent.batch_size": 8, "agent.warmup_steps": 30,
        "env.timeout": 3.0, "train.tensorboard": False, "train.checkpoint_every": 2, "train.chunk_steps": 32,
        "train.pareto_every": 0}


@pytest.fixture(scope="session")
def tiny_runs(tmp_path_factory):
    """Every registered algorithm, 4 episodes x 2 seeds on stage B with 3-second episodes
    (30 steps): ``{algo: (cfg, run_dir)}``, shared by the run, export and ROS tests (each
    copies a run before changing it)."""
    from morlnav import api

    root = tmp_path_factory.mktemp("tiny")
    runs = {}
    for algo in TINY_ALGOS:
        cfg = api.build_config(algo, "B", episodes=4, seeds=[0, 1], settings=TINY)
        runs[algo] = (cfg, api.train(cfg, root / algo, progress=False))
    return runs
