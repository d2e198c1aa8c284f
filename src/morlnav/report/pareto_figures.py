"""Multi-objective figures, each with the CSV of what it draws.

- :func:`front_figure`: the front of a preference-conditioned policy in the six pairs of
  objectives (raw return units, mean over seeds per preference; non-dominated points
  filled, dominated ones hollow) with single-objective agents drawn on the same axes.
- :func:`sweep_figure`: the safety-weight sweep against collision rate, success rate and
  time to goal (mean and 95% CI over seeds).
- :func:`hypervolume_figure`: the hypervolume over training from runs' ``pareto.csv``.
"""

from __future__ import annotations

import csv
import itertools
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from morlnav.evaluate.pareto import mean_points, pareto_mask
from morlnav.files import write_csv
from morlnav.report.figures import save_figure
from morlnav.runs.rundir import run_names
from morlnav.sim.rewards import N_OBJECTIVES, OBJECTIVES

MARKERS = ("s", "^", "D", "v", "P", "X", "*")


def front_figure(front_summary: dict, out_dir: str | os.PathLike, single_objective: Sequence[tuple[str, Sequence]] = (),
                 name: str = "front") -> list[Path]:
    """The front in the six objective pairs, with ``single_objective`` agents as
    ``(label, mean vector return (N_OBJECTIVES,))`` markers. Writes ``<name>.png`` and ``<name>.csv``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    pts = mean_points(front_summary)
    nd = pareto_mask(pts)
    weights = np.asarray(front_summary["weights"])
    fig = Figure(figsize=(13, 8), layout="constrained")
    pairs = list(itertools.combinations(range(N_OBJECTIVES), 2))
    axes = fig.subplots(-(-len(pairs) // 3), 3, squeeze=False).ravel()
    for ax in axes[len(pairs):]:
        ax.set_visible(False)
    for ax, (i, j) in zip(axes, pairs, strict=False):
        ax.scatter(pts[~nd, i], pts[~nd, j], facecolors="none", edgecolors="tab:blue", label="dominated preference")
        ax.scatter(pts[nd, i], pts[nd, j], color="tab:blue", label="non-dominated preference")
        for k, (label, vec) in enumerate(single_objective):
            ax.scatter([vec[i]], [vec[j]], marker=MARKERS[k % len(MARKERS)], s=80, color=f"C{k + 1}", label=label,
                       edgecolors="black")
        ax.set_xlabel(f"return: {OBJECTIVES[i]}")
        ax.set_ylabel(f"return: {OBJECTIVES[j]}")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    run = front_summary.get("run", {})
    fig.suptitle(f"Front of {run.get('algo', 'the policy')} over {len(pts)} preferences, stage "
                 f"{front_summary['suite'].get('stage', '?')} (mean over {front_summary['suite']['seeds']} seed(s))")
    rows = [["preference", *map(float, w), *map(float, p), bool(m)] for w, p, m in zip(weights, pts, nd, strict=True)]
    rows += [[label, *[""] * N_OBJECTIVES, *map(float, vec), ""] for label, vec in single_objective]
    header = ["agent", *(f"w_{c}" for c in OBJECTIVES), *(f"return_{c}" for c in OBJECTIVES),
              "nondominated"]
    return [save_figure(fig, out / f"{name}.png"), write_csv(out / f"{name}.csv", header, rows)]


def _agg(pref: dict, key: str) -> tuple[float, float]:
    a = pref["across_seeds"][key]
    mean = np.nan if a["mean"] is None else a["mean"]
    half = 0.0 if a["ci95"] is None else a["ci95"]
    return mean, half


def sweep_figure(sweep_summary: dict, out_dir: str | os.PathLike, name: str = "safety_sweep") -> list[Path]:
    """Collision rate, success rate and time to goal against the safety weight (the
    preferences of ``sweep_summary``, a Pareto summary over a safety sweep)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    prefs = sweep_summary["preferences"]
    s = np.array([p["w"][1] for p in prefs])
    series = {
        "collision rate": [_agg(p, "collision_rate") for p in prefs],
        "success rate": [_agg(p, "success_rate") for p in prefs],
        "time to goal (s)": [_agg(p, "time_to_goal") for p in prefs],
    }
    fig = Figure(figsize=(13, 4), layout="constrained")
    axes = fig.subplots(1, 3)
    for ax, (label, values) in zip(axes, series.items(), strict=True):
        m = np.array([v[0] for v in values])
        h = np.array([v[1] for v in values])
        ax.plot(s, m, marker="o")
        lo, hi = m - h, m + h
        if "rate" in label:  # a rate's interval stays inside [0, 1]
            lo, hi = np.clip(lo, 0.0, 1.0), np.clip(hi, 0.0, 1.0)
        ax.fill_between(s, lo, hi, alpha=0.25)
        ax.set_xlabel("safety weight (the other three share the rest)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    fig.suptitle(f"Safety-weight sweep, stage {sweep_summary['suite'].get('stage', '?')} "
                 f"(mean ± 95% CI over {sweep_summary['suite']['seeds']} seed(s))")
    header = ["w_safety", *(f"{k}_{x}" for k in ("collision_rate", "success_rate", "time_to_goal")
                            for x in ("mean", "ci95"))]
    rows = [[float(si), *(float(v) for key in series for v in series[key][i])] for i, si in enumerate(s)]
    return [save_figure(fig, out / f"{name}.png"), write_csv(out / f"{name}.csv", header, rows)]


