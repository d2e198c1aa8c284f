"""Several environments per learner (``train.num_envs``) and the update ratio.

- one environment and one update per step is the loop that had only one (today's rows);
- with E = 4 every environment's episodes are those of a single environment replayed
  from its own key stream; episodes are numbered 1..N per seed, exactly N;
- N episodes then ``--resume`` to 2N equals 2N straight (and after SIGKILL), E = 4, two seeds;
- the number of updates is what ``gradient_steps / train_every`` says, counted by hand;
- bad values of the settings get one-line errors naming them.

Runs are tiny (16-unit networks, 50-step episodes).
"""

from __future__ import annotations

import csv
import dataclasses
import shutil
import textwrap
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from records import assert_records_close
from test_training import (  # noqa: F401  (compile_cache: the shared compilation cache fixture)
    assert_trees_equal,
    comparable_rows,
    compile_cache,
    final_carry,
    read_rows,
    train_then_sigkill,
)

from morlnav.agents import make_agent
from morlnav.runs import checkpoint as ckpt
from morlnav.runs import read_config
from morlnav.runs.config import ConfigError, build_config, env_params
from morlnav.sim import core
from morlnav.sim.outcomes import OUTCOME_NAMES
from morlnav.train import loop
from morlnav.train.runner import train

LEGACY = Path(__file__).parent / "fixtures" / "legacy_runs"
E = 4
SETTINGS = {"agent.hidden": [16, 16], "agent.warmup_steps": 100, "agent.batch_size": 16, "agent.buffer_size": 2000,
            "agent.train_every": 2, "agent.gradient_steps": 3, "train.num_envs": E, "train.checkpoint_every": 3,
            "train.chunk_steps": 16, "env.timeout": 5.0, "train.tensorboard": False}
OU = {"agent.exploration": "ou"}  # temporally correlated noise: a per-environment state
EPISODES = 40  # 2N, N = 20 (not a multiple of checkpoint_every)


def cfg_of(algo: str = "mo-td3", episodes: int = EPISODES, seeds=(0, 1), **extra):
    settings = {**SETTINGS, **extra}
    if algo.startswith("mo-") or algo == "envelope-dqn":
        settings["train.pareto_every"] = 0
    return build_config(algo, "B", preset="tuned", episodes=episodes, seeds=list(seeds), settings=settings)


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    """MO-TD3 with OU exploration (per-environment noise state and preference), E = 4,
    seeds 0 and 1, 2N episodes."""
    cfg = cfg_of(**OU)
    run_dir = tmp_path_factory.mktemp("straight") / "run"
    train(cfg, run_dir, progress=False)
    return cfg, run_dir


# ----------------------------------------------------------------------------- E = 1 is today's loop


@pytest.mark.parametrize("name", ["td3", "mo-td3"])
def test_one_env_one_update_per_step_gives_todays_rows(name, tmp_path):
    """The legacy fixtures (made before num_envs existed) trained again from the start: the
    same rows (their config has no num_envs: one environment): outcomes and counts exact, the
    decimals to the float32 rounding of another CPU (see records.py)."""
    cfg = read_config(LEGACY / name)
    assert cfg.train.num_envs == 1 and cfg.agent.train_every == 1 and cfg.agent.gradient_steps == 1
    cfg = dataclasses.replace(cfg, episodes=2, train=dataclasses.replace(cfg.train, pareto_every=0))
    train(cfg, tmp_path / "run", progress=False)
    got = [{k: v for k, v in r.items() if k != "env"} for r in comparable_rows(tmp_path / "run")]
    with open(LEGACY / "expected" / f"{name}_8_episodes.csv", newline="") as f:
        want = [{k: v for k, v in r.items() if k != "wall_seconds"} for r in csv.DictReader(f)]
    assert len(got) == 2 * len(cfg.seeds)
    assert_records_close(got, want[: len(got)], where=name)
    assert {r["env"] for r in comparable_rows(tmp_path / "run")} == {"0"}


