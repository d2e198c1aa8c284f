"""A run's configuration: typed sections, presets as YAML in the package, ``--set`` overrides.

A run's config has the run itself (``algo``, ``preset``, ``episodes``, ``seeds``), ``env``
(:class:`EnvConfig`), ``agent`` (the algorithm's own settings class, e.g.
:class:`~morlnav.agents.td3.TD3Settings`) and ``train`` (:class:`TrainConfig`). It is
resolved as: the settings classes' defaults, then the preset's ``common`` section, then
its section for the algorithm (for one that extends another, e.g. ``mo-td3``, first the
section of the one it extends), then ``--set`` overrides. Each value is checked against
its field (type, bounds, choices: :mod:`morlnav.settings`); a key the algorithm does not
have is an error naming it and the algorithms that do.

The stage is resolved once, when the config is built: a shipped name stays a name, a file
becomes its absolute path (so the run works from any folder later), and the SHA-256 of the
stage's content is kept beside it (``stage_sha256``), so that resuming in a world that
has changed is refused.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from morlnav.agents import ALGORITHMS, Agent, get_algorithm, make_agent, multi_objective_names
from morlnav.agents.base import max_updates_per_step
from morlnav.settings import ConfigError, as_dict, check, coerce, field_types, nearest, setting
from morlnav.sim.params import (
    MAX_ACTION_DELAY,
    MAX_EPISODE_STEPS,
    MAX_SCAN_HISTORY,
    MAX_SCAN_PERIOD,
    MAX_SCAN_STRIDE,
    MAX_SUBSTEP_TRAVEL,
    MAX_SUBSTEPS,
    N_BEAMS,
    REWARD_VARIANTS,
    SCAN_MOTIONS,
    V_MAX,
    make_params,
)
from morlnav.sim.params import observation_size as observation_values
from morlnav.sim.rewards import N_OBJECTIVES
from morlnav.sim.stage import Stage, StageError, available_stages, load_stage

PRESETS = ("reference", "tuned")
MAX_SEED = 2**31 - 1  # seeds are int32 in the compiled loop
MAX_CHUNK_STEPS = 100_000
# The most suite episodes evaluated in one batch (preferences x seeds x episodes); beyond it the
# batch would need tens of GB (about 20 kB per episode while it runs).
MAX_SUITE_EPISODES = 200_000

# Keys of the one flat agent section that morlnav wrote before each algorithm had its own
# settings: a config.yaml of that time lists them all, for every algorithm; reading it back,
# those the algorithm does not have are dropped.
LEGACY_AGENT_KEYS = frozenset({
    "hidden", "batch_size", "buffer_size", "gamma", "lr", "actor_lr", "weight_decay", "max_grad_norm", "tau",
    "warmup_steps", "train_every", "gradient_steps", "reward_scale", "component_scale", "relabel_weights",
    "homotopy_steps", "target_update_every", "eps_start", "eps_decay", "eps_end", "dqn_loss", "double_dqn",
    "critic_loss", "exploration", "ou_theta", "ou_sigma", "noise_sigma", "target_noise", "target_noise_clip",
    "policy_delay"})


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """The simulator settings (see :func:`morlnav.make_params`)."""

    stage: str = setting("B")  # a shipped stage name, or a stage file (its absolute path once resolved)
    reward: str = setting("paper", choices=REWARD_VARIANTS)
    dt: float = setting(0.1, gt=0.0, le=MAX_SUBSTEPS * MAX_SUBSTEP_TRAVEL / V_MAX)
    timeout: float = setting(50.0, gt=0.0)
    lidar_noise: float = setting(0.01, ge=0.0)
    random_mover_phase: bool = setting(True)
    # Sim-to-real options (docs/DEPLOY.md); the defaults are the world without them.
    lidar_dropout: float = setting(0.0, ge=0.0, le=0.99)  # probability a beam reads invalid
    scan_period: int = setting(1, ge=1, le=MAX_SCAN_PERIOD)  # control steps between LiDAR refreshes
    action_delay: int = setting(0, ge=0, le=MAX_ACTION_DELAY)  # control steps from command to effect
    # Scans per observation (1: the reference's 44 values; k: the k - 1 previous scans follow,
    # which show the movers' motion).
    scan_history: int = setting(1, ge=1, le=MAX_SCAN_HISTORY)
    scan_stride: int = setting(1, ge=1, le=MAX_SCAN_STRIDE)  # control steps between those scans
    # What those scans show: as read, or each beam's change since, seen from today's pose.
    scan_motion: str = setting("scans", choices=SCAN_MOTIONS)


MAX_UPDATES_PER_STEP = 1024  # batches sampled per step of a seed: ceil(num_envs / train_every) * gradient_steps


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """How the loop runs and records."""

    num_envs: int = setting(1, ge=1, le=4096)  # environments per seed, stepped together
    checkpoint_every: int = setting(100, ge=1)  # episodes between checkpoints (and CSV flushes)
    chunk_steps: int = setting(1000, ge=1, le=MAX_CHUNK_STEPS)  # environment steps per compiled chunk
    timeout_terminal: bool = setting(False)  # True: the reference code's (timeouts not bootstrapped)
    tensorboard: bool = setting(True)
    keep_checkpoints: int = setting(2, ge=1)
    # Multi-objective: the Pareto evaluation during training (pareto.csv).
    pareto_every: int = setting(0, ge=0, note="0: off")  # episodes between evaluations
    pareto_grid: int = setting(2, ge=1)  # partitions of the weights grid (2: 10 preferences)
    pareto_episodes: int = setting(20, ge=1)  # suite episodes per preference and seed


# Settings a resume may change: how many checkpoints and policy files are kept (the next save
# prunes to the new count). Everything else changes the run's learning or its logs.
RESUMABLE_WITH_ANOTHER = ("train.keep_checkpoints",)


@dataclasses.dataclass(frozen=True)
class RunConfig:
    algo: str
    preset: str
    episodes: int
    seeds: tuple[int, ...]
    env: EnvConfig
    agent: Any  # the algorithm's settings (an AgentSettings subclass)
    train: TrainConfig
    stage_sha256: str | None = None  # of the stage's content; None in runs made before it was kept

    @property
    def multi_objective(self) -> bool:
        return get_algorithm(self.algo).multi_objective

    def to_dict(self) -> dict[str, Any]:
        return {"algo": self.algo, "preset": self.preset, "episodes": self.episodes, "seeds": list(self.seeds),
                "stage_sha256": self.stage_sha256, "env": as_dict(self.env), "agent": as_dict(self.agent),
                "train": as_dict(self.train)}

    def comparable(self) -> dict[str, Any]:
        """Everything that must match to resume: all but the episode count (it may grow) and
        :data:`RESUMABLE_WITH_ANOTHER`, which change what is kept on disk, not what is learnt."""
        d = self.to_dict()
        d.pop("episodes")
        for dotted in RESUMABLE_WITH_ANOTHER:
            section, key = dotted.split(".")
            d[section].pop(key, None)
        return d


def section_classes(algo: str) -> dict[str, type]:
    """The settings class of each section of ``algo``'s config."""
    return {"env": EnvConfig, "agent": get_algorithm(algo).settings, "train": TrainConfig}


