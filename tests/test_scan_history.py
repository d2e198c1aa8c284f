"""``scan_history``: observations that hold the previous scans (the movers' motion, which one
scan cannot show). The layout against the simulator's own scans, the spaces, bad values, a
run that trains with it, and the robot runtime building the same observations as the
simulator (hand-worked ticks, and a closed loop against the in-process episodes)."""

from __future__ import annotations

import json
import math

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import TINY
from gymnasium.utils.env_checker import check_env

from morlnav import api
from morlnav.deploy import runtime as rt
from morlnav.deploy.export import export_policy
from morlnav.deploy.simrobot import SuiteWorld, play_suite
from morlnav.envs.nav_env import NavEnv
from morlnav.runs import ConfigError, env_params, load_policy
from morlnav.sim import core
from morlnav.sim.params import make_params

STEP40 = 2 * math.pi / 40


def _rollout(params, steps, action=(0.6, 0.4)):
    obs, state = core.reset(jax.random.PRNGKey(3), params)
    out = [np.asarray(obs)]
    for t in range(steps):
        obs, state, *_ = core.step(jax.random.PRNGKey(100 + t), state, jnp.asarray(action), params)
        out.append(np.asarray(obs))
    return out


@pytest.mark.parametrize("scan_period, stride", [(1, 1), (2, 1), (1, 3)])
def test_the_past_scans_are_the_scans_of_the_previous_observations(scan_period, stride):
    one = _rollout(make_params("B", scan_period=scan_period), 8)
    three = _rollout(make_params("B", scan_history=3, scan_period=scan_period, scan_stride=stride), 8)
    for t, obs in enumerate(three):
        assert obs.shape == (124,)
        np.testing.assert_array_equal(obs[:44], one[t])  # the usual 44 values, bit for bit
        # stride steps back, then twice that; before the start: the first observation's own scan
        np.testing.assert_array_equal(obs[44:84], three[max(t - stride, 0)][:40])
        np.testing.assert_array_equal(obs[84:124], three[max(t - 2 * stride, 0)][:40])
    assert not np.array_equal(three[6][:40], three[6][44:84])  # a fresh scan after the robot moved: they differ


def test_sizes_spaces_and_the_gymnasium_faces():
    assert make_params("B").observation_size == 44
    assert make_params("B", scan_history=2).observation_size == 84
    env = NavEnv("B", scan_history=3)
    assert env.observation_space.shape == (124,)
    space = env.observation_space
    assert space.low[44:].tolist() == [0.0] * 80 and space.high[44:].tolist() == [1.0] * 80
    check_env(env, skip_render_check=True)
    env.close()
    vec = gym.make_vec("morlnav/MO-StageB-v0", num_envs=2, vectorization_mode="vector_entry_point", scan_history=2)
    obs, _ = vec.reset(seed=0)
    obs2, reward, *_ = vec.step(np.zeros((2, 2), np.float32))
    assert obs.shape == obs2.shape == (2, 84) and reward.shape == (2, 4)
    np.testing.assert_array_equal(obs2[:, 44:], obs[:, :40])
    vec.close()


def test_bad_scan_history_is_refused_naming_it():
    for value in (0, 9, 1.5, True):
        with pytest.raises(ValueError, match=r"scan_history must be an integer in \[1, 8\]"):
            make_params("B", scan_history=value)
    with pytest.raises(ValueError, match=r"scan_stride must be an integer in \[1, 20\]"):
        make_params("B", scan_history=2, scan_stride=21)
    for key, value in (("env.scan_history", 0), ("env.scan_history", 9), ("env.scan_stride", 0)):
        with pytest.raises(ConfigError, match=key):
            api.build_config("td3", "B", settings={key: value})


def _policy_folder(tmp_path, history: int, stride: int = 1):
    """A linear policy whose turn reads the first past beam: a = tanh(10, x[44]), so
    omega = 2 tanh(past beam 0) (and v = 0.22)."""
    size = 40 * history + 4
    meta = {"format": 1, "network": {"layers": [{"w": "layer0_w", "b": "layer0_b"}], "output": "tanh"},
            "observation": {"size": size, "scan_history": history, "scan_stride": stride, "beams": 40,
                            "range_min": 0.12, "range_max": 3.5, "goal_distance_norm": 5.94},
            "actions": {"kind": "continuous", "v_max": 0.22, "w_max": 2.0}, "preference": {"dim": 0},
            "robot": {"collision_distance": 0.13, "goal_tolerance": 0.2, "control_period": 0.1, "timeout": 50.0}}
    w = np.zeros((size, 2), np.float32)
    w[44, 1] = 1.0
    (tmp_path / "policy.json").write_text(json.dumps(meta))
    np.savez(tmp_path / "policy.npz", layer0_w=w, layer0_b=np.array([10.0, 0.0], np.float32))
    return str(tmp_path)


