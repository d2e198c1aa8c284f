"""Run configuration: a typed schema, presets as YAML in the package, ``--set`` overrides.

A run's config has four parts: the run itself (``algo``, ``preset``, ``episodes``,
``seeds``), ``env`` (:class:`EnvConfig`), ``agent`` (:class:`~morlnav.agents.AgentConfig`)
and ``train`` (:class:`TrainConfig`). It is resolved as: schema defaults, then the
preset's ``common`` section, then its section for the algorithm (for a multi-objective
algorithm: first the section of the one it extends, e.g. ``td3`` for ``mo-td3``), then ``--set`` overrides,
each checked against the schema (unknown keys and wrong types are errors naming the key).
"""

from __future__ import annotations

import dataclasses
import difflib
import typing
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from morlnav.agents import ALGORITHMS, BASE_ALGORITHM, MULTI_OBJECTIVE, AgentConfig
from morlnav.sim.params import REWARD_VARIANTS
from morlnav.sim.stage import available_stages

PRESETS = ("reference", "tuned")


class ConfigError(ValueError):
    """A bad setting; the message names it."""


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """The simulator settings (see :func:`morlnav.make_params`)."""

    stage: str = "B"
    reward: str = "paper"
    dt: float = 0.1
    timeout: float = 50.0
    lidar_noise: float = 0.01
    random_mover_phase: bool = True


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """How the loop runs and records."""

    checkpoint_every: int = 100  # episodes between checkpoints (and CSV flushes)
    chunk_steps: int = 1000  # environment steps per compiled chunk
    timeout_terminal: bool = False  # True: the reference code's (timeouts not bootstrapped)
    tensorboard: bool = True
    keep_checkpoints: int = 2
    # Multi-objective: the Pareto evaluation during training (pareto.csv), 0 = off.
    pareto_every: int = 0  # episodes between evaluations
    pareto_grid: int = 2  # partitions of the weights grid (2: 10 preferences)
    pareto_episodes: int = 20  # suite episodes per preference and seed


@dataclasses.dataclass(frozen=True)
class RunConfig:
    algo: str
    preset: str
    episodes: int
    seeds: tuple[int, ...]
    env: EnvConfig
    agent: AgentConfig
    train: TrainConfig

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["seeds"] = list(self.seeds)
        d["agent"]["hidden"] = list(self.agent.hidden)
        d["agent"]["component_scale"] = list(self.agent.component_scale)
        return d

    def comparable(self) -> dict[str, Any]:
        """Everything that must match to resume (the episode count may grow)."""
        d = self.to_dict()
        d.pop("episodes")
        return d


SECTIONS = {"env": EnvConfig, "agent": AgentConfig, "train": TrainConfig}
CHOICES = {
    "agent.dqn_loss": ("mse", "huber"),
    "agent.critic_loss": ("huber", "mse"),
    "agent.exploration": ("ou", "gaussian"),
    "env.reward": REWARD_VARIANTS,
}


def is_multi_objective(algo: str) -> bool:
    return algo in MULTI_OBJECTIVE


def _field_types(cls) -> dict[str, Any]:
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls)}


def _coerce(key: str, value: Any, kind: Any) -> Any:
    """``value`` as the schema's type, or a ConfigError naming ``key``."""
    if kind is bool:
        if isinstance(value, bool):
            return value
    elif kind is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif kind is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        if isinstance(value, str):  # YAML 1.1 reads 1e-3 (no dot) as a string
            try:
                return float(value)
            except ValueError:
                pass
    elif kind is str:
        if isinstance(value, str):
            return value
    elif typing.get_origin(kind) is tuple:
        item = typing.get_args(kind)[0]
        numbers = (int, float) if item is float else (int,)
        if isinstance(value, (list, tuple)) and value and all(
                isinstance(v, numbers) and not isinstance(v, bool) for v in value):
            return tuple(item(v) for v in value)
        example = "[1.0, 1.0, 1.0, 1.0]" if item is float else "[256, 256]"
        raise ConfigError(f"{key} must be a list of {item.__name__}s, e.g. {example}; got {value!r}")
    name = getattr(kind, "__name__", str(kind))
    raise ConfigError(f"{key} must be of type {name}; got {value!r}")


