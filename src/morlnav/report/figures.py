"""The paper's figures from training-run directories.

A run directory holds ``config.yaml`` (``algo``, ``preset``, ``seeds``, ``env.stage``) and ``episodes.csv``
(one row per seed and episode).  From one or more runs this module writes:

* ``reward_curves_{stage}.png/.csv`` (Figs. 5-6): per-window mean reward, mean over seeds, shaded min-max over seeds;
* ``panel_{algo}_{preset}_{stage}.png/.csv`` (Fig. 7): cumulative outcomes, critic loss, actor loss, reward (two
  runs of the same algorithm, preset and stage add their directory's name: one panel each);
* ``best_episodes.csv/.md``: each run's four best windows beside the paper's four best episodes.

Conventions shared by all outputs:

* A window is a block of consecutive episodes of one seed, labelled by its last episode (see :func:`window_means`).
* Seeds are combined per window end: the mean (and min/max) over the seeds that have that window, ignoring NaN;
  ``n_seeds`` says how many contributed, so seeds of unequal length stay visible instead of being cut off.
* A run shorter than one window uses ``min(window, longest seed's episode count)`` for all its seeds, so it still
  gives at least one point; the CSVs carry the episode ends, and the figures mark the shortened window.
"""

from __future__ import annotations

import csv
import json
import os
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from importlib.resources import files
from pathlib import Path

import numpy as np
import yaml
from matplotlib.figure import Figure

from morlnav.files import atomic_write, format_number, write_csv, write_text
from morlnav.runs.rundir import run_names
from morlnav.sim.stage import stage_label

OUTCOMES = ("SUCCESS", "COLLISION_WALL", "COLLISION_OBSTACLE", "TIMEOUT")
OUTCOME_COLORS = {"SUCCESS": "tab:green", "COLLISION_WALL": "tab:red", "COLLISION_OBSTACLE": "tab:orange",
                  "TIMEOUT": "tab:gray"}
# The columns the figures read; other columns of episodes.csv are loaded too but not required.
REQUIRED_COLUMNS = ("seed", "episode", "reward", "outcome", "critic_loss", "actor_loss")
TOP_N = 4
BAND_LABEL = "shaded: min-max over seeds"


@dataclass(frozen=True, eq=False)
class Run:
    """One training run: its config and, per seed, its episode columns ordered by episode (index 0 = episode 1).

    ``seeds`` is the config's list; ``episodes`` has only the seeds with rows in episodes.csv.  ``outcome`` is a
    string array, ``seed``/``episode`` int arrays, every other column float (``nan`` where the file says so).
    """

    path: Path
    algo: str
    preset: str
    stage: str
    seeds: tuple[int, ...]
    episodes: dict[int, dict[str, np.ndarray]]

    @property
    def label(self) -> str:
        return f"{self.algo} ({self.preset})"

    @property
    def n_episodes(self) -> int:
        """Episodes of the longest seed."""
        return max(len(cols["episode"]) for cols in self.episodes.values())


def load_run(run_dir: str | os.PathLike) -> Run:
    """Read ``config.yaml`` and ``episodes.csv`` of a run directory; ``ValueError`` naming the path if malformed."""
    path = Path(run_dir)
    if not path.is_dir():
        raise ValueError(f"run directory not found: {path}")
    config_path = path / "config.yaml"
    if not config_path.is_file():
        raise ValueError(f"config.yaml not found: {config_path}")
    csv_path = path / "episodes.csv"
    if not csv_path.is_file():
        raise ValueError(f"episodes.csv not found: {csv_path}")

    config = yaml.safe_load(config_path.read_text())
    if not isinstance(config, dict):
        raise ValueError(f"{config_path}: expected a mapping at the top level")
    for key in ("algo", "preset", "seeds"):
        if key not in config:
            raise ValueError(f"{config_path}: missing key {key!r}")
    env = config.get("env")
    if not isinstance(env, dict) or "stage" not in env:
        raise ValueError(f"{config_path}: missing key 'env.stage'")
    try:
        seeds = tuple(int(s) for s in config["seeds"])
    except (TypeError, ValueError):
        raise ValueError(f"{config_path}: 'seeds' must be a list of integers") from None

    return Run(path=path, algo=str(config["algo"]), preset=str(config["preset"]), stage=str(env["stage"]),
               seeds=seeds, episodes=_read_episodes(csv_path, seeds))


