"""The comparison of single-objective agents against multi-objective ones at named
preferences, every row on the same suite episodes, mean and 95% CI over seeds.

A single-objective run gives one row (its policy); a multi-objective run one row per
preference of ``preferences`` (default balanced, safety-heavy, speed-heavy: see
:data:`~morlnav.agents.preferences.NAMED_PREFERENCES`).
"""

from __future__ import annotations

import warnings
from pathlib import Path

from rich.markup import escape
from rich.table import Table

from morlnav.agents import with_preference
from morlnav.agents.preferences import COMPARE_PREFERENCES, NAMED_PREFERENCES, PreferenceError, check_weights
from morlnav.evaluate.run import check_stage, policy_on_stage
from morlnav.evaluate.suite import check_episodes, evaluate, format_mean_ci
from morlnav.files import write_csv
from morlnav.runs import RunWarning
from morlnav.runs.machine import mixed_machines_warning, run_machine_types
from morlnav.runs.rundir import run_names

# (metric key, column label, percent?) in table order.
COLUMNS = (
    ("success_rate", "success", True),
    ("collision_wall_rate", "wall coll.", True),
    ("collision_obstacle_rate", "obstacle coll.", True),
    ("timeout_rate", "timeout", True),
    ("time_to_goal", "time to goal (s)", False),
    ("spl", "SPL", False),
    ("min_clearance", "min clearance (m)", False),
    ("smoothness", "|Δω| (rad/s)", False),
    ("return", "return", False),
    ("return_goal", "R goal", False),
    ("return_safety", "R safety", False),
    ("return_speed", "R speed", False),
    ("return_smoothness", "R smooth", False),
)


def compare_runs(run_dirs, episodes: int = 100, *, stage: str | None = None,
                 preferences=COMPARE_PREFERENCES, suite_seed: int | None = None) -> dict:
    """Evaluate every run (multi-objective ones at each named preference) on one stage's suite.

    The stage is ``stage`` or, by default, the first run's training stage (every row on
    the same suite). Returns ``{"stage", "episodes", "rows": [...]}``, each row with
    ``run``, ``algo``, ``preference`` (name or None), ``weights``, ``seeds``,
    ``per_seed`` and ``across_seeds`` (as :func:`~morlnav.evaluate.suite.summarize`); with
    ``trained_on`` (each run's machine types) and ``machines_warning`` (a line when they
    differ, else None: :func:`~morlnav.runs.machine.mixed_machines_warning`, also warned as a
    :class:`~morlnav.runs.RunWarning`).
    """
    if not run_dirs:
        raise ValueError("compare needs at least one run directory")
    if not preferences:
        raise PreferenceError(f"compare needs at least one preference; valid: {', '.join(NAMED_PREFERENCES)}")
    for name in preferences:
        if name not in NAMED_PREFERENCES:
            raise PreferenceError(f"unknown preference {name!r}; valid: {', '.join(NAMED_PREFERENCES)}")
    check_episodes(episodes)
    check_stage(stage)
    names = run_names(run_dirs)
    rows, the_stage = [], stage
    for run_dir in run_dirs:
        cfg, agent, policy, params = policy_on_stage(run_dir, the_stage)
        the_stage = the_stage or cfg.env.stage
        variants = [(None, None, policy)] if agent.objectives == 1 else [
            (name, NAMED_PREFERENCES[name], with_preference(policy, check_weights(NAMED_PREFERENCES[name])))
            for name in preferences]  # checked as every preference is, so the rows match ``eval --weights``
        for name, w, pp in variants:
            s = evaluate(params, agent.greedy, pp, episodes=episodes, suite_seed=suite_seed)
            rows.append({"run": str(run_dir), "name": names[str(run_dir)], "algo": cfg.algo, "preference": name,
                         "weights": None if w is None else list(w), "seeds": list(cfg.seeds),
                         "episodes_trained": cfg.episodes,
                         "per_seed": s["per_seed"], "across_seeds": s["across_seeds"]})
    for r in rows:  # two runs of one algorithm are told apart by their directories
        r["ambiguous"] = len({x["run"] for x in rows if x["algo"] == r["algo"]}) > 1
    trained = {names[str(d)]: run_machine_types(d) for d in run_dirs}
    if (warning := mixed_machines_warning(trained)) is not None:
        warnings.warn(warning, RunWarning, stacklevel=2)
    return {"stage": the_stage, "episodes": episodes, "rows": rows, "trained_on": trained,
            "machines_warning": warning}


def _label(row) -> str:
    return row["algo"] + (f" [{row['name']}]" if row.get("ambiguous") else "") + (
        f" @ {row['preference']}" if row["preference"] else "")


def format_compare_table(result: dict) -> Table:
    table = Table(title=f"Comparison on stage {result['stage']}: {result['episodes']} suite episodes per seed, "
                        "mean ± 95% CI over seeds")
    table.add_column("agent", no_wrap=True)
    table.add_column("episodes", justify="right")
    table.add_column("seeds", justify="right")
    for _, label, _ in COLUMNS:
        table.add_column(label, justify="right")
    for row in result["rows"]:
        table.add_row(escape(_label(row)), str(row["episodes_trained"]), str(len(row["seeds"])),
                      *(format_mean_ci(row["across_seeds"][k], pct, 1 if pct else 2) for k, _, pct in COLUMNS))
    return table


def write_compare_csv(result: dict, path: str | Path) -> Path:
    """One row per agent: label, then ``<metric>_mean`` and ``<metric>_ci95`` columns (NaN: undefined)."""
    def num(x):
        return float("nan") if x is None else float(x)

    header = ["agent", "run", "episodes", "seeds", *(f"{k}_{s}" for k, _, _ in COLUMNS for s in ("mean", "ci95"))]
    rows = [[_label(r), r["run"], r["episodes_trained"], len(r["seeds"]),
             *(num(r["across_seeds"][k][s]) for k, _, _ in COLUMNS for s in ("mean", "ci95"))]
            for r in result["rows"]]
    return write_csv(Path(path), header, rows)
