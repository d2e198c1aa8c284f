"""Checkpoints: the whole training carry, written atomically, verified when read.

A checkpoint is ``checkpoints/ckpt-EEEEEEEE.npz`` (the carry's leaves, replay buffers only
up to their filled size, and its own record as JSON) plus ``checkpoints/latest.json``
naming the newest with its SHA-256. Each file is written under a temporary name, flushed
to disk and renamed into place, and ``latest.json`` moves only after its checkpoint is
complete, so a crash at any instant leaves the last good checkpoint readable and untouched.

A checkpoint also verifies without ``latest.json``: the zip format checks every array's
CRC-32 as it is read, and the record inside says what it holds (:func:`recover`).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import numpy as np

from morlnav.files import atomic_write

LATEST = "latest.json"
RECORD_KEY = "__record__"  # the checkpoint's record, inside its npz


class CheckpointError(RuntimeError):
    """A checkpoint that cannot be read back; the message names the file."""


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def sha256(path: str | Path) -> str:
    """The SHA-256 of a file, hex."""
    return _sha256(Path(path))


def _leaves_with_paths(tree) -> list[tuple[str, np.ndarray]]:
    flat, _ = jax.tree_util.tree_flatten_with_path(tree)
    return [(jax.tree_util.keystr(p), np.asarray(x)) for p, x in flat]


def checkpoint_name(episodes: int) -> str:
    return f"ckpt-{episodes:08d}.npz"


def save(ckpt_dir: Path, episodes: int, carry, meta: dict[str, Any], keep: int = 2,
         replay_rows: int | None = None) -> Path:
    """Write ``carry`` as the checkpoint after ``episodes`` episodes; keep the newest ``keep``.

    ``replay_rows``: rows of each replay array worth saving (the filled size); the rest is
    zeros and is restored as zeros. ``meta`` goes into the record (and ``latest.json``).
    """
    ckpt_dir.mkdir(parents=True, exist_ok=True)
    arrays = {}
    for i, (name, x) in enumerate(_leaves_with_paths(carry)):
        if replay_rows is not None and ".replay." in name and x.ndim >= 2:
            x = x[:, :replay_rows]  # leading axis: seeds
        arrays[f"leaf{i:04d}"] = x
    path = ckpt_dir / checkpoint_name(episodes)
    inner = {"file": path.name, "episodes": episodes, **meta}
    arrays[RECORD_KEY] = np.array(json.dumps(inner))
    atomic_write(path, lambda f: np.savez(f, **arrays), durable=True)
    record = {"file": path.name, "sha256": _sha256(path), "episodes": episodes, **meta}
    atomic_write(ckpt_dir / LATEST, lambda f: f.write(json.dumps(record, indent=1).encode()), durable=True)
    prune(ckpt_dir, keep, path.name)
    return path


def prune(ckpt_dir: Path, keep: int, newest: str | None = None) -> None:
    """Delete all but the newest ``keep`` checkpoints (never ``newest``)."""
    old = sorted(ckpt_dir.glob("ckpt-*.npz"))
    for stale in old[:-keep] if keep > 0 else []:
        if stale.name != newest:
            stale.unlink(missing_ok=True)


def latest(ckpt_dir: Path) -> dict[str, Any] | None:
    """The record of the newest checkpoint, or None when there is none."""
    path = ckpt_dir / LATEST
    if not path.exists():
        return None
    try:
        record = json.loads(path.read_text())
        record["file"], record["sha256"], record["episodes"]
    except (ValueError, KeyError, TypeError) as exc:
        raise CheckpointError(f"{path} is corrupt ({exc!r}); restore it or start again with --force") from exc
    return record


def episodes_of(path: Path) -> int | None:
    """The episode count in a ``ckpt-E.npz`` / ``policy-E.npz`` file name (None if it has none)."""
    try:
        return int(path.stem.split("-", 1)[1])
    except (IndexError, ValueError):
        return None


def verify(path: Path) -> dict[str, Any]:
    """Read a checkpoint file whole (every array's CRC checked) and return its record
    (for a checkpoint written before records were kept inside: from its name, without
    ``wall_seconds``). :class:`CheckpointError` if it does not verify."""
    try:
        with np.load(path) as data:
            for name in data.files:
                data[name]  # reading an array whole checks its CRC-32
            inner = json.loads(str(data[RECORD_KEY])) if RECORD_KEY in data.files else None
    except Exception as exc:
        raise CheckpointError(f"checkpoint {path} cannot be read ({exc!r})") from exc
    record = inner or {"file": path.name, "episodes": episodes_of(path)}
    if record.get("episodes") is None:
        raise CheckpointError(f"checkpoint {path} does not say how many episodes it holds")
    return {**record, "file": path.name, "sha256": _sha256(path)}


def candidates(ckpt_dir: Path) -> list[Path]:
    """The checkpoint files of ``ckpt_dir``, newest first."""
    return sorted(ckpt_dir.glob("ckpt-*.npz"), reverse=True)


def recover(ckpt_dir: Path, before: int | None = None) -> tuple[dict[str, Any] | None, list[str]]:
    """The record of the newest checkpoint that verifies (and holds at most ``before``
    episodes, if given), and the names of the newer ones that did not verify."""
    bad = []
    for path in candidates(ckpt_dir):
        episodes = episodes_of(path)
        if before is not None and (episodes is None or episodes > before):
            continue
        try:
            return verify(path), bad
        except CheckpointError:
            bad.append(path.name)
    return None, bad


def _with_empty_leaves(raw: list, refs: list) -> list:
    """A checkpoint written before the template gained zero-sized leaves (the world's
    sim-to-real options, off) lacks exactly those: they hold nothing, so insert them."""
    empty = [i for i, ref in enumerate(refs) if 0 in ref.shape]
    if not empty or len(raw) + len(empty) != len(refs):
        return raw
    out, it = [], iter(raw)
    for i, ref in enumerate(refs):
        out.append(np.zeros(ref.shape, ref.dtype) if i in empty else next(it))
    return out


def load(ckpt_dir: Path, template, adapt: Callable | None = None,
         record: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
    """Read a checkpoint (the newest, or the one ``record`` names) into the structure of
    ``template`` (shapes and dtypes checked; replay rows beyond the saved ones are zeros).

    ``adapt(record, leaves) -> leaves`` may convert the leaves of a checkpoint written with
    another layout of the carry first. Returns ``(carry, record)``.
    """
    record = latest(ckpt_dir) if record is None else record
    if record is None:
        raise CheckpointError(f"no checkpoint in {ckpt_dir}")
    path = ckpt_dir / record["file"]
    if not path.exists():
        raise CheckpointError(f"checkpoint {path} named by {ckpt_dir / LATEST} is missing")
    if _sha256(path) != record["sha256"]:
        raise CheckpointError(f"checkpoint {path} is corrupt (its SHA-256 does not match {LATEST}); "
                              "restore it or start again with --force")
    flat, treedef = jax.tree_util.tree_flatten_with_path(template)
    try:
        with np.load(path) as data:
            raw = [data[name] for name in sorted(n for n in data.files if n.startswith("leaf"))]
    except Exception as exc:  # a truncated or foreign file
        raise CheckpointError(f"checkpoint {path} cannot be read ({exc!r})") from exc
    if adapt is not None:
        raw = adapt(record, raw)
    raw = _with_empty_leaves(raw, [ref for _, ref in flat])
    if len(raw) != len(flat):
        raise CheckpointError(f"checkpoint {path} has {len(raw)} arrays, expected {len(flat)} "
                              "(was it written by a different config?)")
    leaves = []
    for x, (p, ref) in zip(raw, flat, strict=True):
        name = jax.tree_util.keystr(p)
        if x.shape != ref.shape:
            if ".replay." in name and x.ndim >= 2 and x.shape[:1] + x.shape[2:] == ref.shape[:1] + ref.shape[2:]:
                full = np.zeros(ref.shape, ref.dtype)
                full[:, : x.shape[1]] = x
                x = full
            else:
                raise CheckpointError(f"checkpoint {path}: {name} has shape {x.shape}, expected "
                                      f"{ref.shape} (was it written by a different config?)")
        if x.dtype != ref.dtype:
            raise CheckpointError(f"checkpoint {path}: {name} has dtype {x.dtype}, expected {ref.dtype}")
        leaves.append(x)
    return jax.tree_util.tree_unflatten(treedef, leaves), record
