"""Training a run into its directory (:mod:`morlnav.runs` says what the directory holds).

:func:`train` checks the request against the directory first (:func:`morlnav.runs.plan_run`),
builds the compiled loop and its starting carry (a checkpoint, or a fresh one: the replay
buffers are allocated here), and only then takes the directory's lock and writes. It drives
the loop (:mod:`morlnav.train.loop`) segment by segment: a segment ends when every seed
has completed the next multiple of ``checkpoint_every`` (or of ``pareto_every``) episodes,
or the run's total. At each segment's end the episode rows are appended to
``episodes.csv`` (ordered by episode, then seed) and flushed to disk, the Pareto
evaluation (when due, through ``front_fn``) is appended to ``pareto.csv``, then the policy
file and the checkpoint are written. Resuming drops any log rows after the checkpoint (a
run killed between the writes), so no completed episode is lost or duplicated and the
resumed run is the same, step for step, as one that never stopped (on the same machine:
each process adds its machine to ``machines.csv``, :mod:`morlnav.runs.machine`).

``wall_seconds`` is the wall-clock time since the run began (across resumes), at the
step that ended the episode, interpolated within its compiled chunk; it is the one column
that differs between two runs of the same seed.
"""

from __future__ import annotations

import dataclasses
import functools
import os
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from morlnav.agents import make_agent
from morlnav.agents.base import Agent
from morlnav.files import stale_temporaries
from morlnav.runs import checkpoint as ckpt
from morlnav.runs import logs, machine, policy, rundir
from morlnav.runs.config import (
    ConfigError,
    RunConfig,
    current_stage_digest,
    observation_size,
    params_of,
    run_agent,
)
from morlnav.runs.policy import RunWarning
from morlnav.sim.params import EnvParams
from morlnav.sim.rewards import N_OBJECTIVES
from morlnav.train import loop
from morlnav.train.progress import ProgressBar, TensorBoard


class Snapshot(NamedTuple):
    """A run at a segment's end, as the callbacks of :func:`train` see it."""

    cfg: RunConfig
    agent: Agent
    env_params: EnvParams
    policy_params: Any  # every seed's greedy policy (leading seed axis)
    episodes: int  # completed by every seed
    total_steps: list[int]  # per seed


class OutOfMemoryError(ConfigError):
    """The replay buffers (or the loop) do not fit in memory; the message says how much."""


@functools.lru_cache(maxsize=16)
def _compiled(algo, env, agent_cfg, chunk_steps, timeout_terminal, num_envs):
    params = params_of(env)
    agent = make_agent(algo, agent_cfg, params.observation_size, params.n_movers)
    init = jax.jit(jax.vmap(lambda s: loop.init_carry(agent, agent_cfg, params, s, num_envs)))
    chunk = loop.make_chunk(agent, agent_cfg, params, chunk_steps, timeout_terminal, num_envs)
    return agent, params, init, chunk


@dataclass
class Trainer:
    """The compiled pieces of a run: agent, parameters, initial carry and chunk functions."""

    cfg: RunConfig
    agent: Any
    params: Any
    init: Any
    chunk: Any

    @classmethod
    def build(cls, cfg: RunConfig) -> Trainer:
        """The trainer of ``cfg``; configs that differ only in ``episodes`` and the seed
        values share one (its jitted functions compile once per process)."""
        agent, params, init, chunk = _compiled(cfg.algo, cfg.env, cfg.agent, cfg.train.chunk_steps,
                                               cfg.train.timeout_terminal, cfg.train.num_envs)
        return cls(cfg, agent, params, init, chunk)

    def seeds(self):
        return jnp.asarray(self.cfg.seeds, jnp.int32)

    def template(self):
        return jax.eval_shape(self.init, self.seeds())

    def load(self, ckpt_dir: Path, record=None):
        """The carry of a checkpoint (the newest, or ``record``'s) and its record."""
        return ckpt.load(ckpt_dir, self.template(), record=record)

    def policy_params(self, carries):
        """Every seed's greedy policy (a multi-objective one at the preference of its first
        environment's episode)."""
        envs = loop.Envs(self.cfg.train.num_envs)
        return jax.vmap(lambda s: self.agent.policy_params(loop.env_view(self.agent, envs, s)))(
            jax.tree.map(jnp.asarray, carries.run.agent))


def replay_bytes(cfg: RunConfig) -> int:
    """The memory the replay buffers of ``cfg`` take, all seeds together."""
    obs_size = observation_size(cfg.env)
    agent = run_agent(cfg)
    row = 2 * (obs_size + agent.critic_extra) + agent.stored_action_dim + N_OBJECTIVES + 1
    return 4 * row * cfg.agent.buffer_size * len(cfg.seeds)


def _check_memory(cfg: RunConfig) -> None:
    need = replay_bytes(cfg)
    try:
        have = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return
    if need > have:
        raise OutOfMemoryError(f"the replay buffers need {need / 2**30:.1f} GiB (agent.buffer_size "
                               f"{cfg.agent.buffer_size:,} x {len(cfg.seeds)} seed(s)) but this machine has "
                               f"{have / 2**30:.1f} GiB; lower agent.buffer_size")


