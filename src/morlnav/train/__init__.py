"""Training: configs and presets (:mod:`.config`), the compiled loop (:mod:`.loop`), runs on
disk with logs, checkpoints and resume (:mod:`.runner`)."""

from morlnav.train.config import ConfigError, RunConfig, build_config
from morlnav.train.runner import load_policy, train

__all__ = ["ConfigError", "RunConfig", "build_config", "load_policy", "train"]
