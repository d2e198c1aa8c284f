"""Learning agents, one readable file each: :mod:`.dqn`, :mod:`.ddpg`, :mod:`.td3`."""

from __future__ import annotations

from morlnav.agents import ddpg, dqn, td3
from morlnav.agents.base import Agent, AgentConfig

ALGORITHMS = {"dqn": dqn.make, "ddpg": ddpg.make, "td3": td3.make}


def make_agent(algo: str, cfg: AgentConfig) -> Agent:
    """The agent ``algo`` (one of :data:`ALGORITHMS`) built from ``cfg``."""
    if algo not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {algo!r}; valid: {', '.join(ALGORITHMS)}")
    return ALGORITHMS[algo](cfg)


__all__ = ["ALGORITHMS", "Agent", "AgentConfig", "make_agent"]
