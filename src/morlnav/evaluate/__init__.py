"""Evaluation: a fixed, seeded suite per stage, no exploration noise (:mod:`.suite`), and
runs evaluated from their directories (:mod:`.run`)."""

from morlnav.evaluate.suite import evaluate, format_table, run_suite, summarize, write_json

__all__ = ["evaluate", "format_table", "run_suite", "summarize", "write_json"]
