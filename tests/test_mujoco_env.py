"""The MuJoCo world's Gymnasium faces and ``eval --engine mujoco``: the same ids, spaces,
episodes and outcomes as the kinematic envs, scripted crashes classed alike in both engines,
the transfer evaluation of a run, and the errors of bad requests. The whole
file needs the ``mujoco`` extra except the tests of what happens without it."""

from __future__ import annotations

import json
import pickle
import sys

import gymnasium as gym
import jax.numpy as jnp
import numpy as np
import pytest
from typer.testing import CliRunner

import morlnav  # noqa: F401  (registers the ids)
from morlnav.cli.main import app
from morlnav.envs.nav_env import MONavEnv, NavEnv
from morlnav.envs.registration import env_ids
from morlnav.evaluate.suite import suite_keys
from morlnav.sim import core
from morlnav.sim.stage import StageError, available_stages

try:
    import mujoco  # noqa: F401

    HAVE_MUJOCO = True
except ImportError:
    HAVE_MUJOCO = False
needs_mujoco = pytest.mark.skipif(not HAVE_MUJOCO, reason="the MuJoCo engine needs the mujoco extra: "
                                                          "pip install -e '.[mujoco]'")
runner = CliRunner()
FORWARD = np.array([1.0, 0.0], np.float32)  # v = 0.22 m/s, omega = 0
STILL = np.array([-1.0, 0.0], np.float32)  # v = 0, omega = 0


def _engines(stage, **kw):
    from morlnav.envs.mujoco_env import MuJoCoNavEnv

    return NavEnv(stage, **kw), MuJoCoNavEnv(stage, **kw)


def _play(env, options, action, limit=600):
    env.reset(seed=0, options=options)
    for t in range(1, limit + 1):
        _, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            return info["outcome"], t, env.state_dict()["pos"]
    raise AssertionError("the episode did not end")


@needs_mujoco
def test_every_shipped_stage_has_the_three_mujoco_ids():
    for stage in available_stages():
        ids = env_ids(stage, "mujoco")
        assert ids["continuous"] == f"morlnav/MuJoCo-Stage{stage[:1].upper()}{stage[1:]}-v0"
        assert ids["mo"] == f"morlnav/MO-MuJoCo-Stage{stage[:1].upper()}{stage[1:]}-v0"
        for kind, env_id in ids.items():
            env = gym.make(env_id)
            ours = gym.make(env_ids(stage)[kind])
            assert env.observation_space == ours.observation_space and env.action_space == ours.action_space
            env.close()
            ours.close()
    mo = gym.make(env_ids("B", "mujoco")["mo"]).unwrapped
    assert mo.reward_space == MONavEnv("B").reward_space and mo.reward_dim == 4


@needs_mujoco
def test_the_suite_episodes_start_alike_and_the_first_scan_agrees():
    jax_env, mj_env = _engines("B")
    for key in np.asarray(suite_keys(jax_env.params, 5)):
        o1, i1 = jax_env.reset(options={"episode_key": key})
        o2, i2 = mj_env.reset(options={"episode_key": key})
        s1, s2 = jax_env.state_dict(), mj_env.state_dict()
        for field in ("pos", "heading", "goal", "mover_phase", "initial_goal_distance"):
            np.testing.assert_array_equal(s1[field], s2[field])
        # the same noise on ranges cast by two engines (within 1 mm of each other)
        np.testing.assert_allclose(o1, o2, atol=1e-3 / 3.5 + 1e-6)
        assert set(i1) == set(i2)
        # and one step: the same info keys and types; the kinematic and the wheeled robot close
        _, r1, _, _, j1 = jax_env.step(FORWARD)
        _, r2, _, _, j2 = mj_env.step(FORWARD)
        assert set(j1) == set(j2) and type(r1) is type(r2)
        assert j1["linear_velocity"] == j2["linear_velocity"]  # the command, not the motion
        moved1 = np.linalg.norm(jax_env.state_dict()["pos"] - s1["pos"])
        moved2 = np.linalg.norm(mj_env.state_dict()["pos"] - s2["pos"])
        assert moved1 == pytest.approx(0.022, abs=1e-6)  # 0.22 m/s for 0.1 s, kinematic
        assert 0.005 < moved2 < moved1  # the wheeled robot from rest: accelerating, behind


@needs_mujoco
def test_a_seed_fixes_the_episodes_in_mujoco_too():
    from morlnav.envs.mujoco_env import MuJoCoNavEnv

    rollouts = []
    for _ in range(2):
        env = MuJoCoNavEnv("B")
        obs = [env.reset(seed=7)[0]]
        for t in range(15):
            obs.append(env.step(np.array([0.5, np.sin(t)], np.float32))[0])
        obs.append(env.reset()[0])  # the chain goes on
        rollouts.append(np.stack(obs))
    np.testing.assert_array_equal(rollouts[0], rollouts[1])
    j = NavEnv("B")  # the kinematic env, the same calls: the key chain is the same, so is the next episode
    j.reset(seed=7)
    for t in range(15):
        j.step(np.array([0.5, np.sin(t)], np.float32))
    j.reset()
    for field in ("pos", "goal", "heading", "mover_phase"):
        np.testing.assert_array_equal(j.state_dict()[field], env.state_dict()[field])


