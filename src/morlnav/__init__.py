"""morlnav: single- and multi-objective deep RL for TurtleBot3 navigation on a JAX simulator.

``import morlnav`` registers the Gymnasium ids (``morlnav/StageB-v0`` and friends, see
:mod:`morlnav.envs.registration`) and changes no process-wide setting: JAX's config is as
it was, and its backend is not started. The single Gymnasium env asks for JAX's
synchronous CPU dispatch when it is made (:func:`morlnav.envs.dispatch.prefer_synchronous_dispatch`).
"""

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
