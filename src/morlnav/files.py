"""Writing files so that a reader (or a crash) never sees half of one; the one CSV and JSON
writer of the package, and how its numbers are written (in files and in tables)."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import uuid
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import BinaryIO

import numpy as np


@contextlib.contextmanager
def atomic_path(path: str | Path, *, durable: bool = False) -> Iterator[Path]:
    """Yield a fresh hidden name beside ``path`` to write to; on success it replaces ``path``.

    The temporary name keeps ``path``'s suffix (writers that pick the format by suffix
    work) and is not made by ``mkstemp`` (whose 0600 mode would stick). On any error it is
    removed and ``path`` is untouched. ``durable``: fsync the file and its folder, so that
    the rename survives a power cut (checkpoints, logs).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.parent / f".{path.name}.{uuid.uuid4().hex[:12]}.tmp{path.suffix}"
    try:
        yield tmp
        if durable:
            with open(tmp, "rb") as f:
                os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    if durable:
        fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def atomic_write(path: str | Path, write: Callable[[BinaryIO], object], *, durable: bool = False) -> Path:
    """Call ``write(binary_file)`` under :func:`atomic_path`; return ``path``."""
    with atomic_path(path, durable=durable) as tmp, open(tmp, "wb") as f:
        write(f)
    return Path(path)


def stale_temporaries(folder: str | Path) -> list[Path]:
    """Temporary files that a killed writer left in ``folder``."""
    return sorted(Path(folder).glob(".*.tmp*"))


# ----------------------------------------------------------------------------- CSV and JSON


def csv_cell(value, digits: int | None = None) -> str:
    """One CSV cell: integers as integers, floats exactly (``repr``) or rounded to ``digits``
    decimals, NaN as ``nan``, anything else as ``str``."""
    if isinstance(value, (bool, np.bool_)):
        return str(bool(value))
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        v = float(value)
        if np.isnan(v):
            return "nan"
        return repr(v if digits is None else round(v, digits))
    return str(value)


def csv_text(header: Sequence[str] | None, rows: Iterable[Sequence]) -> str:
    """``header`` (if any) and ``rows`` as CSV text (``\\n`` line ends; cells already strings
    or formatted with :func:`csv_cell`)."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    if header is not None:
        writer.writerow(header)
    writer.writerows([c if isinstance(c, str) else csv_cell(c) for c in row] for row in rows)
    return buf.getvalue()


def write_csv(path: str | Path, header: Sequence[str], rows: Iterable[Sequence], *, durable: bool = False) -> Path:
    """Write a whole CSV file atomically (cells formatted with :func:`csv_cell`)."""
    text = csv_text(header, rows)
    return atomic_write(path, lambda f: f.write(text.encode()), durable=durable)


def append_csv(path: str | Path, rows: Iterable[Sequence[str]]) -> None:
    """Append rows to a CSV file and flush them to disk (a log that must survive a crash)."""
    with open(path, "a", newline="") as f:
        f.write(csv_text(None, rows))
        f.flush()
        os.fsync(f.fileno())


def json_safe(obj):
    """``obj`` with non-finite floats as None and NumPy values as Python ones (strict JSON)."""
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(float(obj)) else None
    return obj


def write_json(data, path: str | Path, *, durable: bool = False) -> Path:
    """Write ``data`` as strict JSON (NaN as null), indented, atomically."""
    text = json.dumps(json_safe(data), indent=2, allow_nan=False)
    return atomic_write(path, lambda f: f.write((text + "\n").encode()), durable=durable)


def write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) atomically."""
    return atomic_write(path, lambda f: f.write(text.encode()))


def format_number(x, digits: int = 3, percent: bool = False) -> str:
    """A number for a table or a report: fixed-point (or percent) with ``digits`` decimals;
    ``"—"`` for an undefined one (None or NaN)."""
    if x is None or (isinstance(x, (float, np.floating)) and np.isnan(x)):
        return "—"
    return format(float(x), f".{digits}%" if percent else f".{digits}f")
