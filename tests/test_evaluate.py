"""The evaluation suite: fixed keys, batched greedy runs, hand-checkable metrics, CIs, output."""

from __future__ import annotations

import json
import math
import zlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from rich.console import Console

from morlnav.evaluate import suite
from morlnav.sim import core
from morlnav.sim.outcomes import COLLISION_WALL, SUCCESS, TIMEOUT
from morlnav.sim.params import make_params

T = 300  # steps in a 30 s episode at dt = 0.1
RATES = ("success_rate", "collision_wall_rate", "collision_obstacle_rate", "timeout_rate")


def policy(p, obs):
    """One scripted family, so the tests share compiled suites: per seed, a constant action
    (``bias``) plus weights on a goal seeker, an ω alternator and a LiDAR-using term."""
    angle = obs[41] * jnp.pi
    seek = jnp.stack([2.0 * jnp.maximum(0.0, 1.0 - jnp.abs(angle) / 0.35) - 1.0, jnp.clip(2.0 * angle, -1.0, 1.0)])
    alt = jnp.where(obs[43] > 0, -1.0, 1.0)  # flip the sign of the previous ω each step
    turn = p["alt"] * alt + p["avoid"] * (obs[10] - obs[30])
    return jnp.clip(p["bias"] + p["seek"] * seek + jnp.stack([0.0, turn]), -1.0, 1.0)


def seeds(*rows):
    """Stack per-seed ``(bias0, bias1, seek, alt, avoid)`` rows into policy params with a seed axis."""
    a = jnp.asarray(rows, jnp.float32)
    return {"bias": a[:, :2], "seek": a[:, 2], "alt": a[:, 3], "avoid": a[:, 4]}


STILL = (-1, 0, 0, 0, 0)  # v = 0, ω = 0
STRAIGHT = (1, 0, 0, 0, 0)  # v = 0.22, ω = 0
SPIN = (-1, 0.5, 0, 0, 0)  # v = 0, ω = 1 rad/s
ALTERNATE = (-1, 0, 0, 1, 0)  # v = 0, ω = +2, -2, +2, ...
SEEK = (0, 0, 1, 0, 0)
SEEK_AVOID = (0, 0, 1, 0, 0.5)


SCRIPTED = (STILL, STRAIGHT, SPIN, SPIN, ALTERNATE, SEEK)  # seeds 0..5 of the `scripted` suite


@pytest.fixture(scope="module")
def scripted():
    """Stage ``empty``, no noise, 30 s: one compiled suite for all the scripted policies."""
    params = make_params("empty", lidar_noise=0.0, timeout=30.0)
    ep = suite.run_suite(params, policy, seeds(*SCRIPTED), episodes=16)
    return params, ep, suite.summarize(ep, suite.suite_meta(params, 16))


@pytest.fixture(scope="module")
def noisy():
    """Stage ``static`` with LiDAR noise and a policy that reads the LiDAR."""
    params = make_params("static", timeout=5.0)
    pp = seeds(SEEK_AVOID, SEEK_AVOID, SEEK)
    return params, pp, suite.run_suite(params, policy, pp, episodes=5)


# ----------------------------------------------------------------------------- keys


def test_default_seed_is_a_stable_function_of_the_stage_name():
    expected = (suite.SUITE_SEED_OFFSET + zlib.crc32(b"empty")) % 2**31
    assert suite.default_suite_seed("empty") == expected
    assert suite.default_suite_seed("B") != suite.default_suite_seed("A")
    assert suite.suite_meta(make_params("empty"), 3)["suite_seed"] == expected


def test_suite_keys_do_not_depend_on_the_episode_count():
    params = make_params("B")
    k5, k10 = np.asarray(suite.suite_keys(params, 5)), np.asarray(suite.suite_keys(params, 10))
    assert k5.shape == (5, 2)
    np.testing.assert_array_equal(k5, k10[:5])
    root = jax.random.PRNGKey(suite.default_suite_seed("B"))
    np.testing.assert_array_equal(k10[7], np.asarray(jax.random.fold_in(root, 7)))
    assert len({tuple(k) for k in k10}) == 10
    assert not np.array_equal(k5, np.asarray(suite.suite_keys(make_params("A"), 5)))
    assert not np.array_equal(k5, np.asarray(suite.suite_keys(params, 5, suite_seed=123)))


