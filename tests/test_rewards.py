"""Reward terms of both variants, the vector reward and the reward of a real step."""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np
import pytest

from morlnav.sim import core, rewards
from morlnav.sim.outcomes import COLLISION_OBSTACLE, COLLISION_WALL, NONE, SUCCESS, TIMEOUT
from morlnav.sim.params import make_params

# v = 0.11, omega = 1.0, goal angle 0.5, d0 = 2, d = 1, clearance 0.2
BASE = dict(v=0.11, omega=1.0, goal_angle=0.5, goal_distance=1.0, initial_goal_distance=2.0,
            min_obstacle_dist=0.2)


def terms(variant, outcome=NONE, **over):
    kw = {**BASE, **over}
    t = rewards.reward_terms(variant, kw["v"], kw["omega"], kw["goal_angle"], kw["goal_distance"],
                             kw["initial_goal_distance"], kw["min_obstacle_dist"], outcome)
    return {k: float(v) for k, v in t.items()}


def paper_scalar(v, omega, angle, d, d0, clearance, outcome):
    """The SPEC §3 paper formula, written out in plain Python."""
    r = (-abs(angle) + 0.5 * (2 * d0 / (d0 + d) - 1) + (-20.0 if clearance < 0.22 else 0.0)
         - 2 * ((0.22 - v) * 10) ** 2 - omega**2 - 1)
    if outcome == SUCCESS:
        r += 2500
    if outcome in (COLLISION_WALL, COLLISION_OBSTACLE):
        r -= 2000
    return r


def reference_scalar(v, omega, angle, d, d0, clearance, outcome):
    r = (-abs(angle) + (2 * d0 / (d0 + d) - 1) + (-20.0 if clearance < 0.22 else 0.0)
         - ((0.22 - v) * 10) ** 2 - omega**2 - 1)
    if outcome == SUCCESS:
        r += 2500
    if outcome in (COLLISION_WALL, COLLISION_OBSTACLE):
        r -= 2000
    return r


def test_paper_terms_hand_worked():
    t = terms("paper")
    assert t["r_yaw"] == pytest.approx(-0.5, abs=1e-6)
    assert t["r_vangular"] == pytest.approx(-1.0, abs=1e-6)
    assert t["r_distance"] == pytest.approx(1 / 6, abs=1e-6)  # 0.5 * (4/3 - 1)
    assert t["r_obstacle"] == pytest.approx(-20.0)
    assert t["r_vlinear"] == pytest.approx(-2.42, abs=1e-5)  # -2 * 1.1^2
    assert t["success"] == 0.0 and t["collision"] == 0.0


def test_reference_terms_hand_worked():
    t = terms("reference")
    assert t["r_yaw"] == pytest.approx(-0.5, abs=1e-6)
    assert t["r_vangular"] == pytest.approx(-1.0, abs=1e-6)
    assert t["r_distance"] == pytest.approx(1 / 3, abs=1e-6)  # 4/3 - 1
    assert t["r_obstacle"] == pytest.approx(-20.0)
    assert t["r_vlinear"] == pytest.approx(-1.21, abs=1e-5)  # -1.1^2
    assert t["success"] == 0.0 and t["collision"] == 0.0


@pytest.mark.parametrize("variant", ["paper", "reference"])
def test_more_hand_values(variant):
    scale_d, scale_v = (0.5, 2.0) if variant == "paper" else (1.0, 1.0)
    # negative angle, reverse turn, robot farther than at the start, at top speed, far from walls
    t = terms(variant, v=0.22, omega=-2.0, goal_angle=-3.0, goal_distance=3.0,
              initial_goal_distance=1.0, min_obstacle_dist=0.5)
    assert t["r_yaw"] == pytest.approx(-3.0, abs=1e-6)
    assert t["r_vangular"] == pytest.approx(-4.0, abs=1e-6)
    assert t["r_distance"] == pytest.approx(scale_d * (2 / 4 - 1), abs=1e-6)  # -0.5 * scale
    assert t["r_obstacle"] == 0.0
    assert t["r_vlinear"] == pytest.approx(0.0, abs=1e-6)
    # at rest: -(2.2)^2 * scale
    t = terms(variant, v=0.0, omega=0.0, goal_distance=0.0, goal_angle=0.0)
    assert t["r_vlinear"] == pytest.approx(-scale_v * 4.84, abs=1e-5)
    assert t["r_vangular"] == 0.0 and t["r_yaw"] == 0.0
    assert t["r_distance"] == pytest.approx(scale_d * 1.0, abs=1e-6)  # at the goal: 2*d0/d0 - 1


