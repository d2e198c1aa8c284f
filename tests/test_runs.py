"""The run directory: policy files (round trip for every algorithm, eval with only policy
files, missing or corrupt ones), and run directories written by an earlier morlnav
(``tests/fixtures/legacy_runs``, made at commit 7f52080) that still evaluate, plot,
compare and resume to what that version produced (decimals to another CPU's float32 rounding)."""

from __future__ import annotations

import csv
import dataclasses
import json
import shutil
import warnings
from pathlib import Path

import jax
import numpy as np
import pytest
from records import assert_records_close
from typer.testing import CliRunner

from morlnav import api
from morlnav.agents import ALGORITHMS, with_preference
from morlnav.cli.main import app
from morlnav.evaluate.compare import write_compare_csv
from morlnav.files import write_csv
from morlnav.runs import CheckpointError, RunWarning, load_policy, read_config
from morlnav.runs import checkpoint as ckpt
from morlnav.runs.machine import (
    MACHINE_COLUMNS,
    _cpuinfo,
    describe_machine,
    mixed_machines_warning,
    read_machines,
    run_machine_types,
    this_machine,
    trained_on,
)
from morlnav.runs.policy import agent_states_from_checkpoint, read_policy
from morlnav.runs.rundir import existing_run_files
from morlnav.train.runner import Trainer

LEGACY = Path(__file__).parent / "fixtures" / "legacy_runs"
cli = CliRunner()


def rows_of(path: Path, drop=("wall_seconds",)) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return [{k: v for k, v in r.items() if k not in drop} for r in csv.DictReader(f)]


def greedy(agent, policy_params, obs):
    return np.asarray(jax.vmap(lambda p: jax.vmap(lambda o: agent.greedy(p, o))(obs))(policy_params))


@pytest.mark.parametrize("algo", ["dqn", "ddpg", "td3", "mo-td3", "mo-ddpg", "envelope-dqn"])
def test_policy_file_acts_as_the_trained_agent(tiny_runs, algo):
    cfg, run = tiny_runs[algo]
    policy_file = run / "policies" / "policy-00000004.npz"
    assert policy_file.stat().st_size < 100_000 < (run / "checkpoints" / "ckpt-00000004.npz").stat().st_size
    record = ckpt.latest(run / "checkpoints")
    assert record["policy"] == policy_file.name and record["policy_sha256"] == ckpt.sha256(policy_file)

    trainer = Trainer.build(cfg)
    carry, _ = trainer.load(run / "checkpoints")
    expected_params = trainer.policy_params(carry)
    loaded_cfg, agent, params = load_policy(run)
    assert loaded_cfg == cfg and agent.name == algo
    obs = np.asarray(carry.run.replay.obs[0, :32])
    if ALGORITHMS[algo].multi_objective:
        for w in ((0.25, 0.25, 0.25, 0.25), (0.1, 0.7, 0.1, 0.1)):
            np.testing.assert_array_equal(greedy(agent, with_preference(params, w), obs),
                                          greedy(trainer.agent, with_preference(expected_params, w), obs))
    else:
        np.testing.assert_array_equal(greedy(agent, params, obs), greedy(trainer.agent, expected_params, obs))
    meta_cfg, _, _ = read_policy(policy_file)
    assert meta_cfg.episodes == 4


def test_policy_file_says_how_to_act(tiny_runs):
    import numpy as onp

    for algo, kind, dim in (("dqn", "discrete", 0), ("mo-td3", "continuous", 4)):
        with onp.load(tiny_runs[algo][1] / "policies" / "policy-00000004.npz") as data:
            meta = json.loads(str(data["__policy__"]))
        assert meta["format"] == 1 and meta["algo"] == algo and meta["observation_size"] == 44
        assert meta["actions"]["kind"] == kind and meta["preference_dim"] == dim
        assert meta["actions"]["v_max"] == 0.22 and meta["actions"]["w_max"] == 2.0
        assert len(meta["actions"].get("table", [0] * 5)) == 5
        assert meta["config"]["agent"]["hidden"] == [8, 8] and meta["seeds"] == [0, 1]


