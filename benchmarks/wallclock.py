"""Suite success against wall-clock seconds: morlnav presets and Stable-Baselines3's TD3.

Three subcommands, each writing (or reading) a JSON curve of ``[train seconds, success]``
points, the success measured on the stage's fixed evaluation suite (greedy policy, the
same episodes for every learner; evaluation time is not counted as training time):

- ``morlnav``: trains a run (``--preset``, ``--set``), evaluating every seed's policy at
  every checkpoint (``train.checkpoint_every`` episodes) through ``progress_fn``;
- ``sb3``: trains SB3's TD3 with its own defaults on ``morlnav/Stage<X>-v0`` for
  ``--seconds``, evaluating through :func:`morlnav.evaluate.evaluate_policy` every
  ``--every-steps`` steps (SB3 and PyTorch are installed for this benchmark only);
- ``plot``: draws the curves (mean over seeds) and prints the time each needs to reach
  80% and 90% success, and the ratios to the first curve.

Usage::

    python benchmarks/wallclock.py morlnav --algo td3 --stage B --episodes 4000 --seeds 0,1,2 \\
        --every 250 --out runs/wallclock/td3_tuned.json
    python benchmarks/wallclock.py morlnav ... --set train.num_envs=1 --set agent.train_every=1 \\
        --out runs/wallclock/td3_tuned_e1.json
    python benchmarks/wallclock.py sb3 --stage B --seconds 900 --every-steps 20000 --out runs/wallclock/sb3_td3.json
    python benchmarks/wallclock.py plot runs/wallclock/*.json --out docs/figures/wallclock.png
"""

from __future__ import annotations

import argparse
import json
import shutil
import time
from pathlib import Path

import numpy as np


def _success(summary: dict) -> list[float]:
    return [float(x) for x in summary["per_seed"]["success_rate"]]


def run_morlnav(args) -> None:
    from morlnav.api import train
    from morlnav.evaluate.suite import evaluate
    from morlnav.runs.config import build_config, parse_set

    seeds = [int(s) for s in args.seeds.split(",")]
    settings = {"train.checkpoint_every": args.every, **parse_set(args.set)}
    cfg = build_config(args.algo, args.stage, preset=args.preset, episodes=args.episodes, seeds=seeds,
                       settings=settings)
    run_dir = Path(args.out).with_suffix("")
    shutil.rmtree(run_dir, ignore_errors=True)
    points, spent = [], {"eval": 0.0}
    t0 = time.perf_counter()

    def progress_fn(snap, rows):
        t = time.perf_counter()
        train_s = t - t0 - spent["eval"]
        s = evaluate(snap.env_params, snap.agent.greedy, snap.policy_params, args.eval_episodes)
        # The seeds train in one vmap-ed program, which costs about what they would one after
        # another on 2 cores: a seed's share of the time is the program's over the seeds.
        points.append({"seconds": train_s / len(seeds), "program_seconds": train_s, "episodes": snap.episodes,
                       "steps": snap.total_steps, "success": _success(s)})
        spent["eval"] += time.perf_counter() - t
        print(f"{snap.episodes:5d} episodes {train_s:7.0f} s  success {np.mean(_success(s)):.1%} "
              f"{_success(s)}", flush=True)

    train(cfg, run_dir, progress=False, progress_fn=progress_fn)
    out = {"label": args.label or f"morlnav {args.algo} {args.preset} {' '.join(args.set)}".strip(),
           "algo": args.algo, "stage": args.stage, "seeds": seeds, "settings": settings, "points": points}
    Path(args.out).write_text(json.dumps(out, indent=1))


