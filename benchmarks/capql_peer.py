"""A peer's multi-objective learner on the same work: MORL-Baselines' CAPQL against MO-TD3.

CAPQL (Lu et al. 2023, MORL-Baselines, PyTorch) trains on ``morlnav/MO-Stage<X>-v0``
unchanged, one environment, for ``--steps`` environment steps (default: the mean steps
per seed of the MO-TD3 run given with ``--mo-run``, so both had the same experience); every
``--every`` steps its front is evaluated on our fixed suite through the foreign-policy
evaluation (:func:`morlnav.evaluate.evaluate_policy`, the policy ``obs -> CAPQL.eval(obs,
w)`` for each preference ``w`` of the weights grid) and scored as MO-TD3's is
(:func:`morlnav.evaluate.pareto.front_metrics`: hypervolume and expected utility of the
normalised mean vector returns). The MO-TD3 run is evaluated on the same suite, the same
preferences; its wall-clock to each hypervolume comes from its ``pareto.csv`` (the Pareto
evaluation during training) and ``episodes.csv``.

Needs, beside morlnav: ``pip install torch==2.13.0 morl-baselines==1.3.0`` (in a venv of its
own: it is not a dependency of morlnav). Usage::

    python benchmarks/capql_peer.py --mo-run runs/paper-morl/mo-td3_B_tuned --every 50000 \\
        --out runs/capql/B_seed0.json --seed 0

or in two parts (CAPQL first, with the MO-TD3 run's steps; the comparison once the run
exists: ``--capql-json`` reads the evaluations instead of training)::

    python benchmarks/capql_peer.py --stage B --steps 752794 --grid 3 --every 250000 --out runs/capql/B_seed0.json
    python benchmarks/capql_peer.py --mo-run RUN --capql-json runs/capql/B_seed0.json --match-steps \\
        --out runs/capql/B_vs.json

``--match-steps`` evaluates every kept policy file of the MO-TD3 run (train it with
``--set train.keep_checkpoints=N``) the way CAPQL's front is: MO-TD3 at CAPQL's step counts,
and its wall-clock to CAPQL's hypervolume on the same measure (without it, the wall-clock
comes from the run's training-time front in ``pareto.csv``: fewer preferences and episodes).
``--curve-json`` takes those evaluations from an earlier ``--out`` of the same run instead
(compared with CAPQL's evaluations so far, then again once CAPQL has finished); a run resumed
to more episodes since is evaluated only at its new policy files.

CAPQL's whole state (networks, optimisers, replay buffer, random states, evaluations so far)
is saved beside ``--out`` every ``--save-every`` steps; the same command with ``--resume``
continues a stopped training from it (a full budget takes hours of one core)::

    python benchmarks/capql_peer.py --stage B --steps 657000 --every 219000 --save-every 50000 \\
        --out runs/capql/B_seed0.json --resume

Each evaluation records ``train_seconds`` (the wall-clock of CAPQL's training, the figure compared)
and ``train_cpu_seconds`` (the process's CPU seconds over the same stretches, all its threads):
CPU seconds well below the wall seconds mean the process did not run all that time (paused, or
its core shared), and the wall figure overstates CAPQL's cost.

Prints a Markdown table and writes ``--out`` (JSON, the file ``morlnav report EXP --peer FILE``
makes a table of in the experiment's report: every evaluation of CAPQL's front with
its steps and training seconds, and MO-TD3's front); ``--out`` is rewritten after each of
CAPQL's evaluations, so a stopped run keeps what it measured.
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import numpy as np

from morlnav.agents.preferences import NAMED_PREFERENCES, weight_grid
from morlnav.envs.registration import env_ids
from morlnav.evaluate import evaluate_front_run, evaluate_policy, evaluate_run
from morlnav.evaluate.pareto import front_metrics
from morlnav.experiment.cells import latest_record
from morlnav.files import write_json
from morlnav.report.peer import PEER_NAME, peer_rows, time_to_hypervolume
from morlnav.runs import read_config
from morlnav.sim.rewards import OBJECTIVES


def _peer_name() -> str:
    """The learner the JSON files name (the comparison may run where MORL-Baselines is not installed)."""
    try:
        return f"CAPQL (morl-baselines {version('morl-baselines')})"
    except PackageNotFoundError:
        return PEER_NAME


PEER = _peer_name()


def capql_front(agent, stage: str, weights: np.ndarray, episodes: int) -> dict:
    """CAPQL's greedy policy at each preference on the suite: points, metrics, the safety point."""
    points = []
    for w in weights:
        s = evaluate_policy(lambda obs, w=w: agent.eval(obs, w.astype(np.float32)), stage, episodes)
        points.append([s["across_seeds"][f"return_{c}"]["mean"] for c in OBJECTIVES])
    safety = evaluate_policy(lambda obs: agent.eval(obs, np.asarray(NAMED_PREFERENCES["safety"], np.float32)),
                             stage, episodes)["across_seeds"]
    return {"points": points, **front_metrics(np.asarray(points), weights),
            "safety": {k: safety[k]["mean"] for k in ("success_rate", "collision_rate")}}


