"""``morlnav pareto``: evaluate a multi-objective run's front, its safety sweep and the
single-objective agents on the same suite, and draw them (:mod:`.pareto_figures`)."""

from __future__ import annotations

from pathlib import Path

from morlnav.agents.preferences import safety_sweep, weight_grid
from morlnav.evaluate.pareto import dominance_margin, format_front_table, mean_points
from morlnav.evaluate.run import evaluate_front_run, evaluate_run
from morlnav.evaluate.suite import check_episodes
from morlnav.files import write_json
from morlnav.report.pareto_figures import front_figure, hypervolume_figure, sweep_figure
from morlnav.runs import read_config
from morlnav.runs.config import ConfigError, check_suite_size
from morlnav.runs.rundir import run_names
from morlnav.sim.rewards import OBJECTIVES


def check_request(run_dir, against, out_dir, grid: int, sweep: int, episodes: int) -> None:
    """Refuse a ``pareto`` request that cannot run, before anything is evaluated."""
    check_episodes(episodes)
    seeds = len(read_config(run_dir).seeds)
    check_suite_size(len(weight_grid(grid)), seeds, episodes, "--grid and --episodes")
    check_suite_size(len(safety_sweep(sweep)), seeds, episodes, "--sweep and --episodes")
    for d in against:
        read_config(d)
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} is a file, not a folder")


def pareto_report(run_dir, against, out_dir, *, grid: int = 3, sweep: int = 6, episodes: int = 50,
                  console=None) -> list[Path]:
    """Writes ``pareto.json`` (front, sweep, single-objective points and their dominance
    margins), ``front.png``, ``safety_sweep.png``, ``hypervolume_training.png`` (if the run
    logged one) and their CSVs into ``out_dir``; returns the paths."""
    check_request(run_dir, against, out_dir, grid, sweep, episodes)
    out = Path(out_dir)
    front = evaluate_front_run(run_dir, grid=grid, episodes=episodes)
    stage = front["run"]["trained_stage"]
    sweep_summary = evaluate_front_run(run_dir, safety_sweep(sweep), episodes=episodes)
    mean_front = mean_points(front)
    others = []
    names = run_names(against)
    algos = [read_config(d).algo for d in against]
    for d in against:
        s = evaluate_run(d, episodes, stage=stage)
        vec = [s["across_seeds"][f"return_{c}"]["mean"] for c in OBJECTIVES]
        label = s["run"]["algo"] + (" @ balanced" if "preference" in s else "")
        if algos.count(s["run"]["algo"]) > 1:
            label += f" [{names[str(d)]}]"  # two runs of one algorithm: told apart by their directories
        others.append({"run": str(d), "label": label, "vector_return": vec,
                       "success_rate": s["across_seeds"]["success_rate"],
                       "collision_rate": s["across_seeds"]["collision_rate"],
                       "dominance_margin": dominance_margin(mean_front, vec)})
    if console is not None:
        console.print(format_front_table(front))
        for o in others:
            verdict = "dominated or met by the front" if o["dominance_margin"] >= 0 else "not dominated"
            console.print(f"{o['label']} ({o['run']}): {verdict} (margin {o['dominance_margin']:+.4f})")
    out.mkdir(parents=True, exist_ok=True)
    paths = [write_json({"front": front, "safety_sweep": sweep_summary, "single_objective": others},
                        out / "pareto.json")]
    paths += front_figure(front, out, [(o["label"], o["vector_return"]) for o in others])
    paths += sweep_figure(sweep_summary, out)
    paths += hypervolume_figure([run_dir], out)
    return paths
