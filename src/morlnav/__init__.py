"""morlnav: single- and multi-objective deep RL for TurtleBot3 navigation on a JAX simulator.

``import morlnav`` registers the Gymnasium ids (``morlnav/StageB-v0`` and friends, see
:mod:`morlnav.envs.registration`).

On import, JAX's CPU async dispatch is turned off (unless ``MORLNAV_ASYNC_DISPATCH=1``):
an environment steps one small computation at a time, and waiting for each on another
thread made a single env ~1.6x slower on 2 cores (docs/BENCHMARKS.md). JAX reads the flag
when it creates its CPU backend, so it has no effect if JAX already ran a computation.
"""

import os as _os

import jax as _jax

if _os.environ.get("MORLNAV_ASYNC_DISPATCH", "0") != "1":
    _jax.config.update("jax_cpu_enable_async_dispatch", False)

from morlnav.envs.nav_env import MONavEnv, NavEnv
from morlnav.envs.registration import env_ids, register_envs
from morlnav.envs.vector_env import MONavVectorEnv, NavVectorEnv
from morlnav.sim.params import EnvParams, make_params
from morlnav.sim.stage import Stage, StageError, available_stages, load_stage

__version__ = "0.1.0"
ENV_IDS = register_envs()

__all__ = [
    "ENV_IDS",
    "EnvParams",
    "MONavEnv",
    "MONavVectorEnv",
    "NavEnv",
    "NavVectorEnv",
    "Stage",
    "StageError",
    "__version__",
    "available_stages",
    "env_ids",
    "load_stage",
    "make_params",
    "register_envs",
]
