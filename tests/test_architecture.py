"""The shape of the package: layers that only point down, no borrowed private names, no
process-wide setting changed by ``import morlnav``, settings that belong to their algorithm,
and an algorithm added from outside ``src/`` (a toy, registered here) that trains,
evaluates, plots and compares through the public API."""

from __future__ import annotations

import ast
import csv
import dataclasses
import json
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import optax
import pytest
from typer.testing import CliRunner

from morlnav import api
from morlnav.agents import ALGORITHMS, Agent, AgentSettings, Algorithm, register, unregister
from morlnav.agents.base import restart_nothing, uniform_continuous
from morlnav.agents.networks import actor_apply, mlp_init
from morlnav.cli.main import app
from morlnav.runs.config import ConfigError, build_config
from morlnav.settings import setting
from morlnav.sim.core import OBS_SIZE

SRC = Path(__file__).resolve().parents[1] / "src" / "morlnav"

# sim < envs < agents < runs < train | evaluate < experiment | deploy < report < api < cli; files and
# settings (writers, typed settings) below them all, physics (the stages in MuJoCo) and render (pictures)
# between sim and envs.
LAYERS = {"files": 0, "settings": 0, "sim": 1, "physics": 1.2, "render": 1.5, "envs": 2, "agents": 3, "runs": 4,
          "train": 5, "evaluate": 5, "experiment": 5.5, "deploy": 5.5, "tune": 5.7, "report": 6, "api": 7, "cli": 8}
ROOT_LAYER = 2.5  # morlnav/__init__.py: the envs' face (registers the ids)


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _layer(module: str) -> float:
    parts = module.split(".")
    return ROOT_LAYER if len(parts) == 1 else LAYERS[parts[1]]


def _package(module: str) -> str:
    return ".".join(module.split(".")[:2])


def _imports(tree: ast.AST, module: str, is_package: bool):
    """``(line, imported module, names)`` for every morlnav import of a module, at any depth."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == "morlnav":
                    yield node.lineno, alias.name, []
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: resolve against this module
                base = module.split(".")
                base = base[: len(base) - node.level + (1 if is_package else 0)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] == "morlnav":
                yield node.lineno, target, [a.name for a in node.names]


def _violations() -> list[str]:
    bad = []
    for path in sorted(SRC.rglob("*.py")):
        module = _module_name(path)
        tree = ast.parse(path.read_text())
        for line, target, names in _imports(tree, module, path.name == "__init__.py"):
            where = f"{path.relative_to(SRC.parent)}:{line}"
            if len(target.split(".")) > 1 and target.split(".")[1] not in LAYERS:
                bad.append(f"{where}: {target} is in no layer")
                continue
            same = _package(target) == _package(module)
            if not same and _layer(target) >= _layer(module) and target != "morlnav":
                bad.append(f"{where}: {module} (layer {_layer(module)}) imports {target} (layer {_layer(target)})")
            if target == "morlnav" and module != "morlnav" and _layer(module) <= ROOT_LAYER:
                bad.append(f"{where}: {module} imports the package root")
            for name in names:  # a module's private names stay in it
                if name.startswith("_") and not name.startswith("__"):
                    bad.append(f"{where}: {module} imports the private name {target}.{name}")
    return bad


def test_layers_only_point_down_and_private_names_stay_private():
    assert _violations() == []


def test_the_import_checker_sees_a_violation(tmp_path, monkeypatch):
    """The rule above can fail: an evaluate module importing train, or a private name."""
    fake = tmp_path / "morlnav"
    (fake / "evaluate").mkdir(parents=True)
    (fake / "train").mkdir()
    (fake / "__init__.py").write_text("")
    (fake / "evaluate" / "bad.py").write_text("def f():\n    from morlnav.train.runner import train\n")
    (fake / "train" / "worse.py").write_text("from morlnav.report.figures import _write_csv\n")
    monkeypatch.setattr(sys.modules[__name__], "SRC", fake)
    found = _violations()
    assert any("evaluate.bad" in v and "morlnav.train.runner" in v for v in found), found
    assert any("private name" in v and "_write_csv" in v for v in found), found
    assert any("train.worse" in v and "layer 6" in v for v in found), found


def test_import_morlnav_leaves_jax_config_and_backend_alone():
    code = textwrap.dedent("""
        import json, jax
        from jax._src import xla_bridge
        before = {k: repr(v) for k, v in jax.config.values.items()}
        import morlnav
        after = {k: repr(v) for k, v in jax.config.values.items()}
        print(json.dumps({"changed": sorted(k for k in before if before[k] != after.get(k)),
                          "started": xla_bridge.backends_are_initialized()}))
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert json.loads(out.stdout.strip().splitlines()[-1]) == {"changed": [], "started": False}