def _read_episodes(csv_path: Path, seeds: tuple[int, ...]) -> dict[int, dict[str, np.ndarray]]:
    with csv_path.open(newline="") as fh:
        reader = csv.DictReader(fh, skipinitialspace=True)
        columns = [c.strip() for c in reader.fieldnames or []]
        missing = [c for c in REQUIRED_COLUMNS if c not in columns]
        if missing:
            raise ValueError(f"{csv_path}: missing column(s) {', '.join(missing)}")
        reader.fieldnames = columns
        rows: dict[int, dict[int, dict]] = {}
        for row in reader:
            line = reader.line_num
            try:
                seed, episode = int(row["seed"]), int(row["episode"])
                parsed = {c: (row[c] or "").strip() if c == "outcome" else _to_float(row[c]) for c in columns
                          if c not in ("seed", "episode")}
            except (TypeError, ValueError):
                raise ValueError(f"{csv_path}:{line}: malformed row") from None
            if seed not in seeds:
                raise ValueError(f"{csv_path}:{line}: seed {seed} is not in config.yaml's seeds {list(seeds)}")
            if episode in rows.setdefault(seed, {}):
                raise ValueError(f"{csv_path}:{line}: duplicate row for seed {seed}, episode {episode}")
            rows[seed][episode] = parsed
    if not rows:
        raise ValueError(f"{csv_path}: no episodes")

    episodes = {}
    for seed in (s for s in seeds if s in rows):
        by_episode = rows[seed]
        order = sorted(by_episode)
        # Windows are positional, so a gap would silently shift every later window.
        if order != list(range(1, len(order) + 1)):
            raise ValueError(f"{csv_path}: seed {seed}'s episodes are not 1..{len(order)} without gaps")
        cols = {"seed": np.full(len(order), seed), "episode": np.asarray(order)}
        for c in by_episode[order[0]]:
            cols[c] = np.asarray([by_episode[e][c] for e in order], dtype=str if c == "outcome" else float)
        episodes[seed] = cols
    return episodes


def _to_float(text: str | None) -> float:
    text = (text or "").strip()
    return float(text) if text else float("nan")


def window_means(values: Sequence[float] | np.ndarray, window: int = 100) -> tuple[np.ndarray, np.ndarray]:
    """Mean of each consecutive block of ``window`` values (value 0 = episode 1), ignoring NaN.

    Returns ``(episode_ends, means)``: block ``i`` covers episodes ``i*window+1 .. (i+1)*window`` and is labelled by
    its last episode.  A final partial block is kept, labelled by the last episode, only if it holds at least
    ``window / 2`` episodes (fewer would be too noisy to sit beside full windows).  An all-NaN block gives NaN.
    """
    values = np.asarray(values, dtype=float)
    if values.ndim != 1:
        raise ValueError(f"values must be one-dimensional, got shape {values.shape}")
    if window < 1:
        raise ValueError(f"window must be at least 1, got {window}")
    n = len(values)
    ends = list(range(window, n + 1, window))
    if n % window and n % window >= window / 2:
        ends.append(n)
    means = [_nanmean(values[i * window:end]) for i, end in enumerate(ends)]
    return np.asarray(ends, dtype=int), np.asarray(means, dtype=float)


def _nanmean(block: np.ndarray) -> float:
    # np.nanmean warns on an all-NaN block; NaN is the documented answer there.
    finite = block[~np.isnan(block)]
    return float(finite.mean()) if finite.size else float("nan")


@dataclass(frozen=True)
class _Curve:
    """Per-window statistics over seeds: the mean, min and max over the seeds that have a value there."""

    ends: np.ndarray
    mean: np.ndarray
    low: np.ndarray
    high: np.ndarray
    n_seeds: np.ndarray


def _effective_window(run: Run, window: int) -> int:
    return min(window, run.n_episodes)