@pytest.mark.parametrize("bad", [0, -3, 2.0, True, "5", None])
def test_episodes_is_validated(bad):
    params = make_params("empty", timeout=1.0)
    with pytest.raises(ValueError, match="^episodes must be an integer >= 1"):
        suite.evaluate(params, policy, seeds(STILL), episodes=bad)
    with pytest.raises(ValueError, match="episodes"):
        suite.run_suite(params, policy, seeds(STILL), episodes=bad)


def test_policy_params_need_one_seed_axis():
    params = make_params("empty", timeout=1.0)
    with pytest.raises(ValueError, match="seed axis"):
        suite.run_suite(params, policy, {"bias": jnp.zeros((2, 2)), "seek": jnp.zeros(3)}, episodes=1)
    with pytest.raises(ValueError, match="seed axis"):
        suite.run_suite(params, policy, {"w": jnp.float32(1.0)}, episodes=1)


# ----------------------------------------------------------------------------- scripted policies


def test_arrays_have_seed_by_episode_shape(scripted):
    _, ep, summary = scripted
    assert set(ep) == set(suite.EPISODE_FIELDS)
    assert all(v.shape == (6, 16) for v in ep.values())
    assert summary["suite"]["seeds"] == 6 and summary["suite"]["episodes"] == 16
    assert summary["suite"]["stage"] == "empty"
    for key in RATES:  # every episode ends (the timeout at the latest), so the rates sum to 1
        assert len(summary["per_seed"][key]) == 6
    total = np.sum([summary["per_seed"][k] for k in RATES], axis=0)
    np.testing.assert_allclose(total, 1.0)


def test_a_robot_that_does_not_move_times_out(scripted):
    _, ep, summary = scripted
    s = 0
    assert np.all(ep["outcome"][s] == TIMEOUT) and np.all(ep["steps"][s] == T)
    np.testing.assert_allclose(ep["time"][s], 30.0, rtol=1e-5)
    np.testing.assert_array_equal(ep["path_length"][s], 0.0)
    np.testing.assert_array_equal(ep["smoothness"][s], 0.0)
    np.testing.assert_array_equal(ep["mean_speed"][s], 0.0)
    assert np.all(ep["min_clearance"][s] >= 0.35)  # the start margin; the robot never moves
    # Per step: r_vlinear = -2 (2.2)^2 = -9.68 and the -1 step penalty; r_distance = 0 (d = d0).
    np.testing.assert_allclose(ep["return_speed"][s], -10.68 * T, rtol=1e-5)
    np.testing.assert_allclose(ep["return_goal"][s], 0.0, atol=1e-5)
    np.testing.assert_array_equal(ep["return_safety"][s], 0.0)
    parts = sum(ep[f"return_{c}"][s] for c in ("goal", "safety", "speed", "smoothness"))
    np.testing.assert_allclose(ep["return"][s], parts, rtol=1e-5)
    per = {k: v[s] for k, v in summary["per_seed"].items()}
    assert per["timeout_rate"] == 1.0 and per["success_rate"] == 0.0
    assert per["spl"] == 0.0 and per["path_length_all"] == 0.0
    assert per["time_to_goal"] is None and per["path_length_success"] is None


def test_full_speed_straight_ahead(scripted):
    params, ep, _ = scripted
    s = 1
    out, steps = ep["outcome"][s], ep["steps"][s]
    np.testing.assert_allclose(ep["mean_speed"][s], 0.22, rtol=1e-6)
    np.testing.assert_array_equal(ep["smoothness"][s], 0.0)
    # One substep per step at dt = 0.1, so every step moves the full 0.022 m, the last included.
    np.testing.assert_allclose(ep["path_length"][s], 0.022 * steps, rtol=1e-4)
    np.testing.assert_allclose(ep["time"][s], 0.1 * steps, rtol=1e-4)
    # 6.6 m in 30 s is more than the arena's diagonal: it hits a wall unless it finds the goal.
    assert set(out.tolist()) <= {SUCCESS, COLLISION_WALL} and np.all(steps < T)
    hit = out == COLLISION_WALL
    assert hit.any()
    assert np.all(ep["min_clearance"][s][hit] < params.collision_threshold)
    assert np.all(ep["min_clearance"][s][~hit] >= params.collision_threshold)