@needs_mujoco
def test_the_idealised_robot_follows_the_kinematic_env():
    jax_env, _ = _engines("empty", lidar_noise=0.0)
    from morlnav.envs.mujoco_env import MuJoCoNavEnv

    mj_env = MuJoCoNavEnv("empty", lidar_noise=0.0, robot="idealised")
    options = {"start": (-1.5, -1.5), "goal": (1.8, 1.8), "heading": 0.0}
    jax_env.reset(options=options)
    mj_env.reset(options=options)
    worst = worst_heading = 0.0
    for t in range(60):  # 6 s of commands that change every step
        a = np.array([0.8 * np.cos(0.2 * t), 0.6 * np.sin(0.15 * t)], np.float32)
        o1, *_ = jax_env.step(a)
        o2, *_ = mj_env.step(a)
        s1, s2 = jax_env.state_dict(), mj_env.state_dict()
        worst = max(worst, float(np.linalg.norm(s1["pos"] - s2["pos"])))
        worst_heading = max(worst_heading, abs(float(s1["heading"] - s2["heading"])))
        # MuJoCo's beams are the scan of its own pose (beams grazing a wall amplify the small pose
        # difference between the engines, so they are not compared with the kinematic env's)
        at_pose = core.lidar_ranges(None, mj_env.params, jnp.asarray(s2["pos"]), jnp.float32(s2["heading"]),
                                    jnp.zeros((0, 2)))
        np.testing.assert_allclose(o2[:40], np.asarray(at_pose) / 3.5, atol=1e-3 / 3.5 + 1e-6)
        np.testing.assert_allclose(o2[40:], o1[40:], atol=0.02)  # goal distance and angle, previous action
    assert worst < 0.012  # the tolerance of docs/WORLD.md "MuJoCo"
    assert worst_heading < 0.05  # rad (0.032 measured: 1.8 degrees after 6 s of changing turns)


CRASHES = [  # (stage, reset options, action, outcome)
    ("empty", {"start": (1.8, 0.0), "heading": 0.0, "goal": (-1.5, 0.0)}, FORWARD, "COLLISION_WALL"),
    ("static", {"start": (1.1, -0.3), "heading": np.pi / 2, "goal": (-1.5, -1.5)}, FORWARD, "COLLISION_WALL"),
    ("B", {"start": (0.5, 1.0), "heading": 0.0, "goal": (0.5, -1.5), "mover_phase": [0.0] * 6}, STILL,
     "COLLISION_OBSTACLE"),
    ("empty", {"start": (0.0, 0.0), "heading": 0.0, "goal": (1.0, 0.0)}, FORWARD, "SUCCESS"),
]


@needs_mujoco
@pytest.mark.parametrize("stage, options, action, outcome", CRASHES, ids=["wall", "box", "mover", "goal"])
def test_scripted_episodes_end_alike_in_both_engines(stage, options, action, outcome):
    jax_env, mj_env = _engines(stage, lidar_noise=0.0)
    got1, steps1, pos1 = _play(jax_env, options, action)
    got2, steps2, pos2 = _play(mj_env, options, action)
    assert got1 == got2 == outcome
    if outcome == "COLLISION_OBSTACLE":  # the robot stood still: the mover came to it on the same clock
        assert steps2 == steps1
        np.testing.assert_allclose(pos2, pos1, atol=1e-3)
    else:  # the wheeled robot, accelerating and capped at 0.211 m/s, gets there a little later
        assert steps1 <= steps2 <= steps1 + 4


@needs_mujoco
def test_a_collision_stops_the_mujoco_robot_where_it_touches():
    from morlnav.envs.mujoco_env import MuJoCoNavEnv

    env = MuJoCoNavEnv("empty", lidar_noise=0.0)
    outcome, _, pos = _play(env, CRASHES[0][1], FORWARD)
    assert outcome == "COLLISION_WALL"
    # the first physics step closer than 0.13 m to the wall at x = 2.35: past 2.22 m by less than a
    # physics step's travel (0.22 m/s x 2 ms = 0.44 mm)
    assert 2.35 - 0.13 - 1e-6 < pos[0] <= 2.35 - 0.13 + 4.4e-4
    assert env.world.pose()[0] == pytest.approx(float(pos[0]), abs=1e-6)  # MuJoCo rewound to that pose


