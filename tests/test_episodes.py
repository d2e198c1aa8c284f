"""Scripted episodes ending in each outcome, plus determinism and jit/no-jit agreement."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from morlnav.sim import core
from morlnav.sim.outcomes import COLLISION_OBSTACLE, COLLISION_WALL, NONE, SUCCESS, TIMEOUT
from morlnav.sim.params import make_params
from morlnav.sim.stage import stage_from_dict

FULL_AHEAD = jnp.array([1.0, 0.0], jnp.float32)  # v = 0.22, omega = 0
STEP_LEN = 0.22 * 0.1


def _jit_step(params):
    return jax.jit(lambda key, state, action: core.step(key, state, action, params))


def _drive(params, state, action, max_steps):
    """Step until the episode ends; returns the list of (outcome, term, trunc, state, reward)."""
    step = _jit_step(params)
    key = jax.random.key(0)
    out = []
    for _ in range(max_steps):
        key, sub = jax.random.split(key)
        _, state, reward, term, trunc, info = step(sub, state, action)
        out.append((int(info["outcome"]), bool(term), bool(trunc), state, float(reward)))
        if bool(term) or bool(trunc):
            break
    return out


def _expect_end_at(hist, n, outcome, *, terminated=True):
    assert len(hist) == n, f"episode ended after {len(hist)} steps, expected {n}"
    for code, term, trunc, _, _ in hist[:-1]:
        assert code == NONE and not term and not trunc
    code, term, trunc, _, _ = hist[-1]
    assert code == outcome
    assert term is terminated
    assert trunc is (not terminated)


def test_drive_into_wall_is_collision_wall():
    params = make_params("empty", lidar_noise=0.0)
    state = core.state_at(params, (0.0, 0.0), 0.0, (-1.5, -1.5))
    hist = _drive(params, state, FULL_AHEAD, 200)
    # collision when 2.35 - 0.022 k < 0.13, i.e. k > 100.9 -> step 101
    _expect_end_at(hist, 101, COLLISION_WALL)
    final = hist[-1][3]
    assert float(final.pos[0]) == pytest.approx(101 * STEP_LEN, abs=1e-4)
    assert float(final.pos[1]) == pytest.approx(0.0, abs=1e-6)
    assert hist[-1][4] < -2000.0


def test_drive_into_wall_heading_minus_y():
    params = make_params("empty", lidar_noise=0.0)
    state = core.state_at(params, (0.5, 1.0), -math.pi / 2, (0.5, 2.0))
    hist = _drive(params, state, FULL_AHEAD, 300)
    # 1.0 + 2.35 = 3.35 to the -y face: 3.35 - 0.022 k < 0.13 -> k > 146.4 -> 147
    _expect_end_at(hist, 147, COLLISION_WALL)


def test_drive_into_static_box_is_collision_wall():
    stage = stage_from_dict(
        {"name": "onebox", "static_boxes": [{"center": [1.0, 0.0], "half_size": [0.2, 0.3]}]}
    )
    params = make_params(stage, lidar_noise=0.0)
    assert params.n_boxes == 1 and params.n_movers == 0
    state = core.state_at(params, (0.0, 0.0), 0.0, (-1.5, 1.5))
    hist = _drive(params, state, FULL_AHEAD, 200)
    # box face at x = 0.8: 0.8 - 0.022 k < 0.13 -> k > 30.45 -> 31
    _expect_end_at(hist, 31, COLLISION_WALL)
    assert float(core.static_clearance(params, hist[-1][3].pos)) == pytest.approx(
        0.8 - 31 * STEP_LEN, abs=1e-4
    )


def test_drive_into_mover_is_collision_obstacle():
    stage = stage_from_dict({
        "name": "onemover",
        "movers": [{"name": "still", "radius": 0.16, "period": 30.0, "keyframes": [[0, 1.0, 0.0]]}],
    })
    params = make_params(stage, lidar_noise=0.0)
    assert params.n_movers == 1 and params.n_boxes == 0
    state = core.state_at(params, (0.0, 0.0), 0.0, (-1.5, 1.5))
    hist = _drive(params, state, FULL_AHEAD, 200)
    # mover surface at x = 0.84: 0.84 - 0.022 k < 0.13 -> k > 32.27 -> 33
    _expect_end_at(hist, 33, COLLISION_OBSTACLE)
    # the stationary mover stays put through the wrap at its period (30 s)
    for t in (0.0, 3.3, 29.99, 30.0, 45.0):
        np.testing.assert_allclose(
            np.asarray(core.mover_positions(params, jnp.zeros(1), jnp.float32(t)))[0], [1.0, 0.0],
            atol=1e-6,
        )


def test_mover_nearer_than_wall_wins_the_outcome():
    # robot near the +y wall (clearance 0.15) driving into a mover: obstacle, not wall
    stage = stage_from_dict({
        "name": "wallmover",
        "movers": [{"radius": 0.16, "period": 10.0, "keyframes": [[0, 1.0, 2.0]]}],
    })
    params = make_params(stage, lidar_noise=0.0)
    state = core.state_at(params, (0.0, 2.2), 0.0, (-1.0, 0.0))
    hist = _drive(params, state, FULL_AHEAD, 100)
    # clearance(k) = hypot(1 - 0.022 k, 0.2) - 0.16 < 0.13 -> 1 - 0.022 k < sqrt(0.29^2 - 0.2^2)
    # = 0.21, i.e. k > 35.9 -> 36 (the wall stays 0.15 m away all along)
    k = math.floor((1 - math.sqrt(0.29**2 - 0.2**2)) / STEP_LEN) + 1
    assert k == 36
    _expect_end_at(hist, k, COLLISION_OBSTACLE)


def test_drive_to_goal_is_success():
    params = make_params("empty", lidar_noise=0.0)
    start, goal = (-1.0, -0.5), (1.0, 1.0)  # 2.5 m apart
    heading = math.atan2(goal[1] - start[1], goal[0] - start[0])
    state = core.state_at(params, start, heading, goal)
    hist = _drive(params, state, FULL_AHEAD, 300)
    expected = math.ceil((2.5 - 0.20) / STEP_LEN)  # 104.5 -> 105
    _expect_end_at(hist, expected, SUCCESS)
    assert hist[-1][4] > 2000.0
    assert float(jnp.linalg.norm(hist[-1][3].pos - jnp.array(goal))) < 0.20


def test_spin_in_place_times_out_at_step_20():
    params = make_params("empty", lidar_noise=0.0, timeout=2.0)
    assert params.timeout_steps == 20
    state = core.state_at(params, (0.3, -0.2), 0.0, (1.5, 1.5))
    spin = jnp.array([-1.0, 1.0], jnp.float32)  # v = 0, omega = 2
    hist = _drive(params, state, spin, 100)
    _expect_end_at(hist, 20, TIMEOUT, terminated=False)
    final = hist[-1][3]
    np.testing.assert_allclose(np.asarray(final.pos), [0.3, -0.2], atol=1e-6)
    assert int(final.steps) == 20
    assert float(final.time) == pytest.approx(2.0, abs=1e-5)
    # 20 steps of 0.2 rad: 4 rad, wrapped
    assert float(final.heading) == pytest.approx(4.0 - 2 * math.pi, abs=1e-4)


def test_default_timeout_is_500_steps():
    assert make_params("empty").timeout_steps == 500
    assert make_params("empty", dt=0.2, timeout=50.0).timeout_steps == 250


# ----------------------------------------------------------------------------- reset


def test_fixed_mover_phase_is_zero():
    params = make_params("B", random_mover_phase=False)
    reset = jax.jit(lambda k: core.reset(k, params))
    for seed in range(3):
        _, state = reset(jax.random.key(seed))
        np.testing.assert_array_equal(np.asarray(state.mover_phase), np.zeros(6))
    params = make_params("B", random_mover_phase=True)
    _, state = jax.jit(lambda k: core.reset(k, params))(jax.random.key(0))
    phase = np.asarray(state.mover_phase)
    assert np.all(phase >= 0) and np.all(phase < np.asarray(params.mover_period))
    assert np.all(phase > 0)  # a random phase is never exactly 0 for six movers at once


def test_reset_satisfies_start_goal_rules():
    params = make_params("B")
    reset = jax.jit(lambda k: core.reset(k, params))
    for seed in range(10):
        obs, state = reset(jax.random.key(seed))
        assert obs.shape == (44,) and obs.dtype == jnp.float32
        movers = core.mover_positions(params, state.mover_phase, state.time)
        assert float(core.static_clearance(params, state.pos)) >= 0.35 - 1e-6
        assert float(core.static_clearance(params, state.goal)) >= 0.35 - 1e-6
        assert float(core.mover_clearance(params, state.pos, movers)) >= 0.5 - 1e-6
        assert float(jnp.linalg.norm(state.goal - state.pos)) >= 1.0
        assert float(state.initial_goal_distance) == pytest.approx(
            float(jnp.linalg.norm(state.goal - state.pos)), abs=1e-6
        )
        np.testing.assert_array_equal(np.asarray(obs[-2:]), [-1.0, 0.0])
        assert int(state.steps) == 0 and float(state.time) == 0.0


# ----------------------------------------------------------------------------- determinism


def _trajectory(params, seed, n_steps, step_fn, reset_fn):
    key = jax.random.key(seed)
    key, k0 = jax.random.split(key)
    obs, state = reset_fn(k0)
    rng = np.random.default_rng(1)
    actions = rng.uniform(-1, 1, size=(n_steps, 2)).astype(np.float32)
    out = [np.asarray(obs)]
    poses, rewards = [], []
    for a in actions:
        key, sub = jax.random.split(key)
        obs, state, r, term, trunc, _ = step_fn(sub, state, jnp.asarray(a))
        out.append(np.asarray(obs))
        poses.append(np.concatenate([np.asarray(state.pos), [float(state.heading)]]))
        rewards.append(float(r))
        if bool(term) or bool(trunc):
            break
    return np.stack(out), np.stack(poses), np.array(rewards)


@pytest.fixture(scope="module")
def b_noisy():
    params = make_params("B", lidar_noise=0.01)
    step = jax.jit(lambda k, s, a: core.step(k, s, a, params))
    reset = jax.jit(lambda k: core.reset(k, params))
    return params, step, reset


def test_same_key_same_trajectory(b_noisy):
    params, step, reset = b_noisy
    a = _trajectory(params, 7, 30, step, reset)
    b = _trajectory(params, 7, 30, step, reset)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    c = _trajectory(params, 8, 30, step, reset)
    assert not np.array_equal(a[0][0], c[0][0])  # another key: another episode


def test_jit_and_no_jit_agree(b_noisy):
    params, step, reset = b_noisy
    jitted = _trajectory(params, 3, 30, step, reset)
    with jax.disable_jit():
        eager = _trajectory(params, 3, 30, lambda k, s, a: core.step(k, s, a, params),
                            lambda k: core.reset(k, params))
    assert jitted[1].shape == eager[1].shape and len(jitted[2]) == 30
    for x, y in zip(jitted, eager, strict=True):
        np.testing.assert_allclose(x, y, atol=1e-5, rtol=1e-5)
