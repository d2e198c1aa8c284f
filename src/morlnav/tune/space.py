"""A search space: the settings a study varies and their ranges, as YAML.

One mapping per algorithm (shipped ones in ``morlnav/tune/spaces/ALGO.yaml``, or a user's
file): each key a setting as ``--set`` names it (``section.key``), each value one of::

    agent.lr: {low: 1.0e-4, high: 3.0e-3, log: true}   # a float (log-uniform with log: true)
    agent.policy_delay: {low: 1, high: 4}              # an integer (both ends integers)
    agent.noise_sigma: {low: 0.1, high: 0.4, step: 0.05}
    agent.hidden: {choices: [[128, 128], [256, 256]]}  # one of these values

:func:`load_space` checks every entry before a study starts: an unknown setting, an empty
range (``low >= high``), no choices, or an end or choice the setting does not accept is a
:class:`~morlnav.settings.ConfigError` of one line naming the entry and the file.
"""

from __future__ import annotations

import dataclasses
import json
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from morlnav.runs.config import ConfigError, build_config
from morlnav.settings import read_yaml_mapping

RANGE_KEYS = ("low", "high", "log", "step")


@dataclasses.dataclass(frozen=True)
class Dimension:
    """One setting of a search space: a range (``low``..``high``) or ``choices``."""

    key: str  # section.key
    low: float | int | None = None
    high: float | int | None = None
    log: bool = False
    step: float | int | None = None
    choices: tuple | None = None

    @property
    def integer(self) -> bool:
        return self.choices is None and all(isinstance(v, int) for v in (self.low, self.high, self.step or 1))

    def to_dict(self) -> dict[str, Any]:
        if self.choices is not None:
            return {"choices": [list(c) if isinstance(c, tuple) else c for c in self.choices]}
        d = {"low": self.low, "high": self.high}
        if self.log:
            d["log"] = True
        if self.step is not None:
            d["step"] = self.step
        return d

    def suggest(self, trial) -> Any:
        """The value an Optuna trial draws for this setting. Choices that are not scalars (a
        network's sizes) are drawn by their JSON text, which Optuna can store."""
        if self.choices is not None:
            labels = [choice_label(c) for c in self.choices]
            return self.choices[labels.index(trial.suggest_categorical(self.key, labels))]
        if self.integer:
            return trial.suggest_int(self.key, self.low, self.high, step=self.step or 1, log=self.log)
        return trial.suggest_float(self.key, float(self.low), float(self.high), step=self.step, log=self.log)

    def value_of(self, stored) -> Any:
        """The setting's value from what Optuna stored for it (a choice by its label)."""
        if self.choices is not None:
            return self.choices[[choice_label(c) for c in self.choices].index(stored)]
        return stored


def choice_label(choice) -> Any:
    return choice if isinstance(choice, (bool, int, float, str)) else json.dumps(list(choice))


def _tupled(value):
    return tuple(value) if isinstance(value, list) else value


def _number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _dimension(algo: str, key: str, spec: Any, label: str) -> Dimension:
    where = f"{label}: {key}"
    if not isinstance(spec, dict):
        raise ConfigError(f"{where} must be {{low, high[, log, step]}} or {{choices: [...]}}; got {spec!r}")
    if "choices" in spec:
        extra = sorted(set(spec) - {"choices"})
        if extra:
            raise ConfigError(f"{where} has choices and {', '.join(extra)}: give either choices or low/high")
        choices = spec["choices"]
        if not isinstance(choices, list) or not choices:
            raise ConfigError(f"{where} has no choices (an empty list): give at least one value")
        dim = Dimension(key, choices=tuple(_tupled(c) for c in choices))
        if len(set(map(choice_label, dim.choices))) != len(dim.choices):
            raise ConfigError(f"{where} lists a choice twice ({choices!r})")
        candidates = list(dim.choices)
    else:
        unknown = sorted(set(spec) - set(RANGE_KEYS))
        if unknown:
            raise ConfigError(f"{where} has unknown field(s) {', '.join(unknown)}; valid: choices, "
                              f"{', '.join(RANGE_KEYS)}")
        if "low" not in spec or "high" not in spec:
            raise ConfigError(f"{where} needs low and high (or choices)")
        low, high, log, step = spec["low"], spec["high"], spec.get("log", False), spec.get("step")
        if not (_number(low) and _number(high)):
            raise ConfigError(f"{where}: low and high must be numbers; got {low!r}, {high!r}")
        if not low < high:
            raise ConfigError(f"{where} has an empty range (low {low} >= high {high})")
        if not isinstance(log, bool):
            raise ConfigError(f"{where}: log must be true or false; got {log!r}")
        if step is not None and (not _number(step) or step <= 0):
            raise ConfigError(f"{where}: step must be a number > 0; got {step!r}")
        if log and (low <= 0 or step is not None):
            raise ConfigError(f"{where}: a log range needs low > 0 and no step")
        dim = Dimension(key, low=low, high=high, log=log, step=step)
        candidates = [low, high]
    for value in candidates:  # every end and choice must be a value the setting takes
        try:
            build_config(algo, settings={key: value})
        except ConfigError as exc:
            text = str(exc)
            if text.startswith(("unknown setting", f"{key!r} is not a setting")):
                raise ConfigError(f"{label}: {text}") from None
            raise ConfigError(f"{where}: {value!r} is not a value it takes ({text})") from None
    return dim


def parse_space(algo: str, data: dict, label: str) -> tuple[Dimension, ...]:
    """The dimensions of a search-space mapping (``label`` names it in errors)."""
    if not data:
        raise ConfigError(f"{label}: the search space is empty; give at least one setting to vary")
    dims = []
    for key, spec in data.items():
        if not isinstance(key, str) or "." not in key:
            raise ConfigError(f"{label}: {key!r} must name a setting as section.key (e.g. agent.lr)")
        dims.append(_dimension(algo, key, spec, label))
    return tuple(dims)


def shipped_space_path(algo: str):
    return resources.files("morlnav") / "tune" / "spaces" / f"{algo}.yaml"


def load_space(algo: str, path: str | Path | None = None) -> tuple[Dimension, ...]:
    """The search space of ``algo``: the file ``path``, or the one morlnav ships for it."""
    if path is None:
        shipped = shipped_space_path(algo)
        if not shipped.is_file():
            raise ConfigError(f"morlnav ships no search space for {algo}; give one with --space FILE.yaml")
        return parse_space(algo, yaml.safe_load(shipped.read_text()) or {}, f"the {algo} search space (shipped)")
    path = Path(path).expanduser()
    if not path.is_file():
        raise ConfigError(f"--space {path}: no such file")
    return parse_space(algo, read_yaml_mapping(path, "a search space (a mapping of section.key: {low, high} or "
                                                     "{choices})"), str(path))


def space_dict(dims: tuple[Dimension, ...]) -> dict[str, Any]:
    """The space as its YAML mapping (what the study records, to refuse another space later)."""
    return {d.key: d.to_dict() for d in dims}