def test_the_single_env_asks_for_synchronous_dispatch_when_it_can():
    code = textwrap.dedent("""
        import jax, morlnav
        assert jax.config.values["jax_cpu_enable_async_dispatch"]
        env = morlnav.NavEnv("empty")
        print(jax.config.values["jax_cpu_enable_async_dispatch"])
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "False"
    started = subprocess.run([sys.executable, "-c", "import jax, jax.numpy as jnp; jnp.zeros(1); import morlnav; "
                              "morlnav.NavEnv('empty'); print(jax.config.values['jax_cpu_enable_async_dispatch'])"],
                             capture_output=True, text=True, check=True)
    assert started.stdout.strip().splitlines()[-1] == "True"  # too late to matter: left as it was


# ----------------------------------------------------------------------------- settings per algorithm


def test_a_setting_of_another_algorithm_names_the_ones_that_have_it():
    with pytest.raises(ConfigError, match=r"'agent\.policy_delay' is not a setting of dqn.*td3, mo-td3"):
        build_config("dqn", "empty", settings={"agent.policy_delay": 3})
    with pytest.raises(ConfigError, match=r"'agent\.eps_decay' is not a setting of ddpg.*dqn, envelope-dqn"):
        build_config("ddpg", "empty", settings={"eps_decay": 0.5})  # a bare key too
    with pytest.raises(ConfigError, match=r"'agent\.homotopy_steps' is not a setting of td3.*envelope-dqn"):
        build_config("td3", "empty", settings={"agent.homotopy_steps": 10})
    res = CliRunner().invoke(app, ["train", "--algo", "dqn", "--stage", "empty", "--out", "/nonexistent/x",
                                   "--set", "agent.tau=0.1"])
    assert res.exit_code == 2 and "'agent.tau' is not a setting of dqn" in res.stderr
    assert "ddpg, td3, mo-td3, mo-ddpg" in res.stderr


def test_each_algorithm_has_only_its_own_settings():
    keys = {name: set(f.name for f in dataclasses.fields(a.settings)) for name, a in ALGORITHMS.items()}
    assert "policy_delay" in keys["td3"] and "policy_delay" not in keys["ddpg"] | keys["dqn"]
    assert "tau" not in keys["dqn"] and "eps_decay" not in keys["td3"]
    multi = {"component_scale", "relabel_weights", "preference_alpha"}
    actor_critic = {"n_step_preferences", "n_step_tolerance", "conditioning"}
    assert keys["mo-td3"] == keys["td3"] | multi | actor_critic
    assert keys["mo-ddpg"] == keys["ddpg"] | multi | actor_critic
    assert keys["envelope-dqn"] == keys["dqn"] | {"component_scale", "relabel_weights", "preference_alpha",
                                                  "homotopy_steps", "homotopy_final", "n_step_preferences"}
    assert "n_step" in keys["dqn"] and "n_step_tolerance" not in keys["envelope-dqn"]
    shared = set(f.name for f in dataclasses.fields(AgentSettings))
    assert all(shared <= k for k in keys.values())


@pytest.mark.parametrize(("key", "value", "needle"), [
    ("agent.lr", float("inf"), "finite"), ("agent.lr", "nan", "finite"), ("agent.lr", 1e300, "float32"),
    ("agent.lr", 0.0, "> 0.0"), ("agent.gamma", 1.5, "<= 1.0"), ("agent.buffer_size", 2**40, "32 bits"),
    ("agent.hidden", [1, 8], ">= 2"), ("agent.critic_loss", "l1", "huber, mse"), ("env.lidar_noise", -0.1, ">= 0"),
    ("agent.component_scale", [1.0, float("inf"), 1.0, 1.0], "finite"), ("train.chunk_steps", 10**6, "<= 100000"),
])
def test_every_setting_is_checked_by_its_field(key, value, needle):
    algo = "mo-td3" if "component" in key else "td3"
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")) as info:
        build_config(algo, "empty", settings={key: value})
    assert needle in str(info.value)


# ----------------------------------------------------------------------------- a toy algorithm from outside src/


@dataclasses.dataclass(frozen=True)
class ToySettings(AgentSettings):
    """A linear actor that imitates the stored actions of the transitions with the best rewards."""

    imitation_lr: float = setting(0.05, gt=0.0)
    top_fraction: float = setting(0.5, gt=0.0, le=1.0)


class ToyState(NamedTuple):
    actor: list
    opt: optax.OptState


def make_toy(cfg: ToySettings) -> Agent:
    tx = optax.sgd(cfg.imitation_lr)

    def init(key):
        actor = mlp_init(key, [OBS_SIZE, 2])
        return ToyState(actor, tx.init(actor))

    def explore(state, obs, key, step):
        a = jnp.clip(actor_apply(state.actor, obs) + 0.3 * jax.random.normal(key, (2,)), -1.0, 1.0)
        return a, a, state

    def update(state, batch, key):
        reward = jnp.sum(batch.reward, axis=-1)
        keep = reward >= jnp.quantile(reward, 1.0 - cfg.top_fraction)

        def loss_fn(actor):
            err = jnp.sum(jnp.square(actor_apply(actor, batch.obs) - batch.action), axis=-1)
            return jnp.sum(jnp.where(keep, err, 0.0)) / jnp.maximum(jnp.sum(keep), 1)

        loss, grads = jax.value_and_grad(loss_fn)(state.actor)
        changes, opt = tx.update(grads, state.opt, state.actor)
        new = ToyState(optax.apply_updates(state.actor, changes), opt)
        return new, {"critic_loss": loss, "actor_loss": jnp.float32(jnp.nan), "actor_updated": jnp.float32(0)}

    return Agent(name="toy", discrete=False, stored_action_dim=2, init=init, explore=explore,
                 random_action=uniform_continuous, episode_start=restart_nothing, update=update,
                 policy_params=lambda s: s.actor, greedy=actor_apply)


@pytest.fixture
def toy():
    register(Algorithm("toy", make_toy, ToySettings))
    yield "toy"
    unregister("toy")


TOY_SETTINGS = {"agent.hidden": [8], "agent.buffer_size": 400, "agent.batch_size": 16, "agent.warmup_steps": 20,
                "agent.imitation_lr": 0.1, "env.timeout": 3.0, "train.tensorboard": False,
                "train.checkpoint_every": 2, "train.chunk_steps": 32}


def test_a_toy_algorithm_registered_from_tests_trains_and_evaluates(toy, tmp_path):
    cfg = build_config(toy, "empty", episodes=4, seeds=[0, 1], settings=TOY_SETTINGS)
    assert isinstance(cfg.agent, ToySettings) and cfg.agent.imitation_lr == 0.1 and cfg.agent.hidden == (8,)
    with pytest.raises(ConfigError, match=r"agent\.top_fraction must be > 0.0 and <= 1.0; got 2.0"):
        build_config(toy, "empty", settings={"agent.top_fraction": 2.0})
    with pytest.raises(ConfigError, match="'agent.tau' is not a setting of toy"):
        build_config(toy, "empty", settings={"agent.tau": 0.1})

    run = api.train(cfg, tmp_path / "toy", progress=False)
    with open(run / "episodes.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [(r["seed"], r["episode"]) for r in rows] == [(s, e) for e in "1234" for s in "01"]
    assert any(r["critic_loss"] != "nan" for r in rows)  # it updated
    summary = api.evaluate_run(run, episodes=3)
    assert summary["run"]["algo"] == "toy" and summary["seeds"] == [0, 1]
    again = api.train(build_config(toy, "empty", episodes=6, seeds=[0, 1], settings=TOY_SETTINGS), run,
                      resume=True, progress=False)
    assert api.read_config(again).episodes == 6
    assert api.plot_runs([run], tmp_path / "figs", window=2)
    assert api.compare_runs([run], episodes=2)["rows"][0]["algo"] == "toy"

    # the command line reads the registry when it runs
    args = ["train", "--algo", toy, "--stage", "empty", "--episodes", "2", "--seeds", "0,1", "--no-progress",
            "--out", str(tmp_path / "cli")] + [x for k, v in TOY_SETTINGS.items() for x in ("--set", f"{k}={v}")]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    res = CliRunner().invoke(app, ["eval", str(tmp_path / "cli"), "--episodes", "2"])
    assert res.exit_code == 0, res.output
    assert "seed 0" in res.stdout and "seed 1" in res.stdout


def test_the_training_loop_reads_in_short_functions():
    tree = ast.parse((SRC / "train" / "loop.py").read_text())
    lengths = {n.name: n.end_lineno - n.lineno + 1 for n in ast.walk(tree)
               if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef)}
    assert {"act", "update_agents", "end_step", "freeze", "make_step"} <= set(lengths)
    assert max(lengths.values()) <= 60, lengths
