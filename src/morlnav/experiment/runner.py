"""Running a grid: check it, record it, train every cell that is not finished, say how each ended.

The same call again skips the finished cells and resumes the others from their
checkpoints (every episode of every cell ends up in its ``episodes.csv`` exactly once: a
run killed mid-segment resumes from its checkpoint, dropping the rows written after it).
Ctrl-C once: every running cell finishes and saves the segment it is in, no new cell
starts; twice: the workers stop at once, each run keeping what its last checkpoint holds.
Cells start costliest first (:func:`longest_first`); results and reports keep the grid's order.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from pathlib import Path

from rich.console import Console

from morlnav.agents import get_algorithm
from morlnav.experiment.backends import CellResult, LocalBackend, Monitor, RayBackend
from morlnav.experiment.cells import STOP, episodes_done, is_finished
from morlnav.experiment.directory import check_directory, write_experiment
from morlnav.experiment.progress import GridProgress
from morlnav.experiment.spec import Cell, Experiment
from morlnav.runs.config import ConfigError


class GridFailed(ConfigError):
    """Some cells failed (the others finished); the message names them and why."""


class _Interrupts:
    """Counts SIGINTs while the grid runs; the first asks every worker to stop (``DIR/.stop``)."""

    def __init__(self, out: Path, monitor: Monitor):
        self.out, self.monitor, self.count = out, monitor, 0

    def __call__(self) -> int:
        """How hard the grid is asked to stop: the SIGINTs, and a stop file made from outside
        (another shell, a scheduler) counts as the first, so that no queued cell starts."""
        return max(self.count, int((self.out / STOP).exists()))

    def handle(self, signum, frame) -> None:
        self.count += 1
        if self.count == 1:
            (self.out / STOP).touch()
            self.monitor.event("experiment", "stopping: each running cell finishes and saves its segment "
                                             "(Ctrl-C again to stop now)")
        else:
            self.monitor.event("experiment", "stopping now: each cell keeps its last checkpoint")

    @contextlib.contextmanager
    def installed(self):
        if threading.current_thread() is not threading.main_thread():
            yield
            return
        old = signal.signal(signal.SIGINT, self.handle)
        try:
            yield
        finally:
            signal.signal(signal.SIGINT, old)


def remaining_work(out: Path, cell: Cell) -> float:
    """The cell's training still to do, in DQN seed-episodes: its seeds x the episodes its newest
    checkpoint has not reached x its algorithm's ``relative_cost``. An estimate: only the order
    cells start in depends on it."""
    left = max(0, cell.config.episodes - episodes_done(out / cell.name))
    return len(cell.config.seeds) * left * get_algorithm(cell.config.algo).relative_cost


def longest_first(out: Path, cells: list[Cell]) -> list[Cell]:
    """``cells`` with the most remaining work first, ties in the grid's order: on a pool of
    workers the costliest cell, started last, would alone set the grid's wall-clock (the
    longest-processing-time-first rule of scheduling)."""
    return sorted(cells, key=lambda c: remaining_work(out, c), reverse=True)  # stable: ties keep their order


def run_experiment(experiment: Experiment, out: str | Path, *, backend: LocalBackend | RayBackend | None = None,
                   retries: int = 2, force: bool = False, console: Console | None = None,
                   live: bool | None = None) -> list[CellResult]:
    """Train every unfinished cell of ``experiment`` into ``out`` (see the module docstring).

    Returns one :class:`CellResult` per cell (``done`` for a cell finished earlier, with 0
    attempts); raises :class:`GridFailed` after the others finished if a cell failed.
    """
    out = Path(out)
    if retries < 0:
        raise ConfigError(f"--retries must be >= 0, got {retries}")
    backend = backend or LocalBackend()
    replace = check_directory(out, experiment, force) or force
    console = console or Console()
    with backend.session():  # Ray connects here: a cluster that refuses leaves nothing written
        write_experiment(out, experiment)
        (out / STOP).unlink(missing_ok=True)
        todo = longest_first(out, [c for c in experiment.cells if not is_finished(out / c.name, c.config)])
        finished = [CellResult(c.name, "done", 0, "finished earlier") for c in experiment.cells if c not in todo]
        with GridProgress(out, list(experiment.cells), console, live) as monitor:
            for r in finished:
                monitor.skipped(r.name)
            interrupts = _Interrupts(out, monitor)
            with interrupts.installed():
                results = backend.run(out, todo, retries=retries, replace=replace, monitor=monitor,
                                      interrupted=interrupts) if todo else []
        (out / STOP).unlink(missing_ok=True)
    order = {c.name: i for i, c in enumerate(experiment.cells)}
    results = sorted(finished + results, key=lambda r: order[r.name])
    failed = [r for r in results if r.status == "failed"]
    if failed:
        raise GridFailed(f"{len(failed)} of {len(results)} cells failed: "
                         + "; ".join(f"{r.name} ({r.message})" for r in failed)
                         + f"; the others are kept; see {out / 'logs'}, then run the same command again")
    if interrupts.count:
        raise KeyboardInterrupt
    return results