@needs_mujoco
def test_mujoco_env_pickles_mid_episode():
    from morlnav.envs.mujoco_env import MuJoCoNavEnv

    env = MuJoCoNavEnv("B")
    env.reset(seed=3)
    for _ in range(5):
        env.step(FORWARD)
    twin = pickle.loads(pickle.dumps(env))
    for _ in range(5):
        o1, r1, *_ = env.step(np.array([0.3, 0.7], np.float32))
        o2, r2, *_ = twin.step(np.array([0.3, 0.7], np.float32))
        np.testing.assert_array_equal(o1, o2)
        assert r1 == r2


@needs_mujoco
def test_mo_mujoco_reward_is_the_vector_of_the_scalar():
    from morlnav.envs.mujoco_env import MOMuJoCoNavEnv, MuJoCoNavEnv

    mo, single = MOMuJoCoNavEnv("B"), MuJoCoNavEnv("B")
    mo.reset(seed=1)
    single.reset(seed=1)
    for _ in range(10):
        _, vec, *_ = mo.step(FORWARD)
        _, r, *_ = single.step(FORWARD)
        assert vec.shape == (4,) and vec.dtype == np.float32
        assert float(np.sum(vec)) == pytest.approx(r, abs=1e-5)


@needs_mujoco
def test_a_policy_runs_unchanged_through_evaluate_policy_in_mujoco():
    from morlnav.evaluate import evaluate_policy

    jax_summary = evaluate_policy(lambda obs: FORWARD, "empty", episodes=3)
    mj_summary = evaluate_policy(lambda obs: FORWARD, "empty", episodes=3, engine="mujoco")
    assert mj_summary["policy"]["env_id"] == "morlnav/MuJoCo-StageEmpty-v0"
    assert mj_summary["policy"]["engine"] == "mujoco"
    assert mj_summary["metrics"] == jax_summary["metrics"]
    # the same straight-line episodes: the outcomes agree, the wheeled robot is slower
    assert mj_summary["per_seed"]["success_rate"] == jax_summary["per_seed"]["success_rate"]
    speed = [s["across_seeds"]["mean_speed"]["mean"] for s in (jax_summary, mj_summary)]
    assert speed == pytest.approx([0.22, 0.22], abs=1e-6)  # the commanded speed, in both
    ttg = [s["across_seeds"]["time_to_goal"]["mean"] for s in (jax_summary, mj_summary)]
    assert ttg[0] is None or ttg[1] >= ttg[0]


@needs_mujoco
def test_eval_engine_mujoco_reports_both_engines_and_the_gap(tiny_runs, tmp_path):
    from morlnav import api
    from morlnav.evaluate.transfer import evaluate_transfer_run

    _, run = tiny_runs["td3"]
    out = tmp_path / "t.json"
    res = runner.invoke(app, ["eval", str(run), "--engine", "mujoco", "--episodes", "3", "--json", str(out)])
    assert res.exit_code == 0, res.output
    assert "Transfer to MuJoCo (burger robot): stage B, 3 episodes x 2 seed(s)" in res.output
    result = json.loads(out.read_text())
    (c,) = result["comparisons"]
    assert c["preference"] is None and result["robot"] == "burger"
    # the kinematic column is the run's own evaluation
    assert c["jax"]["per_seed"] == api.evaluate_run(run, 3)["per_seed"]
    for key in ("success_rate", "collision_rate", "min_clearance"):
        want = np.mean(np.subtract(c["mujoco"]["per_seed"][key], c["jax"]["per_seed"][key]))
        assert c["gap"][key]["mean"] == pytest.approx(want, abs=1e-9)
    assert np.shape(c["mujoco"]["per_episode"]["outcome"]) == (2, 3)
    # a multi-objective run: one comparison per preference
    _, mo_run = tiny_runs["mo-td3"]
    mo = evaluate_transfer_run(mo_run, 2)
    assert [x["preference"] for x in mo["comparisons"]] == ["balanced", "safety", "speed"]
    assert mo["comparisons"][1]["weights"] == pytest.approx([0.1, 0.7, 0.1, 0.1])


@needs_mujoco
def test_eval_engine_mujoco_bad_requests(tiny_runs, tmp_path):
    _, run = tiny_runs["td3"]
    out = tmp_path / "t.json"
    cases = [
        (["--engine", "bullet"], "--engine must be jax or mujoco; got 'bullet'"),
        (["--engine", "mujoco", "--robot", "heavy"], "--robot must be one of burger, idealised; got 'heavy'"),
        (["--robot", "idealised"], "--robot is for --engine mujoco"),
        (["--engine", "mujoco", "--perturb"], "drop --perturb"),
        (["--engine", "mujoco", "--weights-grid", "2"], "drop --weights-grid"),
        (["--engine", "mujoco", "--weights", "safety"], "single-objective run"),
    ]
    for args, message in cases:
        res = runner.invoke(app, ["eval", str(run), "--episodes", "2", "--json", str(out), *args])
        assert res.exit_code == 2 and message in res.output, (args, res.output)
        assert not out.exists()