@pytest.mark.parametrize("variant", ["paper", "reference"])
def test_obstacle_penalty_threshold_is_strict(variant):
    assert terms(variant, min_obstacle_dist=0.2199)["r_obstacle"] == -20.0
    assert terms(variant, min_obstacle_dist=0.22)["r_obstacle"] == 0.0
    assert terms(variant, min_obstacle_dist=0.23)["r_obstacle"] == 0.0
    assert terms(variant, min_obstacle_dist=-0.1)["r_obstacle"] == -20.0


@pytest.mark.parametrize("variant", ["paper", "reference"])
def test_outcome_bonuses(variant):
    assert terms(variant, SUCCESS)["success"] == 2500.0
    assert terms(variant, SUCCESS)["collision"] == 0.0
    for code in (COLLISION_WALL, COLLISION_OBSTACLE):
        assert terms(variant, code)["collision"] == -2000.0
        assert terms(variant, code)["success"] == 0.0
    for code in (NONE, TIMEOUT):
        assert terms(variant, code)["collision"] == 0.0
        assert terms(variant, code)["success"] == 0.0


def test_unknown_variant_raises():
    with pytest.raises(ValueError, match="paper"):
        rewards.reward_terms("bogus", 0.1, 0.0, 0.0, 1.0, 2.0, 1.0, NONE)


@pytest.mark.parametrize("outcome", [NONE, SUCCESS, COLLISION_WALL, COLLISION_OBSTACLE, TIMEOUT])
def test_vector_components_and_sum_equal_paper_scalar(outcome):
    t = rewards.reward_terms("paper", 0.11, 1.0, 0.5, 1.0, 2.0, 0.2, outcome)
    vec = np.asarray(rewards.reward_vector(t), np.float64)
    bonus = {SUCCESS: 2500.0}.get(outcome, 0.0)
    penalty = -2000.0 if outcome in (COLLISION_WALL, COLLISION_OBSTACLE) else 0.0
    np.testing.assert_allclose(
        vec, [1 / 6 + bonus, -20.0 + penalty, -2.42 - 1.0, -0.5 - 1.0], atol=1e-4
    )
    expected = paper_scalar(0.11, 1.0, 0.5, 1.0, 2.0, 0.2, outcome)
    assert vec.sum() == pytest.approx(expected, abs=1e-3)
    scalar = float(rewards.scalar_reward(rewards.reward_vector(t)))
    assert scalar == pytest.approx(expected, abs=1e-3)
    # equal weights 1/4 rank exactly as the scalar: w . r = scalar / 4
    assert float(np.dot(np.full(4, 0.25), vec)) == pytest.approx(expected / 4, abs=1e-3)


def test_vector_is_batched():
    t = rewards.reward_terms("reference", jnp.array([0.0, 0.22]), jnp.array([2.0, 0.0]),
                             jnp.array([1.0, 0.0]), jnp.array([1.0, 1.0]), jnp.array([1.0, 1.0]),
                             jnp.array([1.0, 0.1]), jnp.array([NONE, COLLISION_WALL]))
    vec = np.asarray(rewards.reward_vector(t))
    assert vec.shape == (2, 4)
    np.testing.assert_allclose(vec[0], [0.0, 0.0, -4.84 - 1, -1.0 - 4.0], atol=1e-5)
    np.testing.assert_allclose(vec[1], [0.0, -2020.0, -1.0, 0.0], atol=1e-4)
    np.testing.assert_allclose(np.asarray(rewards.scalar_reward(vec)), vec.sum(-1), atol=1e-4)


@pytest.mark.parametrize("variant", ["paper", "reference"])
def test_reward_bounds_hand_numbers(variant):
    low, high = rewards.reward_bounds(variant)
    s_d, s_v = (0.5, 2.0) if variant == "paper" else (1.0, 1.0)
    np.testing.assert_allclose(low, [-s_d, -2020.0, -s_v * 4.84 - 1, -math.pi - 4.0], atol=1e-5)
    np.testing.assert_allclose(high, [s_d + 2500.0, 0.0, 0.0, 0.0], atol=1e-6)


# ----------------------------------------------------------------------------- through step


def _hand_step(x, y, th, v, w, dt):
    """Closed-form unicycle pose after dt."""
    if w == 0:
        return x + v * dt * math.cos(th), y + v * dt * math.sin(th), th
    return (x + v / w * (math.sin(th + w * dt) - math.sin(th)),
            y - v / w * (math.cos(th + w * dt) - math.cos(th)), th + w * dt)


