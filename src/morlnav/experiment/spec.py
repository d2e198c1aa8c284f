"""An experiment: a grid of training runs (cells), read from a shipped name or a YAML file.

A spec names ``algorithms``, ``stages`` (shipped names or stage files, relative to the
spec's folder), ``presets``, ``seeds`` and ``episodes``; ``settings`` (``section.key:
value``, as ``--set``) apply to every cell and ``overrides`` to the cells they select::

    name: my-grid
    algorithms: [dqn, td3]
    stages: [A, B]
    presets: [tuned]
    seeds: [0, 1, 2]
    episodes: 4000
    settings: {train.checkpoint_every: 200}
    overrides:
      - algorithm: dqn          # any of algorithm, stage, preset: the cells it selects
        stage: B
        settings: {agent.lr: 0.0001}
        episodes: 3000          # and seeds: replace the grid's for those cells
    exclude:                    # cells left out of the grid (the same selectors)
      - {algorithm: td3, stage: A}

A cell is one (algorithm, stage, preset, settings): one run directory ``DIR/NAME``
(``NAME`` = ``algo_stage_preset``), its seeds trained together as ``morlnav train --seeds``
does. :func:`load_spec` checks the whole spec (every cell's config is built, so an unknown
algorithm, stage, preset or setting is found before anything runs) and raises one
:class:`~morlnav.settings.ConfigError` line naming the field and the file.
"""

from __future__ import annotations

import dataclasses
import itertools
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from morlnav.runs.config import ConfigError, RunConfig, build_config, config_from_dict
from morlnav.settings import read_yaml_mapping
from morlnav.sim.stage import available_stages, stage_label

SPEC_KEYS = ("name", "description", "algorithms", "stages", "presets", "seeds", "episodes", "settings", "overrides",
             "exclude")
REQUIRED_KEYS = ("algorithms", "stages", "seeds", "episodes")
OVERRIDE_SELECTORS = ("algorithm", "stage", "preset")
OVERRIDE_KEYS = (*OVERRIDE_SELECTORS, "settings", "episodes", "seeds")


def shipped_specs() -> list[str]:
    """The names of the experiments that come with morlnav (``paper``, ...)."""
    folder = resources.files("morlnav") / "experiment" / "specs"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml"))


@dataclasses.dataclass(frozen=True)
class Cell:
    """One run of the grid: its directory name under the experiment's and its config."""

    name: str
    config: RunConfig
    settings: dict[str, Any]  # the settings given on top of the preset (grid's, then overrides')

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "algo": self.config.algo, "stage": self.config.env.stage,
                "preset": self.config.preset, "episodes": self.config.episodes, "seeds": list(self.config.seeds),
                "settings": dict(self.settings), "config": self.config.to_dict()}


@dataclasses.dataclass(frozen=True)
class Experiment:
    """A resolved grid: every cell's config built and checked."""

    name: str
    description: str
    source: str  # the shipped name or the spec file's absolute path
    cells: tuple[Cell, ...]

    def to_dict(self) -> dict[str, Any]:
        return {"experiment": self.name, "description": self.description, "spec": self.source,
                "cells": [c.to_dict() for c in self.cells]}

    def cell(self, name: str) -> Cell:
        for c in self.cells:
            if c.name == name:
                return c
        names = ", ".join(c.name for c in self.cells)
        raise ConfigError(f"experiment {self.name} has no cell {name!r}; cells: {names}")


def _names(value, field: str, label: str) -> list[str]:
    items = [value] if isinstance(value, str) else value
    if not isinstance(items, list) or not items or not all(isinstance(v, str) and v.strip() for v in items):
        raise ConfigError(f"{label}: {field} must be a name or a non-empty list of names; got {value!r}")
    if len(set(items)) != len(items):
        raise ConfigError(f"{label}: {field} lists a name twice ({value!r})")
    return [v.strip() for v in items]


def _seeds(value, field: str, label: str) -> list[int]:
    items = [value] if isinstance(value, int) and not isinstance(value, bool) else value
    if (not isinstance(items, list) or not items
            or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in items)
            or len(set(items)) != len(items)):
        raise ConfigError(f"{label}: {field} must be a list of distinct non-negative integers; got {value!r}")
    return items


