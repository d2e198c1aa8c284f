"""Experiments: grids of training runs, one command, resumable, on a local pool or Ray.

- :mod:`.spec`: a grid from a shipped name (``paper``, ``paper-reference``, ``paper-morl``)
  or a YAML file, every cell's config built and checked;
- :mod:`.directory`: ``DIR/experiment.yaml`` (the resolved grid), a run directory per cell;
- :mod:`.cells`: training one cell (new, resumed or replaced) and its ``progress.json``;
- :mod:`.backends`: the local process pool and the Ray backend, retries;
- :mod:`.progress`: the live table;
- :mod:`.runner`: :func:`run_experiment`.
"""

from morlnav.experiment.backends import CellResult, LocalBackend, RayBackend
from morlnav.experiment.directory import EXPERIMENT, read_experiment
from morlnav.experiment.runner import GridFailed, run_experiment
from morlnav.experiment.spec import Cell, Experiment, load_spec, parse_spec, shipped_specs

__all__ = ["EXPERIMENT", "Cell", "CellResult", "Experiment", "GridFailed", "LocalBackend", "RayBackend",
           "load_spec", "parse_spec", "read_experiment", "run_experiment", "shipped_specs"]
