"""Any policy on the fixed evaluation suite, through the Gymnasium env.

:func:`evaluate_policy` plays the suite of :mod:`morlnav.evaluate.suite` with a policy that
need not be a morlnav agent: a plain callable ``obs -> action``, or a Stable-Baselines3-style
model with ``predict(obs, deterministic=True) -> (action, state)``. It runs one step at a
time through ``gymnasium.make("morlnav/Stage<X>-v0")`` (``morlnav/Stage<X>-Discrete-v0``
for a discrete policy; :class:`~morlnav.envs.nav_env.NavEnv` itself for a stage file).

**The same episodes.** Episode ``i`` is the suite's episode ``i``: the env is reset with
``options={"episode_key": suite_keys(params, episodes, suite_seed)[i]}``, which plays the
episode in the suite's key scheme (start, goal, heading and mover phases from the first
half of the key's split, the LiDAR noise of step ``t`` from ``fold_in(second half, t)``),
with the env's own ``params`` (stage, reward, dt, timeout, noise) defining the suite.

**The same metrics.** They are accumulated with the suite's own functions
(:func:`~morlnav.sim.episode.start_stats` with the start's clearance,
:func:`~morlnav.sim.episode.add_step`, :func:`~morlnav.evaluate.suite.add_motion`,
:func:`~morlnav.evaluate.suite.episode_metrics`) and summarised by
:func:`~morlnav.evaluate.suite.summarize`, so a policy scores here what it scores in
:func:`~morlnav.evaluate.suite.run_suite`, and :func:`~morlnav.evaluate.suite.format_table`
and the JSON read the same.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import jax
import numpy as np

from morlnav.envs.nav_env import N_DISCRETE, NavEnv
from morlnav.envs.registration import ENGINES, env_ids
from morlnav.evaluate.run import check_stage
from morlnav.evaluate.suite import (
    EPISODE_FIELDS,
    add_motion,
    check_episodes,
    episode_metrics,
    start_motion,
    suite_keys,
    suite_meta,
    summarize,
    write_json,
)
from morlnav.sim import core
from morlnav.sim.episode import add_step, start_stats
from morlnav.sim.outcomes import OUTCOME_NAMES
from morlnav.sim.stage import available_stages

# The env settings that define a suite besides its stage (NavEnv's keyword arguments).
ENV_SETTINGS = ("reward", "lidar_noise", "dt", "timeout", "random_mover_phase", "lidar_dropout", "scan_period",
                "action_delay", "scan_history", "scan_stride", "scan_motion")
_STEP_INFO = ("reward_components", "min_obstacle_dist", "linear_velocity", "angular_velocity")
INT_FIELDS = ("outcome", "steps")


def _brief(x, limit: int = 80) -> str:
    """A one-line description of ``x`` for an error message."""
    text = " ".join(repr(x).split())
    text = text if len(text) <= limit else text[:limit - 3] + "..."
    shape = getattr(x, "shape", None)
    return f"{type(x).__name__}{'' if shape is None else f' of shape {tuple(shape)}'} {text}"


def policy_function(policy) -> tuple[Callable, str]:
    """``(act, kind)``: ``act(obs)`` returns what ``policy`` returns for one observation
    (the action of ``predict(obs, deterministic=True)`` for a model that has ``predict``,
    else ``policy(obs)``), and ``kind`` is ``"predict"`` or ``"callable"``.

    Raises:
        TypeError: ``policy`` is neither callable nor has a ``predict`` method.
    """
    predict = getattr(policy, "predict", None)
    if callable(predict):
        def act(obs):
            out = predict(obs, deterministic=True)
            return out[0] if isinstance(out, tuple) and len(out) == 2 else _NotAPair(out)

        return act, "predict"
    if callable(policy):
        return policy, "callable"
    raise TypeError(f"policy must be a callable obs -> action or an object with a Stable-Baselines3-style "
                    f"predict(obs, deterministic=True) -> (action, state) method; got {_brief(policy)}")


class _NotAPair:
    """What ``predict`` returned when it was not an ``(action, state)`` pair."""

    def __init__(self, value):
        self.value = value


def _discrete(policy, discrete) -> bool:
    """``discrete`` as given, or read from ``policy.action_space`` (a Gymnasium space, as SB3
    models have); ``False`` when neither says."""
    space = getattr(policy, "action_space", None)
    known = isinstance(space, gym.spaces.Space)
    if discrete is None:
        return known and isinstance(space, gym.spaces.Discrete)
    if not isinstance(discrete, (bool, np.bool_)):
        raise TypeError(f"discrete must be True, False or None (read from policy.action_space); got {discrete!r}")
    if known and isinstance(space, gym.spaces.Discrete) != bool(discrete):
        raise ValueError(f"discrete={bool(discrete)} but the policy's action_space is {space}")
    return bool(discrete)


def make_suite_env(stage: str | Path = "B", *, discrete: bool = False, env_kwargs: dict | None = None,
                   engine: str = "jax") -> gym.Env:
    """The Gymnasium env the suite is played in: ``gymnasium.make`` of the stage's registered
    id (its ``-Discrete-`` id if ``discrete``; its ``MuJoCo-`` id for ``engine="mujoco"``)
    for a shipped stage, :class:`NavEnv` (or ``MuJoCoNavEnv``) for a stage file.
    ``env_kwargs``: any of :data:`ENV_SETTINGS` (NavEnv's defaults otherwise)."""
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {', '.join(ENGINES)}; got {engine!r}")
    check_stage(stage)
    kwargs = dict(env_kwargs or {})
    unknown = sorted(set(kwargs) - set(ENV_SETTINGS))
    if unknown:
        raise ValueError(f"unknown env setting {unknown[0]!r}; allowed: {', '.join(ENV_SETTINGS)}")
    if str(stage) in available_stages():
        return gym.make(env_ids(str(stage), engine)["discrete" if discrete else "continuous"], **kwargs)
    if engine == "mujoco":
        from morlnav.envs.mujoco_env import MuJoCoNavEnv

        return MuJoCoNavEnv(stage, discrete=discrete, **kwargs)
    return NavEnv(stage, discrete=discrete, **kwargs)


def _check_space(policy, env: gym.Env) -> None:
    space = getattr(policy, "action_space", None)
    if not isinstance(space, gym.spaces.Space):
        return
    ours = env.action_space
    same = (space.n == ours.n if isinstance(ours, gym.spaces.Discrete) else space.shape == ours.shape)
    if not same:
        raise ValueError(f"the policy's action_space {space} does not fit the env's {ours}")


def _env_action(raw, discrete: bool, episode: int, t: int):
    """The policy's output as an action of the env; ``ValueError`` naming the episode and step."""
    where = f"episode {episode}, step {t}"
    if isinstance(raw, _NotAPair):
        raise TypeError(f"policy.predict(obs, deterministic=True) must return (action, state), as "
                        f"Stable-Baselines3's does; at {where} it returned {_brief(raw.value)}")
    try:
        arr = np.asarray(raw)
    except (TypeError, ValueError):
        arr = np.asarray(None, object)
    if discrete:
        if (arr.size != 1 or arr.ndim > 1 or not np.issubdtype(arr.dtype, np.integer)
                or not 0 <= int(arr.reshape(())) < N_DISCRETE):
            raise ValueError(f"policy action at {where}: the discrete env takes an integer index in "
                             f"[0, {N_DISCRETE}); got {_brief(raw)}")
        return int(arr.reshape(()))
    if arr.shape != (2,) or not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
        raise ValueError(f"policy action at {where}: the continuous env takes 2 numbers (a0, a1 in [-1, 1]); "
                         f"got {_brief(raw)}")
    with np.errstate(over="ignore"):
        arr = arr.astype(np.float32)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"policy action at {where} is not finite (as float32): {_brief(raw)}")
    return arr


