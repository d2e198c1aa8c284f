"""Training runs on disk: ``DIR/config.yaml``, ``DIR/episodes.csv``, ``DIR/tb/``, ``DIR/checkpoints/``
and, for a multi-objective run with ``train.pareto_every``, ``DIR/pareto.csv``.

:func:`train` drives the compiled loop (:mod:`morlnav.train.loop`) segment by segment: a
segment ends when every seed has completed the next multiple of ``checkpoint_every``
(or of ``pareto_every``) episodes, or the run's total. At each segment's end the episode
rows are appended to ``episodes.csv`` (ordered by episode, then seed) and flushed to
disk, the Pareto evaluation (when due) is appended to ``pareto.csv``, and then a
checkpoint is written. Resuming reads the newest checkpoint and drops any CSV rows after
it (a run killed between the writes), so no completed episode is lost or duplicated and the
resumed run is the same, step for step, as one that never stopped.

``wall_seconds`` is the wall-clock time since the run began (across resumes), at the
step that ended the episode, interpolated within its compiled chunk; it is the one column
that differs between two runs of the same seed.
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import io
import os
import shutil
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import yaml

import morlnav
from morlnav.agents import make_agent
from morlnav.files import atomic_write, stale_temporaries
from morlnav.sim.outcomes import OUTCOME_NAMES, SUCCESS
from morlnav.train import checkpoint as ckpt
from morlnav.train import loop
from morlnav.train.config import ConfigError, RunConfig, config_diff, config_from_dict, is_multi_objective

CSV_COLUMNS = ("seed", "episode", "reward", "outcome", "steps", "total_steps", "sim_seconds", "wall_seconds",
               "replay_size", "critic_loss", "actor_loss", "r_goal", "r_safety", "r_speed", "r_smoothness",
               "path_length", "min_clearance")
WEIGHT_COLUMNS = ("w_goal", "w_safety", "w_speed", "w_smoothness")  # multi-objective runs only
INT_COLUMNS = {"seed", "episode", "steps", "total_steps", "replay_size"}
PARETO_COLUMNS = ("seed", "episode", "total_steps", "hypervolume", "expected_utility", "cardinality",
                  "success_rate", "collision_rate", "timeout_rate")


def csv_columns(cfg: RunConfig) -> tuple[str, ...]:
    """The columns of a run's ``episodes.csv``: multi-objective runs add the episode's preference."""
    return CSV_COLUMNS + WEIGHT_COLUMNS if is_multi_objective(cfg.algo) else CSV_COLUMNS


def env_params(cfg: RunConfig):
    """The simulator parameters of a run's ``env`` section."""
    return env_params_of(cfg.env)


def env_params_of(e):
    return morlnav.make_params(e.stage, reward=e.reward, dt=e.dt, timeout=e.timeout, lidar_noise=e.lidar_noise,
                               random_mover_phase=e.random_mover_phase)


@functools.lru_cache(maxsize=16)
def _compiled(algo, env, agent_cfg, chunk_steps, timeout_terminal):
    agent = make_agent(algo, agent_cfg)
    params = env_params_of(env)
    init = jax.jit(jax.vmap(lambda s: loop.init_carry(agent, agent_cfg, params, s)))
    chunk = loop.make_chunk(agent, agent_cfg, params, chunk_steps, timeout_terminal)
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
                                               cfg.train.timeout_terminal)
        return cls(cfg, agent, params, init, chunk)

    def seeds(self):
        return jnp.asarray(self.cfg.seeds, jnp.int32)

    def template(self):
        return jax.eval_shape(self.init, self.seeds())


def _fmt(column: str, value) -> str:
    if column == "outcome":
        return OUTCOME_NAMES[int(value)]
    if column in INT_COLUMNS:
        return str(int(value))
    v = float(value)
    return "nan" if np.isnan(v) else repr(round(v, 6))


def read_config(run_dir: Path) -> RunConfig:
    path = run_dir / "config.yaml"
    if not path.exists():
        raise ConfigError(f"{run_dir} is not a training run (no config.yaml)")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path} is not valid YAML ({exc})") from exc
    if not isinstance(data, dict):
        raise ConfigError(f"{path} is not a morlnav run config")
    return config_from_dict(data, where=str(path))