def test_eval_works_with_only_the_policy_files(tiny_runs, tmp_path):
    _, run = tiny_runs["td3"]
    before = api.evaluate_run(run, episodes=3)
    copy = tmp_path / "run"
    shutil.copytree(run, copy)
    shutil.rmtree(copy / "checkpoints")
    after = api.evaluate_run(copy, episodes=3)
    assert after["per_seed"] == before["per_seed"] and after["run"]["episodes_trained"] == 4
    res = cli.invoke(app, ["eval", str(copy), "--episodes", "2"])
    assert res.exit_code == 0, res.output


def test_missing_or_corrupt_policy_file_falls_back_to_the_checkpoint_saying_so(tiny_runs, tmp_path):
    _, run = tiny_runs["ddpg"]
    before = api.evaluate_run(run, episodes=2)
    for damage in ("missing", "corrupt"):
        copy = tmp_path / damage
        shutil.copytree(run, copy)
        policy_file = copy / "policies" / "policy-00000004.npz"
        if damage == "missing":
            policy_file.unlink()
        else:
            policy_file.write_bytes(policy_file.read_bytes()[:200])
        with pytest.warns(RunWarning, match=f"{policy_file.name}.*{damage}.*ckpt-00000004.npz instead"):
            after = api.evaluate_run(copy, episodes=2)
        assert after["per_seed"] == before["per_seed"]
        res = cli.invoke(app, ["eval", str(copy), "--episodes", "2"])
        assert res.exit_code == 0, res.output
        warning = [line for line in res.stderr.splitlines() if line.startswith("warning:")]
        assert len(warning) == 1 and policy_file.name in warning[0]
        # with the checkpoints gone too, the newest policy file there is the policy: a corrupt one
        # is one error naming it; without it, the older one kept beside it answers
        shutil.rmtree(copy / "checkpoints")
        res = cli.invoke(app, ["eval", str(copy), "--episodes", "2", "--json", str(copy / "e.json")])
        if damage == "corrupt":
            assert res.exit_code == 2 and policy_file.name in res.stderr, res.output
        else:
            assert res.exit_code == 0, res.output
            assert json.loads((copy / "e.json").read_text())["run"]["episodes_trained"] == 2