def _curve(run: Run, column: str, window: int) -> _Curve:
    per_seed = [dict(zip(*window_means(cols[column], window), strict=True)) for cols in run.episodes.values()]
    ends = sorted(set().union(*per_seed))
    mean, low, high, n_seeds = [], [], [], []
    for end in ends:
        vals = np.asarray([d[end] for d in per_seed if end in d and not np.isnan(d[end])])
        n_seeds.append(vals.size)
        for stats, reduce in ((mean, np.mean), (low, np.min), (high, np.max)):
            stats.append(float(reduce(vals)) if vals.size else float("nan"))
    return _Curve(np.asarray(ends, dtype=int), *(np.asarray(a, dtype=float) for a in (mean, low, high)),
                  np.asarray(n_seeds, dtype=int))


def _labels(runs: Sequence[Run]) -> list[str]:
    """``algo (preset)``, plus the directory's name where two runs would otherwise share a label."""
    base = [r.label for r in runs]
    names = run_names([r.path for r in runs])
    return [f"{b} [{names[str(r.path)]}]" if base.count(b) > 1 else b for b, r in zip(base, runs, strict=True)]


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", text)


def reward_curves(runs: Sequence[Run], out_dir: str | os.PathLike, window: int = 100) -> list[Path]:
    """Figs. 5-6: per stage, one line per run of the per-window mean reward (mean over seeds, min-max band).

    Writes ``reward_curves_{stage}.png`` and ``reward_curves_{stage}.csv`` (columns ``algo, preset, episode_end,
    mean, low, high, n_seeds, run``; ``low``/``high`` are the min/max over seeds, ``run`` names the run by its
    directory).  Returns the written paths.
    """
    out_dir = Path(out_dir)
    names = run_names([r.path for r in runs])
    written = []
    for stage in sorted({r.stage for r in runs}):
        stage_runs = [r for r in runs if r.stage == stage]
        labels = dict(zip(map(id, stage_runs), _labels(stage_runs), strict=True))  # told apart within the figure
        fig = Figure(figsize=(8, 4.8), dpi=110)
        ax = fig.add_subplot()
        rows = []
        for run in stage_runs:
            w = _effective_window(run, window)
            curve = _curve(run, "reward", w)
            label = labels[id(run)] + (f" [window {w}]" if w != window else "")
            (line,) = ax.plot(curve.ends, curve.mean, marker="." if len(curve.ends) < 3 else None, label=label)
            if len(run.episodes) > 1:
                ax.fill_between(curve.ends, curve.low, curve.high, color=line.get_color(), alpha=0.2, linewidth=0)
            rows += [[run.algo, run.preset, *vals, names[str(run.path)]]
                     for vals in zip(curve.ends, curve.mean, curve.low, curve.high, curve.n_seeds, strict=True)]
        ax.set_title(f"Stage {stage}: mean reward per {window} episodes ({BAND_LABEL})")
        ax.set_xlabel("episode")
        ax.set_ylabel("reward")
        ax.grid(alpha=0.3)
        ax.legend()
        stem = out_dir / f"reward_curves_{_slug(stage_label(stage))}"
        written += [save_figure(fig, stem.with_suffix(".png")),
                    write_csv(stem.with_suffix(".csv"),
                               ["algo", "preset", "episode_end", "mean", "low", "high", "n_seeds", "run"], rows)]
    return written


