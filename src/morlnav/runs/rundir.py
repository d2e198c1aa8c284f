"""A run directory: what it holds, the rules for starting, replacing and resuming a run
there, and the lock that makes one training process its only writer.

    DIR/config.yaml        the resolved config (written once the run can start)
    DIR/episodes.csv       one row per seed and completed episode   (morlnav.runs.logs)
    DIR/pareto.csv         multi-objective runs with train.pareto_every
    DIR/machines.csv       the machine of each training process               (morlnav.runs.machine)
    DIR/checkpoints/       ckpt-EEEEEEEE.npz and latest.json        (morlnav.runs.checkpoint)
    DIR/policies/          policy-EEEEEEEE.npz beside each checkpoint (morlnav.runs.policy)
    DIR/tb/                TensorBoard events, one folder per seed
    DIR/eval.json          ``morlnav eval``'s and the report's evaluation (a cache)
    DIR/pareto/            ``morlnav pareto``'s report, where no other --out is given
    DIR/.lock              while a process trains into DIR (its holder inside)

:func:`plan_run` checks a request against the directory without writing anything, so that
a request that cannot go ahead changes nothing (a failed ``--force`` leaves the old run as
it was); :class:`RunLock` is held while the plan is carried out.
"""

from __future__ import annotations

import dataclasses
import datetime
import os
import shutil
import socket
import sys
from pathlib import Path
from typing import Any

import filelock
import yaml

from morlnav.files import atomic_write
from morlnav.runs import checkpoint as ckpt
from morlnav.runs import logs
from morlnav.runs.config import ConfigError, RunConfig, config_diff, config_from_dict
from morlnav.settings import read_yaml_mapping

CONFIG = "config.yaml"
EPISODES = "episodes.csv"
PARETO = "pareto.csv"
MACHINES = "machines.csv"
CHECKPOINTS = "checkpoints"
POLICIES = "policies"
TENSORBOARD = "tb"
EVALUATION = "eval.json"
PARETO_REPORT = "pareto"
# The experiment report's caches beside eval.json: a multi-objective cell's named preferences
# and front, and any cell's suite in MuJoCo.
PREFERENCE_EVALUATION = "eval_preferences.json"
FRONT = "front.json"
TRANSFER = "transfer.json"
LOCK = ".lock"
# What evaluating a run writes into it: no run files by themselves (--force still clears them).
EVALUATION_FILES = (EVALUATION, PARETO_REPORT, PREFERENCE_EVALUATION, FRONT, TRANSFER)
RUN_FILES = (CONFIG, EPISODES, PARETO, MACHINES, CHECKPOINTS, POLICIES, TENSORBOARD, *EVALUATION_FILES)


class RunLockedError(ConfigError):
    """Another process is training into the run directory."""


def read_config(run_dir: str | Path) -> RunConfig:
    """The config of the run in ``run_dir`` (:class:`ConfigError` naming the file if there is
    none or it is not a run config)."""
    run_dir = Path(run_dir)
    path = run_dir / CONFIG
    if not path.is_file():
        raise ConfigError(f"{run_dir} is not a training run (no {CONFIG})")
    return config_from_dict(read_yaml_mapping(path, "a morlnav run config"), where=str(path))


def write_config(run_dir: Path, cfg: RunConfig) -> None:
    text = yaml.safe_dump(cfg.to_dict(), sort_keys=False)
    atomic_write(Path(run_dir) / CONFIG, lambda f: f.write(text.encode()), durable=True)


# ----------------------------------------------------------------------------- the lock


def _holder() -> str:
    started = datetime.datetime.now().astimezone().isoformat(timespec="seconds")
    command = " ".join(sys.argv[:4])[:200]
    return f"pid {os.getpid()} on {socket.gethostname()} since {started} ({command})"