def test_agent_states_from_a_checkpoint_hold_the_critics_and_the_policy_file_s_parameters(tiny_runs):
    _, run = tiny_runs["mo-ddpg"]
    cfg, agent, states = agent_states_from_checkpoint(run)
    assert cfg.episodes == 4 and agent.name == "mo-ddpg"
    q = jax.tree_util.tree_leaves(states.critic)[0]
    assert q.shape[0] == 2  # the seed axis: the critic of each trained seed, for diagnosis
    _, _, from_file = load_policy(run)
    for a, b in zip(jax.tree_util.tree_leaves(jax.vmap(agent.policy_params)(states)),
                    jax.tree_util.tree_leaves(from_file), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    with pytest.raises(CheckpointError, match="no checkpoint in"):
        agent_states_from_checkpoint(run / "policies", cfg)
    # what a run directory holds, in RUN_FILES's order (the demo's "run:" line lists these)
    assert existing_run_files(run)[:5] == ["config.yaml", "episodes.csv", "machines.csv", "checkpoints", "policies"]


def test_a_corrupt_policy_file_with_no_checkpoint_is_an_error(tiny_runs, tmp_path):
    _, run = tiny_runs["dqn"]
    copy = tmp_path / "run"
    shutil.copytree(run, copy)
    policy_file = copy / "policies" / "policy-00000004.npz"
    policy_file.write_bytes(b"not a zip")
    (copy / "checkpoints" / "ckpt-00000004.npz").write_bytes(b"not a zip either")
    with pytest.raises(CheckpointError, match=policy_file.name) as info:
        load_policy(copy)
    assert "ckpt-00000004.npz" in str(info.value) and len(str(info.value).splitlines()) == 1


# ----------------------------------------------------------------------------- runs of an earlier morlnav


@pytest.fixture
def legacy(tmp_path):
    copy = tmp_path / "legacy"
    shutil.copytree(LEGACY, copy)
    return copy


LEGACY_RUNS = ("td3", "dqn", "mo-td3")


def test_records_from_another_cpu_match_to_float32_rounding_and_no_further():
    row = {"reward": "-196.745514", "steps": "50", "outcome": "TIMEOUT", "loss": "nan", "mean": 0.0675645}
    assert_records_close([{**row, "reward": "-196.745499", "mean": 0.0675654}], [row])  # measured drifts
    changes = [("reward", "-196.8"), ("steps", "51"), ("outcome", "SUCCESS"), ("loss", "0.1"), ("mean", 0.07)]
    for field, value in changes:
        with pytest.raises(AssertionError, match=rf"\[0\]\.{field}:"):
            assert_records_close([{**row, field: value}], [row])
    with pytest.raises(AssertionError, match="lengths"):
        assert_records_close([row], [row, row])


def test_legacy_runs_have_no_policy_files_and_evaluate_as_before(legacy):
    for name in LEGACY_RUNS:
        run = legacy / name
        assert not (run / "policies").exists()
        weights = (0.1, 0.7, 0.1, 0.1) if name.startswith("mo-") else None
        with warnings.catch_warnings():
            warnings.simplefilter("error", RunWarning)  # an earlier run is not a damaged one: no warning
            summary = api.evaluate_run(run, episodes=6, weights=weights)
        expected = json.loads((legacy / "expected" / f"{name}_eval.json").read_text())
        got = json.loads(json.dumps(summary))
        got["run"].pop("dir")
        assert got.pop("machine") == this_machine()  # the evaluation names where it ran
        assert got.pop("seeds") == expected["run"]["seeds"]
        assert_records_close(got, expected, where=name)


def test_legacy_runs_resume_to_what_a_straight_run_gave(legacy):
    for name in LEGACY_RUNS:
        run = legacy / name
        cfg = read_config(run)
        assert cfg.stage_sha256 is None and cfg.episodes == 4  # written before stage hashes
        before = rows_of(run / "episodes.csv")
        api.train(dataclasses.replace(cfg, episodes=8), run, resume=True, progress=False)
        rows = rows_of(run / "episodes.csv")
        assert rows[: len(before)] == before and len(before) == 4 * len(cfg.seeds)  # its own rows untouched
        assert_records_close(rows, rows_of(legacy / "expected" / f"{name}_8_episodes.csv"), where=name)
        if name == "mo-td3":
            assert_records_close(rows_of(run / "pareto.csv"), rows_of(legacy / "expected" / "mo-td3_8_pareto.csv"))
        assert (run / "policies" / "policy-00000008.npz").is_file()  # it has one now
        assert read_config(run).stage_sha256 is not None
        # written before machines.csv: its first 4 episodes' machine is not known, the resumed ones' is
        assert trained_on(read_machines(run / "machines.csv"), 8) == [(1, 4, None), (5, 8, this_machine())]


def test_legacy_runs_plot_and_compare_as_before(legacy, tmp_path):
    runs = [legacy / name for name in LEGACY_RUNS]
    out = tmp_path / "plot"
    api.plot_runs(runs, out, window=2)
    for expected in sorted((legacy / "expected" / "plot").glob("*.csv")):
        got = rows_of(out / expected.name, drop=("run",))
        want = rows_of(expected, drop=("run",))
        assert_records_close(got, want, where=expected.name)
    result = api.compare_runs(runs, episodes=4, stage="B")
    write_compare_csv(result, tmp_path / "compare.csv")
    got = rows_of(tmp_path / "compare.csv", drop=("run",))
    want = rows_of(legacy / "expected" / "compare.csv", drop=("run",))
    assert_records_close(got, want, where="compare.csv")


def test_legacy_run_policy_comes_from_its_checkpoint_without_reading_the_replay(legacy):
    cfg, agent, params = load_policy(legacy / "td3")
    assert cfg.episodes == 4 and agent.name == "td3"
    assert jax.tree_util.tree_leaves(params)[0].shape[0] == 2  # two seeds


# ----------------------------------------------------------------------------- the machines of a run

CPUINFO = """processor\t: 0
vendor_id\t: AuthenticAMD
cpu family\t: 25
model\t\t: 17
model name\t: AMD EPYC
flags\t\t: fpu sse4_2 avx2 fma avx512f avx512_bf16 xsave

processor\t: 1
model name\t: another
"""


def test_cpuinfo_names_the_model_numbers_and_the_vector_extensions():
    assert _cpuinfo(CPUINFO) == ("AMD EPYC (family 25, model 17)", "sse4_2 avx2 fma avx512f avx512_bf16")
    assert _cpuinfo("model name\t: Apple M2\nflags\t: neon\n") == ("Apple M2", "none")
    machine = {"cpu": "AMD EPYC (family 25, model 17)", "features": "avx2 fma", "cores": 2, "device": "cpu",
               "jax": "0.10.2"}
    assert describe_machine(machine) == "AMD EPYC (family 25, model 17) [avx2 fma], 2 cores, cpu; jax 0.10.2"
    assert describe_machine({**machine, "cores": 1}).endswith("[avx2 fma], 1 core, cpu; jax 0.10.2")
    plain = describe_machine({**machine, "features": "none"}, cores=False)
    assert plain == "AMD EPYC (family 25, model 17), cpu; jax 0.10.2"


def test_trained_on_joins_the_processes_of_one_machine_and_names_the_unrecorded_start():
    a = {"cpu": "A", "features": "avx2", "cores": 2, "device": "cpu", "jax": "1"}
    b = {**a, "cpu": "B"}
    rows = [{"episode": 2001, **b}, {"episode": 1, **a}, {"episode": 1001, **a}]
    assert trained_on(rows, 4000) == [(1, 2000, a), (2001, 4000, b)]
    assert trained_on(rows, 1500) == [(1, 1500, a)]  # a row after the episodes done is not counted
    assert trained_on([{"episode": 1501, **b}], 3000) == [(1, 1500, None), (1501, 3000, b)]
    assert trained_on([], 40) == [(1, 40, None)]
    fewer = {**a, "cores": 1}  # shown apart (the report does not count it as another machine)
    assert trained_on([{"episode": 1, **a}, {"episode": 11, **fewer}], 20) == [(1, 10, a), (11, 20, fewer)]


def test_runs_of_two_machine_types_get_one_warning_line_naming_each_type_and_its_runs(tmp_path):
    a = {"cpu": "A", "features": "avx2", "cores": 2, "device": "cpu", "jax": "1", "jaxlib": "1", "python": "3"}
    b = {**a, "cpu": "B"}
    for name, rows in {"r1": [(1, a)], "r2": [(1, {**a, "cores": 1}), (11, b)]}.items():
        (tmp_path / name).mkdir()
        write_csv(tmp_path / name / "machines.csv", MACHINE_COLUMNS,
                  [[str(first), *(str(m[c]) for c in MACHINE_COLUMNS[1:])] for first, m in rows])
    (tmp_path / "r3").mkdir()  # a run older than machines.csv
    types = {name: run_machine_types(tmp_path / name) for name in ("r1", "r2", "r3")}
    # the cores are not another type: they do not change XLA's code
    assert types == {"r1": ["A [avx2], cpu; jax 1"], "r2": ["A [avx2], cpu; jax 1", "B [avx2], cpu; jax 1"], "r3": []}
    assert mixed_machines_warning({"r1": types["r1"], "r3": []}) is None  # no record: nothing to compare
    assert mixed_machines_warning({"r1": types["r1"], "r1 again": types["r1"]}) is None
    assert mixed_machines_warning(types) == (
        "these runs were trained on 2 machine types (A [avx2], cpu; jax 1: r1, r2; B [avx2], cpu; "
        "jax 1: r2). XLA compiles for the CPU it runs on, so the same config and seeds end with other policies "
        "there; compare runs of one machine type.")


def test_a_run_records_its_machine_and_a_resume_drops_the_rows_it_trains_again(tiny_runs, tmp_path):
    cfg, original = tiny_runs["dqn"]
    here = this_machine()
    rows = read_machines(original / "machines.csv")
    assert rows == [{"episode": 1, **here}]  # one process, from episode 1
    assert set(here) == {"cpu", "features", "cores", "device", "jax", "jaxlib", "python"} and all(here.values())
    run = tmp_path / "run"
    shutil.copytree(original, run)
    with open(run / "machines.csv", "a") as f:  # a process that started at episode 5 and died before a checkpoint
        f.write("5,Lost CPU,none,1,cpu,0,0,3\n")
    api.train(dataclasses.replace(cfg, episodes=6), run, resume=True, progress=False)
    rows = read_machines(run / "machines.csv")
    assert [r["episode"] for r in rows] == [1, 5] and rows[1] == {"episode": 5, **here}
    assert trained_on(rows, 6) == [(1, 6, here)]
    api.train(dataclasses.replace(cfg, episodes=2), run, force=True, progress=False)  # replaced: one row again
    assert read_machines(run / "machines.csv") == [{"episode": 1, **here}]
