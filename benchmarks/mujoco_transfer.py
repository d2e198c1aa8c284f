"""The transfer gap of trained runs: the suite in the kinematic world and in MuJoCo.

For each run directory: ``morlnav.evaluate.transfer.evaluate_transfer_run`` (every seed,
the suite's first ``--episodes`` episodes, the same episodes in both engines; multi-objective
runs at each of ``--preferences``), one JSON per run and preference in ``--out``, and a
table of success and collisions with 95% CIs over seeds and the paired gap. Then:

- ``--speed``: steps/s of the Gymnasium env, one step at a time, in both engines in the
  same process (a fixed random policy, stage B), and of the batched kinematic suite;
- ``--figure``: the run and seed with the most episodes won in the kinematic world but
  lost in MuJoCo; up to four of those episodes replayed in both engines, their
  trajectories on the stage in one figure.

    python benchmarks/mujoco_transfer.py runs/paper/td3_B_tuned runs/paper/dqn_A_tuned \\
        --out runs/transfer/eval --speed --figure docs/figures/transfer_failures.png
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax
import numpy as np

from morlnav.agents.preferences import NAMED_PREFERENCES
from morlnav.api import read_config
from morlnav.evaluate.suite import format_mean_ci, suite_keys
from morlnav.evaluate.transfer import evaluate_transfer_run
from morlnav.sim.outcomes import SUCCESS


def _label(result: dict, comparison: dict) -> str:
    run = result["run"]
    name = f"{run['algo']} {Path(run['dir']).name}" + ("" if result["robot"] == "burger" else f" ({result['robot']})")
    return name + (f" @ {comparison['preference']}" if comparison["preference"] else "")


def evaluate_runs(runs, episodes, preferences, out: Path, reuse: bool = False, robot: str = "burger") -> list[dict]:
    results = []
    for run in runs:
        for pref in preferences:
            multi = read_config(run).multi_objective
            if not multi and pref != preferences[0]:
                continue
            weights = NAMED_PREFERENCES[pref] if multi else None
            name = Path(run).name + (f"_{pref}" if multi else "") + ("" if robot == "burger" else f"_{robot}")
            if reuse and (out / f"{name}.json").is_file():  # written by an earlier run of this script
                results.append(json.loads((out / f"{name}.json").read_text()))
                continue
            t0 = time.perf_counter()
            result = evaluate_transfer_run(run, episodes, weights=weights, robot=robot)
            result["comparisons"][0]["preference"] = pref if multi else None
            (out / f"{name}.json").write_text(json.dumps(result))
            results.append(result)
            c = result["comparisons"][0]
            print(f"{_label(result, c):40s} success {format_mean_ci(c['jax']['across_seeds']['success_rate'], True, 1)}"
                  f" -> {format_mean_ci(c['mujoco']['across_seeds']['success_rate'], True, 1)}  "
                  f"({time.perf_counter() - t0:.0f} s)", flush=True)
    return results


def print_table(results: list[dict]) -> None:
    print("\n| agent | seeds | success, kinematic | success, MuJoCo | gap (points) | collisions, kinematic | "
          "collisions, MuJoCo | time to goal, kinematic (s) | time to goal, MuJoCo (s) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in results:
        c = r["comparisons"][0]
        j, m, g = c["jax"]["across_seeds"], c["mujoco"]["across_seeds"], c["gap"]
        print(f"| {_label(r, c)} | {len(r['seeds'])} | {format_mean_ci(j['success_rate'], True, 1)} | "
              f"{format_mean_ci(m['success_rate'], True, 1)} | {format_mean_ci(g['success_rate'], True, 1)} | "
              f"{format_mean_ci(j['collision_rate'], True, 1)} | {format_mean_ci(m['collision_rate'], True, 1)} | "
              f"{format_mean_ci(j['time_to_goal'], False, 2)} | {format_mean_ci(m['time_to_goal'], False, 2)} |")


def speed(repeats: int = 3, steps: int = 2000) -> None:
    from morlnav.envs.mujoco_env import MuJoCoNavEnv
    from morlnav.envs.nav_env import NavEnv

    rates = {"kinematic": [], "mujoco": []}
    for _ in range(repeats):
        for name, env in (("kinematic", NavEnv("B")), ("mujoco", MuJoCoNavEnv("B"))):
            rng = np.random.default_rng(0)
            actions = rng.uniform(-1, 1, (steps, 2)).astype(np.float32)
            env.reset(seed=0)
            env.step(actions[0])  # compiled
            t0 = time.perf_counter()
            for a in actions:
                _, _, terminated, truncated, _ = env.step(a)
                if terminated or truncated:
                    env.reset()
            rates[name].append(steps / (time.perf_counter() - t0))
    k, m = np.median(rates["kinematic"]), np.median(rates["mujoco"])
    print(f"\nGymnasium env, one step at a time, stage B, median of {repeats} x {steps} steps: kinematic {k:,.0f} "
          f"steps/s, MuJoCo {m:,.0f} steps/s (kinematic / MuJoCo = {k / m:.1f})")


def _trajectory(env, act, key):
    obs, _ = env.reset(options={"episode_key": key})
    path = [env.unwrapped.state_dict()["pos"].copy()]
    for _ in range(env.unwrapped.params.timeout_steps):
        obs, _, terminated, truncated, info = env.step(act(obs))
        path.append(env.unwrapped.state_dict()["pos"].copy())
        if terminated or truncated:
            break
    return np.asarray(path), info["outcome"], env.unwrapped.mover_positions()


def figure(results: list[dict], out_png: Path, episodes: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from morlnav.envs.mujoco_env import MuJoCoNavEnv
    from morlnav.envs.nav_env import NavEnv
    from morlnav.evaluate.run import policy_at, policy_on_stage
    from morlnav.runs.config import env_kwargs

    best = None
    for r in results:
        c = r["comparisons"][0]
        for s in range(len(r["seeds"])):
            lost = [i for i in range(episodes) if c["jax"]["per_episode"]["outcome"][s][i] == SUCCESS
                    and c["mujoco"]["per_episode"]["outcome"][s][i] != SUCCESS]
            if best is None or len(lost) > len(best[2]):
                best = (r, s, lost)
    r, s, lost = best
    if not lost:
        print("\nno episode won in the kinematic world was lost in MuJoCo: no figure")
        return
    c = r["comparisons"][0]
    run = r["run"]["dir"]
    cfg, agent, pp, params = policy_on_stage(run)
    pp, _ = policy_at(run, agent, pp, None if c["weights"] is None else c["weights"])
    one = jax.tree.map(lambda x: x[s], pp)
    greedy = jax.jit(agent.greedy)

    def act(obs):
        return np.asarray(greedy(one, obs))

    keys = np.asarray(suite_keys(params, episodes))
    envs = {"kinematic": NavEnv(cfg.env.stage, **env_kwargs(cfg.env)),
            "MuJoCo": MuJoCoNavEnv(cfg.env.stage, **env_kwargs(cfg.env))}
    shown = lost[:4]
    fig, axes = plt.subplots(1, max(1, len(shown)), figsize=(4 * max(1, len(shown)), 4.2), squeeze=False)
    half = params.arena_half_width
    for ax, i in zip(axes[0], shown, strict=False):
        ax.add_patch(plt.Rectangle((-half, -half), 2 * half, 2 * half, fill=False, lw=1.5))
        for cx, cy, hx, hy in np.asarray(params.boxes):
            ax.add_patch(plt.Rectangle((cx - hx, cy - hy), 2 * hx, 2 * hy, color="0.6"))
        for name, color in (("kinematic", "tab:blue"), ("MuJoCo", "tab:red")):
            path, outcome, movers = _trajectory(envs[name], act, keys[i])
            ax.plot(path[:, 0], path[:, 1], color=color, lw=1.5,
                    label=f"{name}: {outcome.lower()} ({len(path) - 1} steps)")
            ax.plot(*path[-1], "x", color=color, ms=8)
            if name == "MuJoCo":  # the movers when the MuJoCo episode ended
                for (mx, my), radius in zip(movers, np.asarray(params.mover_radius), strict=True):
                    ax.add_patch(plt.Circle((mx, my), radius, fill=False, color=color, ls="--", lw=1))
        goal = envs["kinematic"].state_dict()["goal"]
        ax.add_patch(plt.Circle(goal, params.goal_threshold, color="tab:green", alpha=0.4))
        ax.plot(*path[0], "ko", ms=5)
        ax.set_xlim(-half - 0.1, half + 0.1)
        ax.set_ylim(-half - 0.1, half + 0.1)
        ax.set_aspect("equal")
        ax.set_title(f"episode {i}", fontsize=10)
        ax.legend(fontsize=7, loc="lower left")
    fig.suptitle(f"{r['run']['algo']} ({Path(run).name}, seed {r['seeds'][s]}): suite episodes won in the kinematic "
                 f"world, lost in MuJoCo ({len(lost)} of {episodes}); dashed: the movers when the MuJoCo episode "
                 "ended", fontsize=10)
    fig.tight_layout()
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=110)
    print(f"\nwrote {out_png}: {r['run']['algo']} {Path(run).name} seed {r['seeds'][s]}, episodes {shown} "
          f"(of {len(lost)} won in the kinematic world and lost in MuJoCo)")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--preferences", default="balanced,safety")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--speed", action="store_true")
    ap.add_argument("--figure", type=Path)
    ap.add_argument("--reuse", action="store_true", help="read the JSON of a run already in --out")
    ap.add_argument("--robot", default="burger", help="burger or idealised")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    results = evaluate_runs(args.runs, args.episodes, args.preferences.split(","), args.out, args.reuse, args.robot)
    print_table(results)
    if args.speed:
        speed()
    if args.figure is not None:
        figure(results, args.figure, args.episodes)


if __name__ == "__main__":
    main()