def _cumulative_outcomes(run: Run) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Per episode, the count of each outcome so far summed over seeds; an ended seed keeps adding its totals."""
    found = set().union(*(cols["outcome"] for cols in run.episodes.values()))
    outcomes = list(OUTCOMES) + sorted(found - set(OUTCOMES))
    n = run.n_episodes
    counts = {}
    for outcome in outcomes:
        total = np.zeros(n, dtype=int)
        for cols in run.episodes.values():
            cum = np.cumsum(cols["outcome"] == outcome)
            total += np.pad(cum, (0, n - len(cum)), mode="edge")
        counts[outcome] = total
    return np.arange(1, n + 1), counts


def training_panel(run: Run, out_dir: str | os.PathLike, window: int = 100, name: str | None = None) -> Path:
    """Fig. 7 for one run: a 2x2 panel of cumulative outcomes, critic loss, actor loss and reward per window.

    Outcome counts are summed over seeds; losses and reward are per-window means, averaged over seeds (NaN, i.e.
    no gradient update in the episode, ignored).  Writes ``panel_{algo}_{preset}_{stage}.png`` and a ``.csv`` with
    the same stem in long form (columns ``series, episode, value, n_seeds``; series ``cumulative_{OUTCOME}``,
    ``critic_loss``, ``actor_loss``, ``reward``).  Returns the PNG's path.
    """
    out_dir = Path(out_dir)
    w = _effective_window(run, window)
    fig = Figure(figsize=(11, 8), dpi=100)
    (ax_out, ax_critic), (ax_actor, ax_reward) = fig.subplots(2, 2)
    rows = []

    x, counts = _cumulative_outcomes(run)
    lengths = np.asarray([len(c["episode"]) for c in run.episodes.values()])
    reached = (lengths[:, None] >= x).sum(axis=0)  # seeds that have played each episode
    for outcome, count in counts.items():
        ax_out.plot(x, count, label=outcome, color=OUTCOME_COLORS.get(outcome))
        rows += [[f"cumulative_{outcome}", *vals] for vals in zip(x, count, reached, strict=True)]
    ax_out.set_title("cumulative outcomes (summed over seeds)")
    ax_out.set_ylabel("episodes")
    ax_out.legend(fontsize="small")

    for ax, column, title in ((ax_critic, "critic_loss", "critic loss"), (ax_actor, "actor_loss", "actor loss"),
                              (ax_reward, "reward", "reward")):
        curve = _curve(run, column, w)
        rows += [[column, *vals] for vals in zip(curve.ends, curve.mean, curve.n_seeds, strict=True)]
        ax.set_title(f"{title}, mean per {w} episodes")
        if not np.isfinite(curve.mean).any():
            no_data = "no actor" if column == "actor_loss" and "dqn" in run.algo.lower() else "no updates"
            ax.text(0.5, 0.5, no_data, transform=ax.transAxes, ha="center", va="center", fontsize=14, color="gray")
            ax.set_xlim(1, run.n_episodes)
            ax.set_yticks([])
            continue
        ax.plot(curve.ends, curve.mean, marker="." if len(curve.ends) < 3 else None)
        if column == "reward" and len(run.episodes) > 1:
            ax.fill_between(curve.ends, curve.low, curve.high, alpha=0.2, linewidth=0)
        finite = curve.mean[np.isfinite(curve.mean)]
        if column != "reward" and (finite > 0).all() and finite.max() > 100 * finite.min():
            ax.set_yscale("log")  # losses often fall by orders of magnitude during training

    ax_reward.set_ylabel(f"reward ({BAND_LABEL})" if len(run.episodes) > 1 else "reward")
    for ax in (ax_out, ax_critic, ax_actor, ax_reward):
        ax.set_xlabel("episode")
        ax.grid(alpha=0.3)
    fig.suptitle(f"{run.label}, stage {run.stage}, {len(run.episodes)} seed(s)")
    fig.tight_layout()

    stem = out_dir / (name or panel_name(run))
    write_csv(stem.with_suffix(".csv"), ["series", "episode", "value", "n_seeds"], rows)
    return save_figure(fig, stem.with_suffix(".png"))


def panel_name(run: Run, directory: str | None = None) -> str:
    """``panel_{algo}_{preset}_{stage}``, with ``_{directory}`` when given."""
    stem = f"panel_{_slug(run.algo)}_{_slug(run.preset)}_{_slug(stage_label(run.stage))}"
    return stem + (f"_{_slug(directory)}" if directory else "")


def paper_results() -> dict:
    """The paper's published numbers (``top4[stage][algo] = {"episodes", "rewards"}``, ``notes``)."""
    return json.loads((files("morlnav") / "data" / "paper_results.json").read_text())


def best_windows(run: Run, window: int = 100, n: int = TOP_N) -> list[tuple[int, float]]:
    """The run's ``n`` best per-window mean rewards (mean over seeds) as ``(window's last
    episode, reward)``, best first (ties: the earlier window)."""
    curve = _curve(run, "reward", _effective_window(run, window))
    valid = np.flatnonzero(np.isfinite(curve.mean))
    best = valid[np.argsort(-curve.mean[valid], kind="stable")][:n]
    return [(int(curve.ends[i]), float(curve.mean[i])) for i in best]


