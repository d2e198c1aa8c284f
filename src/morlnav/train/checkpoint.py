"""Checkpoints: the whole training carry, written atomically, verified when read.

A checkpoint is ``checkpoints/ckpt-EEEEEEEE.npz`` (the carry's leaves; replay buffers
only up to their filled size) plus ``checkpoints/latest.json`` naming it with its SHA-256.
Each file is written under a temporary name, flushed to disk and renamed into place, and
``latest.json`` moves only after its checkpoint is complete, so a crash at any instant
leaves the last good checkpoint readable and untouched.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import jax
import numpy as np

from morlnav.files import atomic_write

LATEST = "latest.json"


class CheckpointError(RuntimeError):
    """A checkpoint that cannot be read back; the message names the file."""


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _leaves_with_paths(tree) -> list[tuple[str, np.ndarray]]:
    flat, _ = jax.tree_util.tree_flatten_with_path(tree)
    return [(jax.tree_util.keystr(p), np.asarray(x)) for p, x in flat]


def save(ckpt_dir: Path, episodes: int, carry, meta: dict[str, Any], keep: int = 2,
         replay_rows: int | None = None) -> Path:
    """Write ``carry`` as the checkpoint after ``episodes`` episodes; keep the newest ``keep``.

    ``replay_rows``: rows of each replay array worth saving (the filled size); the rest is
    zeros and is restored as zeros.
    """
    ckpt_dir.mkdir(parents=True, exist_ok=True)
    arrays = {}
    for i, (name, x) in enumerate(_leaves_with_paths(carry)):
        if replay_rows is not None and ".replay." in name and x.ndim >= 2:
            x = x[:, :replay_rows]  # leading axis: seeds
        arrays[f"leaf{i:04d}"] = x
    path = ckpt_dir / f"ckpt-{episodes:08d}.npz"
    atomic_write(path, lambda f: np.savez(f, **arrays), durable=True)
    record = {"file": path.name, "sha256": _sha256(path), "episodes": episodes, **meta}
    atomic_write(ckpt_dir / LATEST, lambda f: f.write(json.dumps(record, indent=1).encode()), durable=True)
    old = sorted(ckpt_dir.glob("ckpt-*.npz"))
    for stale in old[:-keep] if keep > 0 else []:
        if stale.name != path.name:
            stale.unlink(missing_ok=True)
    return path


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


def load(ckpt_dir: Path, template) -> tuple[Any, dict[str, Any]]:
    """Read the newest checkpoint into the structure of ``template`` (shapes and dtypes
    checked; replay rows beyond the saved ones are zeros). Returns (carry, record)."""
    record = latest(ckpt_dir)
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
            leaves = []
            for i, (p, ref) in enumerate(flat):
                x = data[f"leaf{i:04d}"]
                name = jax.tree_util.keystr(p)
                if x.shape != ref.shape:
                    if ".replay." in name and x.shape[:1] + x.shape[2:] == ref.shape[:1] + ref.shape[2:]:
                        full = np.zeros(ref.shape, ref.dtype)
                        full[:, : x.shape[1]] = x
                        x = full
                    else:
                        raise CheckpointError(f"checkpoint {path}: {name} has shape {x.shape}, expected "
                                              f"{ref.shape} (was it written by a different config?)")
                if x.dtype != ref.dtype:
                    raise CheckpointError(f"checkpoint {path}: {name} has dtype {x.dtype}, expected {ref.dtype}")
                leaves.append(x)
    except CheckpointError:
        raise
    except Exception as exc:  # a truncated or foreign file
        raise CheckpointError(f"checkpoint {path} cannot be read ({exc!r})") from exc
    if len(leaves) != len(flat):
        raise CheckpointError(f"checkpoint {path} has the wrong number of arrays")
    return jax.tree_util.tree_unflatten(treedef, leaves), record
