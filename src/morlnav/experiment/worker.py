"""The process that trains one cell for the local backend:
``python -m morlnav.experiment.worker DIR CELL [--replace]``.

Exit codes: 0 the cell is trained; :data:`~morlnav.experiment.cells.EXIT_ERROR` a request that cannot go ahead (the
one ``error:`` line on stderr says why: retrying would not help); :data:`~morlnav.experiment.cells.EXIT_STOPPED`
stopped on request (``DIR/.stop`` exists: the segment in progress is finished and saved
first) or by SIGINT (at once: the last checkpoint holds the run). Anything else (a crash,
a signal) is a failure the runner may retry.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
from pathlib import Path


def _settle() -> None:
    """Pin this process to its CPUs (before XLA sizes its thread pool) and, on Linux, have it
    stopped (SIGINT: its last checkpoint kept) if the runner dies."""
    cpus = os.environ.get("MORLNAV_WORKER_CPUS")  # cells.CPUS_VARIABLE (not imported: JAX is not needed yet)
    if cpus and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {int(c) for c in cpus.split(",")})
    try:
        ctypes.CDLL(None).prctl(1, signal.SIGINT)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def main(argv: list[str] | None = None) -> int:
    _settle()
    args = list(sys.argv[1:] if argv is None else argv)
    replace = "--replace" in args
    args = [a for a in args if a != "--replace"]
    if len(args) != 2:
        print("usage: python -m morlnav.experiment.worker DIR CELL [--replace]", file=sys.stderr)
        return 2
    out, name = Path(args[0]), args[1]

    from morlnav.experiment.cells import EXIT_ERROR, EXIT_STOPPED, Stopped, stop_request, train_cell
    from morlnav.experiment.directory import read_experiment
    from morlnav.runs import CheckpointError, ConfigError

    try:
        cell = read_experiment(out).cell(name)
        train_cell(out / name, cell.config, replace=replace, stop=stop_request(out))
    except Stopped as exc:
        print(f"stopped: {exc}", file=sys.stderr)
        return EXIT_STOPPED
    except KeyboardInterrupt:
        print("stopped: at once (the last checkpoint holds the run)", file=sys.stderr)
        return EXIT_STOPPED
    except (ConfigError, CheckpointError, OSError) as exc:
        print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
        return EXIT_ERROR
    return 0


if __name__ == "__main__":
    sys.exit(main())
