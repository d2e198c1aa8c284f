"""Writing files so that a reader (or a crash) never sees half of one."""

from __future__ import annotations

import contextlib
import os
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import BinaryIO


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
