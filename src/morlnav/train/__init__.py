"""Training: the compiled loop (:mod:`.loop`) and runs trained into their directories
(:mod:`.runner`). Configs and run directories are :mod:`morlnav.runs`'s."""

from morlnav.runs.config import ConfigError, RunConfig, build_config
from morlnav.train.runner import Snapshot, Trainer, train

__all__ = ["ConfigError", "RunConfig", "Snapshot", "Trainer", "build_config", "train"]