def _unknown(key: str, valid: list[str]) -> ConfigError:
    close = difflib.get_close_matches(key, valid, n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    return ConfigError(f"unknown setting {key!r}{hint} (valid: {', '.join(valid)})")


def all_keys() -> list[str]:
    return [f"{s}.{k}" for s, cls in SECTIONS.items() for k in _field_types(cls)]


def apply_settings(sections: dict[str, dict[str, Any]], settings: dict[str, Any], where: str = "") -> None:
    """Merge ``{"section.key" or "key": value}`` into ``sections`` (in place), checked."""
    keys = all_keys()
    for raw_key, value in settings.items():
        key = raw_key
        if "." not in key:  # a bare key is fine when exactly one section has it
            owners = [k for k in keys if k.split(".", 1)[1] == key]
            if len(owners) != 1:
                raise _unknown(raw_key + where, keys)
            key = owners[0]
        section, _, name = key.partition(".")
        if section not in SECTIONS or name not in _field_types(SECTIONS[section]):
            raise _unknown(raw_key + where, keys)
        sections[section][name] = _coerce(key, value, _field_types(SECTIONS[section])[name])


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


def _validate(cfg: RunConfig) -> None:
    if cfg.algo not in ALGORITHMS:
        raise ConfigError(f"unknown algorithm {cfg.algo!r}; valid: {', '.join(ALGORITHMS)}")
    if cfg.env.stage not in available_stages() and not Path(cfg.env.stage).is_file():
        raise ConfigError(f"unknown stage {cfg.env.stage!r}; valid: {', '.join(available_stages())} "
                          "(or a path to a stage YAML file)")
    if not isinstance(cfg.episodes, int) or isinstance(cfg.episodes, bool) or cfg.episodes < 1:
        raise ConfigError(f"episodes must be an integer >= 1; got {cfg.episodes!r}")
    if not cfg.seeds or len(set(cfg.seeds)) != len(cfg.seeds) or any(s < 0 for s in cfg.seeds):
        raise ConfigError(f"seeds must be distinct integers >= 0; got {list(cfg.seeds)!r}")
    for key, allowed in CHOICES.items():
        section, name = key.split(".")
        value = getattr(getattr(cfg, section), name)
        if value not in allowed:
            raise ConfigError(f"{key} must be one of {', '.join(allowed)}; got {value!r}")
    a, t = cfg.agent, cfg.train
    positive_ints = {"agent.batch_size": a.batch_size, "agent.buffer_size": a.buffer_size,
                     "agent.train_every": a.train_every, "agent.gradient_steps": a.gradient_steps,
                     "agent.target_update_every": a.target_update_every, "agent.policy_delay": a.policy_delay,
                     "train.checkpoint_every": t.checkpoint_every, "train.chunk_steps": t.chunk_steps,
                     "train.keep_checkpoints": t.keep_checkpoints, "agent.relabel_weights": a.relabel_weights,
                     "agent.homotopy_steps": a.homotopy_steps, "train.pareto_grid": t.pareto_grid,
                     "train.pareto_episodes": t.pareto_episodes}
    for key, value in positive_ints.items():
        if value < 1:
            raise ConfigError(f"{key} must be >= 1; got {value}")
    if len(a.component_scale) != 4 or not all(c > 0 for c in a.component_scale):
        raise ConfigError("agent.component_scale must be 4 numbers > 0 (goal, safety, speed, smoothness); "
                          f"got {list(a.component_scale)}")
    if t.pareto_every < 0:
        raise ConfigError(f"train.pareto_every must be >= 0 (0: off); got {t.pareto_every}")
    if t.pareto_every > 0 and cfg.algo not in MULTI_OBJECTIVE:
        raise ConfigError(f"train.pareto_every needs a multi-objective algorithm ({', '.join(MULTI_OBJECTIVE)}); "
                          f"{cfg.algo} has one policy, not a front")
    if a.warmup_steps < 0:
        raise ConfigError(f"agent.warmup_steps must be >= 0; got {a.warmup_steps}")
    if any(h < 2 for h in a.hidden):
        raise ConfigError(f"agent.hidden must list layer widths >= 2; got {list(a.hidden)}")
    for key, value, lo, hi in (("agent.gamma", a.gamma, 0.0, 1.0), ("agent.tau", a.tau, 0.0, 1.0),
                               ("agent.eps_decay", a.eps_decay, 0.0, 1.0)):
        if not lo <= value <= hi:
            raise ConfigError(f"{key} must be in [{lo}, {hi}]; got {value}")
    if a.actor_lr < 0:
        raise ConfigError(f"agent.actor_lr must be >= 0 (0: the same as agent.lr); got {a.actor_lr}")
    for key, value in (("agent.lr", a.lr), ("agent.reward_scale", a.reward_scale), ("env.dt", cfg.env.dt),
                       ("env.timeout", cfg.env.timeout)):
        if not value > 0:
            raise ConfigError(f"{key} must be > 0; got {value}")


def build_config(algo: str, stage: str | None = None, *, preset: str = "tuned", episodes: int = 4000,
                 seeds: tuple[int, ...] | list[int] = (0,), settings: dict[str, Any] | None = None) -> RunConfig:
    """Resolve a run's config: schema defaults <- preset <- ``settings`` (``--set``)."""
    if algo not in ALGORITHMS:
        raise ConfigError(f"unknown algorithm {algo!r}; valid: {', '.join(ALGORITHMS)}")
    data = load_preset(preset)
    sections: dict[str, dict[str, Any]] = {s: {} for s in SECTIONS}
    parts = ("common", BASE_ALGORITHM[algo], algo) if algo in BASE_ALGORITHM else ("common", algo)
    for part in parts:
        block = data.get(part) or {}
        flat = {f"{s}.{k}": v for s, kv in block.items() for k, v in (kv or {}).items()}
        apply_settings(sections, flat, where=f" (in preset {preset}.yaml, {part})")
    if stage is not None:
        sections["env"]["stage"] = stage
    apply_settings(sections, settings or {})
    cfg = RunConfig(
        algo=algo, preset=preset, episodes=episodes, seeds=tuple(int(s) for s in seeds),
        env=EnvConfig(**sections["env"]), agent=AgentConfig(**sections["agent"]),
        train=TrainConfig(**sections["train"]),
    )
    _validate(cfg)
    return cfg


def config_from_dict(d: dict[str, Any], where: str = "config.yaml") -> RunConfig:
    """Read back :meth:`RunConfig.to_dict` (a run's ``config.yaml``), checked."""
    try:
        sections: dict[str, dict[str, Any]] = {s: {} for s in SECTIONS}
        flat = {f"{s}.{k}": v for s in SECTIONS for k, v in (d.get(s) or {}).items()}
        apply_settings(sections, flat, where=f" (in {where})")
        cfg = RunConfig(
            algo=d["algo"], preset=d["preset"], episodes=d["episodes"], seeds=tuple(d["seeds"]),
            env=EnvConfig(**sections["env"]), agent=AgentConfig(**sections["agent"]),
            train=TrainConfig(**sections["train"]),
        )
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