def _episodes(value, field: str, label: str) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or value < 1:
        raise ConfigError(f"{label}: {field} must be a positive integer; got {value!r}")
    return value


def _settings(value, field: str, label: str) -> dict[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, dict) or not all(isinstance(k, str) for k in value):
        raise ConfigError(f"{label}: {field} must be a mapping of section.key: value (e.g. agent.lr: 0.001); "
                          f"got {value!r}")
    return dict(value)


def _stage(stage: str, folder: Path | None) -> str:
    """A shipped name as it is; a file relative to the spec's folder (absolute once built)."""
    if stage in available_stages() or folder is None or Path(stage).is_absolute():
        return stage
    return str(folder / stage)


def _cell_name(algo: str, stage: str, preset: str) -> str:
    return f"{algo}_{stage_label(stage)}_{preset}"


def _check_selectors(item: dict, field: str, label: str, grid: dict[str, list[str]]) -> None:
    """Refuse an override's or exclusion's selector naming what the grid does not have."""
    for selector, options in (("algorithm", grid["algorithms"]), ("stage", grid["stages"]),
                              ("preset", grid["presets"])):
        if selector in item and item[selector] not in options:
            raise ConfigError(f"{label}: {field}.{selector} {item[selector]!r} is not in the grid's "
                              f"{selector}s ({', '.join(options)})")


def _overrides(value, label: str, grid: dict[str, list[str]]) -> list[dict[str, Any]]:
    if value is None:
        return []
    if not isinstance(value, list):
        raise ConfigError(f"{label}: overrides must be a list of {{algorithm, stage, preset, settings, episodes, "
                          f"seeds}}; got {value!r}")
    out = []
    for i, item in enumerate(value):
        field = f"overrides[{i}]"
        if not isinstance(item, dict):
            raise ConfigError(f"{label}: {field} must be a mapping; got {item!r}")
        unknown = sorted(set(item) - set(OVERRIDE_KEYS))
        if unknown:
            raise ConfigError(f"{label}: {field} has unknown field(s) {', '.join(map(str, unknown))}; valid: "
                              f"{', '.join(OVERRIDE_KEYS)}")
        _check_selectors(item, field, label, grid)
        parsed = {k: item[k] for k in OVERRIDE_SELECTORS if k in item}
        parsed["settings"] = _settings(item.get("settings"), f"{field}.settings", label)
        if "episodes" in item:
            parsed["episodes"] = _episodes(item["episodes"], f"{field}.episodes", label)
        if "seeds" in item:
            parsed["seeds"] = _seeds(item["seeds"], f"{field}.seeds", label)
        out.append(parsed)
    return out


def _exclusions(value, label: str, grid: dict[str, list[str]]) -> list[dict[str, str]]:
    if value is None:
        return []
    if not isinstance(value, list):
        raise ConfigError(f"{label}: exclude must be a list of {{algorithm, stage, preset}}; got {value!r}")
    out = []
    for i, item in enumerate(value):
        field = f"exclude[{i}]"
        if not isinstance(item, dict) or not item:
            raise ConfigError(f"{label}: {field} must be a mapping of algorithm, stage and/or preset; got {item!r}")
        unknown = sorted(set(map(str, item)) - set(OVERRIDE_SELECTORS))
        if unknown:
            raise ConfigError(f"{label}: {field} has unknown field(s) {', '.join(unknown)}; valid: "
                              f"{', '.join(OVERRIDE_SELECTORS)}")
        _check_selectors(item, field, label, grid)
        out.append(dict(item))
    return out


def _selects(override: dict[str, Any], algo: str, stage: str, preset: str) -> bool:
    return all(override.get(k) in (None, v) for k, v in (("algorithm", algo), ("stage", stage), ("preset", preset)))


