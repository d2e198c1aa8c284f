"""The collisions with movers that trained policies have: who closed the gap, and when could any action still escape?

    python benchmarks/mover_collisions.py RUN [RUN ...] [--episodes 100] [--horizon 30]

The stage's suite episodes are played by each run's greedy policy (every seed; a
multi-objective run at the safety-heavy and balanced preferences), with the state of every
step traced. For each episode that ends in a collision with a mover:

- **at the collision**: the mover's speed, and how fast each side closed the gap (the
  robot's velocity and the mover's along the line between their centres) in the state the
  fatal action was taken in. "mover closed more" counts the collisions where the mover's
  share of the closing speed was the larger one; "robot not closing" those where the robot
  was standing, moving away or passing sideways (its share at most 0.01 m/s), and "robot
  standing" those where it drove at 0.02 m/s or less.
- **escapable k steps before**: from the state ``k`` control steps before the fatal one (k = 1
  is the state the fatal action was taken in), the world stepped on with each of 690 open-
  loop action sequences for ``--horizon`` steps (3 s): the 15 constant commands (speed 0,
  0.11, 0.22 m/s × turn rate −2, −1, 0, 1, 2 rad/s) and every pair of them, the first held
  for 2, 5 or 10 steps and the second after it. The collision was escapable at ``k`` if one
  of them collides with nothing for the horizon (or reaches the goal first). It is an
  estimate from below of what a policy that knew the movers' paths could avoid (a feedback
  policy has more than these sequences), and the LiDAR's noise plays no part in it.

A collision that no sequence escapes from 0.5 s before is one the robot could only have
avoided by acting earlier, on where the mover was going: what one scan does not show.
"""

from __future__ import annotations

import argparse
import itertools
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from morlnav.agents.base import with_preference
from morlnav.agents.preferences import NAMED_PREFERENCES
from morlnav.evaluate.run import policy_on_stage
from morlnav.evaluate.suite import scan_episode, suite_keys
from morlnav.sim import core
from morlnav.sim.outcomes import COLLISION_OBSTACLE, COLLISION_WALL

PREFERENCES = {"safety-heavy": NAMED_PREFERENCES["safety"], "balanced": NAMED_PREFERENCES["balanced"]}
BEFORE = (1, 2, 3, 5, 10, 20)  # control steps before the fatal one
ROBOT_MAX_SPEED = 0.22  # m/s


def action_sequences(horizon: int) -> np.ndarray:
    """``(690, horizon, 2)`` normalised open-loop commands: the 15 constant ones and every
    ordered pair of them, the first held for 2, 5 or 10 steps."""
    commands = [(a0, a1) for a0 in (-1.0, 0.0, 1.0) for a1 in (-1.0, -0.5, 0.0, 0.5, 1.0)]
    seqs = [np.tile(c, (horizon, 1)) for c in commands]
    for hold, (c1, c2) in itertools.product((2, 5, 10), itertools.product(commands, commands)):
        seqs.append(np.concatenate([np.tile(c1, (hold, 1)), np.tile(c2, (horizon - hold, 1))]))
    return np.asarray(seqs, np.float32)


def collides(params, state, actions):
    """Whether the open-loop ``actions (H, 2)`` from ``state`` hit a wall or a mover before the
    goal (the steps after the episode's end are not counted)."""
    def body(carry, a):
        state, done, hit = carry
        _, state2, _, terminated, truncated, info = core.step(jax.random.PRNGKey(0), state, a, params)
        crash = jnp.isin(info["outcome"], jnp.array([COLLISION_WALL, COLLISION_OBSTACLE]))
        return (state2, done | terminated | truncated, hit | (~done & crash)), None

    (_, _, hit), _ = jax.lax.scan(body, (state, jnp.array(False), jnp.array(False)), actions)
    return hit


def traced_suite(params, apply_fn, policy_params, keys):
    """Every seed's suite episodes with their per-step states: ``(outcome (S, E), steps (S, E),
    states (S, E, T, ...), speed (S, E, T))``."""
    def trace(obs, action, info, state):
        return state, info["linear_velocity"]

    def one(pp, key):
        metrics, ((states, speed), _) = scan_episode(params, apply_fn, pp, key, trace=trace)
        return metrics["outcome"], metrics["steps"], states, speed

    per_seed = jax.vmap(one, in_axes=(None, 0))
    return jax.jit(jax.vmap(per_seed, in_axes=(0, None)))(policy_params, keys)