def test_smoothness_of_constant_and_alternating_omega(scripted):
    _, ep, summary = scripted
    # Constant ω = 1 rad/s: only the first step has Δω (against rest), so the mean is |ω| / T.
    np.testing.assert_allclose(ep["smoothness"][2], 1.0 / T, rtol=1e-5)
    # ω = +2, -2, +2, ...: |Δω| is 2 once, then 4 for T - 1 steps.
    np.testing.assert_allclose(ep["smoothness"][4], (2.0 + 4.0 * (T - 1)) / T, rtol=1e-5)
    assert np.all(ep["outcome"][2] == TIMEOUT) and np.all(ep["path_length"][2] == 0.0)
    assert summary["per_seed"]["smoothness"][2] == pytest.approx(1.0 / T, rel=1e-5)


def test_seeds_with_identical_params_give_identical_rows(scripted, noisy):
    _, ep, _ = scripted
    for v in ep.values():
        np.testing.assert_array_equal(v[2], v[3])
    _, _, ep = noisy
    for v in ep.values():
        np.testing.assert_array_equal(v[0], v[1])
    assert not np.array_equal(ep["return"][0], ep["return"][2])  # the LiDAR term changes the run


# ----------------------------------------------------------------------------- goal seeker


def test_goal_seeker_succeeds_on_empty_with_a_sensible_spl(scripted):
    params, ep, summary = scripted
    s = 5
    per = {k: v[s] for k, v in summary["per_seed"].items()}
    assert per["success_rate"] >= 0.95
    assert 0.0 < per["spl"] <= 1.0
    ok = ep["outcome"][s] == SUCCESS
    line, path = ep["straight_line_distance"][s], ep["path_length"][s]
    # Success is declared within goal_threshold of the goal, so a successful path can be shorter
    # than the straight line, but by less than the threshold (triangle inequality).
    assert np.all(path[ok] >= line[ok] - params.goal_threshold)
    assert np.all(path[ok] <= line[ok] + 1.0)  # it turns on the spot, then drives straight
    # SPL's l_i: the straight line less the success radius (the shortest successful path).
    shortest = line - params.goal_threshold
    assert np.allclose(ep["shortest_path"][s], shortest, atol=1e-6)
    spl = np.mean(np.where(ok, shortest / np.maximum(path, shortest), 0.0))
    assert spl < 1.0  # the turn on the spot and the last step's overshoot make paths a bit longer
    assert per["spl"] == pytest.approx(spl, rel=1e-6)
    assert per["time_to_goal"] == pytest.approx(float(np.mean(ep["time"][s][ok])), rel=1e-6)
    assert per["path_length_success"] == pytest.approx(float(np.mean(path[ok])), rel=1e-6)
    np.testing.assert_allclose(ep["time"][s], 0.1 * ep["steps"][s], rtol=1e-4)
    one = suite.summarize({k: v[s:s + 1] for k, v in ep.items()})["across_seeds"]["success_rate"]
    assert one == {"mean": per["success_rate"], "ci95": None, "n": 1}  # one seed: no interval


# ----------------------------------------------------------------------------- determinism


def test_runs_are_deterministic_and_episode_i_is_fixed(noisy):
    params, pp, ep5 = noisy
    again = suite.run_suite(params, policy, pp, episodes=5)
    ep10 = suite.run_suite(params, policy, pp, episodes=10)
    for k in suite.EPISODE_FIELDS:
        np.testing.assert_array_equal(ep5[k], again[k])
        np.testing.assert_array_equal(ep5[k], ep10[k][:, :5])
    other = suite.run_suite(params, policy, pp, episodes=5, suite_seed=1)
    assert not np.array_equal(ep5["straight_line_distance"], other["straight_line_distance"])