def test_without_the_extra_the_errors_name_it(monkeypatch, tiny_runs, tmp_path):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco now raises ImportError
    from morlnav.envs.mujoco_env import MuJoCoNavEnv

    with pytest.raises(ImportError, match=r"pip install -e '\.\[mujoco\]'"):
        MuJoCoNavEnv("B")
    with pytest.raises(ImportError, match=r"the mujoco package: pip install -e '\.\[mujoco\]'"):
        gym.make("morlnav/MuJoCo-StageB-v0")
    _, run = tiny_runs["td3"]
    out = tmp_path / "t.json"
    res = runner.invoke(app, ["eval", str(run), "--engine", "mujoco", "--json", str(out)])
    assert res.exit_code == 2
    assert res.output.strip().splitlines() == [
        "error: --engine mujoco: the MuJoCo engine needs the mujoco package: pip install -e '.[mujoco]'"]
    assert not out.exists()


BAD_STAGES = [
    ("overlapping boxes", {"static_boxes": [{"center": [0.0, 0.0], "half_size": [0.3, 0.3]},
                                            {"center": [0.5, 0.0], "half_size": [0.3, 0.3]}]},
     "field 'static_boxes[1]' overlaps static_boxes[0]"),
    ("mover through a box", {"static_boxes": [{"center": [0.0, 0.0], "half_size": [0.2, 0.2]}],
                             "movers": [{"radius": 0.15, "period": 20.0,
                                         "keyframes": [[0.0, -1.5, 0.3], [10.0, 1.5, 0.3]]}]},
     "field 'movers[0].keyframes[0]' moves the mover (radius 0.15 m) through static_boxes[0]"),
]


@needs_mujoco
@pytest.mark.parametrize("what, fields, message", BAD_STAGES, ids=[b[0] for b in BAD_STAGES])
def test_a_stage_neither_engine_can_hold_gets_the_loaders_error(tmp_path, what, fields, message):
    from morlnav.envs.mujoco_env import MuJoCoNavEnv

    path = tmp_path / "bad.yaml"
    path.write_text(json.dumps({"name": "bad", **fields}))
    errors = []
    for make in (NavEnv, MuJoCoNavEnv):
        with pytest.raises(StageError) as info:
            make(str(path))
        errors.append(str(info.value))
    assert errors[0] == errors[1] and message in errors[0] and str(path) in errors[0]


@needs_mujoco
def test_robot_must_be_known():
    from morlnav.envs.mujoco_env import MuJoCoNavEnv

    with pytest.raises(ValueError, match="robot must be one of burger, idealised"):
        MuJoCoNavEnv("B", robot="heavy")
    with pytest.raises(ValueError, match=r"dt must be a multiple of the physics step 0\.002 s; got 0\.125"):
        MuJoCoNavEnv("B", dt=0.125)
    assert MuJoCoNavEnv("B", dt=0.05).physics_steps == 25


@needs_mujoco
def test_an_exported_policy_runs_unchanged_in_mujoco(tiny_runs, tmp_path):
    from morlnav.deploy.export import export_policy
    from morlnav.deploy.runtime import load
    from morlnav.evaluate import evaluate_policy
    from morlnav.evaluate.transfer import evaluate_transfer_run

    _, run = tiny_runs["td3"]
    policy = load(str(export_policy(run, tmp_path / "policy")))  # NumPy only: what the robot runs
    summary = evaluate_policy(lambda obs: policy.act(obs), "B", episodes=3, engine="mujoco",
                              env_kwargs={"timeout": 3.0})
    # seed 0 of the run in MuJoCo, played by morlnav's own policy: the same episodes, the same ends
    ours = evaluate_transfer_run(run, 3)["comparisons"][0]["mujoco"]
    assert summary["per_seed"]["success_rate"][0] == ours["per_seed"]["success_rate"][0]
    assert summary["per_seed"]["collision_rate"][0] == ours["per_seed"]["collision_rate"][0]
    assert summary["per_seed"]["path_length_all"][0] == pytest.approx(ours["per_seed"]["path_length_all"][0],
                                                                      abs=1e-4)


@needs_mujoco
def test_gymnasium_vectorises_the_mujoco_env():
    envs = gym.make_vec("morlnav/MuJoCo-StageB-v0", num_envs=2, vectorization_mode="sync")
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (2, 44)
    obs, reward, terminated, truncated, info = envs.step(np.stack([FORWARD, STILL]))
    assert obs.shape == (2, 44) and reward.shape == (2,) and set(info["outcome"]) <= {"NONE"}
    envs.close()
