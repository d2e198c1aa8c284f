"""Evaluation: a fixed, seeded suite per stage, no exploration noise (:mod:`.suite`), the
same suite for any policy through the Gymnasium env (:mod:`.external`), Pareto fronts of
multi-objective policies (:mod:`.pareto`), runs evaluated from their directories
(:mod:`.run`) and compared (:mod:`.compare`)."""

from morlnav.evaluate.external import evaluate_policy, run_policy_suite
from morlnav.evaluate.pareto import training_front
from morlnav.evaluate.run import evaluate_front_run, evaluate_run, render_run
from morlnav.evaluate.suite import evaluate, format_table, run_suite, summarize, write_json

__all__ = ["evaluate", "evaluate_front_run", "evaluate_policy", "evaluate_run", "format_table", "render_run",
           "run_policy_suite", "run_suite", "summarize", "training_front", "write_json"]