def closing_speeds(params, state, speed):
    """At ``state`` with the robot's commanded ``speed``: the nearest mover's speed, and how fast
    the robot and that mover each close the gap between them (m/s)."""
    movers = core.mover_positions(params, state.mover_phase, state.time)
    ahead = core.mover_positions(params, state.mover_phase, state.time + params.dt)
    i = jnp.argmin(jnp.linalg.norm(movers - state.pos, axis=1))
    u = (movers[i] - state.pos) / jnp.linalg.norm(movers[i] - state.pos)
    v_mover = (ahead[i] - movers[i]) / params.dt
    v_robot = speed * jnp.array([jnp.cos(state.heading), jnp.sin(state.heading)])
    return jnp.linalg.norm(v_mover), v_robot @ u, -(v_mover @ u)


def analyse(params, outcome, steps, states, speed, horizon: int) -> dict:
    """The statistics of the module's docstring over the episodes that collided with a mover."""
    outcome, steps, speed = np.asarray(outcome), np.asarray(steps), np.asarray(speed)
    states = jax.tree.map(np.asarray, states)  # to the host once; each pick below indexes it
    seed, ep = np.nonzero(outcome == COLLISION_OBSTACLE)
    n_played = outcome.size
    if len(seed) == 0:
        return {"episodes": n_played, "collisions": 0}
    fatal = steps[seed, ep] - 1  # the step whose action collided

    def pick(t):
        return jax.tree.map(lambda x: jnp.asarray(x[seed, ep, t]), states)

    mover_speed, robot_close, mover_close = (np.asarray(x) for x in jax.vmap(
        lambda s, v: closing_speeds(params, s, v))(pick(fatal), jnp.asarray(speed[seed, ep, fatal])))
    seqs = jnp.asarray(action_sequences(horizon))
    any_escape = jax.jit(jax.vmap(lambda s: jnp.any(~jax.vmap(lambda a: collides(params, s, a))(seqs))))
    escapable = {}
    for k in BEFORE:
        ok = fatal - (k - 1) >= 0
        t = np.where(ok, fatal - (k - 1), 0)
        esc = np.asarray(any_escape(pick(t)))
        escapable[k] = float(esc[ok].mean()) if ok.any() else float("nan")
    return {"episodes": n_played, "collisions": len(seed), "mover_speed": mover_speed,
            "mover_faster": float(np.mean(mover_speed > ROBOT_MAX_SPEED)),
            "mover_closed_more": float(np.mean(mover_close > robot_close)),
            "robot_not_closing": float(np.mean(robot_close <= 0.01)),
            "robot_standing": float(np.mean(speed[seed, ep, fatal] <= 0.02)), "escapable": escapable}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--horizon", type=int, default=30, help="control steps each escape sequence is played for")
    a = ap.parse_args()
    head = " ".join(f"{f'k={k}':>5}" for k in BEFORE)
    print(f"{'run':<32} {'preference':<13} {'mover collisions':>16} {'mover v>0.22':>12} {'mover closed more':>17} "
          f"{'robot not closing':>17} {'robot standing':>14} {'median mover v':>14} | escapable k steps before: {head}")
    for run in a.runs:
        cfg, agent, policy_params, params = policy_on_stage(run)
        keys = suite_keys(params, a.episodes)
        rows = ([("-", policy_params)] if agent.objectives == 1 else
                [(name, with_preference(policy_params, w)) for name, w in PREFERENCES.items()])
        for name, pp in rows:
            r = analyse(params, *traced_suite(params, agent.greedy, pp, keys), horizon=a.horizon)
            label = "/".join(Path(run).parts[-2:])
            if r["collisions"] == 0:
                print(f"{label:<32} {name:<13} {0:>7} of {r['episodes']}", flush=True)
                continue
            esc = " ".join(f"{r['escapable'][k]:>5.0%}" for k in BEFORE)
            print(f"{label:<32} {name:<13} {r['collisions']:>7} of {r['episodes']:<5} {r['mover_faster']:>12.0%} "
                  f"{r['mover_closed_more']:>17.0%} {r['robot_not_closing']:>17.0%} {r['robot_standing']:>14.0%} "
                  f"{np.median(r['mover_speed']):>14.3f} | {'':>25}{esc}", flush=True)


if __name__ == "__main__":
    main()
