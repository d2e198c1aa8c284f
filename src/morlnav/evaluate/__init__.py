"""Evaluation: a fixed, seeded suite per stage, no exploration noise (:mod:`.suite`), Pareto
fronts of multi-objective policies (:mod:`.pareto`), runs evaluated from their directories
(:mod:`.run`) and compared (:mod:`.compare`)."""

from morlnav.evaluate.pareto import training_front
from morlnav.evaluate.run import evaluate_front_run, evaluate_run, render_run
from morlnav.evaluate.suite import evaluate, format_table, run_suite, summarize, write_json

__all__ = ["evaluate", "evaluate_front_run", "evaluate_run", "format_table", "render_run", "run_suite", "summarize",
           "training_front", "write_json"]