@jax.jit
def _accumulate(stats, motion, reward, info, old_pos, new_pos):
    """One step of the suite's accumulators (:func:`add_step`, :func:`add_motion`)."""
    return add_step(stats, reward, info, old_pos, new_pos), add_motion(motion, info)


def play_episode(env: gym.Env, act: Callable, discrete: bool, key, episode: int) -> dict:
    """Suite episode ``episode`` (key ``key``) in ``env``; its ``EPISODE_FIELDS``."""
    base = env.unwrapped
    obs, info = env.reset(options={"episode_key": key})
    stats, motion = start_stats(np.float32(info["min_obstacle_dist"])), start_motion()
    pos = base.state_dict()["pos"]
    for t in range(base.params.timeout_steps):  # the env truncates at timeout_steps
        obs, reward, terminated, truncated, info = env.step(_env_action(act(obs), discrete, episode, t))
        new_pos = base.state_dict()["pos"]
        step_info = {k: np.asarray(info[k], np.float32) for k in _STEP_INFO}
        stats, motion = _accumulate(stats, motion, np.float32(reward), step_info, pos, new_pos)
        pos = new_pos
        if terminated or truncated:
            break
    state = core.EnvState(**base.state_dict())
    return episode_metrics(base.params, state, stats, motion, OUTCOME_NAMES.index(info["outcome"]))


def episode_rows(results: list[list[dict]]) -> dict[str, np.ndarray]:
    """:func:`play_episode`'s results, ``results[seed][episode]``, as
    :func:`~morlnav.evaluate.suite.run_suite`'s ``{field: (S, E) array}``."""
    return {k: np.asarray([[r[k] for r in seed] for seed in results], np.int32 if k in INT_FIELDS else np.float32)
            for k in EPISODE_FIELDS}


def run_policy_suite(policy, stage: str | Path = "B", episodes: int = 100, *, discrete: bool | None = None,
                     suite_seed: int | None = None, env_kwargs: dict | None = None,
                     engine: str = "jax") -> dict[str, np.ndarray]:
    """Play the first ``episodes`` episodes of a stage's suite with ``policy`` through the
    Gymnasium env; the per-episode results of :func:`~morlnav.evaluate.suite.run_suite`.

    Arguments as :func:`evaluate_policy`.

    Returns:
        ``{field: (1, episodes) array}`` for ``EPISODE_FIELDS`` (one "seed": the policy),
        as :func:`~morlnav.evaluate.suite.run_suite` returns them.
    """
    rows, _ = _run(policy, stage, episodes, discrete, suite_seed, env_kwargs, engine)
    return rows