def mo_front(run_dir: Path, weights: np.ndarray, episodes: int) -> dict:
    f = evaluate_front_run(run_dir, weights=weights, episodes=episodes)["front"]["across_seeds"]
    safety = evaluate_run(run_dir, episodes, weights=NAMED_PREFERENCES["safety"])["across_seeds"]
    return {"hypervolume": f["hypervolume"]["mean"], "expected_utility": f["expected_utility"]["mean"],
            "safety": {k: safety[k]["mean"] for k in ("success_rate", "collision_rate")}}


def steps_at_episodes(run_dir: Path) -> dict[int, tuple[float, float]]:
    """``{episode: (environment steps per seed, wall seconds)}`` from the run's episodes.csv
    (steps: the mean over seeds of each seed's count when it finished that episode)."""
    per_seed: dict[int, dict[str, int]] = {}
    wall: dict[int, float] = {}
    for r in csv.DictReader((run_dir / "episodes.csv").open()):
        e = int(r["episode"])
        per_seed.setdefault(e, {})[r["seed"]] = int(r["total_steps"])
        wall[e] = max(wall.get(e, 0.0), float(r["wall_seconds"]))
    return {e: (float(np.mean(list(v.values()))), wall[e]) for e, v in per_seed.items()}


def mo_curve(run_dir: Path, weights: np.ndarray, episodes: int, known: list[dict] = ()) -> list[dict]:
    """MO-TD3 over its training: every kept policy file of the run, evaluated as
    :func:`mo_front` does (each alone, in a folder of its own with the run's config), with
    its steps per seed and the run's wall seconds at that episode. Needs the run's policy
    files kept (``--set train.keep_checkpoints=N``). ``known``: points of an earlier curve of
    the same run, kept where the run still has the same episode at the same steps (a run
    resumed to more episodes is evaluated only at its new policy files)."""
    import shutil
    import tempfile

    from morlnav.runs.checkpoint import episodes_of

    at = steps_at_episodes(run_dir)
    done = {m["episode"]: m for m in known
            if m["episode"] in at and np.isclose(m["steps_per_seed"], at[m["episode"]][0])}
    out = []
    for f in sorted((run_dir / "policies").glob("policy-*.npz")):
        e = episodes_of(f)
        if e in done:
            out.append(done.pop(e))
            continue
        if e not in at:
            continue
        with tempfile.TemporaryDirectory() as tmp:
            snap = Path(tmp) / "snap"
            (snap / "policies").mkdir(parents=True)
            shutil.copy(run_dir / "config.yaml", snap / "config.yaml")
            shutil.copy(f, snap / "policies" / f.name)
            front = mo_front(snap, weights, episodes)
        out.append({"episode": e, "steps_per_seed": at[e][0], "wall_seconds": at[e][1], **front})
        print(f"MO-TD3 episode {e} ({at[e][0]:,.0f} steps per seed, {at[e][1]:,.0f} s): hypervolume "
              f"{front['hypervolume']:.3f}, EU {front['expected_utility']:.3f}", flush=True)
    return sorted(out + list(done.values()), key=lambda m: m["episode"])  # with known points whose files were pruned


def mo_time_to(run_dir: Path, hypervolume: float) -> float | None:
    """Training seconds (per the run's clock) until its training-time front first reached
    ``hypervolume`` (mean over seeds), from pareto.csv and episodes.csv; None if never."""
    try:
        rows = list(csv.DictReader((run_dir / "pareto.csv").open()))
        at = steps_at_episodes(run_dir)
    except OSError:
        return None
    by_episode: dict[int, list[float]] = {}
    for r in rows:
        by_episode.setdefault(int(r["episode"]), []).append(float(r["hypervolume"]))
    for episode in sorted(by_episode):
        if np.mean(by_episode[episode]) >= hypervolume and episode in at:
            return at[episode][1]
    return None


