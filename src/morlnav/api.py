"""The Python API with everything wired: what the command line calls.

:func:`train` is :func:`morlnav.train.train` with the Pareto evaluation during training
(``train.pareto_every``, for multi-objective runs) handed in as its ``front_fn``; the rest
is re-exported from the layers below (configs and run directories from :mod:`morlnav.runs`,
evaluation from :mod:`morlnav.evaluate`, figures from :mod:`morlnav.report`).

    from morlnav import api
    cfg = api.build_config("mo-td3", "B", episodes=400, seeds=[0, 1])
    api.train(cfg, "runs/mo-td3_B")
    api.evaluate_run("runs/mo-td3_B", weights="safety")
    api.evaluate_policy(sb3_model, "B")  # any policy, on the same suite (morlnav.evaluate.external)
    api.run_experiment(api.load_spec("paper"), "runs/paper")  # a grid (morlnav.experiment)
    api.write_report("runs/paper")  # its report: runs/paper/report/index.html, report.md, results.tex
    api.run_study("studies/td3_B", api.make_request("td3", "B", seeds=3), trials=20)  # a study (morlnav.tune)
"""

from __future__ import annotations

from pathlib import Path

from morlnav.evaluate import evaluate_front_run, evaluate_policy, evaluate_run, render_run, training_front
from morlnav.evaluate.compare import compare_runs
from morlnav.experiment import load_spec, run_experiment
from morlnav.report.experiment_report import write_report
from morlnav.report.figures import plot_runs
from morlnav.report.pareto_report import pareto_report
from morlnav.runs import ConfigError, RunConfig, build_config, load_policy, parse_set, read_config
from morlnav.train import runner
from morlnav.tune import make_request, run_study


def train(cfg: RunConfig, run_dir: str | Path, *, resume: bool = False, force: bool = False, progress: bool = True,
          progress_fn=None) -> Path:
    """Train ``cfg`` into ``run_dir`` (:func:`morlnav.train.train`), with the Pareto
    evaluation of a multi-objective run wired in."""
    front_fn = training_front if cfg.train.pareto_every else None
    return runner.train(cfg, run_dir, resume=resume, force=force, progress=progress, front_fn=front_fn,
                        progress_fn=progress_fn)


__all__ = ["ConfigError", "RunConfig", "build_config", "compare_runs", "evaluate_front_run", "evaluate_policy",
           "evaluate_run", "load_policy", "load_spec", "make_request", "pareto_report", "parse_set", "plot_runs",
           "read_config", "render_run", "run_experiment", "run_study", "train", "write_report"]
