"""Learning quality: train, then evaluate on the fixed suite, per algorithm, stage and preset.

Each (algo, stage, preset) trains all seeds in one program (``vmap``) into
``OUT/{algo}_{stage}_{preset}`` (a normal run directory: resumable, plottable), then runs
the stage's evaluation suite (``--eval-episodes`` per seed, no exploration noise) and
prints success and collision rates, mean and 95% CI over seeds, beside the targets of the
issue (tuned TD3/DDPG >= 90% on B and >= 80% on A; tuned DQN >= 70%).

Usage::

    python benchmarks/learning.py --episodes 4000 --seeds 0,1,2 --algos td3,ddpg,dqn \\
        --stages B,A --presets tuned,reference --out runs/learning

An existing run directory is resumed (so a long benchmark can be stopped and restarted).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from morlnav.api import train
from morlnav.evaluate.run import evaluate_run
from morlnav.runs.config import build_config

TARGETS = {("td3", "B"): 0.9, ("ddpg", "B"): 0.9, ("td3", "A"): 0.8, ("ddpg", "A"): 0.8,
           ("dqn", "B"): 0.7, ("dqn", "A"): 0.7}


def _fmt(entry: dict) -> str:
    mean, ci = entry["mean"], entry["ci95"]
    if mean is None:
        return "—"
    return f"{mean:.1%}" + (f" ± {ci:.1%}" if ci is not None else "")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=4000)
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--algos", default="td3,ddpg,dqn")
    ap.add_argument("--stages", default="B,A")
    ap.add_argument("--presets", default="tuned")
    ap.add_argument("--eval-episodes", type=int, default=100)
    ap.add_argument("--out", type=Path, default=Path("runs/learning"))
    ap.add_argument("--set", action="append", default=[], help="extra key=value settings for every run")
    args = ap.parse_args()
    from morlnav.runs.config import parse_set

    seeds = [int(s) for s in args.seeds.split(",")]
    results = []
    for preset in args.presets.split(","):
        for stage in args.stages.split(","):
            for algo in args.algos.split(","):
                cfg = build_config(algo, stage, preset=preset, episodes=args.episodes, seeds=seeds,
                                   settings=parse_set(args.set))
                run_dir = args.out / f"{algo}_{stage}_{preset}"
                t = time.perf_counter()
                train(cfg, run_dir, resume=(run_dir / "config.yaml").exists(), progress=False)
                minutes = (time.perf_counter() - t) / 60
                s = evaluate_run(run_dir, args.eval_episodes, json_out=run_dir / "eval.json")["across_seeds"]
                target = TARGETS.get((algo, stage)) if preset == "tuned" else None
                row = {"algo": algo, "stage": stage, "preset": preset, "episodes": args.episodes, "seeds": seeds,
                       "train_minutes": round(minutes, 1), "target": target,
                       **{k: s[k] for k in ("success_rate", "collision_wall_rate", "collision_obstacle_rate",
                                            "timeout_rate", "time_to_goal", "spl", "min_clearance")}}
                results.append(row)
                print(f"{algo:5} {stage:6} {preset:9} success {_fmt(s['success_rate']):>15}  "
                      f"wall {_fmt(s['collision_wall_rate']):>15}  obstacle {_fmt(s['collision_obstacle_rate']):>15}"
                      f"  timeout {_fmt(s['timeout_rate']):>15}  target {target if target else '-'}  "
                      f"({minutes:.1f} min)", flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "learning.json").write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