def capql_checkpoint(out: Path) -> Path:
    """Where :func:`train_capql` keeps CAPQL's state beside ``out``: networks, optimisers,
    replay buffer, counters, random states and the evaluations so far."""
    return out.with_name(out.stem + ".capql.tar")


def capql_modules(agent) -> dict:
    """CAPQL's networks and optimisers by the keys of MORL-Baselines' own ``CAPQL.save``."""
    modules = {"policy_state_dict": agent.policy, "policy_optimizer_state_dict": agent.policy_optim,
               "q_nets_optimizer_state_dict": agent.q_optim}
    for i, (q, target) in enumerate(zip(agent.q_nets, agent.target_q_nets, strict=True)):
        modules[f"q_net_{i}_state_dict"], modules[f"target_q_net_{i}_state_dict"] = q, target
    return modules


def train_capql(stage: str, steps: int, every: int, weights: np.ndarray, episodes: int, seed: int,
                out: Path, save_every: int | None = None, resume: bool = False) -> list[dict]:
    """Train CAPQL for ``steps`` environment steps, its front scored every ``every`` steps;
    ``out`` is rewritten after each evaluation, so a stopped run keeps what it measured.

    Every ``save_every`` steps (default ``every``) and after each evaluation, CAPQL's whole
    state goes to :func:`capql_checkpoint` (atomically); ``resume`` continues from it (same
    stage, steps, evaluation steps, weights, episodes and seed, else refused) with its replay
    buffer, optimisers and random states. MORL-Baselines' ``train`` resets the environment at
    each call, so each save truncates one episode, as each evaluation does."""
    import random

    import gymnasium as gym
    import torch
    from morl_baselines.multi_policy.capql.capql import CAPQL

    from morlnav.files import atomic_write

    save_every = save_every or every
    plan = {"stage": stage, "steps_per_seed": steps, "every": every, "seed": seed, "weights": weights.tolist(),
            "eval_episodes": episodes}
    report_head = {"peer": PEER, **{k: plan[k] for k in ("stage", "steps_per_seed", "seed", "weights")}}  # --out's
    env_id = env_ids(stage)["mo"]
    agent = CAPQL(gym.make(env_id), log=False, seed=seed)
    evals, trained, seconds = [], 0, 0.0
    cpu = 0.0  # the process's CPU seconds beside the wall seconds: a pause or a shared core shows as a gap
    path = capql_checkpoint(out)
    if resume:
        if not path.exists():
            raise SystemExit(f"--resume: no CAPQL checkpoint {path}; run without --resume to start")
        state = torch.load(path, map_location="cpu", weights_only=False)
        for key, value in plan.items():
            if state["plan"].get(key) != value:
                raise SystemExit(f"--resume: {path} was trained with {key}={state['plan'].get(key)!r}, "
                                 f"not {value!r}")
        for key, module in capql_modules(agent).items():
            module.load_state_dict(state[key])
        agent.replay_buffer = state["replay_buffer"]
        agent.global_step, agent.num_episodes = state["global_step"], state["num_episodes"]
        torch.set_rng_state(state["torch_rng"])
        np.random.set_state(state["numpy_rng"])
        random.setstate(state["python_rng"])
        evals, trained, seconds = state["evals"], state["global_step"], state["train_seconds"]
        cpu = state.get("train_cpu_seconds")  # None: a checkpoint from before the CPU clock
        print(f"CAPQL resumed at {trained:,} steps, {seconds:,.0f} s of training", flush=True)
        if evals:  # a stop between the checkpoint and the JSON left the JSON one evaluation behind
            write_json({**report_head, "capql": evals}, out)
    elif path.exists():  # nothing already trained is overwritten
        raise SystemExit(f"a CAPQL checkpoint exists at {path}: add --resume to continue it, or delete it to "
                         "start again")

    def save() -> None:
        state = {key: module.state_dict() for key, module in capql_modules(agent).items()}
        state.update(replay_buffer=agent.replay_buffer, plan=plan, global_step=agent.global_step,
                     num_episodes=agent.num_episodes, torch_rng=torch.get_rng_state(),
                     numpy_rng=np.random.get_state(), python_rng=random.getstate(), evals=evals,
                     train_seconds=seconds, train_cpu_seconds=cpu)
        atomic_write(path, lambda f: torch.save(state, f), durable=True)

    while trained < steps:
        next_eval = min((trained // every + 1) * every, steps)
        chunk = min(next_eval, (trained // save_every + 1) * save_every) - trained
        t0, c0 = time.perf_counter(), time.process_time()
        agent.train(total_timesteps=chunk, eval_env=gym.make(env_id), ref_point=np.zeros(len(OBJECTIVES)),
                    eval_freq=10**12)
        seconds += time.perf_counter() - t0
        cpu = None if cpu is None else cpu + time.process_time() - c0
        trained += chunk
        if trained == next_eval:
            front = capql_front(agent, stage, weights, episodes)
            evals.append({"steps": trained, "train_seconds": seconds, "train_cpu_seconds": cpu, **front})
            used = "" if cpu is None else f" ({cpu:,.0f} s of CPU)"
            print(f"CAPQL {trained:,} steps, {seconds:,.0f} s{used}: hypervolume {front['hypervolume']:.3f}, EU "
                  f"{front['expected_utility']:.3f}, safety-heavy success {front['safety']['success_rate']:.2f} "
                  f"collisions {front['safety']['collision_rate']:.2f}", flush=True)
        save()  # before the JSON: the checkpoint is what a resume trusts
        if trained == next_eval:
            write_json({**report_head, "capql": evals}, out)
    return evals


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mo-run", type=Path, default=None,
                    help="a trained MO-TD3 run directory to compare with (its stage and steps are the defaults)")
    ap.add_argument("--stage", default=None, help="the stage without --mo-run (default B)")
    ap.add_argument("--steps", type=int, default=None, help="CAPQL's environment steps (default: the run's)")
    ap.add_argument("--every", type=int, default=50_000, help="steps between evaluations of CAPQL's front")
    ap.add_argument("--save-every", type=int, default=None,
                    help="steps between saves of CAPQL's whole state beside --out (default: --every)")
    ap.add_argument("--resume", action="store_true",
                    help="continue a stopped CAPQL training from its state saved beside --out")
    ap.add_argument("--grid", type=int, default=2, help="partitions of the weights grid (2: 10 preferences, 3: 20)")
    ap.add_argument("--eval-episodes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--capql-json", type=Path, default=None,
                    help="compare the CAPQL evaluations of an earlier --out instead of training")
    ap.add_argument("--match-steps", action="store_true",
                    help="also evaluate every kept policy file of the MO-TD3 run: MO-TD3 at CAPQL's step "
                         "counts, and its time to CAPQL's hypervolume on the same measure")
    ap.add_argument("--curve-json", type=Path, default=None,
                    help="with --match-steps: take MO-TD3's kept-policy evaluations from an earlier --out "
                         "of the same run instead of evaluating them again")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()

    for name in ("every", "save_every", "steps", "eval_episodes"):
        if getattr(args, name) is not None and getattr(args, name) < 1:
            ap.error(f"--{name.replace('_', '-')} must be at least 1; got {getattr(args, name)}")
    record = cfg = None
    if args.mo_run is not None:
        cfg = read_config(args.mo_run)
        record = latest_record(args.mo_run)
    if args.capql_json is not None:
        done = json.loads(args.capql_json.read_text())
        stage, steps, evals = done["stage"], done["steps_per_seed"], done["capql"]
        peer, seed = done.get("peer", PEER), done.get("seed")
        weights = np.asarray(done["weights"], np.float32)
    else:
        stage = cfg.env.stage if cfg is not None else (args.stage or "B")
        if args.steps is None and record is None:
            ap.error("--steps is needed without --mo-run")
        steps = args.steps or int(np.mean(record["total_steps"]))
        weights = weight_grid(args.grid)
        peer, seed = PEER, args.seed
        evals = train_capql(stage, steps, args.every, weights, args.eval_episodes, args.seed, args.out,
                            save_every=args.save_every, resume=args.resume)
    if args.mo_run is None:
        return
    known = []
    if args.match_steps and args.curve_json is not None:  # the same run's curve, evaluated before
        earlier = json.loads(args.curve_json.read_text())
        if earlier["mo_td3"]["run"] != str(args.mo_run) or earlier["weights"] != weights.tolist():
            ap.error(f"--curve-json {args.curve_json} holds another run's curve or other preferences")
        known = earlier["mo_td3"]["curve"]
    curve = mo_curve(args.mo_run, weights, args.eval_episodes, known) if args.match_steps else []
    # For each CAPQL evaluation, the kept MO-TD3 policy nearest it in steps per seed.
    matched = [min(curve, key=lambda m, n=c["steps"]: abs(m["steps_per_seed"] - n)) for c in evals] if curve else []
    # The run's newest policy is the curve's last point when its files were all kept.
    newest = curve[-1] if curve and curve[-1]["episode"] == record.get("episodes") else None
    ours = {k: newest[k] for k in ("hypervolume", "expected_utility", "safety")} if newest else \
        mo_front(args.mo_run, weights, args.eval_episodes)
    ours_seconds = float(record.get("wall_seconds", float("nan"))) / len(cfg.seeds)  # seeds ran in one program
    final = evals[-1]
    if curve:  # the same measure as CAPQL's: the suite's front of each kept policy
        reach = time_to_hypervolume(curve, final["hypervolume"])
    else:  # the run's own training-time front (pareto.csv: fewer preferences and episodes)
        reach = mo_time_to(args.mo_run, final["hypervolume"])
    result = {"peer": peer, "seed": seed, "stage": stage, "steps_per_seed": steps, "weights": weights.tolist(),
              "capql": evals,
              "mo_td3": {**ours, "run": str(args.mo_run), "seeds": list(cfg.seeds),
                         "train_seconds_per_seed": ours_seconds, "seconds_to_capql_hypervolume": reach,
                         "curve": curve, "at_capql_steps": matched}}
    write_json(result, args.out)
    print("\n| learner | env steps per seed | hypervolume | EU | safety-heavy success | safety-heavy collisions "
          "| training seconds per seed |\n|---|---|---|---|---|---|---|")
    ours_steps = int(np.mean(record["total_steps"]))
    ours_name = f"MO-TD3 ({len(cfg.seeds)} seed{'s' if len(cfg.seeds) > 1 else ''})"
    for name, n, r, s in (("CAPQL (morl-baselines)", final["steps"], final, final["train_seconds"]),
                          (ours_name, ours_steps, ours, ours_seconds)):
        print(f"| {name} | {n:,} | {r['hypervolume']:.3f} | {r['expected_utility']:.3f} | "
              f"{r['safety']['success_rate']:.1%} | {r['safety']['collision_rate']:.1%} | {s:,.0f} |")
    if matched:
        print("\n| env steps per seed: CAPQL / MO-TD3 (episode) | hypervolume CAPQL / MO-TD3 | EU CAPQL / MO-TD3 "
              "| safety-heavy success CAPQL / MO-TD3 | safety-heavy collisions CAPQL / MO-TD3 "
              "| training seconds per seed CAPQL / MO-TD3 |\n|---|---|---|---|---|---|")
        for c, m in zip(evals, matched, strict=True):
            print(f"| {c['steps']:,} / {m['steps_per_seed']:,.0f} ({m['episode']}) | {c['hypervolume']:.3f} / "
                  f"{m['hypervolume']:.3f} | {c['expected_utility']:.3f} / {m['expected_utility']:.3f} | "
                  f"{c['safety']['success_rate']:.1%} / {m['safety']['success_rate']:.1%} | "
                  f"{c['safety']['collision_rate']:.1%} / {m['safety']['collision_rate']:.1%} | "
                  f"{c['train_seconds']:,.0f} / {m['wall_seconds'] / len(cfg.seeds):,.0f} |")
    if curve:  # the wall-clock to each of CAPQL's evaluated fronts, not only its last (the report's rows)
        print("\n| CAPQL's front at | its hypervolume | CAPQL's training seconds | MO-TD3's seconds to it, its "
              "seeds together / per seed | ratio, seeds together / per seed |\n|---|---|---|---|---|")
        for r in peer_rows(result):
            c, t = r["peer"], r["seconds_together"]
            head = f"| {c['steps']:,} steps | {c['hypervolume']:.3f} | {c['train_seconds']:,.0f} |"
            if t is None:
                print(f"{head} not reached | — |")
                continue
            together, per_seed = (("—" if x is None else f"{x:.1f}x") for x in (r["speedup_together"],
                                                                               r["speedup_per_seed"]))
            print(f"{head} {t:,.0f} / {r['seconds_per_seed']:,.0f} | {together} / {per_seed} |")
    if reach is not None:
        print(f"\nMO-TD3 reached CAPQL's final hypervolume after {reach:,.0f} s of its training (its seeds together), "
              f"CAPQL after {final['train_seconds']:,.0f} s: {final['train_seconds'] / max(reach, 1e-9):.1f}x")


if __name__ == "__main__":
    main()
