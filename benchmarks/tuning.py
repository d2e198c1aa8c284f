"""Quick tuning runs: one configuration, training-time outcomes per 50 episodes.

Trains ``algo`` on ``stage`` from the ``tuned`` preset plus ``key=value`` overrides (the
``--set`` syntax; ``seeds=[0,1]`` for several seeds) and prints, every 50 episodes, the
success / wall / obstacle / timeout shares of the last 50 training episodes (exploration
noise on) and the mean reward. This is how the ``tuned`` preset was chosen
(docs/TUNING.md); the evaluation of a finished preset is ``benchmarks/learning.py``.

Usage: ``python benchmarks/tuning.py td3 B 500 agent.lr=0.001 agent.hidden=[128,128]``
"""

from __future__ import annotations

import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

import morlnav
from morlnav.agents import make_agent
from morlnav.runs.config import build_config, parse_set
from morlnav.train import loop


def main() -> None:
    algo, stage, episodes = sys.argv[1], sys.argv[2], int(sys.argv[3])
    settings = parse_set(sys.argv[4:])
    seeds = settings.pop("seeds", [0])
    cfg = build_config(algo, stage, preset="tuned", settings=settings)
    agent = make_agent(algo, cfg.agent)
    params = morlnav.make_params(stage)
    tc = jax.jit(jax.vmap(lambda s: loop.init_carry(agent, cfg.agent, params, s)))(jnp.asarray(seeds))
    chunk = loop.make_chunk(agent, cfg.agent, params, 1000)
    print(f"{algo} {stage} {settings} seeds {seeds}", flush=True)
    t0, rows, reported = time.time(), [], 0
    while True:
        tc, rec = chunk(tc, jnp.int32(episodes))
        r = jax.tree.map(np.asarray, rec)
        for s in range(len(seeds)):
            v = r.valid[s]
            rows += list(zip(r.episode[s][v], r.reward[s][v], r.outcome[s][v], r.total_steps[s][v], strict=True))
        done = int(np.min(np.asarray(tc.run.episodes)))
        while reported + 50 <= done:
            reported += 50
            a = np.array(rows, np.float64)
            m = (a[:, 0] > reported - 50) & (a[:, 0] <= reported)
            o = a[m, 2]
            print(f"[{time.time() - t0:5.0f}s] ep {reported:5d} steps {int(a[:, 3].max()):7d} last 50: success "
                  f"{np.mean(o == 1):.2f} wall {np.mean(o == 2):.2f} obstacle {np.mean(o == 3):.2f} "
                  f"timeout {np.mean(o == 4):.2f} reward {a[m, 1].mean():8.1f}", flush=True)
        if done >= episodes:
            break


if __name__ == "__main__":
    main()
