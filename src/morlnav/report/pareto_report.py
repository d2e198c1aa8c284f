"""``morlnav pareto``: evaluate a multi-objective run's front, its safety sweep and the
single-objective agents on the same suite, and draw them (:mod:`.pareto_figures`)."""

from __future__ import annotations

import warnings
from pathlib import Path

from morlnav.agents.preferences import weight_grid
from morlnav.evaluate.claims import (
    SAFETY_MAX_COLLISIONS,
    SAFETY_MIN_SUCCESS,
    SPEARMAN_MAX,
    claim_weights,
    front_claims,
    per_seed_vector_return,
)
from morlnav.evaluate.pareto import format_front_table, sub_summary
from morlnav.evaluate.run import evaluate_front_run, evaluate_run, pooled_dirs
from morlnav.evaluate.suite import check_episodes
from morlnav.files import write_json
from morlnav.report.pareto_figures import front_figure, hypervolume_figure, sweep_figure
from morlnav.runs import RunWarning, read_config
from morlnav.runs.config import ConfigError, check_suite_size
from morlnav.runs.machine import mixed_machines_warning, run_machine_types
from morlnav.runs.rundir import PARETO_REPORT, run_names
from morlnav.sim.rewards import OBJECTIVES


def check_request(run_dirs, against, out_dir, grid: int, sweep: int, episodes: int) -> Path:
    """Refuse a ``pareto`` request that cannot run, before anything is evaluated; returns the
    folder the report goes to (``out_dir``, by default beside the one run)."""
    check_episodes(episodes)
    if len(run_dirs) > 1 and out_dir is None:
        raise ConfigError(f"{len(run_dirs)} runs pooled need --out: their report belongs to none of them alone")
    seeds = sum(len(read_config(d).seeds) for d in run_dirs)
    check_suite_size(len(claim_weights(grid, sweep)), seeds, episodes, "--grid, --sweep and --episodes")
    for d in against:
        read_config(d)
    out = Path(run_dirs[0]) / PARETO_REPORT if out_dir is None else Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} is a file, not a folder")
    return out


def _claim_lines(claims: dict, labels: dict[str, str]) -> list[str]:
    """The claims of :func:`~morlnav.evaluate.claims.front_claims` in a line each (the Spearman to 3
    decimals: over 6 weights with ties it takes values such as -0.899, which 2 would show as the
    target, -0.90, beside "not met")."""
    def ok(met):
        return "met" if met else "not met"

    safe, sweep = claims["safety_heavy"], claims["sweep"]
    lines = [f"safety-heavy: {safe['success_rate']['mean']:.1%} success, {safe['collision_rate']['mean']:.1%} "
             f"collisions (<= {SAFETY_MAX_COLLISIONS:.0%} with >= {SAFETY_MIN_SUCCESS:.0%}: {ok(safe['met'])})",
             f"safety sweep: collisions {' -> '.join(f'{c:.1%}' for c in sweep['collision_rate'])}, Spearman "
             f"{sweep['spearman']:+.3f} [{sweep['spearman_low']:+.3f}, {sweep['spearman_high']:+.3f}] "
             f"(<= {SPEARMAN_MAX}: {ok(sweep['met'])})"]
    for key, d in claims["dominance"].items():
        lines.append(f"{labels[key]}: dominance margin {d['margin']:+.4f} [{d['low']:+.4f}, {d['high']:+.4f}] "
                     f"(>= 0: {ok(d['met'])})")
    return lines


def pareto_report(run_dir, against, out_dir=None, *, grid: int = 3, sweep: int = 6, episodes: int = 50,
                  console=None) -> list[Path]:
    """Writes ``pareto.json`` (front, sweep, single-objective points and their dominance
    margins, the paper's claims: :func:`~morlnav.evaluate.claims.front_claims`; the machine
    types each run was trained on, and a :class:`~morlnav.runs.RunWarning` when they differ),
    ``front.png``, ``safety_sweep.png``, ``hypervolume_training.png`` (if the run logged
    one) and their CSVs into ``out_dir`` (by default ``run_dir/pareto``, beside its run: two
    runs' reports never collide); returns the paths. The front, the sweep and the named
    preferences are one compiled evaluation (:func:`claim_weights`).

    ``run_dir`` may be a list: runs of one cell trained apart (seeds 0-4, then 5-9), whose
    seeds are evaluated and reckoned as one run's (:func:`~morlnav.runs.load_pooled_policy`);
    several need ``out_dir``."""
    dirs = pooled_dirs(run_dir)
    out = check_request(dirs, against, out_dir, grid, sweep, episodes)
    # the machine types each run was trained on: margins between runs of two types include the machine's
    trained = {str(d): run_machine_types(d) for d in [*dirs, *against]}
    if (warning := mixed_machines_warning(trained)) is not None:
        warnings.warn(warning, RunWarning, stacklevel=2)  # before the evaluation: the CLI shows it at once
    evaluated = evaluate_front_run(dirs, claim_weights(grid, sweep), episodes=episodes)
    n_grid = len(weight_grid(grid))
    front = sub_summary(evaluated, range(n_grid))
    sweep_summary = sub_summary(evaluated, range(n_grid, n_grid + sweep))
    stage = evaluated["run"]["trained_stage"]
    others, per_seed = [], {}
    names = run_names(against)
    algos = [read_config(d).algo for d in against]
    for d in against:
        s = evaluate_run(d, episodes, stage=stage)
        vec = [s["across_seeds"][f"return_{c}"]["mean"] for c in OBJECTIVES]
        label = s["run"]["algo"] + (" @ balanced" if "preference" in s else "")
        if algos.count(s["run"]["algo"]) > 1:
            label += f" [{names[str(d)]}]"  # two runs of one algorithm: told apart by their directories
        per_seed[str(d)] = per_seed_vector_return(s)
        others.append({"run": str(d), "label": label, "vector_return": vec,
                       "success_rate": s["across_seeds"]["success_rate"],
                       "collision_rate": s["across_seeds"]["collision_rate"]})
    claims = front_claims(evaluated, per_seed, grid, sweep)
    for o in others:  # over every evaluated preference, as the claims reckon it
        o["dominance_margin"] = claims["dominance"][o["run"]]["margin"]
    if console is not None:
        console.print(format_front_table(front))
        for line in _claim_lines(claims, {o["run"]: f"{o['label']} ({o['run']})" for o in others}):
            console.print(line)
        console.print(f"the paper's claim {'holds' if claims['met'] else 'does not hold'} for this front")
    out.mkdir(parents=True, exist_ok=True)
    paths = [write_json({"front": front, "safety_sweep": sweep_summary, "single_objective": others,
                         "claims": claims, "trained_on": trained, "machines_warning": warning}, out / "pareto.json")]
    paths += front_figure(front, out, [(o["label"], o["vector_return"]) for o in others])
    paths += sweep_figure(sweep_summary, out)
    paths += hypervolume_figure(dirs, out, pooled=True)
    return paths
