"""Where the cells of a grid train: a local process pool (the default) or a Ray cluster.

Both run :func:`morlnav.experiment.cells.train_cell` for each cell and report each cell's
end as a :class:`CellResult`; both retry a cell whose worker died (killed, out of memory)
up to ``retries`` times, and neither retries a request that cannot go ahead (a config that
differs from the run's, a corrupt checkpoint: the error says why). A stop request (the
file ``DIR/.stop``, made on Ctrl-C) lets every running cell finish and save its segment.

- :class:`LocalBackend`: ``workers`` processes at a time, each ``python -m
  morlnav.experiment.worker`` pinned to its own share of the CPUs with XLA's, OpenMP's and
  BLAS's threads capped to it, so that workers do not oversubscribe the machine; started
  in a session of their own (Ctrl-C reaches the runner, which asks them to stop); they
  share one compilation cache, ``DIR/jax-cache`` (or ``$JAX_COMPILATION_CACHE_DIR``).
- :class:`RayBackend`: one Ray task per cell (``num_cpus``, ``num_gpus``, ``max_retries``)
  on a cluster joined at ``address`` (started with ``ray start --head``) or on a Ray
  started in this process. The experiment's folder must be on a filesystem every node
  sees (the runs and their progress are read from there).
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

from morlnav.experiment.cells import CPUS_VARIABLE, EXIT_ERROR, EXIT_STOPPED, Stopped, stop_request, train_cell
from morlnav.experiment.directory import LOGS
from morlnav.experiment.spec import Cell
from morlnav.runs.config import ConfigError

POLL_SECONDS = 0.5


class CellResult(NamedTuple):
    """How a cell ended: ``status`` done, failed or stopped; ``attempts`` made; why, in one line."""

    name: str
    status: str
    attempts: int
    message: str = ""


class Monitor:
    """What a backend tells while it runs (the runner's progress table implements it)."""

    def event(self, cell: str, what: str) -> None:  # a cell started, was retried, ended
        pass

    def tick(self) -> None:  # called every POLL_SECONDS: redraw from the cells' progress files
        pass


def available_cpus() -> list[int]:
    try:
        return sorted(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return list(range(os.cpu_count() or 1))


# XLA's compiled programs, shared by a grid's local workers: cells of one algorithm compile the
# same programs, and a resumed or retried cell starts in ~20 s instead of ~70 s on 2 cores.
CACHE = "jax-cache"
CACHE_VARIABLE = "JAX_COMPILATION_CACHE_DIR"


def cache_env(out: Path) -> dict[str, str]:
    """The compilation cache the workers of a grid in ``out`` share: ``out/jax-cache``,
    unless the environment names one already."""
    return {CACHE_VARIABLE: os.environ.get(CACHE_VARIABLE) or str((Path(out) / CACHE).resolve())}


def thread_env(threads: int) -> dict[str, str]:
    """Environment variables that cap a worker's compute threads at ``threads``."""
    env = {name: str(threads) for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}
    flags = os.environ.get("XLA_FLAGS", "")
    if threads == 1 and "xla_cpu_multi_thread_eigen" not in flags:
        flags = f"{flags} --xla_cpu_multi_thread_eigen=false".strip()
    env["XLA_FLAGS"] = flags
    return env


def default_workers(n_cells: int) -> int:
    """One worker per CPU, no more than there are cells."""
    return max(1, min(len(available_cpus()), n_cells))


def check_workers(workers: int | None) -> None:
    if workers is not None and workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {workers}")


def _last_error(log: Path) -> str:
    try:
        lines = [ln.strip() for ln in log.read_text(errors="replace").splitlines() if ln.strip()]
    except OSError:
        return ""
    errors = [ln for ln in lines if ln.startswith(("error:", "stopped:"))]
    return (errors or lines or [""])[-1][:300]


def _death(rc: int) -> str:
    if rc < 0:
        try:
            return f"the worker was killed by {signal.Signals(-rc).name}"
        except ValueError:
            return f"the worker was killed by signal {-rc}"
    return f"the worker exited with code {rc}"


@dataclass
class _Job:
    cell: Cell
    attempt: int
    proc: subprocess.Popen
    log: Path


class LocalBackend:
    """A pool of ``workers`` worker processes on this machine."""

    name = "local"

    def __init__(self, workers: int | None = None, pin: bool = True):
        check_workers(workers)
        self.workers = workers
        self.pin = pin

    def session(self):
        return contextlib.nullcontext(self)

    def _cpus(self, workers: int) -> tuple[list[list[int] | None], int]:
        cpus = available_cpus()
        threads = max(1, len(cpus) // workers)
        if not self.pin or workers > len(cpus) or not hasattr(os, "sched_setaffinity"):
            return [None] * workers, threads
        return [cpus[i * threads:(i + 1) * threads] for i in range(workers)], threads

    def run(self, out: Path, cells: list[Cell], *, retries: int, replace: bool, monitor: Monitor,
            interrupted: Callable[[], int]) -> list[CellResult]:
        workers = self.workers or default_workers(len(cells))
        slots, threads = self._cpus(workers)
        env = {**os.environ, **thread_env(threads), **cache_env(out)}
        queue = deque((c, 1) for c in cells)
        running: dict[int, _Job] = {}
        results: list[CellResult] = []
        signalled = 0
        while running or (queue and not interrupted()):
            stopping = interrupted()
            if stopping > 1 and signalled < stopping:  # Ctrl-C again: every worker stops at once
                for job in running.values():
                    job.proc.send_signal(signal.SIGINT)
                signalled = stopping
            while queue and len(running) < workers and not stopping:
                cell, attempt = queue.popleft()
                slot = min(set(range(workers)) - running.keys())
                running[slot] = _launch(out, cell, attempt, {**env, **_pinned(slots[slot])}, replace)
                monitor.event(cell.name, f"started (attempt {attempt})" if attempt > 1 else "started")
            for slot, job in list(running.items()):
                rc = job.proc.poll()
                if rc is not None:
                    del running[slot]
                    retry = rc not in (0, EXIT_STOPPED, EXIT_ERROR) and job.attempt <= retries and not stopping
                    if retry:
                        queue.appendleft((job.cell, job.attempt + 1))
                        monitor.event(job.cell.name, f"{_death(rc)}; retrying ({job.attempt} of {retries} retries)")
                    else:
                        results.append(_ended(job, rc, stopping, monitor))
            monitor.tick()
            if running or queue:
                time.sleep(POLL_SECONDS)
        for cell, attempt in queue:  # stopped before they started
            results.append(CellResult(cell.name, "stopped", attempt - 1, "not started"))
        return results


def _pinned(cpus: list[int] | None) -> dict[str, str]:
    return {CPUS_VARIABLE: ",".join(map(str, cpus))} if cpus else {}


def _launch(out: Path, cell: Cell, attempt: int, env: dict[str, str], replace: bool) -> _Job:
    """Start a worker process for ``cell``, its output appended to ``DIR/logs/CELL.log``."""
    log = out / LOGS / f"{cell.name}.log"
    log.parent.mkdir(parents=True, exist_ok=True)
    with log.open("a") as fh:
        fh.write(f"--- attempt {attempt} at {time.strftime('%Y-%m-%d %H:%M:%S')}\n")
        fh.flush()
        cmd = [sys.executable, "-m", "morlnav.experiment.worker", str(out), cell.name, *(["--replace"] * replace)]
        # A session of its own: Ctrl-C on the terminal reaches the runner only, which asks the workers to stop.
        proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, env=env, start_new_session=True)
    return _Job(cell, attempt, proc, log)


def _ended(job: _Job, rc: int, stopping: int, monitor: Monitor) -> CellResult:
    """How a worker that will not be retried ended."""
    name = job.cell.name
    if rc == 0:
        status, why = "done", ""
    elif rc == EXIT_STOPPED:
        status, why = "stopped", _last_error(job.log)
    elif rc == EXIT_ERROR:
        status, why = "failed", _last_error(job.log)
    else:
        status = "stopped" if stopping else "failed"
        why = _death(rc) + (f" ({job.attempt} attempts)" if job.attempt > 1 else "")
    monitor.event(name, status if status != "failed" else f"failed: {why}")
    return CellResult(name, status, job.attempt, why)


def check_ray(address: str | None) -> None:
    """Ray installed, and ``address`` (HOST:PORT) answering; a one-line error otherwise,
    within seconds (before anything is written)."""
    try:
        import ray  # noqa: F401
    except ImportError:
        raise ConfigError('--backend ray needs Ray: pip install -e ".[ray]" (or pip install "morlnav[ray]")') from None
    if address is None:
        return
    host, sep, port = address.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise ConfigError(f"--address must be HOST:PORT (the head's 'ray start --head' address); got {address!r}")
    try:
        with socket.create_connection((host, int(port)), timeout=3):
            pass
    except OSError as exc:
        raise ConfigError(f"cannot reach the Ray cluster at {address} ({exc.strerror or exc}); start it with "
                          f"'ray start --head --port {port}' or check --address") from None


def _ray_train(out: str, name: str, replace: bool) -> str:
    """A Ray task: train one cell in the worker's process."""
    from morlnav.experiment.directory import read_experiment

    cell = read_experiment(out).cell(name)
    try:
        train_cell(Path(out) / name, cell.config, replace=replace, stop=stop_request(out))
    except Stopped:
        return "stopped"
    return "done"


class RayBackend:
    """One Ray task per cell, on a cluster (``address``) or a Ray started in this process."""

    name = "ray"

    def __init__(self, address: str | None = None, cpus_per_cell: float = 1.0, gpus_per_cell: float = 0.0,
                 num_cpus: int | None = None):
        check_ray(address)
        if cpus_per_cell <= 0:
            raise ConfigError(f"--cpus-per-cell must be > 0, got {cpus_per_cell}")
        if gpus_per_cell < 0:
            raise ConfigError(f"--gpus-per-cell must be >= 0, got {gpus_per_cell}")
        self.address, self.cpus, self.gpus, self.num_cpus = address, cpus_per_cell, gpus_per_cell, num_cpus

    @contextlib.contextmanager
    def session(self):
        """Connected to the cluster (or a Ray started here) while the grid runs; a one-line
        error if Ray cannot connect, before anything is written."""
        import ray

        started_here = not ray.is_initialized()
        if started_here:
            kwargs = {"address": self.address} if self.address else {"num_cpus": self.num_cpus}
            try:
                ray.init(**kwargs, include_dashboard=False, log_to_driver=False, logging_level="ERROR")
            except ConnectionError as exc:
                raise ConfigError(f"cannot connect to the Ray cluster at {self.address} ({' '.join(str(exc).split())})"
                                  "; a cluster started by 'ray start' uses token authentication: run with "
                                  "RAY_AUTH_MODE=token (the token in ~/.ray/auth_token or RAY_AUTH_TOKEN)") from None
        try:
            yield self
        finally:
            if started_here:
                ray.shutdown()

    def run(self, out: Path, cells: list[Cell], *, retries: int, replace: bool, monitor: Monitor,
            interrupted: Callable[[], int]) -> list[CellResult]:
        import ray

        threads = max(1, int(self.cpus))
        task = ray.remote(_ray_train).options(
            num_cpus=self.cpus, num_gpus=self.gpus, max_retries=retries, retry_exceptions=False,
            runtime_env={"env_vars": {**thread_env(threads), **cache_env(out)}})  # a shared folder, as `out`
        refs = {task.remote(str(out.resolve()), c.name, replace): c for c in cells}
        for c in cells:
            monitor.event(c.name, "submitted")
        results, cancelled = [], False
        while refs:
            if interrupted() > 1 and not cancelled:
                for ref in refs:
                    ray.cancel(ref)
                cancelled = True
            ready, _ = ray.wait(list(refs), num_returns=1, timeout=POLL_SECONDS)
            for ref in ready:
                cell = refs.pop(ref)
                try:
                    status = ray.get(ref)
                    results.append(CellResult(cell.name, status, 1))
                    monitor.event(cell.name, status)
                except (ray.exceptions.TaskCancelledError, ray.exceptions.RayTaskError) as exc:
                    if isinstance(exc, ray.exceptions.TaskCancelledError) or isinstance(
                            getattr(exc, "cause", None), KeyboardInterrupt):
                        results.append(CellResult(cell.name, "stopped", 1, "cancelled"))
                        monitor.event(cell.name, "stopped")
                        continue
                    why = " ".join(str(getattr(exc, "cause", exc) or exc).split())[:300]
                    results.append(CellResult(cell.name, "failed", 1, why))
                    monitor.event(cell.name, f"failed: {why}")
                except ray.exceptions.RayError as exc:  # the worker died more than retries times
                    why = f"the Ray worker died ({type(exc).__name__}) after {retries} retries"
                    results.append(CellResult(cell.name, "failed", retries + 1, why))
                    monitor.event(cell.name, f"failed: {why}")
            monitor.tick()
        return results
