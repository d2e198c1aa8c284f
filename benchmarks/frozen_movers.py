"""What limits the front: are the collisions the movers' motion?

The same suite episodes (starts, goals, headings, every mover where it stands at t = 0,
the LiDAR noise) played twice by trained policies: with the movers moving, as trained,
and frozen where they stand (their clocks slowed 10^4 times). A collision the frozen
world does not have is one that only the movers' motion caused; a policy that sees one
scan cannot tell which way a mover goes.

    python benchmarks/frozen_movers.py RUN [RUN ...] [--episodes 100]

Multi-objective runs at four preferences (safety, safety-heavy, balanced, goal); a
single-objective run as it is. Prints one row per (run, preference, world): success,
collisions with walls and with movers, timeouts (all seeds' episodes pooled).
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from morlnav.evaluate.pareto import run_preferences
from morlnav.evaluate.run import policy_on_stage
from morlnav.evaluate.suite import run_suite
from morlnav.sim.outcomes import COLLISION_OBSTACLE, COLLISION_WALL, SUCCESS, TIMEOUT

PREFERENCES = {"safety": (0, 1, 0, 0), "safety-heavy": (0.1, 0.7, 0.1, 0.1), "balanced": (0.25,) * 4,
               "goal": (1, 0, 0, 0)}
SLOWDOWN = 1e4  # the movers' clocks: 50 s of episode move them as 5 ms would


def frozen(params, slowdown: float = SLOWDOWN):
    """``params`` with every mover's loop ``slowdown`` times slower: at a phase drawn as a
    fraction of the (longer) period, each mover starts where it would have, and stays."""
    return dataclasses.replace(params, mover_times=params.mover_times * slowdown,
                               mover_rate=params.mover_rate / slowdown, mover_period=params.mover_period * slowdown)


def rates(outcomes) -> dict[str, float]:
    o = np.asarray(outcomes).reshape(-1)
    return {name: float(np.mean(o == code)) for name, code in
            (("success", SUCCESS), ("wall", COLLISION_WALL), ("mover", COLLISION_OBSTACLE), ("timeout", TIMEOUT))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--episodes", type=int, default=100)
    a = ap.parse_args()
    print(f"{'run':<28} {'preference':<13} {'movers':<7} {'success':>8} {'wall':>6} {'mover':>6} {'timeout':>8}")
    for run in a.runs:
        cfg, agent, policy_params, params = policy_on_stage(run)
        for world, prm in (("moving", params), ("frozen", frozen(params))):
            if agent.objectives == 1:
                rows = [("-", run_suite(prm, agent.greedy, policy_params, a.episodes)["outcome"])]
            else:
                w = np.asarray(list(PREFERENCES.values()), np.float32)
                out = run_preferences(prm, agent.greedy, policy_params, w, a.episodes)["outcome"]
                rows = [(name, out[i]) for i, name in enumerate(PREFERENCES)]
            for name, outcomes in rows:
                r = rates(outcomes)
                print(f"{run.rstrip('/').split('/')[-1]:<28} {name:<13} {world:<7} {r['success']:>8.1%} "
                      f"{r['wall']:>6.1%} {r['mover']:>6.1%} {r['timeout']:>8.1%}", flush=True)


if __name__ == "__main__":
    main()
