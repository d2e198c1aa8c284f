"""The world's sim-to-real options: ``lidar_dropout``, ``scan_period``, ``action_delay``.

The defaults reproduce the world recorded before the options existed, bit for bit; each
option has the effect worked out by hand; the dropout fill is the robot runtime's rule;
the Gymnasium envs and run configs take them, and bad values are refused naming them;
``eval --perturb`` reports the suite under each.
"""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from typer.testing import CliRunner

from morlnav import api
from morlnav.cli.main import app
from morlnav.deploy import runtime
from morlnav.envs.nav_env import NavEnv
from morlnav.runs import env_params
from morlnav.runs.config import ConfigError
from morlnav.sim import core
from morlnav.sim.params import make_params

FIXTURE = Path(__file__).parent / "fixtures" / "trajectory_before_sim_to_real.json"
cli = CliRunner()


def scripted(params, steps=60, seed=7):
    """The scripted episode the fixture recorded (tests/fixtures: made at commit e8d93e3)."""
    key = jax.random.PRNGKey(seed)
    obs, state = core.reset(key, params)
    step = jax.jit(lambda k, s, a: core.step(k, s, a, params))
    poses, observations, states = [[float(state.pos[0]), float(state.pos[1]), float(state.heading)]], [obs], [state]
    for t in range(steps):
        a = jnp.array([np.sin(0.3 * t), np.cos(0.2 * t)], jnp.float32)
        obs, state, _, term, trunc, _ = step(jax.random.fold_in(key, t), state, a)
        poses.append([float(state.pos[0]), float(state.pos[1]), float(state.heading)])
        observations.append(obs)
        states.append(state)
        if bool(term) or bool(trunc):
            break
    return poses, [np.asarray(o) for o in observations], states


@pytest.mark.xla_optimized  # the fixture was recorded from optimised programs: the last bits depend on it
@pytest.mark.parametrize("stage", ["B", "A"])
def test_defaults_reproduce_the_world_before_the_options_bit_for_bit(stage):
    recorded = json.loads(FIXTURE.read_text())[stage]
    poses, observations, states = scripted(make_params(stage, lidar_noise=0.01))
    assert poses == recorded["poses"]
    assert [o.tolist() for o in observations] == recorded["observations"]
    assert states[-1].scan.shape == (0,) and states[-1].pending.shape == (0, 2)  # nothing more carried


def test_scan_period_holds_the_scan_between_refreshes():
    params = make_params("B", lidar_noise=0.0, scan_period=3)
    fresh = make_params("B", lidar_noise=0.0)
    _, held_obs, states = scripted(params, steps=12)
    _, fresh_obs, _ = scripted(fresh, steps=12)
    for t in range(len(held_obs)):
        # steps 0, 3, 6, ... refresh; others repeat the last refresh; the rest of the observation is live
        refresh = t - t % 3
        np.testing.assert_array_equal(held_obs[t][:40], fresh_obs[refresh][:40])
        np.testing.assert_array_equal(held_obs[t][40:], fresh_obs[t][40:])
    assert not np.array_equal(fresh_obs[1][:40], fresh_obs[0][:40])  # the robot moved: holding is visible
    assert states[1].scan.shape == (40,)


def test_action_delay_applies_each_command_steps_later():
    params = make_params("empty", lidar_noise=0.0, action_delay=2)
    state = core.state_at(params, (0.0, 0.0), 0.0, (2.0, 0.0))
    forward, turn = jnp.array([1.0, 0.0]), jnp.array([-1.0, 1.0])
    positions, prev = [], []
    for a in (forward, turn, turn, turn):
        _, state, _, _, _, info = core.step(None, state, a, params)
        positions.append(np.asarray(state.pos))
        prev.append(np.asarray(state.prev_action))
    # steps 1-2: the rest commands queued at reset (v = 0): the robot stays at the origin
    np.testing.assert_allclose(positions[0], [0.0, 0.0], atol=1e-7)
    np.testing.assert_allclose(positions[1], [0.0, 0.0], atol=1e-7)
    # step 3: the first command (full speed ahead, 0.22 m/s for 0.1 s): 0.022 m along x
    np.testing.assert_allclose(positions[2], [0.022, 0.0], atol=1e-6)
    # step 4: the second command (turn on the spot): the position stays, the heading turns 0.2 rad
    np.testing.assert_allclose(positions[3], [0.022, 0.0], atol=1e-6)
    assert float(state.heading) == pytest.approx(0.2, abs=1e-6)
    assert float(info["angular_velocity"]) == pytest.approx(2.0)  # the velocity in effect, not the newest
    # the observation's previous action is the newest command, as on the robot
    np.testing.assert_array_equal(prev[0], [1.0, 0.0])
    np.testing.assert_array_equal(prev[3], [-1.0, 1.0])