def test_suite_matches_a_step_by_step_replay(noisy):
    """Episode 2, seed 2, replayed with core.reset / core.step from the documented keys."""
    params, pp, ep = noisy
    p = jax.tree.map(lambda x: x[2], pp)
    k_reset, k_noise = jax.random.split(suite.suite_keys(params, 5)[2])
    step = jax.jit(lambda k, s, a: core.step(k, s, a, params))
    act = jax.jit(policy)
    obs, state = jax.jit(lambda k: core.reset(k, params))(k_reset)
    ret, path, dw, prev_w = 0.0, 0.0, 0.0, 0.0
    for t in range(params.timeout_steps):
        obs, new, r, term, trunc, info = step(jax.random.fold_in(k_noise, t), state, act(p, obs))
        ret += float(r)
        path += float(jnp.linalg.norm(new.pos - state.pos))
        dw += abs(float(info["angular_velocity"]) - prev_w)
        prev_w = float(info["angular_velocity"])
        state = new
        if bool(term) or bool(trunc):
            break
    assert ep["outcome"][2, 2] == int(info["outcome"])
    assert ep["steps"][2, 2] == t + 1
    assert ep["return"][2, 2] == pytest.approx(ret, rel=1e-4)
    assert ep["path_length"][2, 2] == pytest.approx(path, rel=1e-4)
    assert ep["smoothness"][2, 2] == pytest.approx(dw / (t + 1), rel=1e-4)


def test_a_traced_episode_records_what_it_played(noisy):
    """``scan_episode`` with a trace: the same metrics as the suite's, its played steps as many
    as the episode's, the traced rewards and actions those of the played steps, and the traced
    states those the actions were taken in."""
    params, pp, ep = noisy
    p = jax.tree.map(lambda x: x[2], pp)
    key = suite.suite_keys(params, 5)[2]
    def trace(obs, action, info, state):
        return info["reward_components"], action, state.pos

    metrics, ((r, a, pos), played) = jax.jit(lambda k: suite.scan_episode(params, policy, p, k, trace=trace))(key)
    for k in suite.EPISODE_FIELDS:
        np.testing.assert_array_equal(metrics[k], ep[k][2, 2])
    assert played.shape == (params.timeout_steps,) and r.shape == (params.timeout_steps, 4)
    n = int(ep["steps"][2, 2])
    np.testing.assert_array_equal(np.asarray(played), np.arange(params.timeout_steps) < n)
    for j, c in enumerate(suite.OBJECTIVES):
        assert float(r[:n, j].sum()) == pytest.approx(float(ep[f"return_{c}"][2, 2]), rel=1e-4, abs=1e-3)
    k_reset, k_noise = jax.random.split(key)
    obs0, state0 = core.reset(k_reset, params)
    np.testing.assert_allclose(np.asarray(a[0]), np.asarray(policy(p, obs0)), rtol=1e-6)
    # the state each action was taken in: the reset's first, then the state its step led to
    state1 = core.step(jax.random.fold_in(k_noise, 0), state0, a[0], params)[1]
    np.testing.assert_array_equal(np.asarray(pos[0]), np.asarray(state0.pos))
    np.testing.assert_allclose(np.asarray(pos[1]), np.asarray(state1.pos), rtol=1e-6)


# ----------------------------------------------------------------------------- statistics


def _synthetic():
    """3 seeds x 4 episodes with hand-picked values."""
    outcome = np.array([[1, 1, 2, 4], [1, 2, 3, 4], [2, 2, 4, 4]])
    f = np.zeros((3, 4))
    ep = {k: f.copy() for k in suite.EPISODE_FIELDS}
    ep["outcome"] = outcome
    ep["time"] = np.array([[10.0, 20.0, 3.0, 50.0], [12.0, 1.0, 1.0, 50.0], [1.0, 1.0, 50.0, 50.0]])
    ep["straight_line_distance"] = np.array([[2.0, 3.0, 2.0, 2.0], [1.0, 1.0, 1.0, 1.0], [1.0, 1.0, 1.0, 1.0]])
    ep["shortest_path"] = ep["straight_line_distance"]  # SPL's l_i, set by hand here
    ep["path_length"] = np.array([[2.5, 2.9, 1.0, 0.0], [4.0, 1.0, 1.0, 1.0], [1.0, 1.0, 1.0, 1.0]])
    return ep