def _run(policy, stage, episodes, discrete, suite_seed, env_kwargs, engine="jax"):
    act, kind = policy_function(policy)
    episodes = check_episodes(episodes)
    discrete = _discrete(policy, discrete)
    env = make_suite_env(stage, discrete=discrete, env_kwargs=env_kwargs, engine=engine)  # before JAX starts
    try:
        _check_space(policy, env)
        params = env.unwrapped.params
        keys = np.asarray(suite_keys(params, episodes, suite_seed))
        results = [play_episode(env, act, discrete, keys[i], i) for i in range(episodes)]
    finally:
        env.close()
    rows = episode_rows([results])
    meta = suite_meta(params, episodes, suite_seed)
    about = {"kind": kind, "type": f"{type(policy).__module__}.{type(policy).__qualname__}",
             "env_id": env.spec.id if env.spec is not None else None, "discrete": discrete,
             "engine": engine}
    return rows, (meta, about)


def evaluate_policy(policy, stage: str | Path = "B", episodes: int = 100, *, discrete: bool | None = None,
                    suite_seed: int | None = None, env_kwargs: dict | None = None,
                    json_out: str | Path | None = None, engine: str = "jax") -> dict:
    """Evaluate any policy on the fixed evaluation suite of ``stage``, through the Gymnasium env.

    The episodes are exactly those of :func:`~morlnav.evaluate.suite.run_suite` (same starts,
    goals, headings, mover phases and per-step LiDAR noise) and the metrics are computed the
    same way, so an outside policy (e.g. trained with Stable-Baselines3) is compared with
    morlnav's agents on identical episodes.

    :param policy: a callable ``policy(obs) -> action``, ``obs`` a float32 NumPy array of shape
        ``(44,)`` (``(4 + 40 k,)`` with ``scan_history = k``), ``action`` two numbers in
        ``[-1, 1]`` (a continuous env; outside values are clipped) or an integer index in
        ``[0, 5)`` (a discrete env); or an object with a Stable-Baselines3-style
        ``predict(obs, deterministic=True) -> (action, state)`` method
        (``deterministic=True`` is always passed; a recurrent state is not fed back).
    :param stage: a shipped stage name (``"A"``, ``"B"``, ``"empty"``, ...) or a stage YAML path.
    :param episodes: the first ``episodes`` episodes of the suite (an integer >= 1).
    :param discrete: play the discrete env (``morlnav/Stage<X>-Discrete-v0``, 5 actions);
        ``None``: read it from ``policy.action_space`` if the policy has one (SB3 models do),
        else continuous.
    :param suite_seed: the suite's base seed; ``None`` for the stage's default.
    :param env_kwargs: env settings, any of ``reward``, ``lidar_noise``, ``dt``, ``timeout``,
        ``random_mover_phase``, ``lidar_dropout``, ``scan_period``, ``action_delay``,
        ``scan_history``, ``scan_stride`` (NavEnv's
        defaults otherwise, which are a run's defaults). They
        are part of the suite: compare runs evaluated with the same ones.
    :param json_out: also write the summary to this JSON file.
    :param engine: ``"jax"`` (the kinematic world) or ``"mujoco"`` (the same suite in MuJoCo
        with a wheeled TurtleBot3: ``morlnav/MuJoCo-Stage<X>-v0``; needs the ``mujoco`` extra).
    :return: the summary of :func:`~morlnav.evaluate.suite.summarize` (one "seed", the
        policy), with :func:`~morlnav.evaluate.suite.suite_meta` under ``"suite"`` and
        ``"policy"``: ``kind`` (``"predict"`` or ``"callable"``), ``type``, ``env_id`` and
        ``discrete``. Print it with :func:`~morlnav.evaluate.suite.format_table`.
    :raises TypeError: ``policy`` is neither callable nor has ``predict``, or ``predict``
        does not return a pair.
    :raises ValueError: a bad ``stage`` (a :class:`~morlnav.runs.ConfigError`), ``episodes``,
        ``suite_seed`` or env setting; an action of the wrong shape, type or range, or not
        finite (the message names the episode and the step).

    Example::

        from stable_baselines3 import PPO
        from morlnav.evaluate import evaluate_policy, format_table

        model = PPO.load("ppo_stage_b")
        summary = evaluate_policy(model, "B", episodes=100, json_out="ppo_B.json")
        rich.print(format_table(summary))
    """
    rows, (meta, about) = _run(policy, stage, episodes, discrete, suite_seed, env_kwargs, engine)
    summary = summarize(rows, meta)
    summary["policy"] = about
    if json_out is not None:
        write_json(summary, json_out)
    return summary


__all__ = ["ENV_SETTINGS", "episode_rows", "evaluate_policy", "make_suite_env", "play_episode", "policy_function",
           "run_policy_suite"]