def parse_spec(data: dict, label: str, *, folder: Path | None = None, source: str | None = None) -> Experiment:
    """The experiment of a spec mapping (``label`` names it in errors; stage files are read
    relative to ``folder``)."""
    unknown = sorted(set(map(str, data)) - set(SPEC_KEYS))
    if unknown:
        raise ConfigError(f"{label}: unknown field(s) {', '.join(unknown)}; valid: {', '.join(SPEC_KEYS)}")
    missing = [k for k in REQUIRED_KEYS if k not in data]
    if missing:
        raise ConfigError(f"{label}: missing field(s) {', '.join(missing)}")
    grid = {"algorithms": _names(data["algorithms"], "algorithms", label),
            "stages": _names(data["stages"], "stages", label),
            "presets": _names(data.get("presets", ["tuned"]), "presets", label)}
    seeds = _seeds(data["seeds"], "seeds", label)
    episodes = _episodes(data["episodes"], "episodes", label)
    common = _settings(data.get("settings"), "settings", label)
    overrides = _overrides(data.get("overrides"), label, grid)
    excluded = _exclusions(data.get("exclude"), label, grid)
    name = data.get("name", Path(label).stem)
    if not isinstance(name, str) or not name.strip():
        raise ConfigError(f"{label}: name must be a non-empty string; got {name!r}")

    cells, used, dropped = [], [False] * len(overrides), [False] * len(excluded)
    for algo, stage, preset in itertools.product(grid["algorithms"], grid["stages"], grid["presets"]):
        hits = [i for i, x in enumerate(excluded) if _selects(x, algo, stage, preset)]
        for i in hits:
            dropped[i] = True
        if hits:
            continue
        settings, cell_seeds, cell_episodes, where = dict(common), seeds, episodes, "settings"
        for i, o in enumerate(overrides):
            if _selects(o, algo, stage, preset):
                used[i] = True
                settings.update(o["settings"])
                cell_seeds, cell_episodes = o.get("seeds", cell_seeds), o.get("episodes", cell_episodes)
                where = f"settings or overrides[{i}].settings" if o["settings"] else where
        try:
            cfg = build_config(algo, _stage(stage, folder), preset=preset, episodes=cell_episodes, seeds=cell_seeds,
                               settings=settings)
        except ConfigError as exc:
            text = str(exc)
            what = next((f for prefix, f in (("unknown algorithm", f"algorithms ({algo})"),
                                             ("unknown stage", f"stages ({stage})"),
                                             ("unknown preset", f"presets ({preset})"),
                                             ("episodes", "episodes"), ("seeds", "seeds")) if text.startswith(prefix)),
                        where)
            raise ConfigError(f"{label}: {what}: {text}") from None
        cells.append(Cell(_cell_name(algo, stage, preset), cfg, settings))
    for i, hit in enumerate(used):
        if not hit:
            raise ConfigError(f"{label}: overrides[{i}] selects no cell of the grid")
    for i, hit in enumerate(dropped):
        if not hit:
            raise ConfigError(f"{label}: exclude[{i}] selects no cell of the grid")
    if not cells:
        raise ConfigError(f"{label}: exclude leaves no cell of the grid")
    names = [c.name for c in cells]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ConfigError(f"{label}: stages: two stages make the same cell name(s) {', '.join(twice)}; rename a "
                          "stage file")
    return Experiment(name.strip(), str(data.get("description", "")), source or label, tuple(cells))


def load_spec(spec: str | Path) -> Experiment:
    """The experiment ``spec`` names: a shipped name (:func:`shipped_specs`) or a YAML file."""
    text = str(spec)
    if text in shipped_specs():
        path = resources.files("morlnav") / "experiment" / "specs" / f"{text}.yaml"
        return parse_spec(yaml.safe_load(path.read_text()), f"{text} (shipped)", source=text)
    path = Path(text).expanduser()
    if not path.is_file():
        raise ConfigError(f"unknown experiment {text!r}: not a shipped one ({', '.join(shipped_specs())}) nor a "
                          "YAML file")
    path = path.resolve()
    data = read_yaml_mapping(path, f"a grid spec (a mapping of {', '.join(SPEC_KEYS)})")
    return parse_spec(data, str(path), folder=path.parent, source=str(path))


def experiment_from_dict(data: dict, label: str) -> Experiment:
    """An experiment as ``experiment.yaml`` records it (the resolved grid)."""
    try:
        cells = tuple(Cell(c["name"], config_from_dict(c["config"], f"{label}, cell {c['name']}"),
                           dict(c.get("settings") or {})) for c in data["cells"])
        return Experiment(str(data["experiment"]), str(data.get("description", "")), str(data["spec"]), cells)
    except (KeyError, TypeError) as exc:
        raise ConfigError(f"{label} is not an experiment record (missing {exc})") from None