def read_pareto_log(run_dir: str | os.PathLike) -> list[dict]:
    """The rows of a run's ``pareto.csv`` (numbers as floats); [] when it has none."""
    path = Path(run_dir) / "pareto.csv"
    if not path.exists():
        return []
    with open(path, newline="") as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


def hypervolume_figure(run_dirs: Sequence[str | os.PathLike], out_dir: str | os.PathLike,
                       name: str = "hypervolume_training", *, pooled: bool = False) -> list[Path]:
    """Hypervolume over training episodes (mean over seeds, min-max band), one line per
    run that has a ``pareto.csv``; [] if none has. ``pooled``: the runs are one cell's
    seeds trained apart, drawn as one line over all their seeds, named by the first run."""
    out = Path(out_dir)
    names = run_names(run_dirs)
    logs = [(Path(d), read_pareto_log(d)) for d in run_dirs]
    logs = [(d, rows) for d, rows in logs if rows]
    if not logs:
        return []
    if pooled:
        first = logs[0][0]
        names[str(first)] += f" ({len(logs)} runs pooled)" if len(logs) > 1 else ""
        logs = [(first, [r for _, rows in logs for r in rows])]
    out.mkdir(parents=True, exist_ok=True)
    fig = Figure(figsize=(7, 4.5), layout="constrained")
    ax = fig.subplots()
    csv_rows = []
    for d, rows in logs:
        episodes = sorted({r["episode"] for r in rows})
        per = [[r["hypervolume"] for r in rows if r["episode"] == e] for e in episodes]
        mean = np.array([np.mean(v) for v in per])
        ax.plot(episodes, mean, marker="o", label=names[str(d)])
        ax.fill_between(episodes, [min(v) for v in per], [max(v) for v in per], alpha=0.2)
        csv_rows += [[names[str(d)], int(e), float(np.mean(v)), float(min(v)), float(max(v)), len(v)]
                     for e, v in zip(episodes, per, strict=True)]
    ax.set_xlabel("episode")
    ax.set_ylabel("hypervolume (normalised returns)")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.suptitle("Hypervolume over training (mean over seeds, min–max band)")
    header = ["run", "episode", "hypervolume_mean", "hypervolume_min", "hypervolume_max", "seeds"]
    return [save_figure(fig, out / f"{name}.png"), write_csv(out / f"{name}.csv", header, csv_rows)]
