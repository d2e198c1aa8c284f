"""Evaluation: a fixed, seeded suite per stage, no exploration noise (:mod:`.suite`), and
runs evaluated from their directories (:mod:`.run`)."""

from morlnav.evaluate.run import evaluate_run, render_run
from morlnav.evaluate.suite import evaluate, format_table, run_suite, summarize, write_json

__all__ = ["evaluate", "evaluate_run", "format_table", "render_run", "run_suite", "summarize", "write_json"]