def reward_windows(run: Run, window: int = 100) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Per seed, the per-window mean reward: ``{seed: (window ends, means)}``."""
    w = _effective_window(run, window)
    return {seed: window_means(cols["reward"], w) for seed, cols in run.episodes.items()}


def best_episodes_table(runs: Sequence[Run], out_dir: str | os.PathLike, window: int = 100) -> Path:
    """Each run's four best per-window mean rewards (mean over seeds) beside the paper's four for its stage and algo.

    Ranks are by descending reward (ties: earlier window first); the paper's columns stay blank where the paper
    has no such stage/algo.  Writes ``best_episodes.csv`` (columns ``run, algo, preset, stage, window, rank,
    episode, reward, paper_episode, paper_reward``) and ``best_episodes.md``; returns the CSV's path.
    """
    out_dir = Path(out_dir)
    paper = paper_results()
    names = run_names([r.path for r in runs])
    rows = []
    for run in runs:
        w = _effective_window(run, window)
        ours = best_windows(run, window)
        top = paper["top4"].get(run.stage, {}).get(run.algo.lower(), {"episodes": [], "rewards": []})
        theirs = list(zip(top["episodes"], top["rewards"], strict=True))[:TOP_N]
        blank = [("", "")]
        for rank, (mine, paper_pair) in enumerate(zip(ours + blank * (TOP_N - len(ours)),
                                                      theirs + blank * (TOP_N - len(theirs)), strict=True)):
            rows.append([names[str(run.path)], run.algo, run.preset, run.stage, w, rank + 1, *mine, *paper_pair])

    header = ["run", "algo", "preset", "stage", "window", "rank", "episode", "reward", "paper_episode", "paper_reward"]
    csv_path = write_csv(out_dir / "best_episodes.csv", header, rows)

    labels = dict(zip(map(id, runs), _labels(runs), strict=True))
    md = ["# Four best episodes", "",
          "Ours: the best points of the per-window mean reward (mean over seeds), labelled by the window's last "
          f"episode. Paper: {paper['source']}", "",
          "| run | stage | rank | episode | reward | paper episode | paper reward |",
          "|---|---|---:|---:|---:|---:|---:|"]
    for run, row_group in zip(runs, (rows[i:i + TOP_N] for i in range(0, len(rows), TOP_N)), strict=True):
        for row in row_group:
            md.append(f"| {labels[id(run)]} | {run.stage} | {row[5]} | {row[6]} | {_fmt(row[7])} | {row[8]} | "
                      f"{row[9]} |")
    md += ["", "Notes on the paper's numbers:", "", *(f"- {note}" for note in paper["notes"]), ""]
    write_text(out_dir / "best_episodes.md", "\n".join(md))
    return csv_path


def _fmt(value: float | str) -> str:
    return format_number(value, 1) if isinstance(value, float) else str(value)


def plot_runs(run_dirs: Iterable[str | os.PathLike], out_dir: str | os.PathLike, window: int = 100) -> list[Path]:
    """Load every run and write all figures, their CSVs and the best-episodes table into ``out_dir``.

    Returns the written paths: reward curves (PNG, CSV per stage), one panel PNG and CSV per run, then
    ``best_episodes.csv`` and ``best_episodes.md``.  Runs sharing algo, preset and stage have their directory's name
    added to their panel's file name.
    """
    runs = [load_run(d) for d in run_dirs]
    if not runs:
        raise ValueError("no run directories given")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = reward_curves(runs, out_dir, window)
    stems = [panel_name(run) for run in runs]
    names = run_names([r.path for r in runs])
    for run, stem in zip(runs, stems, strict=True):
        shared = stems.count(stem) > 1  # two runs of one algorithm, preset and stage: one panel each
        png = training_panel(run, out_dir, window, panel_name(run, names[str(run.path)]) if shared else stem)
        written += [png, png.with_suffix(".csv")]
    table = best_episodes_table(runs, out_dir, window)
    return written + [table, table.with_suffix(".md")]


def save_figure(fig: Figure, path: Path) -> Path:
    """Write a matplotlib figure as a PNG, atomically."""
    return atomic_write(path, lambda fh: fig.savefig(fh, format="png"))