def test_the_runtime_holds_the_scans_of_the_ticks_before_and_starts_over_after_a_standstill(tmp_path):
    ctl = rt.Controller(rt.load(_policy_folder(tmp_path, 2)))
    assert ctl.set_goal(2.0, 0.0, "odom", 0.0) is None

    def tick(t, metres, scan_t=None):
        ctl.set_scan([metres] * 40, 0.0, STEP40, 0.12, 3.5, t if scan_t is None else scan_t)
        ctl.set_odom(0.0, 0.0, 0.0, t)
        return ctl.tick(t)

    def omega(metres):  # what the policy turns when the past beam 0 read ``metres``
        return 2.0 * math.tanh(metres / 3.5)

    assert tick(1.0, 2.0).omega == pytest.approx(omega(2.0), abs=1e-6)  # the first tick's past: its own scan
    assert tick(1.1, 1.0).omega == pytest.approx(omega(2.0), abs=1e-6)  # the scan before
    assert tick(1.2, 0.5).omega == pytest.approx(omega(1.0), abs=1e-6)
    assert tick(2.0, 0.5, scan_t=1.2).reason == "stale_scan"  # a standstill: the history starts over
    assert tick(2.1, 3.0).omega == pytest.approx(omega(3.0), abs=1e-6)
    assert ctl.set_goal(1.0, 1.0, "odom", 2.2) is None and ctl.past is None  # a new goal starts over too
    (tmp_path / "bad").mkdir()
    folder = _policy_folder(tmp_path / "bad", 2)
    meta = json.loads((tmp_path / "bad" / "policy.json").read_text())
    meta["observation"]["size"] = 44
    (tmp_path / "bad" / "policy.json").write_text(json.dumps(meta))
    with pytest.raises(rt.PolicyFormatError, match="observation.size 44 is not beams x scan_history"):
        rt.load(folder)


def test_with_a_stride_the_runtime_takes_the_scan_of_stride_ticks_before(tmp_path):
    ctl = rt.Controller(rt.load(_policy_folder(tmp_path, 2, stride=2)))
    assert ctl.set_goal(2.0, 0.0, "odom", 0.0) is None
    omegas = []
    for i, metres in enumerate((2.0, 1.0, 0.5, 3.0, 1.5)):
        t = 1.0 + 0.1 * i
        ctl.set_scan([metres] * 40, 0.0, STEP40, 0.12, 3.5, t)
        ctl.set_odom(0.0, 0.0, 0.0, t)
        omegas.append(ctl.tick(t).omega)
    # two ticks before; the first two ticks have none that old: the first tick's own scan
    want = [2.0 * math.tanh(m / 3.5) for m in (2.0, 2.0, 2.0, 1.0, 0.5)]
    assert omegas == pytest.approx(want, abs=1e-6)


# ----------------------------------------------------------------------------- scan_motion "changes"


def _wall_scan(pos, heading, wall_x=2.0):
    """The normalised 40 beams of a robot at ``pos``, ``heading`` before the one wall x =
    ``wall_x`` (infinite; nothing else within range): r = (wall_x - x) / cos(beam angle)."""
    ang = np.arange(40) * STEP40 + heading
    with np.errstate(divide="ignore"):
        r = np.where(np.cos(ang) > 1e-9, (wall_x - pos[0]) / np.cos(ang), np.inf)
    return np.minimum(r / 3.5, 1.0)


