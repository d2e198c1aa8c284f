"""The paper's reward, the reference code's variant, and the 4-component vector reward.

All terms use SI units: v in m/s, omega in rad/s, distances in m, angles in rad.

``paper`` (the seed's seven formulas)::

    r_yaw       = -|goal_angle|
    r_vangular  = -omega**2
    r_distance  = 1/2 * (2 d0 / (d0 + d) - 1)
    r_obstacle  = -20 if min_obstacle_dist < 0.22 else 0
    r_vlinear   = -2 * ((0.22 - v) * 10)**2
    reward      = r_yaw + r_distance + r_obstacle + r_vlinear + r_vangular - 1
                  + 2500 on SUCCESS, -2000 on COLLISION_WALL / COLLISION_OBSTACLE

``reference`` (the reference code) differs in two places only: ``r_distance`` has no
1/2 and ``r_vlinear`` has no factor 2.

The vector reward groups the same terms so that its plain sum is the scalar reward:
``goal = r_distance + 2500 [SUCCESS]``, ``safety = r_obstacle - 2000 [collision]``,
``speed = r_vlinear - 1``, ``smoothness = r_yaw + r_vangular``.
"""

from __future__ import annotations

import jax.numpy as jnp

from morlnav.sim.outcomes import COLLISION_OBSTACLE, COLLISION_WALL, SUCCESS

# The objectives, in the order of the vector reward: the one tuple every layer uses (replay,
# training records, CSV columns, TensorBoard tags, reward space, reports).
OBJECTIVES = ("goal", "safety", "speed", "smoothness")
N_OBJECTIVES = len(OBJECTIVES)
SUCCESS_BONUS = 2500.0
COLLISION_PENALTY = -2000.0
OBSTACLE_PENALTY = -20.0
STEP_PENALTY = -1.0


def variant_scales(variant: str) -> tuple[float, float]:
    """The (r_distance, r_vlinear) factors of a reward variant: the two places they differ."""
    if variant not in ("paper", "reference"):
        raise ValueError(f"reward variant must be 'paper' or 'reference'; got {variant!r}")
    return (0.5, 2.0) if variant == "paper" else (1.0, 1.0)


def reward_terms(variant, v, omega, goal_angle, goal_distance, initial_goal_distance,
                 min_obstacle_dist, outcome, obstacle_penalty_distance=0.22, v_max=0.22):
    """The individual reward terms (a dict of arrays) for one step."""
    distance_scale, vlinear_scale = variant_scales(variant)
    d0 = initial_goal_distance
    return {
        "r_yaw": -jnp.abs(goal_angle),
        "r_vangular": -(omega**2),
        "r_distance": distance_scale * (2.0 * d0 / (d0 + goal_distance) - 1.0),
        "r_obstacle": jnp.where(min_obstacle_dist < obstacle_penalty_distance, OBSTACLE_PENALTY, 0.0),
        "r_vlinear": -vlinear_scale * ((v_max - v) * 10.0) ** 2,
        "success": jnp.where(outcome == SUCCESS, SUCCESS_BONUS, 0.0),
        "collision": jnp.where(
            (outcome == COLLISION_WALL) | (outcome == COLLISION_OBSTACLE), COLLISION_PENALTY, 0.0
        ),
    }


def reward_vector(terms):
    """The 4-component vector reward (goal, safety, speed, smoothness) from the terms."""
    return jnp.stack(
        [
            terms["r_distance"] + terms["success"],
            terms["r_obstacle"] + terms["collision"],
            terms["r_vlinear"] + STEP_PENALTY,
            terms["r_yaw"] + terms["r_vangular"],
        ],
        axis=-1,
    )


def scalar_reward(vector):
    """The scalar reward: the plain sum of the vector, in component order (left to right,
    so the float32 rounding is fixed)."""
    total = vector[..., 0]
    for i in range(1, N_OBJECTIVES):
        total = total + vector[..., i]
    return total


def reward_bounds(variant: str, v_max: float = 0.22, w_max: float = 2.0):
    """Per-component (low, high) bounds of the vector reward, as two lists."""
    distance_scale, vlinear_scale = variant_scales(variant)
    low = [
        -distance_scale,
        OBSTACLE_PENALTY + COLLISION_PENALTY,
        -vlinear_scale * (v_max * 10.0) ** 2 + STEP_PENALTY,
        -float(jnp.pi) - w_max**2,
    ]
    # speed never exceeds -1 on a real step; the bound is 0 so that the zero reward of a
    # vector env's autoreset step lies inside the space too.
    high = [distance_scale + SUCCESS_BONUS, 0.0, 0.0, 0.0]
    return low, high