def _write_config(run_dir: Path, cfg: RunConfig) -> None:
    text = yaml.safe_dump(cfg.to_dict(), sort_keys=False)
    atomic_write(run_dir / "config.yaml", lambda f: f.write(text.encode()), durable=True)


def prepare_dir(run_dir: Path, cfg: RunConfig, *, resume: bool = False, force: bool = False) -> None:
    """Check that ``run_dir`` can take ``cfg``; refuse to overwrite a different or existing run.

    With ``resume`` the stored config must equal ``cfg`` except for ``episodes`` (which may
    grow). With ``force`` an existing run there is deleted first. Writes nothing else: the
    caller writes ``config.yaml`` once the run can start (a failed resume changes nothing).
    """
    if resume and force:
        raise ConfigError("--resume and --force exclude each other: resume a run, or replace it")
    existing = (run_dir / "config.yaml").exists()
    if existing and force and not resume:
        for name in ("config.yaml", "episodes.csv", "pareto.csv", "checkpoints", "tb", "eval.json"):
            p = run_dir / name
            shutil.rmtree(p) if p.is_dir() else p.unlink(missing_ok=True)
        existing = False
    if existing:
        stored = read_config(run_dir)
        diff = config_diff(stored.comparable(), cfg.comparable())
        if not resume:
            what = f"a different config ({'; '.join(diff)})" if diff else "a run"
            raise ConfigError(f"{run_dir} already holds {what}; use --resume to continue it or --force to replace it")
        if diff:
            raise ConfigError(f"cannot resume {run_dir}: its config differs in {'; '.join(diff)} "
                              "(use --force to start over)")
    elif resume and run_dir.exists() and any(run_dir.iterdir()):
        raise ConfigError(f"{run_dir} has no config.yaml to resume; use --force to start a run there")
    run_dir.mkdir(parents=True, exist_ok=True)


def _truncate_csv(path: Path, episodes: int) -> None:
    """Keep the header and the rows of episodes <= ``episodes`` (rows written after the
    last checkpoint are re-created by the resumed run)."""
    if not path.exists():
        return
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        return
    header, body = rows[0], rows[1:]
    i = header.index("episode")
    keep = [r for r in body if len(r) == len(header) and int(r[i]) <= episodes]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    w.writerows(keep)
    atomic_write(path, lambda f: f.write(buf.getvalue().encode()), durable=True)


class _Progress:
    """A rich progress bar: episodes, success over the last 100, steps/s."""

    def __init__(self, cfg: RunConfig, start: int, enabled: bool):
        self.enabled = enabled
        self.recent = deque(maxlen=100 * len(cfg.seeds))
        if not enabled:
            return
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

        self.bar = Progress(TextColumn(f"{cfg.algo} {cfg.env.stage} seeds {','.join(map(str, cfg.seeds))}"),
                            BarColumn(), MofNCompleteColumn(), TextColumn("{task.fields[stats]}"),
                            TimeElapsedColumn(), transient=False)
        self.task = self.bar.add_task("train", total=cfg.episodes, completed=start, stats="")
        self.bar.start()

    def update(self, episodes_done: int, rows: list[dict], steps_per_s: float) -> None:
        self.recent.extend(r["outcome"] == SUCCESS for r in rows)
        if self.enabled:
            rate = np.mean(self.recent) if self.recent else 0.0
            self.bar.update(self.task, completed=episodes_done,
                            stats=f"success(100) {rate:5.1%}  {steps_per_s:,.0f} steps/s")

    def close(self) -> None:
        if self.enabled:
            self.bar.stop()