@pytest.mark.parametrize("seen_from", ["simulator", "runtime"])
def test_a_past_scan_seen_from_a_new_pose_is_the_scan_read_there(seen_from):
    then, now = (0.0, 0.0, 0.0), (0.5, 0.1, 0.3)
    past, here = _wall_scan(then[:2], then[2]), _wall_scan(now[:2], now[2])
    if seen_from == "simulator":
        params = make_params("empty")
        seen, known = core.seen_from(params, jnp.asarray(past, jnp.float32), jnp.asarray(then, jnp.float32),
                                     jnp.asarray(now, jnp.float32))
        seen, known, atol = np.asarray(seen), np.asarray(known), 2e-6
    else:
        seen, known = rt.seen_from(past, then, now, 3.5, 0.25)
        atol = 1e-12
    # Past beam ends within range lie on the wall between y = -3.28 and 3.28 (beams -69..69
    # degrees, neighbours at most 0.25 m apart in range: beams -54..54); seen from x = 0.5
    # along beam angle b + 0.3: beams whose ray meets the wall inside the joined segments.
    ray = np.arange(40) * STEP40 + 0.3
    hits_y = 0.1 + np.where(np.cos(ray) > 0, 1.5 * np.tan(ray), np.nan)
    joined_r = past * 3.5
    ok = (past < 1) & (np.roll(past, -1) < 1) & (np.abs(joined_r - np.roll(joined_r, -1)) <= 0.25)
    ends_y = np.arange(40) * 0 + joined_r * np.sin(np.arange(40) * STEP40)
    span = (ends_y[ok].min(), np.roll(ends_y, -1)[ok].max())
    inside = np.isfinite(hits_y) & (hits_y > span[0] + 1e-9) & (hits_y < span[1] - 1e-9)
    assert inside.sum() >= 9 and known[0]
    np.testing.assert_array_equal(known, inside)
    np.testing.assert_allclose(seen[known], here[known], atol=atol)  # a wall that stands still: no change
    assert np.all(seen[~known] == 0.0)


def test_changes_show_what_moved_and_nothing_else():
    params = make_params("empty", scan_history=2, scan_stride=1, scan_motion="changes")
    then, now = (0.0, 0.0, 0.0), (0.5, 0.1, 0.3)
    past, here = _wall_scan(then[:2], then[2]), _wall_scan(now[:2], now[2])
    moved = here.copy()
    moved[0] -= 0.1 / 3.5  # something 10 cm nearer along beam 0 now, 35 cm nearer along beam 1
    moved[1] -= 0.35 / 3.5
    for changes in (
            np.asarray(core.scan_changes(params, jnp.asarray(moved, jnp.float32), jnp.asarray(past, jnp.float32),
                                         jnp.asarray(then, jnp.float32), jnp.asarray(now, jnp.float32))),
            rt.scan_changes({"range_max": 3.5, "change_range": 0.2, "surface_gap": 0.25}, moved, past, then, now)):
        assert changes[0] == pytest.approx(-0.5, abs=1e-4)  # -0.1 m / 0.2 m
        assert changes[1] == -1.0  # clipped
        np.testing.assert_allclose(changes[2:], 0.0, atol=1e-4)


def test_the_changes_are_of_the_scan_and_pose_stride_steps_before():
    stride = 3
    one = _rollout(make_params("B"), 9)
    params = make_params("B", scan_history=2, scan_stride=stride, scan_motion="changes")
    obs, state = core.reset(jax.random.PRNGKey(3), params)
    seen = [(np.asarray(obs), np.array([*state.pos, state.heading], np.float32))]
    for t in range(9):
        obs, state, *_ = core.step(jax.random.PRNGKey(100 + t), state, jnp.asarray((0.6, 0.4)), params)
        seen.append((np.asarray(obs), np.array([*state.pos, state.heading], np.float32)))
    for t, (obs, pose) in enumerate(seen):
        assert obs.shape == (84,)
        np.testing.assert_array_equal(obs[:44], one[t])  # the usual 44 values, bit for bit
        before, then = seen[max(t - stride, 0)]
        want = core.scan_changes(params, obs[:40], before[:40], then, pose)
        np.testing.assert_allclose(obs[44:], np.asarray(want), atol=1e-6)
    np.testing.assert_allclose(seen[0][0][44:], 0.0, atol=1e-5)  # the first observation's past is its own
    assert np.abs(seen[-1][0][44:]).max() > 0.0
    space = NavEnv("B", scan_history=2, scan_motion="changes").observation_space
    assert space.low[44:].tolist() == [-1.0] * 40 and space.high[44:].tolist() == [1.0] * 40


