"""End to end on real ROS graphs: the exported node (no morlnav, no JAX in its process)
drives the simulated robot over ROS 2 (Jazzy wheels) and ROS 1 (Debian's rospy and a
rosmaster), each in its own process.

Lockstep reproduces the in-process evaluation of the same policy (outcome and trajectory
within 1e-4 m, against both the exported policy in-process and the JAX policy of the run);
free-running with the LDS quirks, the node keeps driving and never commands outside the
robot's limits. Tests skip, saying why, where ROS is not installed.
"""

from __future__ import annotations

import os

import jax
import numpy as np
import pytest
from typer.testing import CliRunner

from morlnav.cli.main import app
from morlnav.deploy.export import export_policy
from morlnav.deploy.graph import GraphError, check_ros, run_episodes
from morlnav.deploy.simrobot import SuiteWorld, play_suite
from morlnav.evaluate.suite import run_suite
from morlnav.runs import env_params, load_policy
from morlnav.sim.outcomes import OUTCOME_NAMES

cli = CliRunner()


def _ros_missing(ros: int) -> str | None:
    try:
        check_ros(ros)
    except GraphError as exc:
        return str(exc)
    return None


ROS2 = pytest.mark.skipif(_ros_missing(2) is not None, reason=f"ROS 2: {_ros_missing(2)}")
ROS1 = pytest.mark.skipif(_ros_missing(1) is not None, reason=f"ROS 1: {_ros_missing(1)}")


def domain_id(offset: int) -> int:
    """A ROS 2 domain of this test process's own (tests in parallel do not meet)."""
    return 1 + (os.getpid() * 7 + offset) % 100


def jax_trajectories(run, episodes: int):
    """The run's JAX policy (seed 0) in the suite's world, stepped as the simulated robot
    steps it; and ``run_suite``'s outcomes of the same episodes."""
    cfg, agent, params = load_policy(run)
    one = jax.tree.map(lambda x: x[0], params)
    act = jax.jit(agent.greedy)
    played = play_suite(SuiteWorld(env_params(cfg), episodes), lambda obs: np.asarray(act(one, obs)), episodes)
    outcomes = run_suite(env_params(cfg), agent.greedy, jax.tree.map(lambda x: x[:1], params), episodes)["outcome"][0]
    return [np.asarray(p["trajectory"]) for p in played], [OUTCOME_NAMES[int(c)] for c in outcomes]


def check_lockstep(result, run, episodes=3):
    assert len(result["episodes"]) == episodes
    comparison = result["comparison"]
    assert comparison["reproduced"], comparison
    assert comparison["max_deviation_m"] <= 1e-4
    ros_outcomes = [e["outcome"] for e in result["episodes"]]
    assert ros_outcomes == comparison["reference_outcomes"]
    trajectories, suite_outcomes = jax_trajectories(run, episodes)
    assert ros_outcomes == suite_outcomes  # morlnav eval's own outcomes
    for got, want in zip(result["episodes"], trajectories, strict=True):
        assert np.asarray(got["trajectory"]).shape == want.shape
        assert np.max(np.abs(np.asarray(got["trajectory"]) - want)) <= 1e-4
    assert result["node_exit"] == 0
    assert "stopped; episodes:" in result["node_log"]  # the node shut down cleanly (its zero twists sent)


def check_free_running(result):
    c = result["commands"]
    assert c["count"] > 10 and c["non_finite"] == 0
    assert 0.0 <= c["v_min"] and c["v_max"] <= 0.22 + 1e-9 and c["omega_abs_max"] <= 2.0 + 1e-9
    assert c["v_max"] > 0.0  # it drove, not only stood still
    assert "failed" not in result["node_log"] and result["node_exit"] == 0
    assert all(e["outcome"] != "unfinished" for e in result["episodes"])


@pytest.fixture(scope="module")
def exported(tiny_runs, tmp_path_factory):
    root = tmp_path_factory.mktemp("exported")
    return {algo: export_policy(tiny_runs[algo][1], root / algo) for algo in ("td3", "dqn", "mo-td3")}


@ROS2
def test_ros2_lockstep_reproduces_the_in_process_evaluation(tiny_runs, exported, tmp_path):
    result = run_episodes(2, exported["td3"], "B", 3, lockstep=True, domain_id=domain_id(0), workdir=tmp_path)
    check_lockstep(result, tiny_runs["td3"][1])


@ROS1
def test_ros1_lockstep_reproduces_the_in_process_evaluation(tiny_runs, exported, tmp_path):
    result = run_episodes(1, exported["dqn"], "B", 3, lockstep=True, workdir=tmp_path)
    check_lockstep(result, tiny_runs["dqn"][1])


@ROS2
def test_ros2_free_running_with_lds_quirks_keeps_driving_within_the_limits(exported, tmp_path):
    result = run_episodes(2, exported["td3"], "B", 3, lockstep=False, quirks=("zeros", "varying", "5hz"),
                          domain_id=domain_id(1), workdir=tmp_path)
    check_free_running(result)


@ROS1
def test_ros1_free_running_with_lds_quirks_keeps_driving_within_the_limits(exported, tmp_path):
    result = run_episodes(1, exported["dqn"], "B", 3, lockstep=False, quirks=("zeros", "varying", "5hz"),
                          workdir=tmp_path)
    check_free_running(result)


@ROS2
def test_ros2_episode_command_prints_the_outcomes(exported, monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_id(2)))
    res = cli.invoke(app, ["ros2", "episode", "--policy", str(exported["mo-td3"]), "--stage", "B", "--episodes", "2",
                           "--weights", "safety"])
    assert res.exit_code == 0, res.output
    assert "lockstep: the in-process evaluation is reproduced" in res.output
    assert res.output.count("COLLISION") + res.output.count("SUCCESS") + res.output.count("TIMEOUT") >= 4


def test_ros_episode_refuses_bad_input_before_starting(exported, tmp_path):
    def error(args):
        r = cli.invoke(app, args)
        assert r.exit_code == 2, r.output
        return r.output

    assert "unknown stage" in error(["ros2", "episode", "--policy", str(exported["td3"]), "--stage", "nowhere"])
    assert "--quirks needs --free-running" in error(["ros1", "episode", "--policy", str(exported["td3"]),
                                                     "--quirks", "zeros"])
    assert "policy.json" in error(["ros2", "episode", "--policy", str(tmp_path)])
    with pytest.raises(GraphError, match="unknown quirk 'lds03'"):
        run_episodes(2, exported["td3"], "B", 1, lockstep=False, quirks=("lds03",))
