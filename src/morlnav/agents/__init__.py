"""Learning agents, one readable file each.

Single-objective (the scalar reward): :mod:`.dqn`, :mod:`.ddpg`, :mod:`.td3`.
Multi-objective (the vector reward, one preference-conditioned model for every trade-off):
:mod:`.mo_td3`, :mod:`.mo_ddpg`, :mod:`.envelope_dqn`.
"""

from __future__ import annotations

from morlnav.agents import ddpg, dqn, envelope_dqn, mo_ddpg, mo_td3, td3
from morlnav.agents.base import Agent, AgentConfig, with_preference

ALGORITHMS = {"dqn": dqn.make, "ddpg": ddpg.make, "td3": td3.make,
              "mo-td3": mo_td3.make, "mo-ddpg": mo_ddpg.make, "envelope-dqn": envelope_dqn.make}
# The single-objective algorithm each multi-objective one extends (its preset settings apply first).
BASE_ALGORITHM = {"mo-td3": "td3", "mo-ddpg": "ddpg", "envelope-dqn": "dqn"}
MULTI_OBJECTIVE = tuple(BASE_ALGORITHM)


def make_agent(algo: str, cfg: AgentConfig) -> Agent:
    """The agent ``algo`` (one of :data:`ALGORITHMS`) built from ``cfg``."""
    if algo not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {algo!r}; valid: {', '.join(ALGORITHMS)}")
    return ALGORITHMS[algo](cfg)


__all__ = ["ALGORITHMS", "BASE_ALGORITHM", "MULTI_OBJECTIVE", "Agent", "AgentConfig", "make_agent",
           "with_preference"]