class RunLock:
    """The run directory's write lock (``DIR/.lock``, an OS file lock through ``filelock``),
    held for the life of a training process; the holder writes who it is into the lock
    file, so that a second process refuses naming it. The lock goes with the process
    (even on SIGKILL, which leaves the file for the next holder to take over); the file is
    removed on release."""

    def __init__(self, run_dir: str | Path):
        self.run_dir = Path(run_dir)
        self.path = self.run_dir / LOCK
        self._lock = filelock.FileLock(str(self.path), timeout=0, on_acquired=self._write_holder)

    @staticmethod
    def _write_holder(fd: int) -> None:
        os.ftruncate(fd, 0)
        os.pwrite(fd, (_holder() + "\n").encode(), 0)

    def holder(self) -> str:
        try:
            return self.path.read_text().strip() or "another process"
        except OSError:
            return "another process"

    def __enter__(self) -> RunLock:
        self.run_dir.mkdir(parents=True, exist_ok=True)
        try:
            self._lock.acquire()
        except filelock.Timeout:
            raise RunLockedError(f"{self.run_dir} is in use by another training process ({self.holder()}); "
                                 "wait for it to finish or stop it") from None
        return self

    def __exit__(self, *exc) -> None:
        # Removed while still held (filelock's acquire retries on a file unlinked under it), so
        # that a finished run leaves no lock file behind.
        self.path.unlink(missing_ok=True)
        self._lock.release()


# ----------------------------------------------------------------------------- the plan


@dataclasses.dataclass
class Plan:
    """What :func:`plan_run` found: start a ``"new"`` run, ``"replace"`` the one there, or
    ``"resume"`` from ``record``'s checkpoint (``None``: from the start) with ``done``
    episodes complete; ``notes`` are what the user should be told (recoveries)."""

    run_dir: Path
    cfg: RunConfig
    mode: str
    record: dict[str, Any] | None = None
    done: int = 0
    notes: list[str] = dataclasses.field(default_factory=list)


def check_writable(run_dir: Path) -> None:
    """Refuse an output directory that is a file or cannot be written."""
    if run_dir.exists() and not run_dir.is_dir():
        raise ConfigError(f"{run_dir} is a file, not a run directory; choose another --out")
    probe = run_dir
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise ConfigError(f"cannot create {run_dir}: {probe} is a file")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ConfigError(f"cannot write to {probe} (permission denied); choose another --out")


def _stored_comparable(stored: RunConfig, cfg: RunConfig) -> dict[str, Any]:
    d = stored.comparable()
    if stored.stage_sha256 is None:  # a run made before stage hashes: the world cannot be checked
        d["stage_sha256"] = cfg.stage_sha256
    stage = d["env"]["stage"]
    if stage != cfg.env.stage and Path(stage).is_file() and Path(stage).resolve() == Path(cfg.env.stage):
        d["env"]["stage"] = cfg.env.stage  # a relative path of an earlier run, the same file
    return d


def existing_run_files(run_dir: str | Path) -> list[str]:
    """The names of :data:`RUN_FILES` present in ``run_dir``, in that order."""
    return [name for name in RUN_FILES if (Path(run_dir) / name).exists()]


def plan_run(run_dir: str | Path, cfg: RunConfig, *, resume: bool = False, force: bool = False) -> Plan:
    """Check that ``run_dir`` can take ``cfg`` (see the module docstring); writes nothing.

    - a new directory (or one without run files): a new run; ``resume`` refuses;
    - a run there: refused, unless ``resume`` (the stored config, world included, must equal
      ``cfg`` but for ``episodes``, which may grow) or ``force`` (it is replaced);
    - resuming chooses the checkpoint: the one ``latest.json`` names, or, when that file is
      missing or corrupt, the newest that verifies; and never one newer than the episodes
      ``episodes.csv`` (and ``pareto.csv``) hold whole.
    """
    run_dir = Path(run_dir)
    if resume and force:
        raise ConfigError("--resume and --force exclude each other: resume a run, or replace it")
    check_writable(run_dir)
    has_config = (run_dir / CONFIG).exists()
    if force:
        return Plan(run_dir, cfg, "replace" if existing_run_files(run_dir) else "new")
    if not has_config:
        if resume:
            raise ConfigError(f"{run_dir} has no config.yaml to resume (no run there); start one without --resume")
        found = [n for n in existing_run_files(run_dir) if n not in EVALUATION_FILES]
        if found:
            raise ConfigError(f"{run_dir} holds run files ({', '.join(found)}) but no config.yaml; "
                              "use --force to replace them")
        return Plan(run_dir, cfg, "new")
    stored = read_config(run_dir)
    diff = config_diff(_stored_comparable(stored, cfg), cfg.comparable())
    if not resume:
        what = f"a different config ({'; '.join(diff)})" if diff else "a run"
        raise ConfigError(f"{run_dir} already holds {what}; use --resume to continue it or --force to replace it")
    if diff == [f"stage_sha256: {stored.stage_sha256!r} vs {cfg.stage_sha256!r}"]:
        raise ConfigError(f"cannot resume {run_dir}: its stage {cfg.env.stage} has changed since the run started "
                          "(the world differs); put the original stage back, or start again with --force")
    if diff:
        raise ConfigError(f"cannot resume {run_dir}: its config differs in {'; '.join(diff)} (the run's values "
                          "first; a preset may have changed since: give them with --set to resume, or use --force "
                          "to start over)")
    plan = Plan(run_dir, cfg, "resume")
    _choose_checkpoint(plan)
    if cfg.episodes < plan.done:
        raise ConfigError(f"{run_dir} has {plan.done} episodes done; --episodes {cfg.episodes} is below that, "
                          f"so nothing was changed (give --episodes {plan.done} or more)")
    return plan


