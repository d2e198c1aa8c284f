"""An experiment's directory::

    DIR/experiment.yaml    the resolved grid (every cell's config), written before any cell starts
    DIR/CELL/              one run directory per cell (morlnav.runs), with progress.json
    DIR/logs/CELL.log      what each attempt at the cell printed (errors, tracebacks)
    DIR/jax-cache/         XLA's compiled programs, shared by the local workers

Running a grid into a DIR that holds another (a different ``experiment.yaml``) is refused
unless ``force``; then the new grid is recorded, and each cell whose config changed is
retrained from scratch while cells whose config is the same keep their runs (one whose
``episodes`` grew resumes).
"""

from __future__ import annotations

from pathlib import Path

import yaml

from morlnav.experiment.spec import Experiment, experiment_from_dict
from morlnav.files import write_text
from morlnav.runs.config import ConfigError, config_diff
from morlnav.settings import read_yaml_mapping

EXPERIMENT = "experiment.yaml"
LOGS = "logs"


def read_experiment(out: str | Path) -> Experiment:
    """The experiment recorded in ``out`` (a :class:`ConfigError` saying what is expected if none)."""
    out = Path(out)
    path = out / EXPERIMENT
    if not path.is_file():
        raise ConfigError(f"{out} holds no experiment (no {EXPERIMENT}); expected the --out folder of "
                          "'morlnav experiment SPEC --out DIR'")
    return experiment_from_dict(read_yaml_mapping(path, "an experiment record"), str(path))


def grid_difference(old: Experiment, new: Experiment) -> list[str]:
    """What differs between two grids (empty when they are the same)."""
    before, after = {c.name: c for c in old.cells}, {c.name: c for c in new.cells}
    out = [f"cell {n} removed" for n in before if n not in after]
    out += [f"cell {n} added" for n in after if n not in before]
    for name in before.keys() & after.keys():
        a, b = before[name].config.to_dict(), after[name].config.to_dict()
        out += [f"{name}: {d}" for d in config_diff(a, b)]
    return out


def check_directory(out: Path, experiment: Experiment, force: bool) -> bool:
    """Refuse a DIR that is a file or holds another grid (unless ``force``). Returns whether
    a changed grid is replacing the recorded one."""
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} is a file, not a folder")
    if not (out / EXPERIMENT).is_file():
        if out.is_dir() and any(out.iterdir()):
            stray = sorted(p.name for p in out.iterdir())[:5]
            if not force:
                raise ConfigError(f"--out {out} holds files but no {EXPERIMENT} ({', '.join(stray)}); choose a new "
                                  "or empty folder, or give --force to use it")
        return False
    diff = grid_difference(read_experiment(out), experiment)
    if diff and not force:
        shown = "; ".join(diff[:4]) + (f"; and {len(diff) - 4} more" if len(diff) > 4 else "")
        raise ConfigError(f"{out / EXPERIMENT} records another grid ({shown}); run the same spec again to resume it, "
                          "or give --force to run this one there (cells whose config changed start over)")
    return bool(diff)


def write_experiment(out: Path, experiment: Experiment) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    (out / LOGS).mkdir(exist_ok=True)
    text = ("# The resolved grid of this experiment (written by morlnav experiment; read by morlnav report)\n"
            + yaml.safe_dump(experiment.to_dict(), sort_keys=False))
    return write_text(out / EXPERIMENT, text)
