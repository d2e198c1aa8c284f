"""The run directory: where training, evaluation and reporting meet.

- :mod:`.config`: a run's config (the settings of its algorithm, presets, ``--set``);
- :mod:`.rundir`: the directory, the rules for new / ``--force`` / ``--resume``, the lock;
- :mod:`.logs`: ``episodes.csv`` and ``pareto.csv``;
- :mod:`.checkpoint`: the training carry, atomic, SHA-256, keep-N, recovery;
- :mod:`.policy`: the small policy file beside each checkpoint, :func:`load_policy`.
"""

from morlnav.runs.checkpoint import CheckpointError
from morlnav.runs.config import (
    PRESETS,
    ConfigError,
    EnvConfig,
    RunConfig,
    TrainConfig,
    build_config,
    config_from_dict,
    env_params,
    parse_set,
)
from morlnav.runs.logs import EPISODE_COLUMNS, PARETO_COLUMNS, WEIGHT_COLUMNS, episode_columns
from morlnav.runs.policy import RunWarning, load_policy, load_pooled_policy
from morlnav.runs.rundir import RunLock, RunLockedError, plan_run, read_config, write_config

__all__ = ["EPISODE_COLUMNS", "PARETO_COLUMNS", "PRESETS", "WEIGHT_COLUMNS", "CheckpointError", "ConfigError",
           "EnvConfig", "RunConfig", "RunLock", "RunLockedError", "RunWarning", "TrainConfig", "build_config",
           "config_from_dict", "env_params", "episode_columns", "load_policy", "load_pooled_policy", "parse_set",
           "plan_run", "read_config", "write_config"]