class _TensorBoard:
    def __init__(self, run_dir: Path, cfg: RunConfig, start: int):
        self.writers = {}
        if not cfg.train.tensorboard:
            return
        from tensorboardX import SummaryWriter

        # purge_step drops events after the checkpoint that a killed run had written.
        self.writers = {s: SummaryWriter(str(run_dir / "tb" / f"seed_{s}"), purge_step=start + 1)
                        for s in cfg.seeds}
        self.recent = {s: deque(maxlen=100) for s in cfg.seeds}

    def write(self, rows: list[dict]) -> None:
        for r in rows:
            w = self.writers.get(r["seed"])
            if w is None:
                continue
            ep = r["episode"]
            self.recent[r["seed"]].append(r["outcome"] == SUCCESS)
            for name in ("reward", "steps", "critic_loss", "actor_loss", "r_goal", "r_safety", "r_speed",
                         "r_smoothness", "path_length", "min_clearance"):
                v = float(r[name])
                if not np.isnan(v):
                    w.add_scalar(f"episode/{name}", v, ep)
            w.add_scalar("episode/success_rate_100", float(np.mean(self.recent[r["seed"]])), ep)
            for name in WEIGHT_COLUMNS:
                if name in r:
                    w.add_scalar(f"preference/{name}", float(r[name]), ep)

    def write_pareto(self, rows: list[dict]) -> None:
        for r in rows:
            w = self.writers.get(r["seed"])
            if w is not None:
                for name in PARETO_COLUMNS[3:]:
                    w.add_scalar(f"pareto/{name}", float(r[name]), r["episode"])

    def close(self) -> None:
        for w in self.writers.values():
            w.flush()
            w.close()