def test_bad_scan_motion_is_refused_naming_it():
    with pytest.raises(ValueError, match="scan_motion must be one of scans, changes; got 'diff'"):
        make_params("B", scan_history=2, scan_motion="diff")
    with pytest.raises(ValueError, match="scan_motion 'changes' needs scan_history >= 2"):
        make_params("B", scan_motion="changes")
    with pytest.raises(ConfigError, match="env.scan_motion"):
        api.build_config("td3", "B", settings={"env.scan_history": 2, "env.scan_motion": "diff"})


def test_a_policy_file_with_a_bad_scan_motion_is_refused_naming_the_field(tmp_path):
    folder = _policy_folder(tmp_path, 2)
    meta = json.loads((tmp_path / "policy.json").read_text())
    for observation, message in (({"scan_motion": "diff"}, "observation.scan_motion must be one of scans, changes"),
                                 ({"scan_motion": "changes"}, "observation.change_range"),
                                 ({"scan_motion": "changes", "change_range": 0.2, "surface_gap": -1},
                                  "observation.surface_gap must be a number > 0")):
        (tmp_path / "policy.json").write_text(json.dumps({**meta, "observation": {**meta["observation"],
                                                                                   **observation}}))
        with pytest.raises(rt.PolicyFormatError, match=message):
            rt.load(folder)
    (tmp_path / "policy.json").write_text(json.dumps({**meta, "observation": {
        **meta["observation"], "scan_motion": "changes", "change_range": 0.2, "surface_gap": 0.25}}))
    assert rt.load(folder).observation["scan_motion"] == "changes"


# td3 learns from the changes, mo-td3 from the scans: each exported and driven by the runtime.
HISTORY_RUNS = {"td3": {"env.scan_motion": "changes"}, "mo-td3": {}}


@pytest.fixture(scope="module")
def history_runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("history")
    runs = {}
    for algo, extra in HISTORY_RUNS.items():
        cfg = api.build_config(algo, "B", episodes=4, seeds=[0, 1],
                               settings={**TINY, "env.scan_history": 3, "env.scan_stride": 2, **extra})
        runs[algo] = api.train(cfg, root / algo, progress=False)
    return runs


@pytest.mark.parametrize("algo", ["td3", "mo-td3"])
def test_a_run_with_scan_history_trains_and_the_exported_runtime_drives_as_in_process(history_runs, algo, tmp_path):
    run = history_runs[algo]
    cfg, agent, params = load_policy(run)
    assert env_params(cfg).observation_size == 124
    leaves = jax.tree_util.tree_leaves(params["net"] if agent.objectives > 1 else params)
    assert (2, 124 + (4 if agent.objectives > 1 else 0), 8) in [x.shape for x in leaves]  # the actor takes 124 values
    out = export_policy(run, tmp_path / "export")
    meta = json.loads((out / "policy.json").read_text())["observation"]
    assert (meta["size"], meta["scan_history"], meta["scan_stride"], len(meta["layout"])) == (124, 3, 2, 7)
    motion = HISTORY_RUNS[algo].get("env.scan_motion", "scans")
    assert meta["scan_motion"] == motion and ("change_range" in meta) == (motion == "changes")
    policy = rt.load(str(out))
    world = SuiteWorld(env_params(cfg), 3)
    want = play_suite(world, policy.act, 3)  # the simulator's observations
    settings = rt.SupervisorSettings(proximity_stop=False, goal_tolerance=0.0, timeout=1e9)
    ctl = rt.Controller(policy, settings)
    for e, ref in enumerate(want):  # the runtime's own observations, built from scans and odometry
        world.reset(e)
        ctl.set_goal(*world.goal, "odom", 0.0)
        traj = [list(world.pose[:2])]
        for t in range(ref["steps"]):
            now = 0.1 * (t + 1)
            ctl.set_scan(world.scan(40), 0.0, STEP40, 0.12, 3.5, now)
            ctl.set_odom(*world.pose, now)
            cmd = ctl.tick(now)
            world.step(np.array([2.0 * cmd.v / 0.22 - 1.0, cmd.omega / 2.0], np.float32))
            traj.append(list(world.pose[:2]))
        np.testing.assert_allclose(np.asarray(traj), np.asarray(ref["trajectory"]), atol=1e-4)