def all_keys(algo: str) -> list[str]:
    """Every ``section.key`` that ``algo`` takes."""
    return [f"{s}.{k}" for s, cls in section_classes(algo).items() for k in field_types(cls)]


def algorithms_with(key: str) -> list[str]:
    """The registered algorithms that have the setting ``section.key``."""
    return [name for name in ALGORITHMS if key in all_keys(name)]


def _unknown(algo: str, key: str, where: str) -> ConfigError:
    if "." not in key:  # a bare key: the section that has it elsewhere
        full = sorted({k for name in ALGORITHMS for k in all_keys(name) if k.split(".", 1)[1] == key})
        key = full[0] if len(full) == 1 else key
    owners = algorithms_with(key)
    if owners:
        return ConfigError(f"{key!r} is not a setting of {algo}{where}; the algorithms that have it: "
                           f"{', '.join(owners)}")
    valid = all_keys(algo)
    return ConfigError(f"unknown setting {key!r}{where}{nearest(key, valid)} (valid: {', '.join(valid)})")


def apply_settings(algo: str, sections: dict[str, dict[str, Any]], settings: dict[str, Any],
                   where: str = "") -> None:
    """Merge ``{"section.key" or "key": value}`` into ``sections`` (in place), each value
    coerced to its field's type."""
    classes = section_classes(algo)
    keys = all_keys(algo)
    for raw_key, value in settings.items():
        key = str(raw_key)
        if "." not in key:  # a bare key is fine when exactly one section has it
            owners = [k for k in keys if k.split(".", 1)[1] == key]
            if len(owners) != 1:
                raise _unknown(algo, key, where)
            key = owners[0]
        section, _, name = key.partition(".")
        if section not in classes or name not in field_types(classes[section]):
            raise _unknown(algo, key, where)
        sections[section][name] = coerce(key, value, field_types(classes[section])[name])