def train(cfg: RunConfig, run_dir: str | Path, *, resume: bool = False, force: bool = False,
          progress: bool = True) -> Path:
    """Train ``cfg`` into ``run_dir`` (see the module docstring). Returns ``run_dir``."""
    run_dir = Path(run_dir)
    prepare_dir(run_dir, cfg, resume=resume, force=force)
    trainer = Trainer.build(cfg)
    ckpt_dir = run_dir / "checkpoints"
    csv_path = run_dir / "episodes.csv"
    pareto_path = run_dir / "pareto.csv"
    columns = csv_columns(cfg)
    pareto_every = cfg.train.pareto_every

    record = ckpt.latest(ckpt_dir) if resume else None
    if record is not None:
        carries, record = ckpt.load(ckpt_dir, trainer.template())
        carries = jax.device_put(carries)
        done, wall_before = int(record["episodes"]), float(record.get("wall_seconds", 0.0))
        _truncate_csv(csv_path, done)
        _truncate_csv(pareto_path, done)
        for stale in stale_temporaries(ckpt_dir):  # left by a write that was killed
            stale.unlink()
    else:
        carries = trainer.init(trainer.seeds())
        done, wall_before = 0, 0.0
        ckpt_dir.mkdir(exist_ok=True)
        for stale in ckpt_dir.glob("*"):
            stale.unlink()
        with open(csv_path, "w", newline="") as f:
            csv.writer(f, lineterminator="\n").writerow(columns)
        pareto_path.unlink(missing_ok=True)
        if pareto_every:
            with open(pareto_path, "w", newline="") as f:
                csv.writer(f, lineterminator="\n").writerow(PARETO_COLUMNS)
    _write_config(run_dir, cfg)  # only now: a resume that fails to load changes nothing
    if done >= cfg.episodes:
        return run_dir

    bar = _Progress(cfg, done, progress)
    tb = _TensorBoard(run_dir, cfg, done)
    t_start = time.perf_counter()
    steps_at_start = int(np.sum(np.asarray(carries.run.total_steps)))
    every = cfg.train.checkpoint_every
    try:
        while done < cfg.episodes:
            target = min(cfg.episodes, (done // every + 1) * every)
            if pareto_every:  # segments also end where a Pareto evaluation is due
                target = min(target, (done // pareto_every + 1) * pareto_every)
            rows = []
            while True:
                t0 = time.perf_counter()
                carries, records = trainer.chunk(carries, jnp.int32(target))
                records = jax.tree.map(np.asarray, records)
                t1 = time.perf_counter()
                rows += _rows(cfg, records, wall_before + t0 - t_start, t1 - t0)
                reached = int(np.min(np.asarray(carries.run.episodes)))
                # Environment steps per second since this process began (all seeds together).
                rate = (int(np.sum(np.asarray(carries.run.total_steps))) - steps_at_start) / max(t1 - t_start, 1e-9)
                bar.update(min(reached, target), [], rate)
                if reached >= target:
                    break
            rows.sort(key=lambda r: (r["episode"], r["seed"]))
            _append_rows(csv_path, columns, rows)
            tb.write(rows)
            bar.update(target, rows, rate)
            done = target
            host = jax.tree.map(np.asarray, carries)
            if pareto_every and done % pareto_every == 0:
                pareto_rows = training_front(trainer, host, done)
                _append_rows(pareto_path, PARETO_COLUMNS, pareto_rows)
                tb.write_pareto(pareto_rows)
            replay_rows = int(np.max(host.run.replay.size))
            ckpt.save(ckpt_dir, done, host,
                      {"wall_seconds": wall_before + time.perf_counter() - t_start,
                       "total_steps": [int(x) for x in host.run.total_steps]},
                      keep=cfg.train.keep_checkpoints, replay_rows=replay_rows)
    finally:
        bar.close()
        tb.close()
    return run_dir


def _append_rows(path: Path, columns: tuple[str, ...], rows: list[dict]) -> None:
    with open(path, "a", newline="") as f:
        csv.writer(f, lineterminator="\n").writerows([_fmt(c, r[c]) for c in columns] for r in rows)
        f.flush()
        os.fsync(f.fileno())


def training_front(trainer: Trainer, host_carries, episodes: int) -> list[dict]:
    """The Pareto evaluation of every seed's current policy, as ``pareto.csv`` rows: the
    weights grid of ``train.pareto_grid`` partitions, ``train.pareto_episodes`` suite
    episodes per preference (see :mod:`morlnav.evaluate.pareto`)."""
    from morlnav.agents.preferences import weight_grid
    from morlnav.evaluate.pareto import FRONT_METRICS, pareto_summary, run_preferences

    cfg = trainer.cfg
    weights = weight_grid(cfg.train.pareto_grid)
    policy = jax.vmap(trainer.agent.policy_params)(jax.tree.map(jnp.asarray, host_carries.run.agent))
    per_episode = run_preferences(trainer.params, trainer.agent.greedy, policy, weights, cfg.train.pareto_episodes)
    summary = pareto_summary(per_episode, weights)
    prefs = summary["preferences"]  # the same episodes per preference: their mean is the mean over all
    rows = []
    for i, seed in enumerate(cfg.seeds):
        rows.append({
            "seed": seed, "episode": episodes, "total_steps": int(host_carries.run.total_steps[i]),
            **{m: summary["front"]["per_seed"][m][i] for m in FRONT_METRICS},
            **{m: float(np.mean([p["per_seed"][m][i] for p in prefs]))
               for m in ("success_rate", "collision_rate", "timeout_rate")},
        })
    return rows


def _rows(cfg: RunConfig, records: dict[str, np.ndarray], wall_at_start: float, chunk_wall: float) -> list[dict]:
    """The completed episodes of one chunk as dicts (one per valid (seed, step))."""
    valid = records["valid"]
    n_steps = valid.shape[1]
    rows = []
    for s_i, t_i in zip(*np.nonzero(valid), strict=True):
        row = {name: records[name][s_i, t_i] for name in loop.RECORD_FIELDS}
        row["seed"] = cfg.seeds[s_i]
        row["outcome"] = int(row["outcome"])
        row["episode"] = int(row["episode"])
        row["wall_seconds"] = wall_at_start + chunk_wall * (t_i + 1) / n_steps
        weights = row.pop("weights")
        if is_multi_objective(cfg.algo):  # a scalar learner's record holds NaN there
            row.update(zip(WEIGHT_COLUMNS, weights, strict=True))
        rows.append(row)
    return rows


def load_policy(run_dir: str | Path):
    """The trained greedy policy of a run: ``(cfg, agent, policy_params)``, the parameters
    with a leading seed axis (one per trained seed), from the newest checkpoint;
    ``cfg.episodes`` is the checkpoint's episode count."""
    run_dir = Path(run_dir)
    cfg = read_config(run_dir)
    trainer = Trainer.build(cfg)
    carries, record = ckpt.load(run_dir / "checkpoints", trainer.template())
    cfg = dataclasses.replace(cfg, episodes=int(record["episodes"]))  # what the policy has trained
    return cfg, trainer.agent, jax.vmap(trainer.agent.policy_params)(carries.run.agent)