def _sb3_curve(args, seed: int) -> list[dict]:
    import gymnasium as gym
    from stable_baselines3 import TD3
    from stable_baselines3.common.callbacks import BaseCallback

    import morlnav  # noqa: F401  (registers the envs)
    from morlnav.evaluate import evaluate_policy

    env = gym.make(f"morlnav/Stage{args.stage}-v0")
    model = TD3("MlpPolicy", env, seed=seed, verbose=0)  # SB3's own defaults
    points, spent = [], {"eval": 0.0, "t0": time.perf_counter()}

    class Every(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps % args.every_steps:
                return True
            t = time.perf_counter()
            train_s = t - spent["t0"] - spent["eval"]
            s = evaluate_policy(model, args.stage, args.eval_episodes)
            points.append({"seconds": train_s, "steps": self.num_timesteps, "success": _success(s)[0]})
            spent["eval"] += time.perf_counter() - t
            print(f"seed {seed} {self.num_timesteps:8d} steps {train_s:7.0f} s  success {_success(s)[0]:.1%}",
                  flush=True)
            return train_s < args.seconds

    model.learn(total_timesteps=10**9, callback=Every())
    return points


def run_sb3(args) -> None:
    seeds = [int(s) for s in args.seeds.split(",")]
    curves = [_sb3_curve(args, seed) for seed in seeds]
    n = min(len(c) for c in curves)
    points = [{"seconds": float(np.mean([c[i]["seconds"] for c in curves])), "steps": curves[0][i]["steps"],
               "success": [c[i]["success"] for c in curves]} for i in range(n)]
    out = {"label": args.label or "Stable-Baselines3 TD3 (its defaults)", "algo": "sb3-td3", "stage": args.stage,
           "seeds": seeds, "points": points}
    Path(args.out).write_text(json.dumps(out, indent=1))


def first_time(points: list[dict], level: float) -> float | None:
    """The training seconds at which the mean success over seeds first reaches ``level``."""
    for p in points:
        if np.mean(p["success"]) >= level:
            return p["seconds"]
    return None


def run_plot(args) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curves = [json.loads(Path(f).read_text()) for f in args.curves]
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for c in curves:
        x = [p["seconds"] / 60 for p in c["points"]]
        y = [np.mean(p["success"]) for p in c["points"]]
        n = len(c["seeds"])
        ax.plot(x, y, marker="o", ms=3, label=f"{c['label']} ({n} seed{'s' if n > 1 else ''})")
    ax.axhline(0.9, color="grey", lw=0.5, ls="--")
    ax.axhline(0.8, color="grey", lw=0.5, ls=":")
    ax.set_xlabel("training wall-clock per seed (min, 2 cores)")
    ax.set_ylabel("suite success (mean over seeds)")
    ax.set_ylim(0, 1)
    ax.legend(fontsize=8)
    ax.set_title(f"Stage {curves[0]['stage']}: success on the fixed suite against training time")
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    base = {lv: first_time(curves[0]["points"], lv) for lv in (0.8, 0.9)}
    for c in curves:
        cells = []
        for lv in (0.8, 0.9):
            t = first_time(c["points"], lv)
            ratio = f" ({t / base[lv]:.1f}x)" if t is not None and base[lv] else ""
            cells.append(f"{lv:.0%}: " + (f"{t:.0f} s{ratio}" if t is not None else "not reached"))
        last = c["points"][-1]
        print(f"{c['label']:50} " + "  ".join(cells) + f"  last: {np.mean(last['success']):.1%} at "
              f"{last['seconds']:.0f} s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    m = sub.add_parser("morlnav")
    m.add_argument("--algo", default="td3")
    m.add_argument("--stage", default="B")
    m.add_argument("--preset", default="tuned")
    m.add_argument("--episodes", type=int, default=4000)
    m.add_argument("--seeds", default="0,1,2")
    m.add_argument("--every", type=int, default=250, help="episodes between evaluations")
    m.add_argument("--set", action="append", default=[])
    m.add_argument("--eval-episodes", type=int, default=100)
    m.add_argument("--label", default="")
    m.add_argument("--out", required=True)
    s = sub.add_parser("sb3")
    s.add_argument("--stage", default="B")
    s.add_argument("--seeds", default="0")
    s.add_argument("--seconds", type=float, default=900)
    s.add_argument("--every-steps", type=int, default=20_000)
    s.add_argument("--eval-episodes", type=int, default=100)
    s.add_argument("--label", default="")
    s.add_argument("--out", required=True)
    p = sub.add_parser("plot")
    p.add_argument("curves", nargs="+")
    p.add_argument("--out", required=True)
    args = ap.parse_args()
    {"morlnav": run_morlnav, "sb3": run_sb3, "plot": run_plot}[args.cmd](args)


if __name__ == "__main__":
    main()
