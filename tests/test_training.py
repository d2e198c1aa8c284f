"""Training runs end to end: exact resume (also after SIGKILL), determinism, checkpoints,
bad input, timeouts, the CSV log and the eval/plot commands on a trained run.

The runs are tiny (16-unit networks, 50-step episodes, a few dozen episodes) and shared
between tests through module-scoped fixtures. Each config shape is compiled once: a
persistent JAX compilation cache (in a temporary folder, unless one is configured
already) also serves the training subprocess of the SIGKILL test, and ``Trainer.build``
shares one trainer between configs that differ only in episodes and seed values.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import jax
import numpy as np
import pytest
from typer.testing import CliRunner

from morlnav.cli.main import app
from morlnav.runs import checkpoint as ckpt
from morlnav.runs import load_policy, read_config
from morlnav.runs.checkpoint import CheckpointError
from morlnav.runs.config import PRESETS, ConfigError, build_config, parse_set
from morlnav.runs.logs import EPISODE_COLUMNS as CSV_COLUMNS
from morlnav.sim.stage import available_stages
from morlnav.train.runner import Trainer, train

cli = CliRunner()

TD3_STAGE = DQN_STAGE = "static"  # boxes: some episodes end in collisions, so episode lengths (and seeds) differ
# One environment and one update per step: the loop as the paper runs it (tests/test_many_envs.py
# covers train.num_envs > 1).
BASE_SETTINGS = {"agent.hidden": [16, 16], "agent.warmup_steps": 100, "agent.batch_size": 16,
                 "train.num_envs": 1, "agent.train_every": 1,
                 "train.checkpoint_every": 3, "train.chunk_steps": 64, "env.timeout": 5.0,
                 "train.tensorboard": False}
# TD3: the buffer outlives the run (checkpoints save the filled rows only, loading pads with
# zeros); timeouts are truncations (stored done = 0).
TD3_SETTINGS = {**BASE_SETTINGS, "agent.buffer_size": 500}
TD3_EPISODES = 8  # 2N, N = 4 (not a multiple of checkpoint_every)
# DQN: the buffer wraps around; timeouts are terminal (stored done = 1, the reference's way).
DQN_SETTINGS = {**BASE_SETTINGS, "agent.buffer_size": 300, "agent.target_update_every": 25,
                "train.timeout_terminal": True}
DQN_EPISODES = 10  # 2N, N = 5
PAIR_EPISODES = 24  # the two-seed DQN run (vmap and SIGKILL tests)


def td3_cfg(episodes: int = TD3_EPISODES, seeds=(0,), **extra):
    return build_config("td3", TD3_STAGE, preset="tuned", episodes=episodes, seeds=list(seeds),
                        settings={**TD3_SETTINGS, **extra})


def dqn_cfg(episodes: int = DQN_EPISODES, seeds=(0,), **extra):
    return build_config("dqn", DQN_STAGE, preset="tuned", episodes=episodes, seeds=list(seeds),
                        settings={**DQN_SETTINGS, **extra})


def read_rows(run_dir: Path) -> list[dict[str, str]]:
    with open(run_dir / "episodes.csv", newline="") as f:
        return list(csv.DictReader(f))


def comparable_rows(run_dir: Path) -> list[dict[str, str]]:
    """The CSV rows without ``wall_seconds`` (the one column allowed to differ)."""
    return [{k: v for k, v in r.items() if k != "wall_seconds"} for r in read_rows(run_dir)]


def final_carry(run_dir: Path, cfg):
    carry, record = ckpt.load(run_dir / "checkpoints", Trainer.build(cfg).template())
    return carry, record


def assert_trees_equal(a, b) -> None:
    la, ta = jax.tree_util.tree_flatten_with_path(a)
    lb, tb = jax.tree_util.tree_flatten_with_path(b)
    assert ta == tb
    for (path, x), (_, y) in zip(la, lb, strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y), err_msg=jax.tree_util.keystr(path))


def cli_train_args(out: Path, episodes: int = TD3_EPISODES, seed: int = 0, settings=None) -> list[str]:
    """``morlnav train`` arguments for :func:`td3_cfg` (``settings`` replace TD3_SETTINGS)."""
    args = ["train", "--algo", "td3", "--stage", TD3_STAGE, "--episodes", str(episodes), "--seed", str(seed),
            "--no-progress", "--out", str(out)]
    for k, v in (settings or TD3_SETTINGS).items():
        args += ["--set", f"{k}={json.dumps(v)}"]
    return args


def assert_one_line_error(res, *needles: str) -> str:
    assert res.exit_code == 2, res.output
    err = res.stderr.strip()
    assert err.startswith("error: "), err
    assert len(err.splitlines()) == 1, err
    assert "Traceback" not in res.output
    for needle in needles:
        assert needle in err, err
    return err


def snapshot(run_dir: Path) -> dict[str, bytes]:
    """Every file of a run directory, by relative path."""
    return {str(p.relative_to(run_dir)): p.read_bytes() for p in sorted(run_dir.rglob("*")) if p.is_file()}


# ----------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module", autouse=True)
def compile_cache():
    """The session's persistent compilation cache (conftest.py), every program written to it
    while this module runs; the environment that shares it with subprocesses."""
    path = jax.config.jax_compilation_cache_dir
    saved = {name: getattr(jax.config, name) for name in (
        "jax_persistent_cache_min_compile_time_secs", "jax_persistent_cache_min_entry_size_bytes")}
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)

    yield {"JAX_COMPILATION_CACHE_DIR": path, "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0",
           "JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES": "-1"}
    for name, value in saved.items():
        jax.config.update(name, value)
    from jax.experimental.compilation_cache import compilation_cache

    compilation_cache.reset_cache()


@pytest.fixture(scope="module")
def td3_run(tmp_path_factory):
    """TD3, seed 0, 2N episodes straight; also the in-memory carry of its last checkpoint."""
    cfg = td3_cfg()
    captured = {}
    save = ckpt.save

    def spy(ckpt_dir, episodes, carry, *args, **kwargs):
        captured["carry"] = jax.tree.map(np.array, carry)  # a copy, whatever happens to the buffers
        captured["episodes"] = episodes
        return save(ckpt_dir, episodes, carry, *args, **kwargs)

    run_dir = tmp_path_factory.mktemp("td3") / "run"
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(ckpt, "save", spy)
        train(cfg, run_dir, progress=False)
    assert captured["episodes"] == cfg.episodes
    return cfg, run_dir, captured["carry"]


@pytest.fixture(scope="module")
def td3_half(tmp_path_factory):
    """TD3, seed 0, the first N = 4 episodes (checkpoints after 3 and 4)."""
    cfg = td3_cfg(TD3_EPISODES // 2)
    run_dir = tmp_path_factory.mktemp("td3_half") / "run"
    train(cfg, run_dir, progress=False)
    return cfg, run_dir


@pytest.fixture(scope="module")
def dqn_run(tmp_path_factory):
    """DQN, seed 0, 2N episodes straight."""
    cfg = dqn_cfg()
    run_dir = tmp_path_factory.mktemp("dqn") / "run"
    train(cfg, run_dir, progress=False)
    return cfg, run_dir


@pytest.fixture(scope="module")
def dqn_pair(tmp_path_factory):
    """DQN, seeds 0 and 1 in one vmapped run."""
    cfg = dqn_cfg(PAIR_EPISODES, seeds=(0, 1))
    run_dir = tmp_path_factory.mktemp("dqn_pair") / "run"
    train(cfg, run_dir, progress=False)
    return cfg, run_dir


@pytest.fixture(scope="module")
def dqn_seed1(tmp_path_factory):
    """DQN, seed 1 alone, as long as the pair."""
    cfg = dqn_cfg(PAIR_EPISODES, seeds=(1,))
    run_dir = tmp_path_factory.mktemp("dqn_seed1") / "run"
    train(cfg, run_dir, progress=False)
    return cfg, run_dir


# ----------------------------------------------------------------------------- 1. resume


@pytest.mark.parametrize("algo", ["td3", "dqn"])
def test_resume_equals_straight_run(algo, request, tmp_path):
    make = td3_cfg if algo == "td3" else dqn_cfg
    full_cfg, straight = request.getfixturevalue(f"{algo}_run")[:2]
    half = full_cfg.episodes // 2
    assert half % full_cfg.train.checkpoint_every != 0
    run_dir = tmp_path / "run"
    if algo == "td3":  # reuse the N-episode run of the fixture
        shutil.copytree(request.getfixturevalue("td3_half")[1], run_dir)
    else:
        train(make(half), run_dir, progress=False)
    assert len(read_rows(run_dir)) == half
    assert ckpt.latest(run_dir / "checkpoints")["episodes"] == half

    train(make(full_cfg.episodes), run_dir, resume=True, progress=False)
    assert comparable_rows(run_dir) == comparable_rows(straight)
    resumed, rec_a = final_carry(run_dir, full_cfg)
    reference, rec_b = final_carry(straight, full_cfg)
    assert rec_a["episodes"] == rec_b["episodes"] == full_cfg.episodes
    assert rec_a["total_steps"] == rec_b["total_steps"]
    assert_trees_equal(resumed, reference)  # step for step: agent, optimiser, replay, keys


def test_resume_of_a_finished_run_changes_nothing(td3_run, tmp_path):
    cfg, straight, _ = td3_run
    run_dir = tmp_path / "run"
    shutil.copytree(straight, run_dir)
    before = snapshot(run_dir)
    train(cfg, run_dir, resume=True, progress=False)
    assert snapshot(run_dir) == before


# ----------------------------------------------------------------------------- 2. determinism


def test_same_seed_gives_identical_logs(td3_run, tmp_path):
    cfg, straight, _ = td3_run
    again = train(td3_cfg(), tmp_path / "again", progress=False)
    assert comparable_rows(again) == comparable_rows(straight)
    assert_trees_equal(final_carry(again, cfg)[0], final_carry(straight, cfg)[0])
    walls = [float(r["wall_seconds"]) for r in read_rows(again)]
    assert all(w > 0 for w in walls) and walls == sorted(walls)


def test_different_seeds_give_different_logs(dqn_run, dqn_seed1):
    seed0 = comparable_rows(dqn_run[1])
    seed1 = comparable_rows(dqn_seed1[1])[:len(seed0)]
    assert {r["seed"] for r in seed0} == {"0"} and {r["seed"] for r in seed1} == {"1"}
    for column in ("reward", "r_goal", "path_length", "min_clearance"):
        assert [r[column] for r in seed0] != [r[column] for r in seed1], column


EXACT_COLUMNS = ("seed", "episode", "outcome", "steps", "total_steps", "replay_size")


def assert_rows_close(actual: list[dict[str, str]], expected: list[dict[str, str]], rtol: float = 1e-4) -> None:
    """Counts and outcomes exactly; the float columns to ``rtol`` (NaN where the other is NaN)."""
    assert len(actual) == len(expected)
    for a, b in zip(actual, expected, strict=True):
        assert a.keys() == b.keys()
        assert [a[c] for c in EXACT_COLUMNS] == [b[c] for c in EXACT_COLUMNS], (a, b)
        for c in a.keys() - set(EXACT_COLUMNS):
            np.testing.assert_allclose(float(a[c]), float(b[c]), rtol=rtol, atol=rtol, err_msg=f"{c}: {a} vs {b}")


def test_vmapped_seeds_match_single_seed_runs(dqn_pair, dqn_seed1, dqn_run):
    """Seed 1 of the two-seed run is seed 1 alone, and seed 0 of it is seed 0 alone.

    Not bit for bit: XLA's CPU code for a batch of two environments rounds the reward
    components and observations differently (in the last bit of float32) from the code for
    one, so the logged sums differ by ~1e-7 relative; counts, outcomes and steps are equal.
    """
    pair = comparable_rows(dqn_pair[1])
    assert_rows_close(comparable_rows(dqn_seed1[1]), [r for r in pair if r["seed"] == "1"])
    # seed 0 alone (the 2N-episode run) is the start of the pair's seed 0
    assert_rows_close(comparable_rows(dqn_run[1]), [r for r in pair if r["seed"] == "0"][:DQN_EPISODES])


# ----------------------------------------------------------------------------- 3. SIGKILL


def train_then_sigkill(code: str, run_dir: Path, kill_after: int, env: dict, tmp_path: Path) -> None:
    """Run ``code`` (a training into ``run_dir``) in a subprocess; SIGKILL it as soon as its
    checkpoint of ``kill_after`` episodes (or later) is written."""
    latest_path = run_dir / "checkpoints" / ckpt.LATEST
    with open(tmp_path / "stderr.txt", "wb") as err:
        proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.DEVNULL, stderr=err,
                                env={**os.environ, **env})
        try:
            deadline = time.monotonic() + 240
            while True:
                assert proc.poll() is None, (f"training ended (rc {proc.returncode}) before it was killed: "
                                             + (tmp_path / "stderr.txt").read_text()[-2000:])
                assert time.monotonic() < deadline, "no checkpoint within the time limit"
                try:
                    episodes = json.loads(latest_path.read_text())["episodes"]
                except (FileNotFoundError, ValueError):
                    episodes = 0
                if episodes >= kill_after:
                    break
                time.sleep(0.005)
            os.kill(proc.pid, signal.SIGKILL)
            assert proc.wait(timeout=60) == -signal.SIGKILL
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()


def test_sigkill_then_resume_loses_and_duplicates_nothing(dqn_pair, compile_cache, tmp_path):
    cfg, straight = dqn_pair
    run_dir = tmp_path / "run"
    code = textwrap.dedent(f"""
        from morlnav.runs.config import build_config
        from morlnav.train.runner import train
        cfg = build_config("dqn", {DQN_STAGE!r}, preset="tuned", episodes={cfg.episodes}, seeds=[0, 1],
                           settings={DQN_SETTINGS!r})
        train(cfg, {str(run_dir)!r}, progress=False)
    """)
    kill_after = 2 * cfg.train.checkpoint_every  # two checkpoints written (the older one pruned later)
    train_then_sigkill(code, run_dir, kill_after, compile_cache, tmp_path)
    killed_at = ckpt.latest(run_dir / "checkpoints")["episodes"]
    assert kill_after <= killed_at < cfg.episodes
    assert len(read_rows(run_dir)) >= 2 * killed_at  # rows up to the checkpoint are on disk

    train(cfg, run_dir, resume=True, progress=False)
    rows = comparable_rows(run_dir)
    pairs = [(int(r["seed"]), int(r["episode"])) for r in rows]
    assert sorted(pairs) == [(s, e) for s in (0, 1) for e in range(1, cfg.episodes + 1)]
    assert len(set(pairs)) == len(pairs)
    assert rows == comparable_rows(straight)
    assert_trees_equal(final_carry(run_dir, cfg)[0], final_carry(straight, cfg)[0])


# ----------------------------------------------------------------------------- 4. checkpoint round trip


def greedy_actions(agent, policy_params, obs):
    """Greedy actions of every seed (leading axis of ``policy_params``) on a batch of observations."""
    per_seed = jax.vmap(lambda p: jax.vmap(lambda o: agent.greedy(p, o))(obs))
    return np.asarray(per_seed(policy_params))


def test_checkpoint_round_trip(td3_run, tmp_path):
    cfg, run_dir, in_memory = td3_run
    trainer = Trainer.build(cfg)
    template = trainer.template()

    loaded, record = ckpt.load(run_dir / "checkpoints", template)
    assert record["episodes"] == cfg.episodes
    assert record["total_steps"] == [int(x) for x in in_memory.run.total_steps]
    assert_trees_equal(loaded, in_memory)  # the whole carry, replay rows beyond the saved ones included
    assert 0 < int(in_memory.run.replay.size[0]) < cfg.agent.buffer_size  # saved in part, padded on load

    resaved = tmp_path / "ckpts"
    path = ckpt.save(resaved, cfg.episodes, loaded, {"note": "copy"},
                     replay_rows=int(np.max(loaded.run.replay.size)))
    assert path.name == f"ckpt-{cfg.episodes:08d}.npz"
    again, record2 = ckpt.load(resaved, template)
    assert record2["note"] == "copy" and record2["file"] == path.name
    assert_trees_equal(again, in_memory)

    # the policy: load_policy (twice) and the re-saved leaves give the same greedy actions
    obs = np.asarray(in_memory.run.replay.obs[0, :64])
    cfg1, agent1, params1 = load_policy(run_dir)
    _, _, params2 = load_policy(run_dir)
    assert cfg1 == cfg
    expected = greedy_actions(trainer.agent, jax.vmap(trainer.agent.policy_params)(in_memory.run.agent), obs)
    assert expected.shape == (1, 64, 2) and np.isfinite(expected).all()
    assert np.ptp(expected[0], axis=0).max() > 0  # the actions depend on the observation
    np.testing.assert_array_equal(greedy_actions(agent1, params1, obs), expected)
    np.testing.assert_array_equal(greedy_actions(agent1, params2, obs), expected)
    np.testing.assert_array_equal(
        greedy_actions(agent1, jax.vmap(trainer.agent.policy_params)(again.run.agent), obs), expected)


def test_checkpoints_are_pruned_and_latest_names_the_newest(td3_run, dqn_pair):
    for cfg, run_dir in (td3_run[:2], dqn_pair):
        names = sorted(p.name for p in (run_dir / "checkpoints").iterdir())
        ends = sorted({min(cfg.episodes, e) for e in range(cfg.train.checkpoint_every,
                                                            cfg.episodes + cfg.train.checkpoint_every,
                                                            cfg.train.checkpoint_every)})
        kept = [f"ckpt-{e:08d}.npz" for e in ends[-cfg.train.keep_checkpoints:]]
        assert names == sorted([*kept, ckpt.LATEST])  # no temporary files left either
        assert ckpt.latest(run_dir / "checkpoints")["file"] == kept[-1]


# ----------------------------------------------------------------------------- 5. corrupt / failed checkpoints


def newest_checkpoint(run_dir: Path) -> Path:
    return sorted((run_dir / "checkpoints").glob("ckpt-*.npz"))[-1]


def test_corrupt_checkpoint_is_refused(td3_run, tmp_path):
    cfg, straight, _ = td3_run
    run_dir = tmp_path / "run"
    shutil.copytree(straight, run_dir)
    path = newest_checkpoint(run_dir)
    assert ckpt.latest(run_dir / "checkpoints")["file"] == path.name
    data = bytearray(path.read_bytes())
    mid = len(data) // 2
    data[mid:mid + 16] = bytes(b ^ 0xFF for b in data[mid:mid + 16])
    path.write_bytes(bytes(data))
    corrupted = path.read_bytes()
    latest_before = (run_dir / "checkpoints" / ckpt.LATEST).read_bytes()
    csv_before = (run_dir / "episodes.csv").read_bytes()

    with pytest.raises(CheckpointError, match="corrupt") as info:
        train(td3_cfg(cfg.episodes + 3), run_dir, resume=True, progress=False)
    assert str(path) in str(info.value)
    assert path.read_bytes() == corrupted
    assert (run_dir / "checkpoints" / ckpt.LATEST).read_bytes() == latest_before
    assert (run_dir / "episodes.csv").read_bytes() == csv_before
    # the policy file beside it still serves eval: it does not need the checkpoint ...
    assert load_policy(run_dir)[0] == cfg

    res = cli.invoke(app, [*cli_train_args(run_dir, cfg.episodes + 3), "--resume"])
    assert_one_line_error(res, path.name, "corrupt")
    assert path.read_bytes() == corrupted
    assert (run_dir / "episodes.csv").read_bytes() == csv_before
    # ... until it is corrupt too: then the error names both files
    policy = run_dir / "policies" / json.loads(latest_before)["policy"]
    policy.write_bytes(policy.read_bytes()[:-50])
    with pytest.raises(CheckpointError, match=policy.name) as info:
        load_policy(run_dir)
    assert path.name in str(info.value)
    res = cli.invoke(app, ["eval", str(run_dir), "--episodes", "2"])
    assert_one_line_error(res, policy.name, path.name)


def test_failed_resume_leaves_config_yaml_alone(td3_run, tmp_path):
    cfg, straight, _ = td3_run
    run_dir = tmp_path / "run"
    shutil.copytree(straight, run_dir)
    newest_checkpoint(run_dir).write_bytes(b"garbage")
    before = snapshot(run_dir)
    with pytest.raises(CheckpointError):
        train(td3_cfg(cfg.episodes + 3), run_dir, resume=True, progress=False)
    assert snapshot(run_dir) == before


def test_truncated_missing_and_unreadable_checkpoints(td3_run, tmp_path):
    cfg, straight, _ = td3_run
    template = Trainer.build(cfg).template()
    run_dir = tmp_path / "run"
    shutil.copytree(straight, run_dir)
    ckpt_dir = run_dir / "checkpoints"
    path = newest_checkpoint(run_dir)

    # truncated, with a matching hash (as if latest.json were rewritten for it): unreadable
    path.write_bytes(path.read_bytes()[:1000])
    record = json.loads((ckpt_dir / ckpt.LATEST).read_text())
    (ckpt_dir / ckpt.LATEST).write_text(json.dumps({**record, "sha256": ckpt._sha256(path)}))
    with pytest.raises(CheckpointError, match="cannot be read") as info:
        ckpt.load(ckpt_dir, template)
    assert str(path) in str(info.value)

    path.unlink()
    with pytest.raises(CheckpointError, match="missing") as info:
        ckpt.load(ckpt_dir, template)
    assert str(path) in str(info.value)

    (ckpt_dir / ckpt.LATEST).write_text("{not json")
    with pytest.raises(CheckpointError, match=ckpt.LATEST):
        ckpt.load(ckpt_dir, template)
    # resuming recovers from the newest checkpoint that verifies (the older one), saying so,
    # and re-creates the episodes after it exactly
    res = cli.invoke(app, [*cli_train_args(run_dir), "--resume"])
    assert res.exit_code == 0, res.output
    warning = [line for line in res.stderr.splitlines() if line.startswith("warning: ")]
    assert len(warning) == 1 and ckpt.LATEST in warning[0] and "ckpt-00000006.npz" in warning[0], res.stderr
    assert comparable_rows(run_dir) == comparable_rows(straight)

    # a checkpoint of another shape (the two-seed template) names the leaf
    shutil.rmtree(ckpt_dir)
    shutil.copytree(straight / "checkpoints", ckpt_dir)
    with pytest.raises(CheckpointError, match="shape"):
        ckpt.load(ckpt_dir, Trainer.build(td3_cfg(seeds=(0, 1))).template())


def test_failed_checkpoint_write_keeps_the_previous_one(td3_half, td3_run, tmp_path, monkeypatch):
    half_cfg, half = td3_half
    run_dir = tmp_path / "run"
    shutil.copytree(half, run_dir)
    ckpt_dir = run_dir / "checkpoints"
    before = {p.name: p.read_bytes() for p in ckpt_dir.iterdir()}

    def broken_savez(file, *args, **kwargs):
        file.write(b"PK\x03\x04 half a zip file")
        raise OSError("no space left on device (simulated)")

    monkeypatch.setattr(np, "savez", broken_savez)
    with pytest.raises(OSError, match="simulated"):
        train(td3_cfg(), run_dir, resume=True, progress=False)
    monkeypatch.undo()
    assert {p.name: p.read_bytes() for p in ckpt_dir.iterdir()} == before  # and no temporary file
    carry, record = final_carry(run_dir, half_cfg)
    assert record["episodes"] == half_cfg.episodes
    # the segment's rows reached the CSV before its checkpoint failed ...
    assert len(read_rows(run_dir)) == 2 * half_cfg.train.checkpoint_every
    # ... and the next resume drops them and re-creates them exactly
    train(td3_cfg(), run_dir, resume=True, progress=False)
    assert comparable_rows(run_dir) == comparable_rows(td3_run[1])


def test_failed_latest_write_keeps_the_previous_checkpoint(td3_run, tmp_path, monkeypatch):
    cfg, straight, in_memory = td3_run
    run_dir = tmp_path / "run"
    shutil.copytree(straight, run_dir)
    ckpt_dir = run_dir / "checkpoints"
    before = {p.name: p.read_bytes() for p in ckpt_dir.iterdir()}
    write = ckpt.atomic_write

    def crash_on_latest(path, callback, **kwargs):
        if path.name != ckpt.LATEST:
            return write(path, callback, **kwargs)

        def half_written(f):
            f.write(b'{"file": "ckpt-')
            raise OSError("crash while writing latest.json (simulated)")

        return write(path, half_written, **kwargs)

    monkeypatch.setattr(ckpt, "atomic_write", crash_on_latest)
    with pytest.raises(OSError, match="simulated"):
        ckpt.save(ckpt_dir, 99, in_memory, {"wall_seconds": 1.0}, replay_rows=cfg.agent.buffer_size)
    monkeypatch.undo()
    after = {p.name: p.read_bytes() for p in ckpt_dir.iterdir()}
    assert set(after) == set(before) | {"ckpt-00000099.npz"}  # the new npz is complete; no temporary file
    assert all(after[name] == data for name, data in before.items())
    carry, record = final_carry(run_dir, cfg)
    assert record["episodes"] == cfg.episodes
    assert_trees_equal(carry, in_memory)


# ----------------------------------------------------------------------------- 6. bad input


def test_bad_algorithm_stage_preset_and_settings_python_api():
    with pytest.raises(ConfigError, match="unknown algorithm 'ppo'.*dqn, ddpg, td3"):
        build_config("ppo", "empty")
    with pytest.raises(ConfigError, match="unknown stage") as info:
        build_config("td3", "nowhere")
    assert all(s in str(info.value) for s in available_stages())
    with pytest.raises(ConfigError, match="unknown preset 'fast'.*reference, tuned"):
        build_config("td3", "empty", preset="fast")
    with pytest.raises(ConfigError, match=r"'agent\.lrr'.*did you mean 'agent\.lr'"):
        build_config("td3", "empty", settings=parse_set(["agent.lrr=1"]))
    with pytest.raises(ConfigError, match=r"agent\.lr must be of type float.*'abc'"):
        build_config("td3", "empty", settings=parse_set(["agent.lr=abc"]))
    with pytest.raises(ConfigError, match="key=value"):
        parse_set(["foo"])
    with pytest.raises(ConfigError, match="agent.hidden"):
        build_config("td3", "empty", settings={"agent.hidden": "big"})
    with pytest.raises(ConfigError, match="episodes"):
        build_config("td3", "empty", episodes=0)
    with pytest.raises(ConfigError, match="seeds"):
        build_config("td3", "empty", seeds=[1, 1])
    assert parse_set(["agent.lr=0.001", "lr=2"]) == {"agent.lr": 0.001, "lr": 2}
    assert build_config("td3", "empty", settings={"lr": 0.5}).agent.lr == 0.5  # a bare key of one section


def test_set_accepts_exponent_floats():
    assert build_config("td3", "empty", settings=parse_set(["agent.lr=1e-3"])).agent.lr == 1e-3


@pytest.mark.parametrize(("args", "needles"), [
    (["--algo", "ppo"], ["ppo", "dqn, ddpg, td3"]),
    (["--stage", "nowhere"], ["nowhere", *available_stages()]),
    (["--preset", "fast"], ["fast", ", ".join(PRESETS)]),
    (["--set", "agent.lrr=1"], ["agent.lrr", "did you mean 'agent.lr'"]),
    (["--set", "agent.lr=abc"], ["agent.lr", "float", "abc"]),
    (["--set", "foo"], ["--set", "key=value", "foo"]),
    (["--set", "agent.lr=[1"], ["agent.lr"]),
    (["--episodes", "0"], ["episodes"]),
    (["--seeds", "0,x"], ["--seeds"]),
])
def test_cli_bad_input(args, needles, tmp_path):
    out = tmp_path / "run"
    options = {"--algo": "td3", "--stage": "empty", "--out": str(out)}
    sets = []
    for flag, value in zip(args[::2], args[1::2], strict=True):
        if flag == "--set":
            sets += [flag, value]
        else:
            options[flag] = value
    res = cli.invoke(app, ["train", *[a for kv in options.items() for a in kv], *sets, "--no-progress"])
    assert_one_line_error(res, *needles)
    assert not out.exists()


def test_cli_refuses_to_overwrite_an_existing_run(td3_run, tmp_path):
    cfg, straight, _ = td3_run
    run_dir = tmp_path / "run"
    shutil.copytree(straight, run_dir)
    before = snapshot(run_dir)
    other = {**TD3_SETTINGS, "agent.lr": cfg.agent.lr * 3}  # surely not the preset's

    # the same config without --resume, a different config with or without --resume
    assert_one_line_error(cli.invoke(app, cli_train_args(run_dir)), "already holds a run", "--resume", "--force")
    assert_one_line_error(cli.invoke(app, cli_train_args(run_dir, settings=other)),
                          "different config", "agent.lr", "--force")
    assert_one_line_error(cli.invoke(app, [*cli_train_args(run_dir, settings=other), "--resume"]),
                          "cannot resume", "agent.lr")
    assert_one_line_error(cli.invoke(app, [*cli_train_args(run_dir, seed=1), "--resume"]), "seeds")
    assert snapshot(run_dir) == before

    # --resume with the same config: already complete, nothing changes
    res = cli.invoke(app, [*cli_train_args(run_dir), "--resume"])
    assert res.exit_code == 0, res.output
    assert snapshot(run_dir) == before

    # a directory without a run: --resume refuses it unless empty
    stray = tmp_path / "stray"
    stray.mkdir()
    (stray / "notes.txt").write_text("mine")
    assert_one_line_error(cli.invoke(app, [*cli_train_args(stray), "--resume"]), "no config.yaml")
    assert [p.name for p in stray.iterdir()] == ["notes.txt"]

    # --force replaces the run (seed 1, fewer episodes: a different config of the same shape)
    res = cli.invoke(app, [*cli_train_args(run_dir, episodes=2, seed=1), "--force"])
    assert res.exit_code == 0, res.output
    assert read_config(run_dir) == td3_cfg(2, seeds=(1,))
    rows = read_rows(run_dir)
    assert [(r["seed"], r["episode"]) for r in rows] == [("1", "1"), ("1", "2")]
    assert sorted(p.name for p in (run_dir / "checkpoints").iterdir()) == ["ckpt-00000002.npz", ckpt.LATEST]


# ----------------------------------------------------------------------------- 7. timeouts


def expected_slot_steps(total_steps: int, capacity: int) -> np.ndarray:
    """The (1-based) environment step whose transition each replay slot holds (0: never written)."""
    steps = np.arange(1, total_steps + 1)
    slot_step = np.zeros(capacity, np.int64)
    slot_step[(steps - 1) % capacity] = steps  # later steps overwrite earlier ones
    return slot_step


@pytest.mark.parametrize("name", ["td3_run", "dqn_run", "dqn_pair"])
def test_timeout_transitions_are_stored_per_timeout_terminal(name, request):
    """``done`` is 1 exactly at the last transition of an episode that ended in a collision
    or success, and at a timeout's too with ``timeout_terminal``; 0 everywhere else."""
    cfg, run_dir = request.getfixturevalue(name)[:2]
    terminal = cfg.train.timeout_terminal
    assert terminal == (cfg.algo == "dqn")  # both ways are covered
    rows = read_rows(run_dir)
    carry, _ = final_carry(run_dir, cfg)
    replay = carry.run.replay
    capacity = cfg.agent.buffer_size
    for i, seed in enumerate(cfg.seeds):
        mine = [r for r in rows if int(r["seed"]) == seed]
        total = int(carry.run.total_steps[i])
        assert total == int(mine[-1]["total_steps"])
        assert int(replay.size[i]) == min(total, capacity) and int(replay.pos[i]) == total % capacity
        slot_step = expected_slot_steps(total, capacity)
        timeout_ends = {int(r["total_steps"]) for r in mine if r["outcome"] == "TIMEOUT"}
        other_ends = {int(r["total_steps"]) for r in mine if r["outcome"] != "TIMEOUT"}
        assert np.isin(slot_step, list(timeout_ends)).any()  # some timeout transitions are in the buffer
        terminal_steps = list(other_ends | timeout_ends) if terminal else list(other_ends)
        expected = np.isin(slot_step, terminal_steps).astype(np.float32)
        np.testing.assert_array_equal(np.asarray(replay.done[i]), expected)