def _out_of_memory(cfg: RunConfig, exc: BaseException) -> OutOfMemoryError:
    return OutOfMemoryError(f"out of memory allocating the run (replay buffers {replay_bytes(cfg) / 2**30:.1f} GiB "
                            f"for agent.buffer_size {cfg.agent.buffer_size:,} x {len(cfg.seeds)} seed(s)); "
                            f"lower agent.buffer_size ({' '.join(str(exc).split())[:160]})")


def _is_oom(exc: BaseException) -> bool:
    return isinstance(exc, MemoryError) or "RESOURCE_EXHAUSTED" in str(exc) or "Out of memory" in str(exc)


def _starting_carry(trainer: Trainer, plan: rundir.Plan):
    """The carry to start from and the wall time already spent (allocates the buffers)."""
    cfg = trainer.cfg
    _check_memory(cfg)
    try:
        if plan.record is not None:
            carries, record = trainer.load(plan.run_dir / rundir.CHECKPOINTS, plan.record)
            return jax.device_put(carries), float(record.get("wall_seconds", 0.0))
        return trainer.init(trainer.seeds()), 0.0
    except ckpt.CheckpointError:
        raise
    except Exception as exc:
        if _is_oom(exc):
            raise _out_of_memory(cfg, exc) from exc
        raise


def _prepare_files(plan: rundir.Plan) -> None:
    """Carry out the plan on disk (under the lock): replace, start or trim the run's files."""
    run_dir, cfg = plan.run_dir, plan.cfg
    columns = logs.episode_columns(cfg.multi_objective)
    if plan.mode == "replace":
        rundir.clear_run(run_dir)
    if plan.record is None:  # a run from its first episode
        ckpt_dir = run_dir / rundir.CHECKPOINTS
        ckpt_dir.mkdir(parents=True, exist_ok=True)
        for stale in ckpt_dir.glob("*"):
            stale.unlink()
        policy.prune_policies(run_dir, after=0)
        logs.start_log(run_dir / rundir.EPISODES, columns)
        machine.start_machines(run_dir / rundir.MACHINES)
        (run_dir / rundir.PARETO).unlink(missing_ok=True)
        if cfg.train.pareto_every:
            logs.start_log(run_dir / rundir.PARETO, logs.PARETO_COLUMNS)
        return
    logs.truncate_log(run_dir / rundir.EPISODES, plan.done)
    logs.truncate_log(run_dir / rundir.PARETO, plan.done)
    logs.truncate_log(run_dir / rundir.MACHINES, plan.done)  # processes whose episodes are trained again
    for stale in stale_temporaries(run_dir / rundir.CHECKPOINTS):  # left by a write that was killed
        stale.unlink()
    policy.prune_policies(run_dir, after=plan.done)


def train(cfg: RunConfig, run_dir: str | Path, *, resume: bool = False, force: bool = False, progress: bool = True,
          front_fn: Callable[[Snapshot], list[dict]] | None = None,
          progress_fn: Callable[[Snapshot, list[dict]], None] | None = None) -> Path:
    """Train ``cfg`` into ``run_dir`` (see the module docstring). Returns ``run_dir``.

    ``front_fn(snapshot) -> rows``: the Pareto evaluation of a multi-objective run every
    ``train.pareto_every`` episodes (``pareto.csv`` rows, e.g.
    :func:`morlnav.evaluate.training_front`; required when ``pareto_every > 0``).
    ``progress_fn(snapshot, rows)``: called after each segment with its episode rows.
    Notes on what was recovered are issued as :class:`~morlnav.runs.RunWarning`.
    """
    run_dir = Path(run_dir)
    if cfg.stage_sha256 is None:  # a config read back from a run made before stage hashes
        cfg = dataclasses.replace(cfg, stage_sha256=current_stage_digest(cfg))
    if cfg.train.pareto_every and front_fn is None:
        raise ConfigError("train.pareto_every needs front_fn, the Pareto evaluation (morlnav.evaluate.training_front;"
                          " morlnav.api.train passes it), or set train.pareto_every=0")
    plan = rundir.plan_run(run_dir, cfg, resume=resume, force=force)
    if plan.mode == "resume" and plan.done >= cfg.episodes:
        for note in plan.notes:
            warnings.warn(note, RunWarning, stacklevel=2)
        return run_dir  # nothing to train, nothing written
    trainer = Trainer.build(cfg)
    carries, wall_before = _starting_carry(trainer, plan)
    with rundir.RunLock(run_dir):
        again = rundir.plan_run(run_dir, cfg, resume=resume, force=force)  # it may have changed meanwhile
        if (again.mode, again.done, (again.record or {}).get("file")) != (plan.mode, plan.done,
                                                                          (plan.record or {}).get("file")):
            raise ConfigError(f"{run_dir} changed while the run was starting (another process?); try again")
        for note in plan.notes:
            warnings.warn(note, RunWarning, stacklevel=2)
        _prepare_files(plan)
        machine.record_machine(run_dir / rundir.MACHINES, plan.done + 1)
        rundir.write_config(run_dir, cfg)  # only now: a request that fails earlier changes nothing
        _run_segments(trainer, run_dir, carries, plan.done, wall_before, progress, front_fn, progress_fn)
    return run_dir


