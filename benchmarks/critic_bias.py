"""What turns a multi-objective actor-critic's safety weight around: its critic's error per preference.

    python benchmarks/critic_bias.py RUN [RUN ...] [--episodes 100] [--points 6] [--per-seed]

For each preference of the safety sweep (the safety weight from 0 to 1, the others sharing
the rest), the stage's suite episodes are played by the run's greedy policy, every seed.
At every step the critic the actor climbs (MO-DDPG's one, MO-TD3's first twin) predicts
``Q(s, pi(s, w), w)``; the discounted return that followed (``gamma`` of the run, the
learning reward's scaling undone) is what it should have predicted. The **bias** is their
difference per objective in raw reward units, averaged over the steps of the episodes that
ended in a success or a collision (after a timeout the rest of the return is unknown).

A critic that is too optimistic about safety where the safety weight is high is one the
actor exploits there: it steers toward what the critic wrongly thinks is safe. Prints one
row per (run, safety weight): collisions, timeouts, each objective's bias over all those steps,
the safety bias over the steps of the episodes that ended in a collision and in a success,
and the bias of ``w . Q``.
"""

from __future__ import annotations

import argparse

import jax
import jax.numpy as jnp
import numpy as np

from morlnav.agents.networks import actor_apply, critic_apply, with_weights
from morlnav.agents.preferences import safety_sweep
from morlnav.evaluate.suite import scan_episode, suite_keys
from morlnav.runs import env_params
from morlnav.runs.policy import agent_states_from_checkpoint
from morlnav.sim.outcomes import COLLISION_OBSTACLE, COLLISION_WALL, SUCCESS, TIMEOUT
from morlnav.sim.rewards import OBJECTIVES

SAFETY = OBJECTIVES.index("safety")


def climbed_critic(state):
    """The critic whose ``w . Q`` the actor maximises."""
    return state.critic if hasattr(state, "critic") else state.critics[0]


def discounted_returns(rewards, alive, gamma: float):
    """``G_t = alive_t (r_t + gamma G_{t+1})`` over the time axis 0 of ``rewards (T, ...)``:
    the return from each step of an episode to its end (0 after it)."""
    def back(g, x):
        r, a = x
        g = a[..., None] * (r + gamma * g)
        return g, g

    _, g = jax.lax.scan(back, jnp.zeros_like(rewards[0]), (rewards, alive), reverse=True)
    return g


def episode_bias(params, actor, critic, w, key, gamma: float, scale):
    """One greedy suite episode at preference ``w``: per step the critic's prediction and the
    return that followed (raw units), whether the step was played, and the outcome."""
    def act(actor, obs):
        return actor_apply(actor, with_weights(obs, w))

    def predicted(obs, action, info, _state):
        return critic_apply(critic, with_weights(obs, w), action) / scale, info["reward_components"]

    metrics, ((q, r), alive) = scan_episode(params, act, actor, key, trace=predicted)
    g = discounted_returns(jnp.where(alive[:, None], r, 0.0), alive.astype(jnp.float32), gamma)
    return q - g, alive, metrics["outcome"]


def run_bias(run: str, episodes: int, points: int) -> list[dict]:
    cfg, _agent, states = agent_states_from_checkpoint(run)
    params = env_params(cfg)
    scale = cfg.agent.reward_scale * jnp.asarray(cfg.agent.component_scale, jnp.float32)
    keys = suite_keys(params, episodes)
    sweep = safety_sweep(points)
    one = jax.vmap(lambda a, c, w, k: episode_bias(params, a, c, w, k, cfg.agent.gamma, scale),
                   in_axes=(None, None, None, 0))  # episodes
    per_seed = jax.vmap(one, in_axes=(0, 0, None, None))  # seeds
    run_all = jax.jit(jax.vmap(per_seed, in_axes=(None, None, 0, None)))  # preferences
    out = run_all(states.actor, climbed_critic(states), jnp.asarray(sweep), keys)
    bias, alive, outcome = (np.asarray(x) for x in out)
    # bias (W, S, E, T, 4), alive (W, S, E, T), outcome (W, S, E)
    rows = []
    for i, w in enumerate(sweep):
        played = alive[i]
        ended = (outcome[i] != TIMEOUT)[..., None] & played
        collided = np.isin(outcome[i], (COLLISION_WALL, COLLISION_OBSTACLE))
        b = bias[i][ended]  # (steps, 4)
        safety_of = {name: bias[i][mask[..., None] & played][:, SAFETY]
                     for name, mask in (("collided", collided), ("succeeded", outcome[i] == SUCCESS))}
        rows.append({"safety_weight": float(w[SAFETY]), "collisions": float(collided.mean()),
                     "timeouts": float((outcome[i] == TIMEOUT).mean()), "bias": b.mean(axis=0),
                     **{f"safety_bias_{k}": float(v.mean()) if len(v) else float("nan") for k, v in safety_of.items()},
                     "utility_bias": float((b @ w).mean()),
                     # per seed: the safety bias over its ended episodes' steps, and its collisions
                     "per_seed": [(float(bias[i, k][ended[k]][:, SAFETY].mean()), float(collided[k].mean()))
                                  for k in range(bias.shape[1])]})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--points", type=int, default=6)
    ap.add_argument("--per-seed", action="store_true", help="then each seed's safety bias / collisions per weight")
    a = ap.parse_args()
    head = "  ".join(f"{c + ' bias':>12}" for c in OBJECTIVES)
    print(f"{'run':<22} {'w_safety':>8} {'collide':>8} {'timeout':>8} {head} "
          f"{'safety bias: collided':>22} {'succeeded':>10} {'w.Q bias':>9}")
    for run in a.runs:
        rows = run_bias(run, a.episodes, a.points)
        for r in rows:
            biases = "  ".join(f"{x:>12.1f}" for x in r["bias"])
            print(f"{run.rstrip('/').split('/')[-1]:<22} {r['safety_weight']:>8.2f} {r['collisions']:>8.1%} "
                  f"{r['timeouts']:>8.1%} {biases} {r['safety_bias_collided']:>22.1f} "
                  f"{r['safety_bias_succeeded']:>10.1f} {r['utility_bias']:>9.1f}",
                  flush=True)
        if a.per_seed:
            print("  per seed, safety bias / collisions at each safety weight: "
                  + ", ".join(f"{r['safety_weight']:.1f}" for r in rows))
            for k in range(len(rows[0]["per_seed"])):
                cells = "  ".join(f"{r['per_seed'][k][0]:+6.0f} / {r['per_seed'][k][1]:4.0%}" for r in rows)
                print(f"  seed {k}: {cells}", flush=True)


if __name__ == "__main__":
    main()