# ----------------------------------------------------------------------------- 8. the CSV


@pytest.mark.parametrize("name", ["td3_run", "dqn_run", "dqn_pair"])
def test_csv_columns_and_invariants(name, request):
    cfg, run_dir = request.getfixturevalue(name)[:2]
    with open(run_dir / "episodes.csv", newline="") as f:
        header = next(csv.reader(f))
    assert tuple(header) == CSV_COLUMNS
    rows = read_rows(run_dir)
    assert len(rows) == cfg.episodes * len(cfg.seeds)
    # written by episode, then seed
    assert [(int(r["episode"]), int(r["seed"])) for r in rows] == [
        (e, s) for e in range(1, cfg.episodes + 1) for s in cfg.seeds]
    for seed in cfg.seeds:
        mine = [r for r in rows if int(r["seed"]) == seed]
        assert [int(r["episode"]) for r in mine] == list(range(1, cfg.episodes + 1))
        total = [int(r["total_steps"]) for r in mine]
        assert all(b > a for a, b in zip(total, total[1:], strict=False))
        assert np.diff([0, *total]).tolist() == [int(r["steps"]) for r in mine]
        for r in mine:
            assert int(r["replay_size"]) == min(int(r["total_steps"]), cfg.agent.buffer_size)
            parts = sum(float(r[c]) for c in ("r_goal", "r_safety", "r_speed", "r_smoothness"))
            reward = float(r["reward"])
            assert abs(parts - reward) <= 1e-3 * max(1.0, abs(reward)), r
            assert r["outcome"] in {"SUCCESS", "COLLISION_WALL", "COLLISION_OBSTACLE", "TIMEOUT"}
            assert 0 < float(r["sim_seconds"]) <= cfg.env.timeout + 1e-4
            assert float(r["path_length"]) >= 0 and float(r["min_clearance"]) > 0
        if total[-1] > cfg.agent.buffer_size:
            assert int(mine[-1]["replay_size"]) == cfg.agent.buffer_size  # capped at the buffer
        trained = [r for r in mine if int(r["total_steps"]) - int(r["steps"]) >= cfg.agent.warmup_steps + 1]
        assert trained and all(r["critic_loss"] != "nan" for r in trained)
        assert mine[0]["critic_loss"] == "nan"  # warm-up: no updates yet
        if cfg.algo == "dqn":
            assert all(r["actor_loss"] == "nan" for r in mine)
    if name == "dqn_pair":  # the boxes end some episodes early: lengths differ between seeds
        assert len({r["outcome"] for r in rows}) > 1
        assert cfg.agent.buffer_size < int(rows[-1]["total_steps"])


