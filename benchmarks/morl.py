"""Multi-objective learning quality: MO-TD3 against the single-objective agents on one stage.

Trains (or resumes) the multi-objective run ``OUT/{algo}_{stage}_{preset}``, then on the
stage's fixed suite (``--eval-episodes`` per seed and preference, no exploration noise):

the claims of :mod:`morlnav.evaluate.claims` (the experiment report checks the same):

1. the **safety-heavy** preference ``(0.1, 0.7, 0.1, 0.1)``: target <= 2% collisions with
   >= 90% success;
2. the **safety-weight sweep** (``--sweep`` points, the other weights sharing the rest):
   the collision rate must fall as the safety weight rises (Spearman rank correlation
   between weight and collision rate <= -0.9);
3. the **front** (the weights grid of ``--grid`` partitions, the sweep and the named
   preferences: every point the one model reaches on the suite) against every
   single-objective run given with ``--so``: dominated or met (dominance margin >= 0, in
   normalised units, see :func:`morlnav.evaluate.pareto.dominance_margin`, with its
   bootstrap interval over seeds). With
   ``--match-steps`` each single-objective run is first resumed, 100 episodes at a time,
   until its mean environment steps per seed reach the multi-objective run's.

Usage::

    python benchmarks/morl.py --episodes 1000 --seeds 0,1,2 --stage B --out runs/morl \\
        --so runs/learning/td3_B_tuned --so runs/learning/ddpg_B_tuned --so runs/learning/dqn_B_tuned

``--run DIR`` evaluates an existing multi-objective run (its newest checkpoint) instead.
Prints a Markdown summary and writes ``OUT/morl_{algo}_{stage}_ep{episodes}.json``.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from morlnav.agents.preferences import weight_grid
from morlnav.api import train
from morlnav.evaluate.claims import claim_weights, front_claims, per_seed_vector_return
from morlnav.evaluate.pareto import mean_points, pareto_mask
from morlnav.evaluate.run import evaluate_front_run, evaluate_run
from morlnav.evaluate.suite import format_mean_ci, write_json
from morlnav.runs import read_config
from morlnav.runs.config import build_config, parse_set


def mean_steps(run_dir: Path) -> float:
    """Mean over seeds of the environment steps of a run's last logged episode."""
    last = {}
    with open(run_dir / "episodes.csv", newline="") as f:
        for row in csv.DictReader(f):
            last[row["seed"]] = int(row["total_steps"])
    return float(np.mean(list(last.values())))


def pct(agg) -> str:
    return format_mean_ci(agg, percent=True, digits=1)