@pytest.mark.parametrize("variant", ["paper", "reference"])
def test_step_reward_recomputed_by_hand(variant):
    params = make_params("empty", reward=variant, lidar_noise=0.0)
    # 0.2 m from the +x wall, driving along it (heading +y), goal 1.5 m ahead
    start, heading, goal = (2.15, 0.0), math.pi / 2, (2.15, 1.5)
    state = core.state_at(params, start, heading, goal)
    action = jnp.array([0.0, 0.5], jnp.float32)  # v = 0.11, omega = 1.0
    obs, new, reward, term, trunc, info = core.step(None, state, action, params)

    v, w = 0.11, 1.0
    x, y, th = _hand_step(*start, heading, v, w, 0.1)
    d = math.hypot(goal[0] - x, goal[1] - y)
    angle = math.remainder(math.atan2(goal[1] - y, goal[0] - x) - th, 2 * math.pi)
    clearance = 2.35 - max(abs(x), abs(y))
    assert 0.13 < clearance < 0.22  # inside the penalty band, not a collision

    np.testing.assert_allclose(np.asarray(new.pos), [x, y], atol=1e-6)
    assert float(info["goal_distance"]) == pytest.approx(d, abs=1e-5)
    assert float(info["goal_angle"]) == pytest.approx(angle, abs=1e-5)
    assert float(info["min_obstacle_dist"]) == pytest.approx(clearance, abs=1e-6)
    assert float(info["linear_velocity"]) == pytest.approx(v, abs=1e-6)
    assert float(info["angular_velocity"]) == pytest.approx(w, abs=1e-6)
    assert float(info["initial_goal_distance"]) == pytest.approx(1.5, abs=1e-6)
    assert int(info["outcome"]) == NONE and not bool(term) and not bool(trunc)

    fn = paper_scalar if variant == "paper" else reference_scalar
    expected = fn(v, w, angle, d, 1.5, clearance, NONE)
    assert float(reward) == pytest.approx(expected, abs=1e-4)
    comps = np.asarray(info["reward_components"], np.float64)
    s_d, s_v = (0.5, 2.0) if variant == "paper" else (1.0, 1.0)
    np.testing.assert_allclose(
        comps,
        [s_d * (3.0 / (1.5 + d) - 1), -20.0, -s_v * (1.1**2) - 1, -abs(angle) - 1.0],
        atol=1e-4,
    )
    assert comps.sum() == pytest.approx(float(reward), abs=1e-4)
    # prev_action in the observation is the action just taken
    np.testing.assert_allclose(np.asarray(obs[-2:]), [0.0, 0.5], atol=1e-7)
    assert float(obs[40]) == pytest.approx(d / 5.94, abs=1e-6)
    assert float(obs[41]) == pytest.approx(angle / math.pi, abs=1e-6)


def test_step_reward_on_success_and_far_from_walls():
    params = make_params("empty", lidar_noise=0.0)
    # goal 0.21 m ahead: one full-speed step (0.022 m) lands within 0.20 m
    state = core.state_at(params, (0.0, 0.0), 0.0, (0.21, 0.0))
    _, _, reward, term, trunc, info = core.step(None, state, jnp.array([1.0, 0.0]), params)
    assert int(info["outcome"]) == SUCCESS and bool(term) and not bool(trunc)
    d = 0.21 - 0.022
    expected = paper_scalar(0.22, 0.0, 0.0, d, 0.21, 2.35 - 0.022, SUCCESS)
    assert float(reward) == pytest.approx(expected, abs=1e-3)
    np.testing.assert_allclose(
        np.asarray(info["reward_components"]),
        [0.5 * (0.42 / (0.21 + d) - 1) + 2500.0, 0.0, -1.0, 0.0], atol=1e-3,
    )


def test_step_reward_on_wall_collision():
    params = make_params("empty", lidar_noise=0.0)
    # 0.14 m from the +x wall, heading at it: after 0.022 m clearance 0.118 < 0.13
    state = core.state_at(params, (2.21, 0.0), 0.0, (0.0, 0.0))
    _, new, reward, term, _, info = core.step(None, state, jnp.array([1.0, 0.0]), params)
    assert int(info["outcome"]) == COLLISION_WALL and bool(term)
    x = 2.21 + 0.022
    d = x
    expected = paper_scalar(0.22, 0.0, math.pi, d, 2.21, 2.35 - x, COLLISION_WALL)
    assert float(new.pos[0]) == pytest.approx(x, abs=1e-6)
    # goal straight behind: |angle| = pi (wrapped to -pi)
    assert abs(float(info["goal_angle"])) == pytest.approx(math.pi, abs=1e-5)
    assert float(reward) == pytest.approx(expected, abs=1e-3)
    assert float(info["reward_components"][1]) == pytest.approx(-2020.0)
