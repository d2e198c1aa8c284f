"""Property tests: whatever the actions, dt and seed, the simulator stays finite and in bounds.

Each (stage, dt) pair compiles one ``lax.scan`` rollout (auto-reset on episode end, as a
vectorised env would), cached for the whole module; dt is drawn from a small grid covering
one, two and three collision sub-steps so the compile count stays bounded.
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from morlnav.sim import core, rewards
from morlnav.sim.outcomes import COLLISION_OBSTACLE, COLLISION_WALL
from morlnav.sim.params import MAX_SUBSTEP_TRAVEL, make_params
from morlnav.sim.stage import stage_from_dict

N_STEPS = 50
DTS = (0.05, 0.23, 0.5)  # n_substeps 1, 2, 3
BOXES_STAGE = stage_from_dict({
    "name": "boxes",
    "static_boxes": [
        {"center": [0.0, 1.0], "half_size": [1.0, 0.02]},  # a thin wall
        {"center": [-1.2, -1.0], "half_size": [0.3, 0.3]},
        {"center": [1.2, -1.2], "half_size": [0.2, 0.4]},
    ],
    "movers": [{"radius": 0.16, "period": 20.0,
                "keyframes": [[0, -1.5, 0.0], [10, 1.5, 0.0]]}],
})
STAGES = {"empty": "empty", "B": "B", "boxes": BOXES_STAGE}


@functools.cache
def _params(stage: str, dt: float):
    return make_params(STAGES[stage], dt=dt, lidar_noise=0.01)


@functools.cache
def _rollout(stage: str, dt: float):
    """Jitted rollout(key, s0, use_reset, actions) -> per-step records (before auto-reset)."""
    params = _params(stage, dt)

    def rollout(key, s0, use_reset, actions):
        k0, key = jax.random.split(key)
        _, sr = core.reset(k0, params)
        s_init = jax.tree.map(lambda a, b: jnp.where(use_reset, a, b), sr, s0)

        def body(carry, a):
            s, k = carry
            k, ks, kr = jax.random.split(k, 3)
            obs, s1, r, term, trunc, info = core.step(ks, s, a, params)
            done = term | trunc
            _, s_reset = core.reset(kr, params)
            nxt = jax.tree.map(lambda x, y: jnp.where(done, x, y), s_reset, s1)
            rec = dict(obs=obs, reward=r, comps=info["reward_components"], pos=s1.pos,
                       heading=s1.heading, time=s1.time, clearance=info["min_obstacle_dist"],
                       static=core.static_clearance(params, s1.pos), outcome=info["outcome"],
                       term=term, trunc=trunc)
            return (nxt, k), rec

        _, recs = jax.lax.scan(body, (s_init, key), actions)
        return recs

    return jax.jit(rollout)


def _run(stage, dt, seed, actions, s0=None):
    params = _params(stage, dt)
    use_reset = s0 is None
    if s0 is None:
        s0 = core.state_at(params, (0.0, 0.0), 0.0, (1.0, 1.0))
    recs = _rollout(stage, dt)(jax.random.key(seed), s0, jnp.bool_(use_reset),
                               jnp.asarray(actions, jnp.float32))
    return params, {k: np.asarray(v) for k, v in recs.items()}


def _check_invariants(params, recs):
    half = params.arena_half_width
    for name in ("obs", "reward", "comps", "pos", "heading", "time", "clearance", "static"):
        assert np.all(np.isfinite(recs[name])), f"non-finite {name}"
    obs = recs["obs"]
    assert obs.shape == (len(recs["reward"]), 44) and obs.dtype == np.float32
    assert np.all(obs[:, :41] >= 0.0) and np.all(obs[:, :41] <= 1.0)
    assert np.all(obs[:, 41:] >= -1.0) and np.all(obs[:, 41:] <= 1.0)
    # never beyond a wall, never inside a box or a mover
    assert np.all(np.abs(recs["pos"]) < half), recs["pos"][np.abs(recs["pos"]).max(-1) >= half]
    assert np.all(recs["clearance"] >= 0.0), recs["clearance"].min()
    # the stop is at most one sub-step inside the collision threshold for static obstacles
    slack = params.collision_threshold - MAX_SUBSTEP_TRAVEL - 1e-4
    assert np.all(recs["static"] >= slack), recs["static"].min()
    wall = recs["outcome"] == COLLISION_WALL
    assert np.all(recs["static"][wall] < params.collision_threshold)
    assert np.all(recs["term"][(recs["outcome"] == COLLISION_OBSTACLE) | wall])
    assert not np.any(recs["term"] & recs["trunc"])
    # the vector reward stays inside its documented bounds and sums to the scalar reward
    low, high = rewards.reward_bounds(params.reward_variant)
    assert np.all(recs["comps"] >= np.asarray(low) - 1e-3)
    assert np.all(recs["comps"] <= np.asarray(high) + 1e-3)
    np.testing.assert_allclose(recs["comps"].sum(-1), recs["reward"], rtol=1e-5, atol=1e-3)


extreme = st.sampled_from([1e30, -1e30, math.inf, -math.inf, 1.0, -1.0, 0.0, 1e-30, 5.0])
anyfloat = st.floats(allow_nan=False, allow_infinity=True, width=32)
component = st.one_of(extreme, anyfloat, st.floats(-1.0, 1.0))
actions_st = st.lists(st.tuples(component, component), min_size=N_STEPS, max_size=N_STEPS)


@settings(max_examples=25, deadline=None)
@given(stage=st.sampled_from(sorted(STAGES)), dt=st.sampled_from(DTS),
       seed=st.integers(0, 2**31 - 1), actions=actions_st)
def test_random_and_extreme_actions_stay_finite_and_inside(stage, dt, seed, actions):
    params, recs = _run(stage, dt, seed, actions)
    _check_invariants(params, recs)


@settings(max_examples=25, deadline=None)
@given(stage=st.sampled_from(["empty", "boxes"]), seed=st.integers(0, 2**31 - 1),
       x=st.floats(-1.9, 1.9), y=st.floats(-1.9, 1.9),
       face=st.sampled_from([0.0, math.pi / 2, math.pi, -math.pi / 2]),
       tilt=st.floats(-0.3, 0.3), turn=st.sampled_from([0.0, 0.0, 1.0, -1.0, 0.3]))
def test_top_speed_at_a_wall_with_dt_half_never_passes_it(stage, seed, x, y, face, tilt, turn):
    params = _params(stage, 0.5)
    s0 = core.state_at(params, (x, y), face + tilt, (-x, -y))
    if float(core.static_clearance(params, s0.pos)) < 0.2:
        return  # the start itself must be a legal pose
    if float(core.mover_clearance(params, s0.pos, core.mover_positions(params, s0.mover_phase,
                                                                     s0.time))) < 0.2:
        return
    actions = np.tile([1.0, turn], (N_STEPS, 1))  # 0.11 m per step, straight (or arcing)
    _, recs = _run(stage, 0.5, seed, actions, s0=s0)
    _check_invariants(params, recs)
    if turn == 0.0:  # 50 x 0.11 m = 5.5 m straight > 4.45 m to the faced wall: it ends
        assert np.any(recs["term"])


def test_straight_at_each_wall_stops_short_of_it():
    """Deterministic: dt = 0.5, top speed, straight at every wall and at the thin box."""
    for stage, x, y, heading in [("empty", 0.0, 0.0, 0.0), ("empty", 0.0, 0.0, math.pi / 2),
                                 ("empty", 0.3, 0.1, math.pi), ("empty", 0.0, 0.0, -math.pi / 2),
                                 ("empty", 0.0, 0.0, math.pi / 4),  # into the corner
                                 ("boxes", 0.0, 0.0, math.pi / 2),  # thin wall at y in 0.98..1.02
                                 ("boxes", 0.0, 2.0, -math.pi / 2)]:
        params = _params(stage, 0.5)
        s0 = core.state_at(params, (x, y), heading, (-1.9, -1.9) if y < 1 else (1.9, 1.9))
        _, recs = _run(stage, 0.5, 0, np.tile([1.0, 0.0], (N_STEPS, 1)), s0=s0)
        first = int(np.argmax(recs["term"]))
        assert recs["term"][first] and recs["outcome"][first] == COLLISION_WALL, (stage, heading)
        assert recs["static"][first] >= params.collision_threshold - MAX_SUBSTEP_TRAVEL - 1e-4
        assert recs["static"][first] < params.collision_threshold
        _check_invariants(params, recs)
