"""The logs of a run: ``episodes.csv`` and ``pareto.csv``, their columns, appending and repair.

``episodes.csv`` has one row per seed and completed episode, ordered by episode then seed,
with the environment (of the seed's ``train.num_envs``) it ran in; a multi-objective run
adds the episode's preference (``w_<objective>``). ``pareto.csv`` has
one row per seed and Pareto evaluation during training. The objective columns come from
:data:`morlnav.sim.rewards.OBJECTIVES`. Rows are appended and flushed to disk at each
checkpoint; resuming drops the rows written after the checkpoint it resumes from.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Iterable
from pathlib import Path

from morlnav.files import append_csv, csv_cell, write_csv
from morlnav.sim.outcomes import OUTCOME_NAMES
from morlnav.sim.rewards import OBJECTIVES

REWARD_COLUMNS = tuple(f"r_{o}" for o in OBJECTIVES)
WEIGHT_COLUMNS = tuple(f"w_{o}" for o in OBJECTIVES)  # multi-objective runs only
EPISODE_COLUMNS = ("seed", "env", "episode", "reward", "outcome", "steps", "total_steps", "sim_seconds", "wall_seconds",
                   "replay_size", "critic_loss", "actor_loss", *REWARD_COLUMNS, "path_length", "min_clearance")
INT_COLUMNS = frozenset({"seed", "env", "episode", "steps", "total_steps", "replay_size"})
FRONT_COLUMNS = ("hypervolume", "expected_utility", "cardinality")
PARETO_COLUMNS = ("seed", "episode", "total_steps", *FRONT_COLUMNS, "success_rate", "collision_rate", "timeout_rate")
LOG_DIGITS = 6  # decimals of the float columns


def episode_columns(multi_objective: bool) -> tuple[str, ...]:
    """The columns of ``episodes.csv``: a multi-objective run adds the episode's preference."""
    return EPISODE_COLUMNS + WEIGHT_COLUMNS if multi_objective else EPISODE_COLUMNS


def log_columns(path: Path, columns: tuple[str, ...]) -> tuple[str, ...]:
    """The columns to append to the log at ``path``: its header's, where it has one made
    before a column was added (such a run keeps its layout), else ``columns``."""
    if path.exists():
        header, _ = read_log(path)
        if header and set(header) <= set(columns):
            return tuple(header)
    return columns


def cell(column: str, value) -> str:
    """One logged value: outcomes by name, counts as integers, floats to :data:`LOG_DIGITS`."""
    if column == "outcome":
        return OUTCOME_NAMES[int(value)]
    if column in INT_COLUMNS:
        return str(int(value))
    return csv_cell(float(value), LOG_DIGITS)


def start_log(path: Path, columns: tuple[str, ...]) -> None:
    """A new log holding its header only."""
    write_csv(path, columns, [], durable=True)


def append_rows(path: Path, columns: tuple[str, ...], rows: Iterable[dict]) -> None:
    """Append ``rows`` (dicts with every column) and flush them to disk."""
    append_csv(path, [[cell(c, r[c]) for c in columns] for r in rows])


def read_log(path: Path) -> tuple[list[str], list[list[str]]]:
    """Header and complete rows of a log (a last line cut short, without its line end, is
    left out: its last number may be cut too)."""
    text = path.read_text()
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    rows = list(csv.reader(io.StringIO(text, newline="")))
    if not rows:
        return [], []
    header = rows[0]
    return header, [r for r in rows[1:] if len(r) == len(header) and all(r)]


def truncate_log(path: Path, episodes: int) -> None:
    """Keep the header and the rows of episodes ``<= episodes`` (rows written after the
    checkpoint a run resumes from are re-created by the resumed run)."""
    if not path.exists():
        return
    header, body = read_log(path)
    if not header:
        return
    i = header.index("episode")
    write_csv(path, header, [r for r in body if int(r[i]) <= episodes], durable=True)


def _seed_episodes(path: Path) -> set[tuple[int, int]]:
    """The ``(seed, episode)`` of every complete row of a log (none if it is missing)."""
    if not path.exists():
        return set()
    header, body = read_log(path)
    if "episode" not in header or "seed" not in header:
        return set()
    i_seed, i_ep = header.index("seed"), header.index("episode")
    have = set()
    for r in body:
        try:
            have.add((int(r[i_seed]), int(r[i_ep])))
        except ValueError:
            continue
    return have


def logged_episodes(path: Path, seeds: tuple[int, ...]) -> int:
    """The largest ``E`` such that every seed has a complete row for each of episodes ``1..E``."""
    have = _seed_episodes(path)
    done = 0
    while all((s, done + 1) in have for s in seeds):
        done += 1
    return done


def evaluated_episodes(path: Path, seeds: tuple[int, ...], every: int, upto: int) -> int:
    """The largest multiple ``E <= upto`` of ``every`` such that ``pareto.csv`` has every
    seed's row at each multiple ``<= E``."""
    if every <= 0:
        return upto
    have = _seed_episodes(path)
    done = 0
    while done + every <= upto and all((s, done + every) in have for s in seeds):
        done += every
    return done
