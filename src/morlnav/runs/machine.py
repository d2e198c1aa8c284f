"""The machines a run was trained on: ``DIR/machines.csv``, one row per training process.

Training is a pure function of the config and the seed on one machine, but XLA compiles for
the CPU it runs on (vector width, fused multiply-add), so the same run trained on another CPU
type rounds differently and, over thousands of episodes, gives another policy. The row a
process appends names the episode it started from and what decides that rounding: the CPU
model and its vector features, the cores it could use, the accelerator, and jax/jaxlib.
Resuming from a checkpoint drops the rows of processes whose episodes are trained again.
"""

from __future__ import annotations

import os
import platform
import sys
from pathlib import Path

from morlnav.files import append_csv, write_csv
from morlnav.runs.rundir import MACHINES

MACHINE_COLUMNS = ("episode", "cpu", "features", "cores", "device", "jax", "jaxlib", "python")
# The CPU flags XLA's code generation depends on (the x86 vector and FMA extensions).
VECTOR_FEATURES = ("sse4_2", "avx", "avx2", "fma", "avx512f", "avx512_bf16", "amx_tile")


def _cpuinfo(text: str) -> tuple[str, str]:
    """``(model, features)`` of the first processor in a Linux ``/proc/cpuinfo`` text."""
    fields: dict[str, str] = {}
    for line in text.splitlines():
        if not line.strip():
            if fields:
                break
            continue
        key, _, value = line.partition(":")
        fields.setdefault(key.strip(), value.strip())
    model = fields.get("model name", "")
    if "cpu family" in fields and "model" in fields:  # a VM may hide the model number from the name
        model = f"{model} (family {fields['cpu family']}, model {fields['model']})".strip()
    flags = set(fields.get("flags", "").split())
    return model, " ".join(f for f in VECTOR_FEATURES if f in flags) or "none"


def _cpu() -> tuple[str, str]:
    try:
        model, features = _cpuinfo(Path("/proc/cpuinfo").read_text())
    except OSError:
        model, features = "", "unknown"  # not Linux: the flags are not read
    return model or platform.processor() or platform.machine() or "unknown", features


def this_machine() -> dict[str, str | int]:
    """This process's machine: the :data:`MACHINE_COLUMNS` but ``episode`` (no cell empty:
    the logs leave rows with an empty cell out as cut short)."""
    import jax  # jax only here: the module's file functions need none
    import jaxlib

    cpu, features = _cpu()
    try:
        cores = len(os.sched_getaffinity(0))  # the cores this process may run on (taskset counts)
    except AttributeError:
        cores = os.cpu_count() or 0
    devices = jax.devices()
    device = devices[0].device_kind + (f" x{len(devices)}" if len(devices) > 1 else "")
    return {"cpu": cpu, "features": features, "cores": cores, "device": device, "jax": jax.__version__,
            "jaxlib": jaxlib.__version__, "python": platform.python_version() or sys.version.split()[0]}


def describe_machine(machine: dict, cores: bool = True) -> str:
    """One line: ``"AMD EPYC (family 25, model 17) [avx2 fma avx512f], 2 cores, cpu; jax 0.10.2"``;
    ``cores=False`` leaves the cores out (what decides the rounding: the experiment's workers
    run pinned to one core, a report beside them on all)."""
    features = f" [{machine['features']}]" if machine.get("features") not in (None, "", "none", "unknown") else ""
    n = machine["cores"]
    count = f", {n} core{'' if int(n) == 1 else 's'}" if cores else ""
    return f"{machine['cpu']}{features}{count}, {machine['device']}; jax {machine['jax']}"


def machine_types(machines) -> list[str]:
    """The distinct machine types among ``machines`` (dicts, or None for an unrecorded one,
    left out), as :func:`describe_machine` without the cores, in the order first seen: what
    decides the rounding, so two entries mean two policies from one config and seed."""
    seen: list[str] = []
    for m in machines:
        if m is not None and (line := describe_machine(m, cores=False)) not in seen:
            seen.append(line)
    return seen


def run_machine_types(run_dir) -> list[str]:
    """The machine types a training run was trained on, from its ``machines.csv`` (none for a
    run older than the file)."""
    return machine_types(read_machines(Path(run_dir) / MACHINES))


def mixed_machines_warning(runs: dict[str, list[str]]) -> str | None:
    """The message of a :class:`~morlnav.runs.RunWarning` when the runs ``{name: machine types}``
    (:func:`run_machine_types`) were trained on more than one machine type, each type with the
    runs it trained; None when they share one (runs with no record are not counted)."""
    kinds = list(dict.fromkeys(t for types in runs.values() for t in types))
    if len(kinds) < 2:
        return None
    groups = "; ".join(f"{kind}: {', '.join(name for name, types in runs.items() if kind in types)}" for kind in kinds)
    return (f"these runs were trained on {len(kinds)} machine types ({groups}). XLA compiles for the "
            "CPU it runs on, so the same config and seeds end with other policies there; compare runs of one "
            "machine type.")


def start_machines(path: Path) -> None:
    """A new ``machines.csv`` holding its header only (a run from its first episode)."""
    write_csv(path, MACHINE_COLUMNS, [], durable=True)


def record_machine(path: Path, first_episode: int) -> None:
    """Append this process's row: a training process that starts at ``first_episode``; a run
    older than this file gets its header first."""
    if not path.exists():
        start_machines(path)
    row = {"episode": first_episode, **this_machine()}
    append_csv(path, [[str(row[c]) for c in MACHINE_COLUMNS]])


def read_machines(path: Path) -> list[dict]:
    """The rows of ``machines.csv`` as dicts (``episode`` and ``cores`` as ints); none if the
    run predates the file. A row cut short by a crash is left out."""
    from morlnav.runs.logs import read_log

    if not path.exists():
        return []
    header, body = read_log(path)
    rows = []
    for r in body:
        row = dict(zip(header, r, strict=True))
        try:
            row["episode"], row["cores"] = int(row["episode"]), int(row["cores"])
        except (KeyError, ValueError):
            continue
        rows.append(row)
    return rows


def trained_on(rows: list[dict], episodes: int) -> list[tuple[int, int, dict | None]]:
    """``(first, last, machine)`` per stretch of a run's ``episodes`` episodes, from its
    ``machines.csv`` rows; episodes before the first row (a run older than the file) have
    machine ``None``. Consecutive rows of the same machine are one stretch."""
    starts: list[tuple[int, dict | None]] = [
        (r["episode"], {k: v for k, v in r.items() if k != "episode"})
        for r in sorted(rows, key=lambda r: r["episode"]) if r["episode"] <= episodes]
    if not starts or starts[0][0] > 1:
        starts.insert(0, (1, None))
    stretches: list[tuple[int, int, dict | None]] = []
    for i, (first, machine) in enumerate(starts):
        last = starts[i + 1][0] - 1 if i + 1 < len(starts) else episodes
        if last < first:
            continue
        if stretches and _line(stretches[-1][2]) == _line(machine):
            first, machine = stretches.pop()[0::2]  # the same machine again: one stretch
        stretches.append((first, last, machine))
    return stretches


def _line(machine: dict | None) -> str | None:
    return None if machine is None else describe_machine(machine)