def parse_set(items: list[str]) -> dict[str, Any]:
    """``["agent.lr=0.001", ...]`` -> ``{"agent.lr": 0.001}`` (values read as YAML)."""
    out = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set expects key=value (e.g. agent.lr=0.001); got {item!r}")
        try:
            out[key.strip()] = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise ConfigError(f"--set {key.strip()}: cannot read value {text!r}") from exc
    return out


def load_preset(name: str) -> dict[str, Any]:
    if name not in PRESETS:
        raise ConfigError(f"unknown preset {name!r}; valid: {', '.join(PRESETS)}")
    text = (resources.files("morlnav") / "presets" / f"{name}.yaml").read_text()
    return yaml.safe_load(text) or {}


def stage_digest(stage: Stage) -> str:
    """SHA-256 of a stage's world (arena, boxes, movers and their loops; not its file's
    comments, description or location)."""
    world = dataclasses.asdict(stage)
    world.pop("source")
    world.pop("description")
    return hashlib.sha256(json.dumps(world, sort_keys=True).encode()).hexdigest()


def resolve_stage(stage: str) -> tuple[str, Stage]:
    """``(name or absolute path, loaded stage)``; a :class:`ConfigError` naming it if it
    cannot be loaded."""
    text = str(stage)
    if text in available_stages():
        return text, load_stage(text)
    path = Path(text).expanduser()
    if not path.is_file():
        raise ConfigError(f"unknown stage {text!r}; valid: {', '.join(available_stages())} "
                          "(or a path to a stage YAML file)")
    try:
        return str(path.resolve()), load_stage(path.resolve())
    except StageError as exc:
        raise ConfigError(str(exc)) from exc


def grid_size(partitions: int) -> int:
    """The number of preferences of the simplex grid with ``partitions`` partitions."""
    return math.comb(partitions + N_OBJECTIVES - 1, N_OBJECTIVES - 1)


def check_suite_size(preferences: int, seeds: int, episodes: int, what: str) -> None:
    """Refuse an evaluation batch larger than :data:`MAX_SUITE_EPISODES`."""
    total = preferences * seeds * episodes
    if total > MAX_SUITE_EPISODES:
        raise ConfigError(f"{what}: {preferences} preference(s) x {seeds} seed(s) x {episodes} episodes = {total:,} "
                          f"suite episodes in one batch; the limit is {MAX_SUITE_EPISODES:,}")


