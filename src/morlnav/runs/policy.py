"""Policy files: the trained greedy policy of every seed, without replay or optimiser state.

Beside every checkpoint a run writes ``policies/policy-EEEEEEEE.npz`` (kilobytes, where a
checkpoint with its replay buffer takes up to hundreds of MB): the policy parameters of
every seed (leading seed axis) and, as JSON, what is needed to act with them: the
algorithm and its settings (hence the network), the run's config, the observation size,
the action mapping (the five discrete actions, or ``v = (a0 + 1) / 2 * v_max``,
``omega = a1 * w_max``), the objectives and the preference dimension of a multi-objective
policy, and the file format's version. ``latest.json`` records its name and SHA-256.

:func:`load_policy` reads a run's newest policy file and nothing else. A run written before
policy files existed falls back to its checkpoint; a missing or corrupt policy file falls
back to an intact checkpoint too, saying so (a :class:`RunWarning`), and is an error naming
the file when there is none.
"""

from __future__ import annotations

import dataclasses
import json
import warnings
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from morlnav.agents.base import first_env_state
from morlnav.files import atomic_write, stale_temporaries
from morlnav.runs import checkpoint as ckpt
from morlnav.runs.config import ConfigError, RunConfig, config_diff, config_from_dict, observation_size, run_agent
from morlnav.runs.rundir import POLICIES, read_config
from morlnav.sim.core import DISCRETE_ACTIONS
from morlnav.sim.params import V_MAX, W_MAX
from morlnav.sim.rewards import OBJECTIVES

POLICY_DIR = POLICIES
FORMAT = 1
META_KEY = "__policy__"


class RunWarning(UserWarning):
    """Something about a run that the user should know (a fallback, a recovery); work goes on."""


def policy_name(episodes: int) -> str:
    return f"policy-{episodes:08d}.npz"


def _agent_template(agent, n_seeds: int, num_envs: int = 1):
    """The agent states of a checkpoint: a seed axis, and with several environments per
    seed an environment axis on the ``episode_state`` fields (as the training loop keeps them)."""
    one = jax.eval_shape(agent.init, jax.random.PRNGKey(0))
    if num_envs > 1 and agent.episode_state:
        one = one._replace(**{f: jax.ShapeDtypeStruct((num_envs, *getattr(one, f).shape), getattr(one, f).dtype)
                              for f in agent.episode_state})
    return jax.tree.map(lambda x: jax.ShapeDtypeStruct((n_seeds, *x.shape), x.dtype), one)


def _policy_template(agent, n_seeds: int):
    one = jax.eval_shape(lambda k: agent.policy_params(agent.init(k)), jax.random.PRNGKey(0))
    return jax.tree.map(lambda x: jax.ShapeDtypeStruct((n_seeds, *x.shape), x.dtype), one)


def describe(cfg: RunConfig, agent) -> dict[str, Any]:
    """What a policy file says about how to act with its parameters."""
    if agent.discrete:
        actions = {"kind": "discrete", "table": np.asarray(DISCRETE_ACTIONS).tolist(),
                   "mapping": "index i -> normalised action table[i] -> v = (a0 + 1) / 2 * v_max, omega = a1 * w_max"}
    else:
        actions = {"kind": "continuous", "mapping": "v = (a0 + 1) / 2 * v_max, omega = a1 * w_max"}
    multi = agent.objectives > 1
    return {"format": FORMAT, "algo": cfg.algo, "episodes": cfg.episodes, "seeds": list(cfg.seeds),
            "observation_size": observation_size(cfg.env), "actions": {**actions, "v_max": V_MAX, "w_max": W_MAX},
            "objectives": list(OBJECTIVES) if multi else [], "preference_dim": len(OBJECTIVES) if multi else 0,
            "config": cfg.to_dict()}


