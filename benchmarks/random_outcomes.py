"""Outcome table of a random (or scripted goal-seeking) policy, 1000 episodes per stage
(SPEC §1: stage A must be harder than B). Every episode runs to its end inside one jitted ``lax.scan``.

    python benchmarks/random_outcomes.py [--episodes 1000] [--stages A,B,...] [--seed 0]
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

import morlnav
from morlnav.sim import core
from morlnav.sim.outcomes import OUTCOME_NAMES
from morlnav.sim.params import make_params


def policy_outcomes(stage, episodes: int, seed: int = 0, policy: str = "random") -> dict:
    """Run ``episodes`` episodes in parallel; return outcome counts and mean length.

    ``random``: uniform actions. ``goal``: a scripted controller that turns toward the goal
    and drives straight at it, blind to obstacles (a stand-in for a policy that has
    learned the goal term only)."""
    params = make_params(stage)
    steps = params.timeout_steps

    @jax.jit
    def run(key):
        k_reset, k_run = jax.random.split(key)
        _, state = jax.vmap(core.reset, in_axes=(0, None))(jax.random.split(k_reset, episodes), params)

        def act(key, state):
            if policy == "random":
                return jax.random.uniform(key, (episodes, 2), minval=-1.0, maxval=1.0)
            _, angle = jax.vmap(core.goal_polar)(state.pos, state.heading, state.goal)
            forward = jnp.where(jnp.abs(angle) < 0.3, 1.0, -1.0)
            return jnp.stack([forward, jnp.clip(2.0 * angle, -1.0, 1.0)], axis=-1)

        def body(carry, _):
            key, state, outcome, length = carry
            key, ka, ks = jax.random.split(key, 3)
            actions = act(ka, state)
            _, new_state, _, _, _, info = jax.vmap(core.step, in_axes=(0, 0, 0, None))(
                jax.random.split(ks, episodes), state, actions, params)
            running = outcome == 0
            outcome = jnp.where(running, info["outcome"], outcome)
            length = length + running.astype(jnp.int32)
            state = jax.tree.map(lambda n, o: jnp.where(
                running.reshape((-1,) + (1,) * (n.ndim - 1)), n, o), new_state, state)
            return (key, state, outcome, length), None

        init = (k_run, state, jnp.zeros(episodes, jnp.int32), jnp.zeros(episodes, jnp.int32))
        (_, _, outcome, length), _ = jax.lax.scan(body, init, None, length=steps)
        return outcome, length

    outcome, length = jax.device_get(run(jax.random.key(seed)))
    counts = {name: int(np.sum(outcome == i)) for i, name in enumerate(OUTCOME_NAMES) if i}
    return {"stage": stage, "episodes": episodes, **counts, "mean_steps": float(length.mean())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--stages", default=",".join(morlnav.available_stages()))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--policy", choices=["random", "goal"], default="random")
    args = ap.parse_args()
    print(f"policy: {args.policy}, {args.episodes} episodes per stage, seed {args.seed}")
    print("| stage | success | wall collision | obstacle collision | timeout | mean steps |")
    print("|---|---|---|---|---|---|")
    for stage in args.stages.split(","):
        t = time.perf_counter()
        r = policy_outcomes(stage, args.episodes, args.seed, args.policy)
        n = r["episodes"]
        pct = {k: 100.0 * r[k] / n for k in OUTCOME_NAMES[1:]}
        print(f"| {stage} | {pct['SUCCESS']:.1f}% | {pct['COLLISION_WALL']:.1f}% | "
              f"{pct['COLLISION_OBSTACLE']:.1f}% | {pct['TIMEOUT']:.1f}% | {r['mean_steps']:.0f} |"
              f"  ({time.perf_counter() - t:.1f} s)")


if __name__ == "__main__":
    main()