def _validate(cfg: RunConfig) -> None:
    if cfg.algo not in ALGORITHMS:
        raise ConfigError(f"unknown algorithm {cfg.algo!r}; valid: {', '.join(ALGORITHMS)}")
    if cfg.preset not in PRESETS:
        raise ConfigError(f"unknown preset {cfg.preset!r}; valid: {', '.join(PRESETS)}")
    if not isinstance(cfg.episodes, int) or isinstance(cfg.episodes, bool) or not 1 <= cfg.episodes <= MAX_SEED:
        raise ConfigError(f"episodes must be an integer in [1, {MAX_SEED}]; got {cfg.episodes!r}")
    seeds = cfg.seeds
    if (not seeds or len(set(seeds)) != len(seeds)
            or any(isinstance(s, bool) or not isinstance(s, int) or not 0 <= s <= MAX_SEED for s in seeds)):
        raise ConfigError(f"seeds must be distinct integers in [0, {MAX_SEED}] (2**31 - 1); got {list(seeds)!r}")
    for section in ("env", "agent", "train"):
        check(getattr(cfg, section), section)
    steps = max(1, int(round(cfg.env.timeout / cfg.env.dt)))
    if steps > MAX_EPISODE_STEPS:
        raise ConfigError(f"env.timeout / env.dt must be <= {MAX_EPISODE_STEPS} steps per episode; got "
                          f"{cfg.env.timeout} / {cfg.env.dt} = {steps}")
    t, a = cfg.train, cfg.agent
    if a.batch_size > a.buffer_size:
        raise ConfigError(f"agent.batch_size {a.batch_size} is larger than agent.buffer_size {a.buffer_size}: the "
                          "replay would never hold a batch and no update would ever run; lower agent.batch_size")
    if t.num_envs > a.buffer_size:
        raise ConfigError(f"train.num_envs {t.num_envs} is larger than agent.buffer_size {a.buffer_size}: one step's "
                          "transitions must fit in the replay; lower train.num_envs")
    per_step = max_updates_per_step(a, t.num_envs)
    if per_step > MAX_UPDATES_PER_STEP:
        raise ConfigError(f"agent.gradient_steps {a.gradient_steps} every agent.train_every {a.train_every} "
                          f"transitions with train.num_envs {t.num_envs} would make up to {per_step} updates per "
                          f"step; at most {MAX_UPDATES_PER_STEP} are allowed: raise agent.train_every")
    if t.pareto_every > 0 and not cfg.multi_objective:
        names = ", ".join(multi_objective_names())
        raise ConfigError(f"train.pareto_every needs a multi-objective algorithm ({names}); "
                          f"{cfg.algo} has one policy, not a front")
    if t.pareto_every > 0:
        check_suite_size(grid_size(t.pareto_grid), len(seeds), t.pareto_episodes,
                         "train.pareto_grid and train.pareto_episodes")


def _sections_from(algo: str, preset: str) -> dict[str, dict[str, Any]]:
    data = load_preset(preset)
    sections: dict[str, dict[str, Any]] = {s: {} for s in ("env", "agent", "train")}
    chain, a = [algo], get_algorithm(algo)
    while a.extends is not None:  # the sections of the algorithms it extends apply first
        chain.insert(0, a.extends)
        a = get_algorithm(a.extends)
    for part in ("common", *chain):
        block = data.get(part) or {}
        flat = {f"{s}.{k}": v for s, kv in block.items() for k, v in (kv or {}).items()}
        apply_settings(algo, sections, flat, where=f" (in preset {preset}.yaml, {part})")
    return sections


def _make(algo, preset, episodes, seeds, sections, stage_sha256) -> RunConfig:
    classes = section_classes(algo)
    try:
        return RunConfig(algo=algo, preset=preset, episodes=episodes, seeds=tuple(seeds),
                         env=classes["env"](**sections["env"]), agent=classes["agent"](**sections["agent"]),
                         train=classes["train"](**sections["train"]), stage_sha256=stage_sha256)
    except TypeError as exc:
        raise ConfigError(f"not a morlnav run config ({exc})") from exc


def build_config(algo: str, stage: str | None = None, *, preset: str = "tuned", episodes: int = 4000,
                 seeds: tuple[int, ...] | list[int] = (0,), settings: dict[str, Any] | None = None) -> RunConfig:
    """Resolve a run's config: defaults <- preset <- ``settings`` (``--set``); every value
    checked, the stage loaded (and hashed)."""
    if algo not in ALGORITHMS:
        raise ConfigError(f"unknown algorithm {algo!r}; valid: {', '.join(ALGORITHMS)}")
    sections = _sections_from(algo, preset)
    if stage is not None:
        sections["env"]["stage"] = stage
    apply_settings(algo, sections, settings or {})
    seeds = list(seeds)
    if not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds):
        raise ConfigError(f"seeds must be integers; got {seeds!r}")
    stage_name, world = resolve_stage(sections["env"].get("stage", EnvConfig.stage))
    sections["env"]["stage"] = stage_name
    cfg = _make(algo, preset, episodes, seeds, sections, stage_digest(world))
    _validate(cfg)
    return cfg


