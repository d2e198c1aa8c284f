"""Hyperparameter studies (``morlnav tune``): Optuna's TPE sampler and median pruning over
trials that are runs on the experiment backends.

- :mod:`.space`: the search space per algorithm, as YAML (shipped ones in ``spaces/``);
- :mod:`.study`: the study in SQLite beside its trials' runs, resumable; the best settings
  as a preset section.
"""

from morlnav.tune.space import Dimension, load_space, parse_space
from morlnav.tune.study import (
    StudyRequest,
    baseline_params,
    best,
    make_request,
    open_study,
    preset_section,
    run_study,
    set_options,
    summary_lines,
)

__all__ = ["Dimension", "StudyRequest", "baseline_params", "best", "load_space", "make_request", "open_study",
           "parse_space", "preset_section", "run_study", "set_options", "summary_lines"]
