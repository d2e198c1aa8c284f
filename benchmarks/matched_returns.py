"""How far the matched n-step returns of a multi-objective actor-critic reach, per preference.

    python benchmarks/matched_returns.py RUN [RUN ...] [--rows 20000] [--n 3] [--tolerance 0.5]

``agent.n_step_preferences matched`` cuts each relabelled copy's n-step return before the
first later step whose stored action is not, within ``n_step_tolerance`` per component,
what the target actor does there under the copy's preference
(:func:`morlnav.agents.preferences.matched_n_step`). This reads a run's newest checkpoint
(its replay and every seed's target actor), draws ``--rows`` rows per seed as the loop draws
them, and for each preference counts the steps its returns take: among the rows whose
episode goes on for all ``n`` steps, the mean steps taken, the share cut at the first later
step (a one-step return) and the share followed to the end. Preferences: fresh draws from
the simplex (what the update trains under), then the safety sweep and the named ones.

``--n`` and ``--tolerance`` default to the run's own (``--n`` to 3 for a one-step run): on a
run trained otherwise it says how far matched returns would reach under its policy.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from morlnav.agents import replay as rb
from morlnav.agents.networks import actor_apply, with_weights
from morlnav.agents.preferences import NAMED_PREFERENCES, policy_follows, safety_sweep, sample_weights
from morlnav.agents.td3 import actor_view
from morlnav.runs import read_config
from morlnav.train import loop
from morlnav.train.runner import Trainer


def steps_taken(replay, actor_target, obs_size, w, rows, n, tolerance, stride):
    """Per drawn row under preferences ``w`` (``(R, 4)``): the steps the matched return takes,
    and whether the row's episode goes on for all ``n`` steps."""
    chain = rb.n_step_rows(replay, rows, n, 0.99, stride, chain=True).chain
    follow = policy_follows(chain, w, lambda o, w: actor_apply(actor_target, with_weights(actor_view(obs_size, o), w)),
                            tolerance)
    return rb.steps_taken(chain, follow).sum(axis=1), jnp.all(chain.going, axis=1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--rows", type=int, default=20_000)
    parser.add_argument("--n", type=int, default=None)
    parser.add_argument("--tolerance", type=float, default=None)
    args = parser.parse_args()
    prefs = {"fresh draws (Dirichlet(1))": None}
    prefs.update({f"safety weight {w[1]:.1f}": tuple(float(x) for x in w) for w in np.asarray(safety_sweep(6))})
    prefs.update({name: w for name, w in NAMED_PREFERENCES.items()})
    for run in args.runs:
        cfg = read_config(run)
        n = args.n or (cfg.agent.n_step if cfg.agent.n_step > 1 else 3)
        tol = args.tolerance or getattr(cfg.agent, "n_step_tolerance", 0.5)
        trainer = Trainer.build(cfg)
        carries, record = trainer.load(run / "checkpoints")
        agents = carries.run.agent
        stride = loop.Envs(cfg.train.num_envs).n
        print(f"{run} (episode {record['episodes']}, n {n}, tolerance {tol}, {cfg.agent.n_step_preferences}): "
              "per preference, over the rows whose episode goes on all n steps and every seed:")
        print(f"  {'preference':<28} {'mean steps':>10} {'cut at step 1':>14} {'all n':>8}")
        fn = jax.jit(steps_taken, static_argnums=(2, 5, 6, 7))
        for name, w in prefs.items():
            taken, full = [], []
            for s in range(len(cfg.seeds)):
                replay = jax.tree.map(lambda x, s=s: jnp.asarray(x[s]), carries.run.replay)
                actor = jax.tree.map(lambda x, s=s: jnp.asarray(x[s]), agents.actor_target)
                key = jax.random.fold_in(jax.random.PRNGKey(0), s)
                rows = rb.drawn_rows(key, replay, args.rows)
                ws = (sample_weights(jax.random.fold_in(key, 1), (args.rows,)) if w is None
                      else jnp.broadcast_to(jnp.asarray(w, jnp.float32), (args.rows, 4)))
                t, f = fn(replay, actor, trainer.params.observation_size, ws, rows, n, tol, stride)
                taken.append(np.asarray(t))
                full.append(np.asarray(f))
            t, f = np.concatenate(taken), np.concatenate(full)
            t = t[f]
            print(f"  {name:<28} {t.mean():>10.2f} {np.mean(t == 1):>13.1%} {np.mean(t == n):>8.1%}")


if __name__ == "__main__":
    main()
