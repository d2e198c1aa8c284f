"""Training one cell of an experiment, and what the runner reads of a cell while it trains.

:func:`train_cell` is what a worker runs, whatever the backend: the cell's run directory is
started, resumed from its checkpoint, or (``replace``, when the grid was changed with
``--force``) replaced. After every segment it writes ``progress.json`` in the run
directory (episodes done, success over the last 100, steps/s), which the runner polls to
draw its table. A stop request (:class:`StopRequest`, e.g. set by Ctrl-C) ends training
after the segment in progress: its episodes, checkpoint and policy are written first.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections import deque
from pathlib import Path

import numpy as np

from morlnav.evaluate import training_front
from morlnav.files import write_json
from morlnav.runs import checkpoint as ckpt
from morlnav.runs import rundir
from morlnav.runs.config import ConfigError, RunConfig, config_diff
from morlnav.sim.outcomes import SUCCESS
from morlnav.train import runner

PROGRESS = "progress.json"
EXIT_ERROR = 2  # a worker's exit code: a request that cannot go ahead (not retried)
EXIT_STOPPED = 3  # a worker's exit code: stopped on request
CPUS_VARIABLE = "MORLNAV_WORKER_CPUS"  # the CPUs the runner gives a worker, e.g. "0" or "2,3"


class Stopped(Exception):
    """Training of a cell ended early at a segment's end, on request."""


class StopRequest:
    """Stop at the next segment's end once ``path`` exists (a file, so that it reaches workers
    in other processes and, on a shared filesystem, on other machines)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)

    def __bool__(self) -> bool:
        return self.path.exists()


def _same_config(stored: RunConfig, cfg: RunConfig) -> bool:
    """Two configs of one run (the episode count may differ)."""
    return not config_diff(stored.comparable(), cfg.comparable())


def _mode(run_dir: Path, cfg: RunConfig, replace: bool) -> dict[str, bool]:
    """``train``'s resume / force flags for this cell's directory."""
    if not (run_dir / rundir.CONFIG).is_file():
        # No config.yaml: nothing trained there yet (the config is written before any episode),
        # at most the empty files of a start that was killed; starting over loses nothing.
        return {"resume": False, "force": any((run_dir / n).exists() for n in rundir.RUN_FILES)}
    if replace and not _same_config(rundir.read_config(run_dir), cfg):
        return {"resume": False, "force": True}
    return {"resume": True, "force": False}  # train refuses a run whose config differs, naming the difference


def latest_record(run_dir: Path) -> dict:
    """The record of the cell's newest checkpoint (empty if none, or unreadable)."""
    try:
        return ckpt.latest(run_dir / rundir.CHECKPOINTS) or {}
    except ckpt.CheckpointError:
        return {}


def episodes_done(run_dir: Path) -> int:
    """Episodes every seed of the cell has completed, by its newest checkpoint (0 if none)."""
    return int(latest_record(run_dir).get("episodes", 0))


def steps_done(run_dir: Path) -> int:
    """Environment steps of all the cell's seeds, by its newest checkpoint (0 if none)."""
    return int(sum(latest_record(run_dir).get("total_steps", [])))


def is_finished(run_dir: Path, cfg: RunConfig) -> bool:
    """The cell's run holds all its episodes under this very config."""
    if not (run_dir / rundir.CONFIG).is_file() or episodes_done(run_dir) < cfg.episodes:
        return False
    try:
        return _same_config(rundir.read_config(run_dir), cfg)
    except ConfigError:
        return False


def read_progress(run_dir: Path) -> dict | None:
    """The cell's last ``progress.json`` (None while there is none, or it cannot be read)."""
    try:
        return json.loads((run_dir / PROGRESS).read_text())
    except (OSError, ValueError):
        return None


@dataclasses.dataclass
class _Progress:
    run_dir: Path
    cfg: RunConfig
    stop: StopRequest | None
    started: float = dataclasses.field(default_factory=time.perf_counter)
    steps_at_start: int = 0  # the steps of the checkpoint the run starts from

    def __post_init__(self):
        self.recent = deque(maxlen=100 * len(self.cfg.seeds))

    def __call__(self, snap, rows) -> None:
        self.recent.extend(r["outcome"] == SUCCESS for r in rows)
        steps = int(np.sum(snap.total_steps))
        elapsed = max(time.perf_counter() - self.started, 1e-9)
        write_json({"episodes": snap.episodes, "total": self.cfg.episodes,
                    "success_100": float(np.mean(self.recent)) if self.recent else None,
                    "steps_per_s": (steps - self.steps_at_start) / elapsed, "env_steps": steps,
                    "wall_seconds": rows[-1]["wall_seconds"] if rows else None, "time": time.time()},
                   self.run_dir / PROGRESS)
        if self.stop and snap.episodes < self.cfg.episodes:
            raise Stopped(f"stopped at {snap.episodes} episodes")


def train_cell(run_dir: str | Path, cfg: RunConfig, *, replace: bool = False, stop: StopRequest | None = None) -> Path:
    """Train the cell ``cfg`` into ``run_dir`` (new, resumed or, with ``replace``, replaced when
    its config differs). Raises :class:`Stopped` if ``stop`` was set before the end."""
    run_dir = Path(run_dir)
    if stop:  # asked to stop before this cell began (a queued Ray task, say)
        raise Stopped("stopped before it started")
    front_fn = training_front if cfg.train.pareto_every else None
    mode = _mode(run_dir, cfg, replace)
    progress = _Progress(run_dir, cfg, stop, steps_at_start=steps_done(run_dir) if mode["resume"] else 0)
    return runner.train(cfg, run_dir, progress=False, front_fn=front_fn, progress_fn=progress, **mode)


STOP = ".stop"


def stop_request(out: str | Path) -> StopRequest:
    """The stop request of the experiment in ``out``: the file ``out/.stop``."""
    return StopRequest(Path(out) / STOP)