def test_lidar_dropout_fills_beams_as_the_robot_runtime_does():
    # The JAX fill and the runtime's NumPy fill agree on any mask.
    rng = np.random.default_rng(3)
    for _ in range(50):
        ranges = rng.uniform(0.2, 3.5, 40).astype(np.float32)
        valid = rng.random(40) < rng.uniform(0.0, 1.0)
        jax_fill = np.asarray(core.fill_invalid(jnp.asarray(ranges), jnp.asarray(valid), 3.5))
        np.testing.assert_allclose(jax_fill, runtime.fill_invalid(ranges.astype(np.float64), valid, 3.5), rtol=1e-6)
    # In the world: every beam is its true range or a neighbour's, about p of them replaced.
    params = make_params("B", lidar_noise=0.0, lidar_dropout=0.3)
    exact = make_params("B", lidar_noise=0.0)
    state = core.state_at(params, (0.5, -0.4), 0.7, (1.0, 1.0))
    truth = np.asarray(core.observation(None, exact, state))[:40]
    replaced = []
    for i in range(200):
        seen = np.asarray(core.observation(jax.random.PRNGKey(i), params, state))[:40]
        assert all(np.any(np.isclose(x, truth)) for x in seen)
        replaced.append(np.mean(~np.isclose(seen, truth)))
    # A replaced beam can equal its own range by chance only when neighbours are equal: rare here.
    assert 0.22 < float(np.mean(replaced)) < 0.33


def test_envs_and_configs_take_the_options_and_refuse_bad_values(tmp_path):
    env = NavEnv("B", lidar_dropout=0.2, scan_period=2, action_delay=1)
    check_env(env, skip_render_check=True)
    env.close()
    vec = gym.make_vec("morlnav/StageB-v0", num_envs=2, vectorization_mode="vector_entry_point", scan_period=2,
                       action_delay=1)
    obs, _ = vec.reset(seed=0)
    obs2, *_ = vec.step(np.zeros((2, 2), np.float32))
    np.testing.assert_array_equal(obs2[:, :40], obs[:, :40])  # step 1 of a 2-step scan period: held
    vec.close()
    cfg = api.build_config("td3", "B", settings={"env.lidar_dropout": 0.1, "env.scan_period": 2,
                                                 "env.action_delay": 1})
    p = env_params(cfg)
    assert (p.lidar_dropout, p.scan_period, p.action_delay) == (0.1, 2, 1)
    for key, value, text in (("env.scan_period", 0, "env.scan_period"), ("env.action_delay", -1, "env.action_delay"),
                             ("env.lidar_dropout", 1.0, "env.lidar_dropout"), ("env.scan_period", 1.5,
                                                                               "env.scan_period")):
        with pytest.raises(ConfigError, match=text):
            api.build_config("td3", "B", settings={key: value})
    for kwargs, name in (({"scan_period": 0}, "scan_period"), ({"action_delay": 51}, "action_delay"),
                         ({"lidar_dropout": -0.1}, "lidar_dropout")):
        with pytest.raises(ValueError, match=name):
            make_params("B", **kwargs)


def test_eval_perturb_reports_the_suite_under_each_option(tiny_runs, tmp_path):
    out = tmp_path / "perturb.json"
    res = cli.invoke(app, ["eval", str(tiny_runs["td3"][1]), "--episodes", "4", "--perturb", "--json", str(out)])
    assert res.exit_code == 0, res.output
    for name in ("as trained", "lidar_dropout=0.1", "scan_period=2", "action_delay=1", "all together"):
        assert name in res.output
    result = json.loads(out.read_text())
    assert [c["name"] for c in result["conditions"]][0] == "as trained"
    plain = api.evaluate_run(tiny_runs["td3"][1], 4)
    as_trained = result["conditions"][0]["summary"]
    assert as_trained["per_seed"]["success_rate"] == plain["per_seed"]["success_rate"]
    assert as_trained["per_seed"]["return"] == plain["per_seed"]["return"]
    together = result["conditions"][-1]["summary"]["suite"]
    assert (together["lidar_dropout"], together["scan_period"], together["action_delay"]) == (0.1, 2, 1)
    bad = cli.invoke(app, ["eval", str(tiny_runs["mo-td3"][1]), "--perturb", "--weights-grid", "2"])
    assert bad.exit_code == 2 and "--perturb" in bad.output