def mean_ci(agg, digits: int = 4) -> str:
    return format_mean_ci(agg, digits=digits)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--algo", default="mo-td3")
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--stage", default="B")
    ap.add_argument("--preset", default="tuned")
    ap.add_argument("--eval-episodes", type=int, default=100)
    ap.add_argument("--grid", type=int, default=3)
    ap.add_argument("--sweep", type=int, default=6)
    ap.add_argument("--so", type=Path, action="append", default=[], help="a single-objective run (repeat)")
    ap.add_argument("--match-steps", action="store_true")
    ap.add_argument("--out", type=Path, default=Path("runs/morl"))
    ap.add_argument("--set", action="append", default=[], help="extra key=value settings for the MO run")
    ap.add_argument("--run", type=Path, help="evaluate this multi-objective run as it is (no training)")
    args = ap.parse_args()

    if args.run is not None:
        run_dir = args.run
        cfg = read_config(run_dir)
        seeds = list(cfg.seeds)
        args.episodes = int(json.loads((run_dir / "checkpoints" / "latest.json").read_text())["episodes"])
    else:
        seeds = [int(s) for s in args.seeds.split(",")]
        cfg = build_config(args.algo, args.stage, preset=args.preset, episodes=args.episodes, seeds=seeds,
                           settings=parse_set(args.set))
        run_dir = args.out / f"{args.algo}_{args.stage}_{args.preset}"
        t = time.perf_counter()
        train(cfg, run_dir, resume=(run_dir / "config.yaml").exists(), progress=False)
        print(f"trained {run_dir} in {(time.perf_counter() - t) / 60:.1f} min (resumed if it existed)")
    args.algo, args.stage = cfg.algo, cfg.env.stage
    mo_steps = mean_steps(run_dir)

    so_steps = {}
    for d in args.so:
        so_cfg = read_config(d)
        while args.match_steps and mean_steps(d) < mo_steps:
            so_cfg = dataclasses.replace(so_cfg, episodes=so_cfg.episodes + 100)
            train(so_cfg, d, resume=True, progress=False)
        so_steps[str(d)] = mean_steps(d)

    weights = claim_weights(args.grid, args.sweep)
    t = time.perf_counter()
    front = evaluate_front_run(run_dir, weights, episodes=args.eval_episodes)
    print(f"evaluated {len(weights)} preferences x {len(seeds)} seeds x {args.eval_episodes} episodes in "
          f"{time.perf_counter() - t:.0f} s")
    prefs = front["preferences"]
    pts = mean_points(front)  # (W, 4), mean over seeds
    n_grid = len(weight_grid(args.grid))

    so_evals = {str(d): evaluate_run(d, args.eval_episodes, stage=args.stage) for d in args.so}
    claims = front_claims(front, {d: per_seed_vector_return(s) for d, s in so_evals.items()}, args.grid, args.sweep)
    safety, sweep, quality = claims["safety_heavy"], claims["sweep"], claims["grid"]
    so_rows = []
    for d, s in so_evals.items():
        so_rows.append({"run": d, "algo": s["run"]["algo"], "steps": so_steps[d],
                        "vector_return": per_seed_vector_return(s).mean(axis=0).tolist(),
                        "success_rate": s["across_seeds"]["success_rate"],
                        "collision_rate": s["across_seeds"]["collision_rate"], **claims["dominance"][d]})

    print(f"\n### {args.algo} on {args.stage}, {args.episodes} episodes x {len(seeds)} seeds "
          f"({mo_steps:,.0f} steps per seed)\n")
    print(f"- safety-heavy (0.1, 0.7, 0.1, 0.1): success {pct(safety['success_rate'])}, collisions "
          f"{pct(safety['collision_rate'])}, timeouts {pct(safety['timeout_rate'])} -> target "
          f"(>= 90%, <= 2%) {'met' if safety['met'] else 'NOT met'}")
    print(f"- safety sweep: weight {', '.join(f'{x:.2f}' for x in sweep['w_safety'])} -> collision rate "
          f"{', '.join(f'{c:.3f}' for c in sweep['collision_rate'])}; Spearman {sweep['spearman']:+.2f} "
          f"({'met' if sweep['met'] else 'NOT met'})")
    print(f"- front over the {n_grid}-preference grid: hypervolume {mean_ci(quality['hypervolume'])}, expected "
          f"utility {mean_ci(quality['expected_utility'])}, cardinality {mean_ci(quality['cardinality'], 1)}; "
          f"non-dominated among all {len(weights)} points (seed mean): {int(pareto_mask(pts).sum())}")
    print("\n| single-objective run | steps per seed | success | collisions | vector return (goal, safety, speed, "
          "smoothness) | dominance margin [95% CI] | dominated or met |")
    print("|---|---|---|---|---|---|---|")
    for r in so_rows:
        print(f"| {r['algo']} ({r['run']}) | {r['steps']:,.0f} | {pct(r['success_rate'])} | {pct(r['collision_rate'])} "
              f"| {', '.join(f'{x:.0f}' for x in r['vector_return'])} | {r['margin']:+.4f} [{r['low']:+.4f}, "
              f"{r['high']:+.4f}] | {'yes' if r['met'] else 'no'} |")
    print("\n| preference (goal, safety, speed, smooth) | success | collisions | timeouts | time to goal | "
          "vector return |")
    print("|---|---|---|---|---|---|")
    for p, v in zip(prefs[n_grid:], pts[n_grid:], strict=True):
        a = p["across_seeds"]
        ttg = a["time_to_goal"]["mean"]
        print(f"| {', '.join(f'{x:.2f}' for x in p['w'])} | {pct(a['success_rate'])} | {pct(a['collision_rate'])} | "
              f"{pct(a['timeout_rate'])} | {'—' if ttg is None else f'{ttg:.1f} s'} | "
              f"{', '.join(f'{x:.0f}' for x in v)} |")
    write_json({"run": str(run_dir), "mo_steps_per_seed": mo_steps, "front": front, "single_objective": so_rows,
                "claims": claims}, args.out / f"morl_{args.algo}_{args.stage}_ep{args.episodes}.json")
    print(json.dumps({"safety_target_met": safety["met"], "sweep_spearman": sweep["spearman"],
                      "dominated_or_met": [r["met"] for r in so_rows], "all_claims_met": claims["met"]}))


if __name__ == "__main__":
    main()