def save_policy(run_dir: Path, cfg: RunConfig, agent, policy_params, keep: int) -> tuple[Path, str]:
    """Write the policy after ``cfg.episodes`` episodes; keep the newest ``keep``. Returns
    the path and its SHA-256."""
    folder = Path(run_dir) / POLICY_DIR
    flat, _ = jax.tree_util.tree_flatten_with_path(policy_params)
    meta = {**describe(cfg, agent), "leaves": [jax.tree_util.keystr(p) for p, _ in flat]}
    arrays = {f"leaf{i:04d}": np.asarray(x) for i, (_, x) in enumerate(flat)}
    arrays[META_KEY] = np.array(json.dumps(meta))
    path = folder / policy_name(cfg.episodes)
    atomic_write(path, lambda f: np.savez(f, **arrays), durable=True)
    prune_policies(run_dir, keep=keep, newest=path.name)
    return path, ckpt.sha256(path)


def prune_policies(run_dir: Path, *, keep: int | None = None, newest: str | None = None,
                   after: int | None = None) -> None:
    """Delete policy files: all but the newest ``keep``, those of more than ``after``
    episodes (written after the checkpoint a run resumes from), and stale temporaries."""
    folder = Path(run_dir) / POLICY_DIR
    if not folder.is_dir():
        return
    files = sorted(folder.glob("policy-*.npz"))
    doomed = []
    if after is not None:
        doomed += [p for p in files if ckpt.episodes_of(p) is None or ckpt.episodes_of(p) > after]
    if keep is not None and keep > 0:
        doomed += [p for p in files[:-keep] if p.name != newest]
    for p in {*doomed, *stale_temporaries(folder)}:
        p.unlink(missing_ok=True)


def read_policy(path: Path, sha256: str | None = None):
    """``(cfg, agent, policy_params)`` from one policy file (``sha256``: check it too)."""
    if not path.is_file():
        raise ckpt.CheckpointError(f"policy file {path} is missing")
    if sha256 is not None and ckpt.sha256(path) != sha256:
        raise ckpt.CheckpointError(f"policy file {path} is corrupt (its SHA-256 does not match latest.json)")
    try:
        with np.load(path) as data:
            meta = json.loads(str(data[META_KEY]))
            leaves = [data[f"leaf{i:04d}"] for i in range(len(meta["leaves"]))]
    except Exception as exc:
        raise ckpt.CheckpointError(f"policy file {path} cannot be read ({exc!r})") from exc
    if meta.get("format") != FORMAT:
        raise ckpt.CheckpointError(f"policy file {path} has format {meta.get('format')!r}; this morlnav reads {FORMAT}")
    try:
        cfg = config_from_dict(meta["config"], where=str(path))
    except ConfigError as exc:
        raise ckpt.CheckpointError(f"policy file {path}: {exc}") from exc
    agent = run_agent(cfg)
    template = _policy_template(agent, len(cfg.seeds))
    flat, treedef = jax.tree_util.tree_flatten(template)
    if len(flat) != len(leaves) or any(x.shape != t.shape for x, t in zip(leaves, flat, strict=True)):
        raise ckpt.CheckpointError(f"policy file {path} does not match its algorithm's network ({cfg.algo})")
    params = jax.tree_util.tree_unflatten(treedef, [jnp.asarray(x) for x in leaves])
    return cfg, agent, params


def agent_states_from_checkpoint(run_dir: str | Path, cfg: RunConfig | None = None,
                                 record: dict[str, Any] | None = None):
    """``(cfg, agent, states)`` from a checkpoint (the newest, or ``record``'s): the whole agent
    state of every seed (leading seed axis; critics and targets too, for diagnosis), each
    seed's episode fields those of its first environment. ``cfg`` defaults to the run's."""
    cfg = read_config(Path(run_dir)) if cfg is None else cfg
    ckpt_dir = Path(run_dir) / "checkpoints"
    record = ckpt.latest(ckpt_dir) if record is None else record
    if record is None:
        raise ckpt.CheckpointError(f"no checkpoint in {ckpt_dir}")
    agent = run_agent(cfg)
    template = _agent_template(agent, len(cfg.seeds), cfg.train.num_envs)
    n = len(jax.tree_util.tree_leaves(template))
    state, record = ckpt.load(ckpt_dir, template, adapt=lambda rec, leaves: leaves[:n], record=record)
    cfg = dataclasses.replace(cfg, episodes=int(record["episodes"]))
    state = jax.tree.map(jnp.asarray, state)
    if cfg.train.num_envs > 1:  # the environment axis follows the seed axis
        state = first_env_state(agent, state, axis=1)
    return cfg, agent, state


