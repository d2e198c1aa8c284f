"""``morlnav export``: the exported folder acts as the trained policy without JAX or morlnav.

Round trips for every algorithm (the runtime's and ONNX's actions against ``load_policy``'s
on 1000 random observations, in a subprocess where ``import jax`` fails), what
``policy.json`` says, the runtime's own imports (stdlib and NumPy only, Python 3.10
syntax), and the bad inputs: a run without a policy, a folder in the way, a foreign
format version, missing fields.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import jax
import numpy as np
import pytest
from conftest import TINY_ALGOS
from typer.testing import CliRunner

from morlnav.agents import with_preference
from morlnav.cli.main import app
from morlnav.deploy import runtime
from morlnav.deploy.export import ExportError, export_policy
from morlnav.runs import load_policy

cli = CliRunner()
RUNTIME_SRC = Path(runtime.__file__)
SAFETY = (0.1, 0.7, 0.1, 0.1)

# Runs in a fresh interpreter in which importing jax (or morlnav) fails: the folder alone acts.
ACT_WITHOUT_JAX = textwrap.dedent("""
    import sys
    sys.modules["jax"] = None      # import jax -> ImportError
    sys.modules["morlnav"] = None
    folder, obs_file, out_file, pref = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4]
    sys.path.insert(0, folder)
    import numpy as np
    import morlnav_runtime as rt
    try:
        import jax  # noqa: F401
        raise SystemExit("jax imported")
    except ImportError:
        pass
    policy = rt.load(folder)
    obs = np.load(obs_file)
    w = None if pref == "-" else [float(x) for x in pref.split(",")]
    actions = policy.act(obs, w)
    result = {"runtime": actions}
    try:
        import onnxruntime as ort
    except ImportError:
        ort = None
    if ort is not None and (__import__("os").path.exists(folder + "/policy.onnx")):
        sess = ort.InferenceSession(folder + "/policy.onnx", providers=["CPUExecutionProvider"])
        feeds = {"observation": obs}
        if policy.preference_dim:
            feeds["preference"] = np.tile(policy.check_preference(w), (len(obs), 1))
        result["onnx"] = sess.run(["action"], feeds)[0]
    np.savez(out_file, **result)
