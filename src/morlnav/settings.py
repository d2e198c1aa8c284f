"""Typed settings with their bounds: one declaration per setting, one checking loop for all.

A settings class is a frozen dataclass whose fields are made with :func:`setting`; the
field's type annotation says what a value must be (``int``, ``float``, ``bool``, ``str``,
``tuple[int, ...]`` or ``tuple[float, ...]``) and its metadata says which values are
allowed (bounds, choices, a length). :func:`coerce` turns a value read from YAML or
``--set`` into the field's type and :func:`check` checks a whole instance; both raise
:class:`ConfigError` with one line that names the setting (``section.key``).

Every number must be representable where it is used: floats finite and within float32's
range, integers within int32's (``inf``, ``nan``, ``1e400`` and ``2**40`` are refused
wherever a number is set).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import typing
from pathlib import Path
from typing import Any

import yaml

FLOAT32_MAX = 3.4028234663852886e38
INT32_RANGE = (-(2**31), 2**31 - 1)


class ConfigError(ValueError):
    """A bad setting or request; the message names it and says what is allowed."""


def read_yaml_mapping(path: Path, expected: str) -> dict:
    """The mapping in the YAML file ``path``; a :class:`ConfigError` naming the file if it is
    not valid YAML or not a mapping (``expected`` says what it should be, e.g. "a run config")."""
    try:
        data = yaml.safe_load(Path(path).read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path} is not valid YAML ({' '.join(str(exc).split())})") from exc
    if not isinstance(data, dict):
        raise ConfigError(f"{path} is not {expected}")
    return data


def setting(default: Any, *, ge: float | None = None, gt: float | None = None, le: float | None = None,
            choices: tuple | None = None, length: int | None = None, item_gt: float | None = None,
            item_ge: float | None = None, note: str = "") -> Any:
    """A dataclass field with its default and what is allowed.

    ``ge``/``gt``/``le``: bounds of a number; ``choices``: the allowed values;
    ``length``: the exact length of a tuple; ``item_gt``/``item_ge``: a bound on each item
    of a tuple; ``note``: what an odd value means (said in the error), e.g. ``"0: off"``.
    """
    meta = {"ge": ge, "gt": gt, "le": le, "choices": choices, "length": length, "item_gt": item_gt,
            "item_ge": item_ge, "note": note}
    if isinstance(default, (list, tuple)):
        return dataclasses.field(default=tuple(default), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def field_types(cls) -> dict[str, Any]:
    """``{field name: type}`` of a settings dataclass (its annotations resolved)."""
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls)}


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def coerce(key: str, value: Any, kind: Any) -> Any:
    """``value`` as the type ``kind``, or a :class:`ConfigError` naming ``key``."""
    if kind is bool:
        if isinstance(value, bool):
            return value
    elif kind is int:
        if isinstance(value, int) and not isinstance(value, bool):
            if not INT32_RANGE[0] <= value <= INT32_RANGE[1]:
                raise ConfigError(f"{key} must fit in 32 bits (|value| < 2**31); got {value!r}")
            return value
    elif kind is float:
        if isinstance(value, str):  # YAML 1.1 reads 1e-3 (no dot) as a string
            try:
                value = float(value)
            except ValueError:
                pass
        if _is_number(value):
            if not math.isfinite(value) or abs(value) > FLOAT32_MAX:
                raise ConfigError(f"{key} must be a finite number (within float32's range); got {value!r}")
            return float(value)
    elif kind is str:
        if isinstance(value, str):
            return value
    elif typing.get_origin(kind) is tuple:
        item = typing.get_args(kind)[0]
        ok = (lambda v: _is_number(v)) if item is float else (lambda v: isinstance(v, int) and not isinstance(v, bool))
        if isinstance(value, (list, tuple)) and value and all(ok(v) for v in value):
            for i, v in enumerate(value):
                coerce(f"{key}[{i}]", v, item)  # each item in range
            return tuple(item(v) for v in value)
        example = "[1.0, 1.0, 1.0, 1.0]" if item is float else "[256, 256]"
        raise ConfigError(f"{key} must be a list of {item.__name__}s, e.g. {example}; got {value!r}")
    name = getattr(kind, "__name__", str(kind))
    raise ConfigError(f"{key} must be of type {name}; got {value!r}")


def _bound_text(meta) -> str:
    parts = []
    if meta["gt"] is not None:
        parts.append(f"> {meta['gt']}")
    if meta["ge"] is not None:
        parts.append(f">= {meta['ge']}")
    if meta["le"] is not None:
        parts.append(f"<= {meta['le']}")
    return " and ".join(parts)


def check_value(key: str, value: Any, meta) -> None:
    """Check one coerced value against its field metadata."""
    note = f" ({meta['note']})" if meta.get("note") else ""
    if meta.get("choices") is not None and value not in meta["choices"]:
        raise ConfigError(f"{key} must be one of {', '.join(map(str, meta['choices']))}; got {value!r}")
    if isinstance(value, tuple):
        if meta.get("length") is not None and len(value) != meta["length"]:
            raise ConfigError(f"{key} must list {meta['length']} numbers{note}; got {list(value)}")
        if meta.get("item_gt") is not None and not all(v > meta["item_gt"] for v in value):
            raise ConfigError(f"{key} must list numbers > {meta['item_gt']}{note}; got {list(value)}")
        if meta.get("item_ge") is not None and not all(v >= meta["item_ge"] for v in value):
            raise ConfigError(f"{key} must list numbers >= {meta['item_ge']}{note}; got {list(value)}")
        return
    if not _is_number(value):
        return
    lo_ok = (meta.get("gt") is None or value > meta["gt"]) and (meta.get("ge") is None or value >= meta["ge"])
    hi_ok = meta.get("le") is None or value <= meta["le"]
    if not (lo_ok and hi_ok):
        raise ConfigError(f"{key} must be {_bound_text(meta)}{note}; got {value}")


def check(obj, section: str) -> None:
    """Check every field of the settings instance ``obj`` (its type and its bounds)."""
    kinds = field_types(type(obj))
    for f in dataclasses.fields(obj):
        key = f"{section}.{f.name}"
        value = coerce(key, getattr(obj, f.name), kinds[f.name])
        check_value(key, value, f.metadata or {})


def as_dict(obj) -> dict[str, Any]:
    """A settings instance as plain YAML-able values (tuples as lists)."""
    return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(obj).items()}


def nearest(key: str, valid: list[str]) -> str:
    """``"; did you mean 'x'?"`` for the closest of ``valid``, or ``""``."""
    close = difflib.get_close_matches(key, valid, n=1)
    return f"; did you mean {close[0]!r}?" if close else ""