def test_ci_worked_by_hand_for_three_seeds():
    summary = suite.summarize(_synthetic())
    per, across = summary["per_seed"], summary["across_seeds"]
    assert per["success_rate"] == [0.5, 0.25, 0.0]
    assert per["collision_wall_rate"] == [0.25, 0.25, 0.5]
    assert per["collision_obstacle_rate"] == [0.0, 0.25, 0.0]
    assert per["timeout_rate"] == [0.25, 0.25, 0.5]
    # mean 0.25, sample sd 0.25, half-width t(0.975, 2) * 0.25 / sqrt(3)
    assert across["success_rate"]["mean"] == pytest.approx(0.25)
    assert across["success_rate"]["ci95"] == pytest.approx(4.302653 * 0.25 / math.sqrt(3), rel=1e-6)
    assert across["success_rate"]["n"] == 3
    # time to goal: 15 and 12 s; seed 2 has no success, so n = 2 and t(0.975, 1) = 12.706205
    assert per["time_to_goal"] == [15.0, 12.0, None]
    assert across["time_to_goal"] == pytest.approx({"mean": 13.5, "ci95": 12.706205 * 1.5, "n": 2})
    # SPL seed 0: (2/2.5 + 3/3 + 0 + 0) / 4 = 0.45; seed 1: (1/4) / 4; seed 2: 0
    assert per["spl"] == pytest.approx([0.45, 0.0625, 0.0])
    assert per["path_length_success"] == pytest.approx([2.7, 4.0, None])
    assert per["path_length_all"] == pytest.approx([6.4 / 4, 7.0 / 4, 1.0])


def test_t_quantiles():
    assert suite.t_quantile_975(1) == pytest.approx(12.706205)
    assert suite.t_quantile_975(30) == pytest.approx(2.042272)
    values = [suite.t_quantile_975(df) for df in range(1, 200)]
    assert all(a > b for a, b in zip(values, values[1:], strict=False)) and values[-1] > 1.959964
    for df in (1, 4, 29, 31, 45, 120):  # the t CDF at the quantile is 0.975 (float32 betainc)
        q = suite.t_quantile_975(df)
        cdf = 1.0 - 0.5 * float(jax.scipy.special.betainc(df / 2, 0.5, df / (df + q * q)))
        assert cdf == pytest.approx(0.975, abs=1e-6)
    assert suite.t_quantile_975(10**6) == pytest.approx(1.959964, abs=1e-5)
    with pytest.raises(ValueError):
        suite.t_quantile_975(0)


# ----------------------------------------------------------------------------- output


def test_json_and_table(tmp_path, scripted):
    _, _, summary = scripted
    path = suite.write_json(summary, tmp_path / "out" / "eval.json")
    text = path.read_text()
    assert "NaN" not in text
    assert json.loads(text) == json.loads(json.dumps(summary))
    assert [p.name for p in path.parent.iterdir()] == ["eval.json"]  # no temp file left behind
    assert json.loads(text)["per_seed"]["time_to_goal"][0] is None
    # Stray NaN or NumPy values are written as strict JSON too.
    suite.write_json({"x": float("nan"), "y": np.float32(1.5), "z": np.arange(2)}, path)
    assert json.loads(path.read_text()) == {"x": None, "y": 1.5, "z": [0, 1]}

    table = suite.format_table(summary)
    assert table.row_count == len(suite.METRIC_KEYS)
    assert len(table.columns) == 4 + 6
    console = Console(width=200, record=True)
    console.print(table)
    out = console.export_text()
    assert "success rate" in out and "SPL" in out and "stage empty" in out


def test_evaluate_is_run_suite_then_summarize(scripted):
    params, ep, summary = scripted
    got = suite.evaluate(params, policy, seeds(*SCRIPTED), episodes=16)
    assert got == summary
    assert set(got["across_seeds"]) == set(suite.METRIC_KEYS)
    json.dumps(got, allow_nan=False)