def _choose_checkpoint(plan: Plan) -> None:
    run_dir, cfg = plan.run_dir, plan.cfg
    ckpt_dir = run_dir / CHECKPOINTS
    latest_path = ckpt_dir / ckpt.LATEST
    try:
        record = ckpt.latest(ckpt_dir)
        problem = None if record is not None else f"{latest_path} is missing"
    except ckpt.CheckpointError:
        record, problem = None, f"{latest_path} is corrupt"
    if record is None:
        record, bad = ckpt.recover(ckpt_dir)
        if record is not None:
            skipped = f"; {', '.join(bad)} did not verify" if bad else ""
            plan.notes.append(f"{problem}; resuming from {ckpt_dir / record['file']}, the newest checkpoint that "
                              f"verifies{skipped}")
        elif bad:
            raise ckpt.CheckpointError(f"{problem} and no checkpoint in {ckpt_dir} verifies ({', '.join(bad)}); "
                                       "restore them or start again with --force")
        elif problem.endswith("corrupt"):
            raise ckpt.CheckpointError(f"{problem} and {ckpt_dir} has no checkpoint; restore it or start again "
                                       "with --force")
        elif logs.logged_episodes(run_dir / EPISODES, cfg.seeds) > 0:
            raise ckpt.CheckpointError(f"{run_dir} has logged episodes but no checkpoint to resume from "
                                       f"({problem}); start again with --force")
        else:
            plan.notes.append(f"{run_dir} has no checkpoint yet; starting from episode 1")
            return
    plan.record, plan.done = record, int(record["episodes"])
    covered = _logged_whole(run_dir, cfg, plan.done)
    if covered >= plan.done:
        return
    older, _ = ckpt.recover(ckpt_dir, before=covered)
    if older is None:
        raise ckpt.CheckpointError(
            f"{run_dir / EPISODES} holds episodes 1..{covered} only, but the checkpoint is at {plan.done} and no older "
            "checkpoint verifies; restore the logs or start again with --force")
    plan.notes.append(f"{run_dir / EPISODES} holds episodes 1..{covered} only (a line cut short?); resuming from "
                      f"{ckpt_dir / older['file']} instead of episode {plan.done}")
    plan.record, plan.done = older, int(older["episodes"])


def _logged_whole(run_dir: Path, cfg: RunConfig, done: int) -> int:
    """The most episodes whose log rows are all on disk (both logs), up to ``done``."""
    covered = min(done, logs.logged_episodes(run_dir / EPISODES, cfg.seeds))
    every = cfg.train.pareto_every
    if every > 0:
        evaluated = logs.evaluated_episodes(run_dir / PARETO, cfg.seeds, every, covered)
        if evaluated < (covered // every) * every:
            covered = evaluated + every - 1  # a checkpoint before the first missing evaluation
    return covered


def clear_run(run_dir: Path) -> None:
    """Delete the files of the run in ``run_dir`` (``--force``, after every check passed)."""
    for name in RUN_FILES:
        p = run_dir / name
        if p.is_dir():
            shutil.rmtree(p)
        else:
            p.unlink(missing_ok=True)


def run_names(run_dirs) -> dict[str, str]:
    """Each run named by its directory: the folder's name, with as many parent folders as it
    takes to tell the runs apart (``{str(dir): name}``)."""
    paths = [Path(d) for d in run_dirs]
    distinct = len({p.resolve() for p in paths})
    for depth in range(1, 64):
        names = ["/".join(p.resolve().parts[-depth:]) for p in paths]
        if len(set(names)) == distinct:
            break
    return {str(p): n for p, n in zip(paths, names, strict=True)}