def policy_from_checkpoint(run_dir: Path, cfg: RunConfig, record: dict[str, Any] | None = None):
    """``(cfg, agent, policy_params)`` from a checkpoint (the newest, or ``record``'s): the
    agent states lead the carry, whatever its layout, so only they are read."""
    cfg, agent, state = agent_states_from_checkpoint(run_dir, cfg, record)
    return cfg, agent, jax.vmap(agent.policy_params)(state)


def load_policy(run_dir: str | Path):
    """The trained greedy policy of a run: ``(cfg, agent, policy_params)``, the parameters
    with a leading seed axis (one per trained seed), from its newest policy file;
    ``cfg.episodes`` is the number of episodes the policy has trained.

    Falls back to the checkpoint (see the module docstring).
    """
    run_dir = Path(run_dir)
    ckpt_dir = run_dir / "checkpoints"
    try:
        record = ckpt.latest(ckpt_dir)
    except ckpt.CheckpointError:
        record = None  # corrupt: the policy files still say which is newest
    if record is None:
        newest = sorted((run_dir / POLICY_DIR).glob("policy-*.npz"))
        if newest:
            return read_policy(newest[-1])
        return policy_from_checkpoint(run_dir, read_config(run_dir))
    if "policy" not in record:  # a run made before policy files
        return policy_from_checkpoint(run_dir, read_config(run_dir), record)
    path = run_dir / POLICY_DIR / record["policy"]
    try:
        return read_policy(path, record.get("policy_sha256"))
    except ckpt.CheckpointError as policy_error:
        try:
            out = policy_from_checkpoint(run_dir, read_config(run_dir), record)
        except (ckpt.CheckpointError, ConfigError) as exc:
            raise ckpt.CheckpointError(f"{policy_error}; and the checkpoint cannot stand in for it: {exc}") from exc
        warnings.warn(f"{policy_error}; using the policy in checkpoint {ckpt_dir / record['file']} instead",
                      RunWarning, stacklevel=2)
        return out


def load_pooled_policy(run_dirs):
    """The trained greedy policies of runs of one cell trained apart (seeds 0-4, then 5-9),
    as one run of all their seeds: ``(cfg, agent, policy_params)``, the seeds in the runs'
    order. :class:`ConfigError` unless every run is the first's but for its seeds (the
    episodes their policies trained included) and no seed is in two runs."""
    dirs = [Path(d) for d in run_dirs]
    if not dirs:
        raise ConfigError("no run to pool: give one run directory or more")
    loaded = [load_policy(d) for d in dirs]
    if len(loaded) == 1:
        return loaded[0]
    cfg, agent, _ = loaded[0]
    base = {**cfg.to_dict(), "seeds": None}
    owner: dict[int, Path] = {}
    for d, (other, _, _) in zip(dirs, loaded, strict=True):
        if diff := config_diff(base, {**other.to_dict(), "seeds": None}):
            diff.sort(key=lambda item: "." in item.split(":")[0])  # algo, episodes, preset before a section's
            more = f" and {len(diff) - 3} more" if len(diff) > 3 else ""
            raise ConfigError(f"cannot pool {dirs[0]} with {d}: they differ in {'; '.join(diff[:3])}{more} (the "
                              "first's value first); pooled runs may differ in their seeds alone")
        for s in other.seeds:
            if s in owner:
                raise ConfigError(f"cannot pool {d} with {owner[s]}: seed {s} is in both; pooled runs need "
                                  "seeds of their own")
            owner[s] = d
    params = jax.tree.map(lambda *xs: jnp.concatenate(xs, axis=0), *(p for _, _, p in loaded))
    return dataclasses.replace(cfg, seeds=tuple(owner)), agent, params
