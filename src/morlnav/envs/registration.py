"""Gymnasium ids for every shipped stage, registered on ``import morlnav``.

For a stage ``X`` (``A``, ``B``, ``empty``, ...): ``morlnav/StageX-v0`` (continuous
actions), ``morlnav/StageX-Discrete-v0`` (5 actions) and ``morlnav/MO-StageX-v0`` (vector
reward); ``empty`` becomes ``StageEmpty``. Each has a ``vector_entry_point`` for
``gymnasium.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")``.
"""

from __future__ import annotations

import gymnasium as gym

from morlnav.sim.stage import available_stages

NAMESPACE = "morlnav"


def stage_id_name(stage: str) -> str:
    return "Stage" + stage[:1].upper() + stage[1:]


def env_ids(stage: str) -> dict[str, str]:
    """The three registered ids of a stage, keyed ``continuous``, ``discrete`` and ``mo``."""
    base = stage_id_name(stage)
    return {
        "continuous": f"{NAMESPACE}/{base}-v0",
        "discrete": f"{NAMESPACE}/{base}-Discrete-v0",
        "mo": f"{NAMESPACE}/MO-{base}-v0",
    }


def register_envs() -> list[str]:
    """Register every shipped stage's ids (idempotent). Returns the ids."""
    ids = []
    for stage in available_stages():
        names = env_ids(stage)
        specs = [
            (names["continuous"], "NavEnv", "NavVectorEnv", {"stage": stage}, False),
            (names["discrete"], "NavEnv", "NavVectorEnv", {"stage": stage, "discrete": True}, False),
            # MO-Gymnasium disables the passive checker too: it expects a scalar reward.
            (names["mo"], "MONavEnv", "MONavVectorEnv", {"stage": stage}, True),
        ]
        for env_id, cls, vec_cls, kwargs, no_checker in specs:
            if env_id not in gym.registry:
                gym.register(
                    id=env_id,
                    entry_point=f"morlnav.envs.nav_env:{cls}",
                    vector_entry_point=f"morlnav.envs.vector_env:{vec_cls}",
                    kwargs=kwargs,
                    disable_env_checker=no_checker,
                )
            ids.append(env_id)
    return ids