# ----------------------------------------------------------------------------- E = 4: well-formed episodes


def replay_env(cfg, seed: int, env: int, n_steps: int) -> list[tuple[int, str, float]]:
    """Environment ``env`` of ``seed`` stepped alone, unbatched, from its own key stream with
    warm-up (uniform random) actions: its episodes' ``(steps, outcome, reward)``."""
    agent = make_agent(cfg.algo, cfg.agent)
    params = env_params(cfg)
    n = cfg.train.num_envs
    _, k_reset, run_key = jax.random.split(jax.random.PRNGKey(seed), 3)
    step = jax.jit(lambda k, s, a: core.step(k, s, a, params))
    reset = jax.jit(lambda k: core.reset(k, params))
    _, state = reset(jax.random.split(k_reset, n)[env])
    episodes, reward = [], 0.0
    for _ in range(n_steps):
        keys = loop.StepKeys(*jax.random.split(run_key, 6))
        action, _ = agent.random_action(jax.random.split(keys.random_action, n)[env])
        _, state, r, term, trunc, info = step(jax.random.split(keys.env, n)[env], state, action)
        reward += float(r)
        if bool(term | trunc):
            episodes.append((int(state.steps), OUTCOME_NAMES[int(info["outcome"])], reward))
            _, state = reset(jax.random.split(keys.reset, n)[env])
            reward = 0.0
        run_key = keys.next
    return episodes


def test_each_env_runs_its_own_key_stream_and_episodes_are_numbered_1_to_n(tmp_path):
    cfg = cfg_of("td3", episodes=9, **{"agent.warmup_steps": 10**6})  # random actions throughout
    train(cfg, tmp_path / "run", progress=False)
    rows = read_rows(tmp_path / "run")
    for seed in (0, 1):
        mine = [r for r in rows if r["seed"] == str(seed)]
        assert [int(r["episode"]) for r in mine] == list(range(1, 10))  # unique, consecutive, exactly N
        ends = [int(r["total_steps"]) for r in mine]
        assert ends == sorted(ends) and all(t % E == 0 for t in ends)  # numbered in the order they ended
        n_steps = ends[-1] // E
        for env in range(E):
            logged = [(int(r["steps"]), r["outcome"], float(r["reward"])) for r in mine if r["env"] == str(env)]
            replayed = replay_env(cfg, seed, env, n_steps)
            assert [x[:2] for x in logged] == [x[:2] for x in replayed[: len(logged)]]
            np.testing.assert_allclose([x[2] for x in logged], [x[2] for x in replayed[: len(logged)]], rtol=1e-5)
        assert {r["env"] for r in mine} <= {str(e) for e in range(E)}


@pytest.mark.parametrize("algo", ["td3", "ddpg", "dqn", "mo-ddpg", "envelope-dqn"])
def test_every_algorithm_trains_with_several_envs(algo, tmp_path):
    """(MO-TD3 is the module's main run.) Three environments, one seed: N well-formed rows,
    a multi-objective run's preferences on the simplex."""
    cfg = cfg_of(algo, episodes=4, seeds=(3,), **{"agent.hidden": [8, 8], "train.num_envs": 3})
    train(cfg, tmp_path / "run", progress=False)
    rows = read_rows(tmp_path / "run")
    assert [int(r["episode"]) for r in rows] == [1, 2, 3, 4]
    assert all(r["seed"] == "3" and r["env"] in {"0", "1", "2"} for r in rows)
    if cfg.multi_objective:
        for r in rows:
            w = [float(r[k]) for k in r if k.startswith("w_")]
            assert len(w) == 4 and min(w) >= 0 and abs(sum(w) - 1) < 1e-5