""")


def _random_obs(n=1000, seed=0):
    rng = np.random.default_rng(seed)
    obs = rng.uniform(0.0, 1.0, (n, 44)).astype(np.float32)
    obs[:, 41:] = rng.uniform(-1.0, 1.0, (n, 3))  # goal angle / pi and the previous action are signed
    return obs


def _reference(run, obs, seed_index, w):
    cfg, agent, params = load_policy(run)
    if agent.objectives > 1:
        params = with_preference(params, np.asarray(w if w is not None else (0.25,) * 4))
    one = jax.tree.map(lambda x: x[seed_index], params)
    return np.asarray(jax.vmap(lambda o: agent.greedy(one, o))(obs))


@pytest.mark.parametrize("algo", TINY_ALGOS)
def test_exported_policy_acts_as_load_policy_without_jax(tiny_runs, algo, tmp_path):
    pytest.importorskip("onnx")
    run = tiny_runs[algo][1]
    multi = algo.startswith("mo-") or algo == "envelope-dqn"
    out = export_policy(run, tmp_path / "export", seed_index=1, weights=SAFETY if multi else None, onnx=True)
    obs = _random_obs()
    np.save(tmp_path / "obs.npy", obs)
    # The exported default preference, then another one given at act time.
    for pref in ([None, (0.7, 0.1, 0.1, 0.1)] if multi else [None]):
        arg = "-" if pref is None else ",".join(map(str, pref))
        subprocess.run([sys.executable, "-c", ACT_WITHOUT_JAX, str(out), str(tmp_path / "obs.npy"),
                        str(tmp_path / "out.npz"), arg], check=True, cwd=tmp_path)
        got = np.load(tmp_path / "out.npz")
        want = _reference(run, obs, 1, pref if pref is not None else (SAFETY if multi else None))
        assert np.max(np.abs(got["runtime"] - want)) <= 1e-5
        if "onnx" in got:
            assert np.max(np.abs(got["onnx"] - want)) <= 1e-5
        else:
            assert importlib_missing("onnxruntime")
        if algo in ("dqn", "envelope-dqn"):  # the actions are rows of the discrete table, exactly
            table = np.asarray(json.loads((out / "policy.json").read_text())["actions"]["table"], np.float32)
            assert all(any(np.array_equal(a, row) for row in table) for a in got["runtime"][:50])


def importlib_missing(name: str) -> bool:
    import importlib.util

    return importlib.util.find_spec(name) is None


def test_policy_json_says_how_to_act(tiny_runs, tmp_path):
    out = export_policy(tiny_runs["envelope-dqn"][1], tmp_path / "e", weights=SAFETY)
    meta = json.loads((out / "policy.json").read_text())
    assert meta["format"] == runtime.FORMAT and meta["algo"] == "envelope-dqn" and meta["stage"] == "B"
    assert meta["seed"] == 0 and meta["episodes_trained"] == 4
    assert meta["network"]["sizes"] == [48, 8, 8, 20] and meta["network"]["output"] == "linear"
    obs = meta["observation"]
    assert (obs["size"], obs["beams"], obs["range_max"], obs["goal_distance_norm"]) == (44, 40, 3.5, 5.94)
    assert obs["goal_angle_norm"] == pytest.approx(np.pi) and obs["rest_action"] == [-1.0, 0.0]
    assert meta["actions"]["kind"] == "discrete" and len(meta["actions"]["table"]) == 5
    assert meta["preference"]["dim"] == 4 and meta["preference"]["default"] == pytest.approx(SAFETY)
    assert meta["preference"]["objectives"] == ["goal", "safety", "speed", "smoothness"]
    assert meta["robot"] == {"collision_distance": 0.13, "goal_tolerance": 0.2, "control_period": 0.1,
                             "timeout": pytest.approx(3.0)}
    td3 = json.loads((export_policy(tiny_runs["td3"][1], tmp_path / "t") / "policy.json").read_text())
    assert td3["preference"] == {"dim": 0} and td3["network"]["output"] == "tanh"
    assert td3["actions"]["kind"] == "continuous" and (td3["actions"]["v_max"], td3["actions"]["w_max"]) == (0.22, 2.0)
    names = sorted(p.name for p in (tmp_path / "t").iterdir())
    assert names == ["morlnav_runtime.py", "policy.json", "policy.npz", "ros1_node.py", "ros2_node.py"]


def test_the_runtime_imports_only_the_standard_library_and_numpy():
    allowed = {"__future__", "json", "math", "os", "dataclasses", "numpy"}
    for path in (RUNTIME_SRC, RUNTIME_SRC.with_name("ros2_node.py"), RUNTIME_SRC.with_name("ros1_node.py")):
        # Humble's Python 3.10 (the runtime and the ROS 1 node: Noetic's 3.8 too)
        version = (3, 10) if path.name == "ros2_node.py" else (3, 8)
        tree = ast.parse(path.read_text(), feature_version=version)
        imported = {alias.name.split(".")[0] for node in ast.walk(tree) if isinstance(node, ast.Import)
                    for alias in node.names}
        imported |= {node.module.split(".")[0] for node in ast.walk(tree)
                     if isinstance(node, ast.ImportFrom) and node.module}
        assert "morlnav" not in imported and "jax" not in imported, path
        if path == RUNTIME_SRC:
            assert imported <= allowed, imported - allowed


def test_export_cli_writes_the_folder_and_refuses_bad_input(tiny_runs, tmp_path):
    out = tmp_path / "policy"
    res = cli.invoke(app, ["export", str(tiny_runs["mo-td3"][1]), "--out", str(out), "--seed-index", "1",
                           "--weights", "safety"])
    assert res.exit_code == 0, res.output
    assert "wrote" in res.output and (out / "policy.npz").is_file()
    assert json.loads((out / "policy.json").read_text())["seed"] == 1
    again = cli.invoke(app, ["export", str(tiny_runs["mo-td3"][1]), "--out", str(out)])  # re-export in place
    assert again.exit_code == 0, again.output

    def error(args):
        r = cli.invoke(app, ["export", *args])
        assert r.exit_code == 2, r.output
        return r.output

    (tmp_path / "empty_run").mkdir()
    assert "has no policy to export" in error([str(tmp_path / "empty_run"), "--out", str(tmp_path / "x")])
    assert "--seed-index must be in [0, 2)" in error([str(tiny_runs["td3"][1]), "--out", str(tmp_path / "y"),
                                                       "--seed-index", "2"])
    assert "takes no --weights" in error([str(tiny_runs["td3"][1]), "--out", str(tmp_path / "z"), "--weights",
                                          "safety"])
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "notes.txt").write_text("mine")
    assert "notes.txt" in error([str(tiny_runs["td3"][1]), "--out", str(tmp_path / "busy")])
    assert (tmp_path / "busy" / "notes.txt").read_text() == "mine"  # nothing of the user's lost


def test_a_run_whose_policy_and_checkpoints_are_gone_is_an_error_naming_it(tiny_runs, tmp_path):
    import shutil

    run = tmp_path / "gutted"
    shutil.copytree(tiny_runs["td3"][1], run)
    shutil.rmtree(run / "policies")
    shutil.rmtree(run / "checkpoints")
    with pytest.raises(ExportError, match="gutted has no policy to export"):
        export_policy(run, tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_policy_json_of_another_version_or_missing_fields_is_refused_naming_it(tiny_runs, tmp_path):
    out = export_policy(tiny_runs["td3"][1], tmp_path / "p")
    meta = json.loads((out / "policy.json").read_text())
    (out / "policy.json").write_text(json.dumps({**meta, "format": 99}))
    with pytest.raises(runtime.PolicyFormatError, match="format 99"):
        runtime.load(str(out))
    for field in ("robot", "observation.range_max", "network.layers", "actions.w_max"):
        broken = json.loads(json.dumps(meta))
        section, _, key = field.partition(".")
        if key:
            del broken[section][key]
        else:
            del broken[section]
        (out / "policy.json").write_text(json.dumps(broken))
        with pytest.raises(runtime.PolicyFormatError, match=f"missing field '{field}"):
            runtime.load(str(out))
    (out / "policy.json").write_text(json.dumps(meta))
    assert runtime.load(str(out)).kind == "continuous"  # intact again: loads