def config_from_dict(d: dict[str, Any], where: str = "config.yaml") -> RunConfig:
    """Read back :meth:`RunConfig.to_dict` (a run's ``config.yaml``), checked; a config of
    an earlier morlnav (one flat agent section, no stage hash) is read too."""
    try:
        algo = d["algo"]
        if algo not in ALGORITHMS:
            raise ConfigError(f"{where}: unknown algorithm {algo!r}; valid: {', '.join(ALGORITHMS)}")
        sections: dict[str, dict[str, Any]] = {s: {} for s in ("env", "agent", "train")}
        ours = set(field_types(get_algorithm(algo).settings))
        agent = {k: v for k, v in (d.get("agent") or {}).items() if k in ours or k not in LEGACY_AGENT_KEYS}
        flat = {f"{s}.{k}": v for s, kv in (("env", d.get("env")), ("agent", agent), ("train", d.get("train")))
                for k, v in (kv or {}).items()}
        apply_settings(algo, sections, flat, where=f" (in {where})")
        cfg = _make(algo, d["preset"], d["episodes"], d["seeds"], sections, d.get("stage_sha256"))
    except (KeyError, TypeError, AttributeError) as exc:
        raise ConfigError(f"{where} is not a morlnav run config ({exc!r})") from exc
    _validate(cfg)
    return cfg


def config_diff(a: dict[str, Any], b: dict[str, Any], prefix: str = "") -> list[str]:
    """The keys whose values differ between two nested dicts, as ``section.key``."""
    out = []
    for key in sorted(set(a) | set(b)):
        va, vb = a.get(key), b.get(key)
        name = f"{prefix}{key}"
        if isinstance(va, dict) and isinstance(vb, dict):
            out += config_diff(va, vb, prefix=name + ".")
        elif va != vb:
            out.append(f"{name}: {va!r} vs {vb!r}")
    return out


def current_stage_digest(cfg: RunConfig) -> str:
    """The SHA-256 of the run's stage as it is now (:class:`ConfigError` if it cannot be loaded)."""
    return stage_digest(resolve_stage(cfg.env.stage)[1])


def env_params(cfg: RunConfig, stage: str | None = None):
    """The simulator parameters of a run's ``env`` section (on ``stage`` instead, if given)."""
    return params_of(cfg.env, stage)


def env_kwargs(e: EnvConfig) -> dict[str, Any]:
    """The keyword arguments of :func:`morlnav.make_params` (and of the Gymnasium envs) that
    an ``env`` section sets, all but the stage."""
    return {k: v for k, v in as_dict(e).items() if k != "stage"}


def observation_size(e: EnvConfig) -> int:
    """Values in an observation of the ``env`` section ``e`` (44 with one scan)."""
    return observation_values(N_BEAMS, e.scan_history)


def stage_movers(e: EnvConfig) -> int:
    """The movers of the ``env`` section's stage (what a privileged critic sees)."""
    try:
        return len(load_stage(e.stage).movers)
    except StageError as exc:
        raise ConfigError(str(exc)) from exc


def run_agent(cfg: RunConfig) -> Agent:
    """The agent of a run: its algorithm and settings, for its stage's observations."""
    return make_agent(cfg.algo, cfg.agent, observation_size(cfg.env), stage_movers(cfg.env))


def params_of(e: EnvConfig, stage: str | None = None):
    """The simulator parameters of an ``env`` section (on ``stage`` instead, if given)."""
    try:
        return make_params(stage or e.stage, **env_kwargs(e))
    except StageError as exc:
        raise ConfigError(str(exc)) from exc


__all__ = ["MAX_SEED", "MAX_SUITE_EPISODES", "PRESETS", "ConfigError", "EnvConfig", "RunConfig", "TrainConfig",
           "algorithms_with", "all_keys", "apply_settings", "build_config", "check_suite_size",
           "config_diff", "config_from_dict", "current_stage_digest", "env_params", "grid_size",
           "load_preset", "observation_size", "params_of", "parse_set", "resolve_stage", "run_agent",
           "section_classes", "stage_digest", "stage_movers"]