def test_per_env_exploration_state_differs_between_envs(straight):
    """Each environment draws its own preference per episode (MO-TD3): the first episodes
    of a seed's four environments have four different preferences; each keeps its own OU
    noise state."""
    cfg, run_dir = straight
    rows = read_rows(run_dir)
    first = {}
    for r in rows:
        if r["seed"] == "0":
            first.setdefault(r["env"], tuple(r[k] for k in r if k.startswith("w_")))
    assert len(first) >= 2 and len(set(first.values())) == len(first)
    carry, _ = final_carry(run_dir, cfg)
    noise, w = np.asarray(carry.run.agent.noise), np.asarray(carry.run.agent.w)
    assert noise.shape == (2, E, 2) and w.shape == (2, E, 4)  # one OU state and preference per environment
    running = [tuple(x) for x in noise.reshape(-1, 2) if np.any(x != 0)]  # 0: restarted at the last step
    assert len(running) >= E and len(set(running)) == len(running)


# ----------------------------------------------------------------------------- resume, SIGKILL


def test_n_then_resume_to_2n_equals_2n_straight(straight, tmp_path):
    cfg, straight_dir = straight
    run_dir = tmp_path / "run"
    train(dataclasses.replace(cfg, episodes=EPISODES // 2), run_dir, progress=False)
    assert len(read_rows(run_dir)) == 2 * (EPISODES // 2)
    train(cfg, run_dir, resume=True, progress=False)
    assert comparable_rows(run_dir) == comparable_rows(straight_dir)
    assert_trees_equal(final_carry(run_dir, cfg)[0], final_carry(straight_dir, cfg)[0])


def test_pending_episodes_wait_in_the_checkpoint(straight):
    """Episodes that ended in a seed's stopping step past its target are held in the carry
    (for a resume), never logged: the last checkpoint has N logged rows per seed and its
    carry counts at least N."""
    cfg, run_dir = straight
    carry, record = final_carry(run_dir, cfg)
    assert record["episodes"] == EPISODES
    counted = np.asarray(carry.run.episodes)
    pending = np.asarray(carry.pending.valid)
    assert np.all(counted >= EPISODES)
    np.testing.assert_array_equal(pending.sum(axis=1), counted - EPISODES)


def test_sigkill_then_resume_loses_and_duplicates_nothing(straight, compile_cache, tmp_path):  # noqa: F811
    cfg, straight_dir = straight
    run_dir = tmp_path / "run"
    code = textwrap.dedent(f"""
        from morlnav.runs.config import build_config
        from morlnav.train.runner import train
        settings = {dict(SETTINGS, **OU, **{"train.pareto_every": 0})!r}
        cfg = build_config("mo-td3", "B", preset="tuned", episodes={cfg.episodes}, seeds=[0, 1], settings=settings)
        train(cfg, {str(run_dir)!r}, progress=False)
    """)
    train_then_sigkill(code, run_dir, cfg.train.checkpoint_every, compile_cache, tmp_path)
    killed_at = ckpt.latest(run_dir / "checkpoints")["episodes"]
    assert killed_at < cfg.episodes, "the run finished before the kill"
    train(cfg, run_dir, resume=True, progress=False)
    rows = comparable_rows(run_dir)
    pairs = [(int(r["seed"]), int(r["episode"])) for r in rows]
    assert sorted(pairs) == [(s, e) for s in (0, 1) for e in range(1, cfg.episodes + 1)]
    assert rows == comparable_rows(straight_dir)


# ----------------------------------------------------------------------------- the update ratio


@pytest.mark.parametrize(("num_envs", "train_every", "gradient_steps", "expected"), [
    (4, 2, 3, 3 * (100 // 2 - 40 // 2)),  # two rounds of 3 in every step of 4 transitions: 90
    (4, 3, 3, 3 * (100 // 3 - 40 // 3)),  # rounds straddle steps (1 or 2 per step): 60
    (4, 8, 1, 1 * (100 // 8 - 40 // 8)),  # one round every other step: 7
    (1, 1, 1, 100 - 40),  # the reference's one update per step
])
def test_update_count_is_what_the_ratio_says(num_envs, train_every, gradient_steps, expected):
    """25 steps of 4 environments (100 transitions; 100 steps of one), 40 of warm-up: one round
    of ``gradient_steps`` per multiple of ``train_every`` in transitions 41..100."""
    cfg = build_config("dqn", "B", preset="tuned", episodes=1, settings={
        "agent.hidden": [8, 8], "agent.warmup_steps": 40, "agent.batch_size": 8, "agent.buffer_size": 200,
        "agent.train_every": train_every, "agent.gradient_steps": gradient_steps, "train.num_envs": num_envs})
    agent = make_agent("dqn", cfg.agent)
    params = env_params(cfg)
    steps = 100 // num_envs
    carry = jax.jit(jax.vmap(lambda s: loop.init_carry(agent, cfg.agent, params, s, num_envs)))(jnp.arange(2))
    chunk = loop.make_chunk(agent, cfg.agent, params, steps, num_envs=num_envs)
    carry, _ = chunk(carry, jnp.int32(10**6))
    np.testing.assert_array_equal(np.asarray(carry.run.total_steps), [100, 100])
    np.testing.assert_array_equal(np.asarray(carry.run.agent.updates), [expected, expected])


def test_updates_due_counts_multiples_past_warmup():
    from morlnav.agents.base import AgentSettings

    cfg = AgentSettings(warmup_steps=10, train_every=4, gradient_steps=2, batch_size=1)
    # transitions 9..24 (before 8): multiples of 4 past 10 are 12, 16, 20, 24 -> 4 rounds of 2
    assert int(loop.updates_due(cfg, 8, 24, 100)) == 8
    assert int(loop.updates_due(cfg, 0, 10, 100)) == 0  # all warm-up
    assert int(loop.updates_due(cfg, 10, 12, 100)) == 2
    assert int(loop.updates_due(cfg, 10, 12, 0)) == 0  # the replay holds no batch yet
    assert loop.max_updates_per_step(cfg, 16) == 8 and loop.max_updates_per_step(cfg, 3) == 2


# ----------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(("settings", "needles"), [
    ({"train.num_envs": 0}, ("train.num_envs", ">= 1")),
    ({"train.num_envs": 2.5}, ("train.num_envs",)),
    ({"train.num_envs": "many"}, ("train.num_envs",)),
    ({"agent.train_every": 0}, ("agent.train_every", ">= 1")),
    ({"agent.gradient_steps": -1}, ("agent.gradient_steps",)),
    ({"agent.batch_size": 300, "agent.buffer_size": 200}, ("agent.batch_size", "agent.buffer_size", "never")),
    ({"train.num_envs": 300, "agent.buffer_size": 200}, ("train.num_envs", "agent.buffer_size")),
    ({"train.num_envs": 4096, "agent.train_every": 1, "agent.gradient_steps": 1}, ("agent.train_every", "per step")),
])
def test_bad_settings_get_one_line_errors(settings, needles):
    with pytest.raises(ConfigError) as err:
        build_config("td3", "B", settings=settings)
    msg = str(err.value)
    assert "\n" not in msg
    for needle in needles:
        assert needle in msg, msg


def test_resuming_with_other_num_envs_is_refused_and_changes_nothing(straight, tmp_path):
    cfg, straight_dir = straight
    run_dir = tmp_path / "run"
    shutil.copytree(straight_dir, run_dir)
    before = {p: p.read_bytes() for p in run_dir.rglob("*") if p.is_file()}
    other = build_config("mo-td3", "B", preset="tuned", episodes=2 * EPISODES, seeds=[0, 1],
                         settings={**SETTINGS, "train.num_envs": 2, "train.pareto_every": 0})
    with pytest.raises(ConfigError) as err:
        train(other, run_dir, resume=True, progress=False)
    assert "train.num_envs" in str(err.value) and "\n" not in str(err.value)
    assert {p: p.read_bytes() for p in run_dir.rglob("*") if p.is_file()} == before
