"""Gymnasium ids for every shipped stage, registered on ``import morlnav``.

For a stage ``X`` (``A``, ``B``, ``empty``, ...): ``morlnav/StageX-v0`` (continuous
actions), ``morlnav/StageX-Discrete-v0`` (5 actions) and ``morlnav/MO-StageX-v0`` (vector
reward); ``empty`` becomes ``StageEmpty``. Each has a ``vector_entry_point`` for
``gymnasium.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")``.

The same three in MuJoCo (:mod:`morlnav.envs.mujoco_env`): ``morlnav/MuJoCo-StageX-v0``,
``morlnav/MuJoCo-StageX-Discrete-v0`` and ``morlnav/MO-MuJoCo-StageX-v0`` (vectorised by
Gymnasium's sync or async vector envs). Registering them needs no MuJoCo; making one
without the ``mujoco`` extra raises an ``ImportError`` naming it.
"""

from __future__ import annotations

import gymnasium as gym

from morlnav.sim.stage import available_stages

NAMESPACE = "morlnav"
ENGINES = ("jax", "mujoco")


def stage_id_name(stage: str) -> str:
    return "Stage" + stage[:1].upper() + stage[1:]


def env_ids(stage: str, engine: str = "jax") -> dict[str, str]:
    """The three registered ids of a stage, keyed ``continuous``, ``discrete`` and ``mo``;
    ``engine="mujoco"``: those of the MuJoCo world."""
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {', '.join(ENGINES)}; got {engine!r}")
    base = ("MuJoCo-" if engine == "mujoco" else "") + stage_id_name(stage)
    return {
        "continuous": f"{NAMESPACE}/{base}-v0",
        "discrete": f"{NAMESPACE}/{base}-Discrete-v0",
        "mo": f"{NAMESPACE}/MO-{base}-v0",
    }


def register_envs() -> list[str]:
    """Register every shipped stage's ids in both engines (idempotent). Returns the ids."""
    ids = []
    for stage in available_stages():
        for engine, module, single, multi, vector in (
                ("jax", "nav_env", "NavEnv", "MONavEnv", "NavVectorEnv"),
                ("mujoco", "mujoco_env", "MuJoCoNavEnv", "MOMuJoCoNavEnv", None)):
            names = env_ids(stage, engine)
            specs = [
                (names["continuous"], single, vector, {"stage": stage}, False),
                (names["discrete"], single, vector, {"stage": stage, "discrete": True}, False),
                # MO-Gymnasium disables the passive checker too: it expects a scalar reward.
                (names["mo"], multi, vector and "MO" + vector, {"stage": stage}, True),
            ]
            for env_id, cls, vec_cls, kwargs, no_checker in specs:
                if env_id not in gym.registry:
                    gym.register(
                        id=env_id,
                        entry_point=f"morlnav.envs.{module}:{cls}",
                        vector_entry_point=vec_cls and f"morlnav.envs.vector_env:{vec_cls}",
                        kwargs=kwargs,
                        disable_env_checker=no_checker,
                    )
                ids.append(env_id)
    return ids