# ----------------------------------------------------------------------------- 9. eval and plot


def test_cli_eval_and_plot_on_a_trained_run(td3_run, tmp_path):
    _, run_dir, _ = td3_run
    before = snapshot(run_dir)
    out = tmp_path / "eval" / "out.json"
    res = cli.invoke(app, ["eval", str(run_dir), "--episodes", "4", "--json", str(out)])
    assert res.exit_code == 0, res.output
    summary = json.loads(out.read_text())
    rate = summary["across_seeds"]["success_rate"]
    assert 0.0 <= rate["mean"] <= 1.0
    assert summary["run"]["algo"] == "td3" and summary["run"]["seeds"] == [0]

    figs = tmp_path / "figs"
    res = cli.invoke(app, ["plot", str(run_dir), "--out", str(figs)])
    assert res.exit_code == 0, res.output
    pngs = sorted(figs.glob("*.png"))
    assert pngs and all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in pngs)
    assert snapshot(run_dir) == before  # eval and plot leave the run alone


def _tensorboard_scalars(run_dir: Path) -> dict[tuple[str, int], float]:
    """(tag, step) -> value from the TFRecord event files under ``run_dir`` (read by hand:
    8-byte length, 4-byte CRC, an Event protobuf, 4-byte CRC)."""
    from tensorboardX.proto.event_pb2 import Event

    out = {}
    for path in sorted(run_dir.rglob("events.out.tfevents.*")):
        data = path.read_bytes()
        i = 0
        while i < len(data):
            n = int.from_bytes(data[i:i + 8], "little")
            event = Event.FromString(data[i + 12:i + 12 + n])
            i += 12 + n + 4
            for v in event.summary.value:
                out[(v.tag, event.step)] = v.simple_value
    return out


def test_tensorboard_scalars_match_the_csv(tmp_path):
    cfg = td3_cfg(4, **{"train.tensorboard": True})
    train(cfg, tmp_path / "run", progress=False)
    scalars = _tensorboard_scalars(tmp_path / "run" / "tb" / "seed_0")
    rows = read_rows(tmp_path / "run")
    assert len(rows) == 4
    for r in rows:
        ep = int(r["episode"])
        assert scalars[("episode/reward", ep)] == pytest.approx(float(r["reward"]), rel=1e-5)
        assert scalars[("episode/min_clearance", ep)] == pytest.approx(float(r["min_clearance"]), rel=1e-5)
    successes = np.cumsum([r["outcome"] == "SUCCESS" for r in rows]) / np.arange(1, 5)
    assert [scalars[("episode/success_rate_100", e)] for e in range(1, 5)] == pytest.approx(successes)
    assert not any(tag.startswith("preference/") for tag, _ in scalars)  # a scalar learner has no preference