def _segment_target(cfg: RunConfig, done: int) -> int:
    every = cfg.train.checkpoint_every
    target = min(cfg.episodes, (done // every + 1) * every)
    if cfg.train.pareto_every:  # segments also end where a Pareto evaluation is due
        target = min(target, (done // cfg.train.pareto_every + 1) * cfg.train.pareto_every)
    return target


def _run_segments(trainer: Trainer, run_dir: Path, carries, done: int, wall_before: float, progress: bool,
                  front_fn, progress_fn) -> None:
    cfg = trainer.cfg
    # A run begun before the env column keeps the columns its log has.
    columns = logs.log_columns(run_dir / rundir.EPISODES, logs.episode_columns(cfg.multi_objective))
    bar = ProgressBar(cfg, done, progress)
    tb = TensorBoard(run_dir, cfg, done)
    t_start = time.perf_counter()
    steps_at_start = int(np.sum(np.asarray(carries.run.total_steps)))
    try:
        while done < cfg.episodes:
            target = _segment_target(cfg, done)
            rows = []
            while True:
                t0 = time.perf_counter()
                carries, records = trainer.chunk(carries, jnp.int32(target))
                records = jax.tree.map(np.asarray, records)
                t1 = time.perf_counter()
                rows += episode_rows(cfg, records, wall_before + t0 - t_start, t1 - t0)
                reached = min(int(np.min(np.asarray(carries.run.episodes))), target)
                # Environment steps per second since this process began (all seeds together).
                rate = (int(np.sum(np.asarray(carries.run.total_steps))) - steps_at_start) / max(t1 - t_start, 1e-9)
                bar.update(min(reached, target), [], rate)
                if reached >= target:
                    break
            rows.sort(key=lambda r: (r["episode"], r["seed"]))
            logs.append_rows(run_dir / rundir.EPISODES, columns, rows)
            tb.write(rows)
            bar.update(target, rows, rate)
            done = target
            host = jax.tree.map(np.asarray, carries)
            snap = Snapshot(dataclasses.replace(cfg, episodes=done), trainer.agent, trainer.params,
                            trainer.policy_params(host), done, [int(x) for x in host.run.total_steps])
            if cfg.train.pareto_every and done % cfg.train.pareto_every == 0:
                front_rows = front_fn(snap)
                logs.append_rows(run_dir / rundir.PARETO, logs.PARETO_COLUMNS, front_rows)
                tb.write_pareto(front_rows)
            _save(run_dir, snap, host, wall_before + time.perf_counter() - t_start)
            if progress_fn is not None:
                progress_fn(snap, rows)
    finally:
        bar.close()
        tb.close()


def _save(run_dir: Path, snap: Snapshot, host, wall_seconds: float) -> None:
    """The policy file, then the checkpoint (which names it), of a segment's end."""
    cfg = snap.cfg
    path, sha = policy.save_policy(run_dir, cfg, snap.agent, snap.policy_params, keep=cfg.train.keep_checkpoints)
    meta = {"wall_seconds": wall_seconds, "total_steps": snap.total_steps, "policy": path.name,
            "policy_sha256": sha}
    ckpt.save(run_dir / rundir.CHECKPOINTS, snap.episodes, host, meta, keep=cfg.train.keep_checkpoints,
              replay_rows=int(np.max(host.run.replay.size)))


def episode_rows(cfg: RunConfig, records: loop.EpisodeRecord, wall_at_start: float, chunk_wall: float) -> list[dict]:
    """The completed episodes of one chunk as dicts (one per valid (seed, step, environment)),
    keyed by the columns of ``episodes.csv`` (``outcome`` an outcome code)."""
    valid = records.valid
    n_steps = valid.shape[1]
    rows = []
    for s_i, t_i, e_i in zip(*np.nonzero(valid), strict=True):
        r = {name: getattr(records, name)[s_i, t_i, e_i] for name in loop.EpisodeRecord._fields}
        row = {k: r[k] for k in ("reward", "steps", "total_steps", "sim_seconds", "replay_size", "critic_loss",
                                 "actor_loss", "path_length", "min_clearance")}
        row.update(seed=cfg.seeds[s_i], env=int(e_i), episode=int(r["episode"]), outcome=int(r["outcome"]),
                   wall_seconds=wall_at_start + chunk_wall * (t_i + 1) / n_steps)
        row.update(zip(logs.REWARD_COLUMNS, r["components"], strict=True))
        if cfg.multi_objective:  # a scalar learner's record holds NaN there
            row.update(zip(logs.WEIGHT_COLUMNS, r["weights"], strict=True))
        rows.append(row)
    return rows
