"""Learning agents, one readable file each, and the registry that names them.

Single-objective (the scalar reward): :mod:`.dqn`, :mod:`.ddpg`, :mod:`.td3`.
Multi-objective (the vector reward, one preference-conditioned model for every trade-off):
:mod:`.mo_td3`, :mod:`.mo_ddpg`, :mod:`.envelope_dqn`.

Each module declares its settings dataclass and an :class:`~morlnav.agents.base.Algorithm`
(``ALGORITHM``); registering it (one line below, or :func:`register` from your own code)
is all the rest of morlnav needs: configs, presets, training, evaluation and the command
line read the registry.
"""

from __future__ import annotations

import dataclasses

from morlnav.agents import ddpg, dqn, envelope_dqn, mo_ddpg, mo_td3, td3
from morlnav.agents.base import Agent, AgentSettings, Algorithm, MultiObjectiveSettings, with_preference
from morlnav.sim.core import OBS_SIZE

ALGORITHMS: dict[str, Algorithm] = {}


def register(algorithm: Algorithm, *, replace: bool = False) -> Algorithm:
    """Add ``algorithm`` to the registry under its name (``replace`` to redefine one)."""
    if not isinstance(algorithm, Algorithm):
        raise TypeError(f"register() takes an Algorithm; got {type(algorithm).__name__}")
    if algorithm.name in ALGORITHMS and not replace:
        raise ValueError(f"algorithm {algorithm.name!r} is registered already (pass replace=True to redefine it)")
    if algorithm.extends is not None and algorithm.extends not in ALGORITHMS:
        raise ValueError(f"algorithm {algorithm.name!r} extends {algorithm.extends!r}, which is not registered")
    if not (isinstance(algorithm.settings, type) and issubclass(algorithm.settings, AgentSettings)):
        raise TypeError(f"algorithm {algorithm.name!r}: settings must be an AgentSettings subclass")
    ALGORITHMS[algorithm.name] = algorithm
    return algorithm


def unregister(name: str) -> None:
    """Remove ``name`` from the registry (nothing happens if it is not there)."""
    ALGORITHMS.pop(name, None)


for _module in (dqn, ddpg, td3, mo_td3, mo_ddpg, envelope_dqn):
    register(_module.ALGORITHM)


def get_algorithm(name: str) -> Algorithm:
    """The registered algorithm ``name``; ``ValueError`` listing the registered ones."""
    if name not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {name!r}; valid: {', '.join(ALGORITHMS)}")
    return ALGORITHMS[name]


def multi_objective_names() -> tuple[str, ...]:
    """The registered multi-objective algorithms."""
    return tuple(n for n, a in ALGORITHMS.items() if a.multi_objective)


def settings_for(name: str, settings=None):
    """``settings`` as an instance of ``name``'s settings class: ``None`` gives its defaults;
    an instance of a class whose fields it has (e.g. the shared :class:`AgentSettings`) is
    extended with its defaults."""
    cls = get_algorithm(name).settings
    if settings is None or type(settings) is cls:
        return cls() if settings is None else settings
    theirs = {f.name for f in dataclasses.fields(settings)}
    ours = {f.name for f in dataclasses.fields(cls)}
    if not theirs <= ours:
        extra = ", ".join(sorted(theirs - ours))
        raise TypeError(f"{type(settings).__name__} has settings that {name} does not ({extra})")
    return cls(**{k: getattr(settings, k) for k in theirs})


def make_agent(name: str, settings=None, obs_size: int = OBS_SIZE, n_movers: int = 0) -> Agent:
    """The agent ``name`` (a registered algorithm) built from ``settings`` (see
    :func:`settings_for`) for observations of ``obs_size`` values (44, the reference's; an
    env's ``params.observation_size`` with ``scan_history > 1``) on a stage of ``n_movers``
    movers (what a privileged critic sees: ``agent.critic_movers``)."""
    algorithm = get_algorithm(name)
    settings = settings_for(name, settings)
    kwargs = {}
    if obs_size != OBS_SIZE:  # an algorithm registered before observations could grow takes none
        kwargs["obs_size"] = obs_size
    if getattr(settings, "critic_movers", False) and n_movers:
        kwargs["n_movers"] = n_movers
    return algorithm.make(settings, **kwargs)


__all__ = ["ALGORITHMS", "Agent", "AgentSettings", "Algorithm", "MultiObjectiveSettings", "get_algorithm",
           "make_agent", "multi_objective_names", "register", "settings_for", "unregister", "with_preference"]
