"""Test-wide settings: headless rendering (no display on CI machines), and one XLA
compilation cache for the whole session and the processes it starts (the CLI, a grid's
workers, a study's trials): the tests train the same tiny configurations many times, each
process compiling the same programs again otherwise. Under pytest-xdist the controller
sets it before its workers start, so they share it (`-n auto --dist loadfile`: a file's
tests stay in one worker, with its module fixtures, its Ray and its ROS graph; the files that
read the session's tiny runs stay in one worker together, which trains them once)."""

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
# The tests compile far more than they compute (tiny networks, a few hundred steps): XLA
# without most of its optimisations compiles about twice as fast, and the suite takes about
# half the CPU (docs/BENCHMARKS.md). Set before JAX is imported, inherited by subprocesses;
# tests marked `xla_optimized` compile as a user's run does (the fixture below).
os.environ.setdefault("JAX_DISABLE_MOST_OPTIMIZATIONS", "1")
if not os.environ.get("JAX_COMPILATION_CACHE_DIR"):  # set before JAX is imported, inherited by subprocesses
    os.environ["JAX_COMPILATION_CACHE_DIR"] = tempfile.mkdtemp(prefix="morlnav-tests-jax-cache-")
    atexit.register(shutil.rmtree, os.environ["JAX_COMPILATION_CACHE_DIR"], ignore_errors=True)

import pytest  # noqa: E402

TINY_ALGOS = ("dqn", "ddpg", "td3", "mo-td3", "mo-ddpg", "envelope-dqn")
TINY = {"agent.hidden": [8, 8], "agent.buffer_size": 200, "agent.batch_size": 8, "agent.warmup_steps": 30,
        "env.timeout": 3.0, "train.tensorboard": False, "train.checkpoint_every": 2, "train.chunk_steps": 32,
        "train.pareto_every": 0}


def pytest_configure(config):
    config.addinivalue_line("markers", "xla_optimized: compile with all of XLA's optimisations, as users' runs do "
                            "(bit-for-bit fixtures recorded from optimised programs; tests that compute more "
                            "than they compile)")


@pytest.fixture(autouse=True)
def _xla_optimizations(request, monkeypatch):
    if request.node.get_closest_marker("xla_optimized") is None:
        yield
        return
    import jax

    before = jax.config.read("jax_disable_most_optimizations")
    monkeypatch.setenv("JAX_DISABLE_MOST_OPTIMIZATIONS", "0")  # for the processes the test starts
    jax.config.update("jax_disable_most_optimizations", False)
    jax.clear_caches()  # the setting is not in jit's key: drop programs compiled without it
    try:
        yield
    finally:
        jax.config.update("jax_disable_most_optimizations", before)
        jax.clear_caches()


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


# The files that read ``tiny_runs``. Under ``--dist loadfile`` they form one scheduling unit, so
# that one worker trains the runs (the scheduler sees node ids only, so the list is written
# out; collection checks it). pytest-xdist's own ``--dist loadgroup`` would do it with marks,
# but 3.8 cannot group under pytest 9 (it renames ``item._nodeid``, which pytest 9 no longer reads).
TINY_RUN_FILES = {"test_export.py", "test_mujoco_env.py", "test_ros.py", "test_runs.py", "test_sim_to_real.py"}


@pytest.hookimpl(optionalhook=True)  # a hook of pytest-xdist, absent from a serial run without it
def pytest_xdist_make_scheduler(config, log):
    if config.getvalue("dist") != "loadfile":
        return None
    from xdist.scheduler import LoadFileScheduling

    class TinyRunsTogether(LoadFileScheduling):
        def _split_scope(self, nodeid):
            file = super()._split_scope(nodeid)
            return "tiny_runs" if file.rsplit("/", 1)[-1] in TINY_RUN_FILES else file

    return TinyRunsTogether(config, log)


def pytest_collection_modifyitems(config, items):
    unlisted = sorted({item.path.name for item in items if "tiny_runs" in getattr(item, "fixturenames", ())}
                      - TINY_RUN_FILES)
    if unlisted:
        raise pytest.UsageError(f"tiny_runs is read by {', '.join(unlisted)}, not in TINY_RUN_FILES: "
                               "add it there (tests/conftest.py)")
