"""``morlnav report DIR``: an experiment beside the paper's results, as one document.

Every trained cell is evaluated on its stage's fixed suite (greedy, ``episodes`` per seed);
the evaluation is cached beside the run (``eval.json``; for a multi-objective cell also
``eval_preferences.json`` and ``front.json``) and computed again only when the run's
newest checkpoint is another one. The report folder gets:

- ``index.html``: one self-contained page (figures embedded, nothing referenced outside it);
- ``report.md`` with its figures (``figures/*.png``, each with the CSV of its numbers);
- ``results.tex``: the tables in booktabs form; ``results.json``: the numbers behind them.

Contents: the grid, the paper's Figs. 5-6 per stage (reward per 100 episodes, band over
seeds), Fig. 7's panel per cell, the four best episodes beside the paper's, the suite table
(mean ± 95% CI over seeds, and the interquartile mean with its stratified-bootstrap
interval: :mod:`morlnav.evaluate.statistics`), each algorithm's success pooled over its
stages, wall-clock and environment steps per cell, the machines each cell was trained and
evaluated on (:mod:`morlnav.runs.machine`: results differ between CPU types), the paper's four
findings checked one by one, and for multi-objective cells the paper's claim checked
(:mod:`morlnav.evaluate.claims`: the verdict in one sentence, the safety-heavy preference,
the safety sweep, the front's quality and its dominance margin over each single-objective
cell of its stage), the comparison with the single-objective agents and the front with
them on it.
"""

from __future__ import annotations

import datetime
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np

from morlnav.agents.preferences import COMPARE_PREFERENCES, NAMED_PREFERENCES, weight_grid
from morlnav.evaluate.claims import (
    CLAIM_GRID,
    CLAIM_SWEEP,
    SAFETY_MAX_COLLISIONS,
    SAFETY_MIN_SUCCESS,
    SPEARMAN_MAX,
    claim_weights,
    front_claims,
    per_seed_vector_return,
)
from morlnav.evaluate.compare import COLUMNS as COMPARE_COLUMNS
from morlnav.evaluate.run import evaluate_front_run, evaluate_run
from morlnav.evaluate.statistics import format_iqm_ci, iqm_ci
from morlnav.evaluate.suite import check_episodes, format_mean_ci
from morlnav.experiment.cells import latest_record
from morlnav.experiment.directory import read_experiment
from morlnav.experiment.spec import Cell
from morlnav.files import format_number, write_json
from morlnav.report.document import Image, Section, Table, write_document
from morlnav.report.figures import (
    Run,
    best_episodes_table,
    best_windows,
    load_run,
    paper_results,
    reward_curves,
    reward_windows,
    stage_label,
    training_panel,
)
from morlnav.report.pareto_figures import front_figure
from morlnav.report.peer import compare_peer, peer_section, pool_peers, read_peer
from morlnav.runs.config import ConfigError
from morlnav.runs.machine import describe_machine, machine_types, read_machines, this_machine, trained_on
from morlnav.runs.rundir import EVALUATION, FRONT, MACHINES, PREFERENCE_EVALUATION, TRANSFER
from morlnav.sim.rewards import OBJECTIVES

WINDOW = 100  # episodes per point, as the paper's curves
TOP_N = 4
PAPER_ALGOS = ("ddpg", "td3", "dqn")  # the paper's order of best reward
COLLISION_WINDOW = 1000  # training episodes (per seed, the last ones) in which collisions are counted
FREQUENT = 0.10  # "frequent": at least one training episode in ten ends in a collision
SUITE_COLUMNS = COMPARE_COLUMNS[:8]  # success .. smoothness


# ----------------------------------------------------------------------------- evaluations, cached


def cached(run_dir: Path, record: dict, name: str, key: dict, compute: Callable[[], dict]) -> dict:
    """``run_dir/name``, computed again when the run's newest checkpoint (``record``) or ``key`` changed."""
    ident = {"checkpoint": f"{record['file']} {record.get('policy_sha256') or record['sha256']}", **key}
    path = run_dir / name
    try:
        data = json.loads(path.read_text())
        if data.get("cache") == ident:
            return data
    except (OSError, ValueError, AttributeError):
        pass
    data = compute()
    data["cache"] = ident
    write_json(data, path)
    return data


class _CellResults:
    """A trained cell: its run (episodes), checkpoint record and suite evaluations."""

    def __init__(self, cell: Cell, run_dir: Path, episodes: int, transfer: bool = False):
        self.cell, self.dir, self.cfg = cell, run_dir, cell.config
        self.run: Run = load_run(run_dir)
        self.record = record = latest_record(run_dir)
        key = {"episodes": episodes}
        self.eval = cached(run_dir, record, EVALUATION, key, lambda: evaluate_run(run_dir, episodes))
        self.transfer = None  # the suite in MuJoCo (balanced preference for multi-objective cells)
        if transfer:
            from morlnav.evaluate.transfer import evaluate_transfer_run

            weights = NAMED_PREFERENCES["balanced"] if self.cfg.multi_objective else None
            self.transfer = cached(run_dir, record, TRANSFER, {**key, "robot": "burger"},
                                   lambda: evaluate_transfer_run(run_dir, episodes, weights=weights))
        # the machine of each stretch of the cell's episodes (morlnav.runs.machine.trained_on)
        self.trained_on = trained_on(read_machines(run_dir / MACHINES), self.done)
        self.preferences, self.front = {}, None
        if self.cfg.multi_objective:
            others = [p for p in COMPARE_PREFERENCES if p != "balanced"]
            prefs = cached(run_dir, record, PREFERENCE_EVALUATION, key, lambda: {
                p: evaluate_run(run_dir, episodes, weights=NAMED_PREFERENCES[p]) for p in others})
            self.preferences = {"balanced": self.eval, **{p: prefs[p] for p in others}}
            self.front = cached(run_dir, record, FRONT, {**key, "claims": [CLAIM_GRID, CLAIM_SWEEP]},
                                lambda: evaluate_front_run(run_dir, claim_weights(), episodes=episodes))

    @property
    def name(self) -> str:
        return self.cell.name

    @property
    def algo(self) -> str:
        return self.cfg.algo

    @property
    def stage(self) -> str:
        return stage_label(self.cfg.env.stage)

    @property
    def done(self) -> int:
        return int(self.record["episodes"])

    @property
    def wall_minutes(self) -> float:
        return float(self.record.get("wall_seconds", float("nan"))) / 60

    @property
    def env_steps(self) -> int:
        return int(sum(self.record.get("total_steps", [])))

    @property
    def steps_per_seed(self) -> float:
        return self.env_steps / max(len(self.record.get("total_steps", [])), 1)

    @property
    def evaluated_on(self) -> dict | None:
        return self.eval.get("machine")  # None: evaluated before evaluations named their machine

    def vector_return(self) -> list[float]:
        return [self.eval["across_seeds"][f"return_{c}"]["mean"] for c in OBJECTIVES]


# ----------------------------------------------------------------------------- the paper's findings


def _fmt(x: float, digits: int = 0) -> str:
    return format_number(x, digits).replace("-", "−")


def _by(cells: list[_CellResults]) -> dict[tuple[str, str], _CellResults]:
    return {(c.algo, c.stage): c for c in cells}


def _best(c: _CellResults) -> float:
    return best_windows(c.run, WINDOW, 1)[0][1]


def _paper_best(algo: str, stage: str) -> float | None:
    top = paper_results()["top4"].get(stage, {}).get(algo)
    return None if not top else top["rewards"][0]  # the paper's rank 1 (its list is best first)


def _verdict(results: list[bool]) -> str:
    if not results:
        return "not checked"
    return "holds" if all(results) else ("partly holds" if any(results) else "does not hold")


def _finding_order(cells) -> dict:
    by = _by(cells)
    stages = sorted({s for (_, s) in by if all((a, s) in by for a in PAPER_ALGOS)})
    checks, parts = [], []
    for s in stages:
        best = {a: _best(by[(a, s)]) for a in PAPER_ALGOS}
        ok = best["ddpg"] > best["td3"] > best["dqn"]
        checks.append(ok)
        order = " > ".join(a.upper() for a in sorted(best, key=best.get, reverse=True))
        paper = ", ".join(f"{a.upper()} {_fmt(_paper_best(a, s))}" for a in PAPER_ALGOS
                          if _paper_best(a, s) is not None)
        parts.append(f"stage {s}: {order} ("
                     + ", ".join(f"{a.upper()} {_fmt(best[a])}" for a in PAPER_ALGOS)
                     + (f"; paper: {paper}" if paper else "") + ")")
    why = "; ".join(parts) if parts else "needs DQN, DDPG and TD3 on a stage"
    return {"finding": "DDPG > TD3 > DQN in best reward on both stages", "verdict": _verdict(checks),
            "numbers": why, "measure": f"best mean reward over a window of {WINDOW} episodes (mean over seeds)"}


def _finding_stages(cells) -> dict:
    by = _by(cells)
    checks, parts = [], []
    for a in PAPER_ALGOS:
        if (a, "A") in by and (a, "B") in by:
            best_a, best_b = _best(by[(a, "A")]), _best(by[(a, "B")])
            succ_a = by[(a, "A")].eval["across_seeds"]["success_rate"]["mean"]
            succ_b = by[(a, "B")].eval["across_seeds"]["success_rate"]["mean"]
            checks.append(best_b > best_a)
            parts.append(f"{a.upper()}: B {_fmt(best_b)} vs A {_fmt(best_a)} (suite success B {succ_b:.0%}, "
                         f"A {succ_a:.0%})")
    return {"finding": "stage B scores higher than stage A", "verdict": _verdict(checks),
            "numbers": "; ".join(parts) if parts else "needs stages A and B",
            "measure": f"best mean reward over a window of {WINDOW} episodes, B against A, per algorithm"}


def _collision_share(c: _CellResults) -> float:
    outcomes = np.concatenate([cols["outcome"][-COLLISION_WINDOW:] for cols in c.run.episodes.values()])
    return float(np.isin(outcomes, ("COLLISION_WALL", "COLLISION_OBSTACLE")).mean())


def _finding_collisions(cells) -> dict:
    paper = [c for c in cells if c.algo in PAPER_ALGOS]
    checks = [_collision_share(c) >= FREQUENT for c in paper]
    parts = [f"{c.algo.upper()} {c.stage}: {_collision_share(c):.0%} in training, "
             f"{c.eval['across_seeds']['collision_rate']['mean']:.0%} on the suite" for c in paper]
    return {"finding": "collisions stay frequent for all three", "verdict": _verdict(checks),
            "numbers": "; ".join(parts) if parts else "needs DQN, DDPG or TD3",
            "measure": f"share of collisions in each seed's last {COLLISION_WINDOW} training episodes (with "
                       f"exploration); frequent: at least {FREQUENT:.0%}"}


def stability(run: Run) -> float:
    """How much the reward curve moves once learning has settled: the standard deviation of
    the per-window mean reward over the second half of training, averaged over seeds
    (lower is more stable)."""
    spreads = []
    for ends, means in reward_windows(run, WINDOW).values():
        half = means[ends > ends[-1] / 2] if len(ends) else means
        if np.isfinite(half).sum() >= 2:
            spreads.append(float(np.nanstd(half, ddof=1)))
    return float(np.mean(spreads)) if spreads else float("nan")


def _finding_stable(cells) -> dict:
    by = _by(cells)
    stages = sorted({s for (_, s) in by if all((a, s) in by for a in PAPER_ALGOS)})
    checks, parts = [], []
    for s in stages:
        spread = {a: stability(by[(a, s)].run) for a in PAPER_ALGOS}
        checks.append(min(spread, key=spread.get) == "td3")
        parts.append(f"stage {s}: " + ", ".join(f"{a.upper()} {_fmt(spread[a])}" for a in PAPER_ALGOS))
    return {"finding": "TD3's curve is the most stable", "verdict": _verdict(checks),
            "numbers": "; ".join(parts) if parts else "needs DQN, DDPG and TD3 on a stage",
            "measure": f"standard deviation of the mean reward per {WINDOW} episodes over the second half of "
                       "training, mean over seeds (lower: more stable)"}


def findings(cells: list[_CellResults]) -> list[dict]:
    """The paper's four findings, each with our verdict and the numbers behind it."""
    single = [c for c in cells if not c.cfg.multi_objective]
    return [f(single) for f in (_finding_order, _finding_stages, _finding_collisions, _finding_stable)]


# ----------------------------------------------------------------------------- tables


def _grid_table(exp, results: dict[str, _CellResults]) -> Table:
    rows = []
    for cell in exp.cells:
        c = results.get(cell.name)
        cfg = cell.config
        state = "not trained" if c is None else f"{c.done}/{cfg.episodes}"
        rows.append([cell.name, cfg.algo, stage_label(cfg.env.stage), cfg.preset, ",".join(map(str, cfg.seeds)),
                     state, ", ".join(f"{k}={v}" for k, v in cell.settings.items()) or "—"])
    return Table("The grid", ["cell", "algorithm", "stage", "preset", "seeds", "episodes", "settings"], rows,
                 "grid", align="lllllrl")


def _mean_ci_cells(summary: dict, columns) -> list[str]:
    """``mean ± 95% CI`` of each ``(key, label, percent?)`` column of a suite summary."""
    return [format_mean_ci(summary["across_seeds"][k], pct, 1 if pct else 2) for k, _, pct in columns]


TRANSFER_COLUMNS = ("success in MuJoCo", "transfer gap")
IQM_COLUMNS = (("success_rate", "success IQM [95% CI]"), ("collision_rate", "collisions IQM [95% CI]"))


def cell_iqm(summary: dict, key: str) -> dict:
    """The IQM over seeds of a suite metric and its bootstrap interval."""
    return iqm_ci(summary["per_seed"][key])


def _suite_table(cells: list[_CellResults], episodes: int, transfer: bool = False) -> Table:
    rows = [[c.name, *_mean_ci_cells(c.eval, SUITE_COLUMNS),
             *(format_iqm_ci(cell_iqm(c.eval, k), percent=True) for k, _ in IQM_COLUMNS)] for c in cells]
    note = (f"{episodes} suite episodes per seed on the cell's stage, greedy policy (multi-objective cells at the "
            "balanced preference); mean ± 95% CI over seeds (Student t); IQM: the interquartile mean over seeds "
            "with its 95% percentile interval from a bootstrap over seeds (Agarwal et al. 2021).")
    columns = ["cell", *(label for _, label, _ in SUITE_COLUMNS), *(label for _, label in IQM_COLUMNS)]
    if transfer:
        for row, c in zip(rows, cells, strict=True):
            comparison = c.transfer["comparisons"][0]
            row += [format_mean_ci(comparison["mujoco"]["across_seeds"]["success_rate"], True, 1),
                    format_mean_ci(comparison["gap"]["success_rate"], True, 1)]
        columns += TRANSFER_COLUMNS
        note += (" Transfer: the same episodes in MuJoCo with a wheeled TurtleBot3 Burger (morlnav eval --engine "
                 "mujoco); the gap is MuJoCo's success minus the kinematic world's, per seed (paired).")
    return Table("Suite results", columns, rows, "suite", note)


def pooled_success(cells: list[_CellResults]) -> dict[str, dict]:
    """Per algorithm and preset: the IQM of the per-seed suite success pooled over its stages,
    with the stratified-bootstrap interval (seeds resampled within each stage)."""
    groups: dict[str, list[_CellResults]] = {}
    for c in cells:
        groups.setdefault(f"{c.algo} ({c.cfg.preset})", []).append(c)
    return {name: {"stages": [c.stage for c in group], "seeds": sum(len(c.cfg.seeds) for c in group),
                   **iqm_ci([c.eval["per_seed"]["success_rate"] for c in group])}
            for name, group in groups.items()}


def _pooled_table(pooled: dict[str, dict]) -> Table:
    rows = [[name, ", ".join(g["stages"]), str(g["seeds"]), format_iqm_ci(g, percent=True)]
            for name, g in pooled.items()]
    return Table("Success over the stages", ["algorithm", "stages", "runs", "success IQM [95% CI]"], rows, "pooled",
                 "Each run (seed x stage) one score, its suite success; the interquartile mean of them with a "
                 "stratified bootstrap's 95% percentile interval (seeds resampled within each stage; rliable's "
                 "method).", align="llrr")


def _wallclock_table(cells: list[_CellResults]) -> Table:
    rows = []
    for c in cells:
        steps_per_s = c.env_steps / (c.wall_minutes * 60) if c.wall_minutes > 0 else float("nan")
        rows.append([c.name, str(len(c.cfg.seeds)), str(c.done), f"{c.env_steps:,}", _fmt(c.wall_minutes, 1),
                     f"{steps_per_s:,.0f}"])
    return Table("Training cost", ["cell", "seeds", "episodes", "env steps (all seeds)", "wall-clock (min)",
                                   "env steps/s"], rows, "cost",
                 "Wall-clock of the cell's training (its seeds together, in one program), across resumes; "
                 "evaluations not included.")


def _machine(machine: dict | None) -> str:
    return "not recorded" if machine is None else describe_machine(machine)


def _stretches(stretches: list[tuple[int, int, dict | None]]) -> str:
    if len(stretches) == 1:
        return _machine(stretches[0][2])
    return "; ".join(f"episodes {a}–{b}: {_machine(m)}" for a, b, m in stretches)


def machines_note(cells: list[_CellResults]) -> str | None:
    """A warning when the cells were trained or evaluated on more than one recorded machine
    (told apart by what decides the rounding: not by the cores they were given)."""
    machines = [m for c in cells for _, _, m in c.trained_on] + [c.evaluated_on for c in cells]
    seen = machine_types(machines)
    if len(seen) < 2:
        return None
    return (f"**These cells ran on {len(seen)} machines.** XLA compiles for the CPU it runs on, so the same "
            "config and seed trained on another CPU type rounds differently and ends with another policy; the "
            "difference between machines can exceed the 95% CIs over seeds. Compare cells of one machine.")


def _machines_table(cells: list[_CellResults], report_machine: str) -> Table:
    rows = [[c.name, _stretches(c.trained_on), _machine(c.evaluated_on)] for c in cells]
    return Table("Machines", ["cell", "trained on", "evaluated on"], rows, "machines",
                 "The CPU (with the vector extensions XLA compiles for), the cores the process could use, the "
                 f"device and jax, from each run's machines.csv and evaluation; this report ran on {report_machine}.",
                 align="lll")


def _best_table(cells: list[_CellResults]) -> Table:
    rows = []
    for c in cells:
        ours = best_windows(c.run, WINDOW, TOP_N)
        top = paper_results()["top4"].get(c.stage, {}).get(c.algo, {"episodes": [], "rewards": []})
        theirs = list(zip(top["episodes"], top["rewards"], strict=True))
        for rank in range(max(len(ours), len(theirs))):
            mine = ours[rank] if rank < len(ours) else ("", float("nan"))
            paper = theirs[rank] if rank < len(theirs) else ("", None)
            rows.append([c.name, str(rank + 1), str(mine[0]), _fmt(mine[1]), str(paper[0]),
                         "—" if paper[1] is None else _fmt(paper[1])])
    return Table("The four best episodes beside the paper's", ["cell", "rank", "episode", "reward",
                                                                "paper episode", "paper reward"], rows, "best",
                 f"Ours: the best mean rewards over windows of {WINDOW} episodes (mean over seeds), labelled by "
                 "the window's last episode. " + " ".join(paper_results()["notes"][:2]), align="lrrrrr")


def _findings_table(found: list[dict]) -> Table:
    return Table("The paper's findings, checked", ["finding", "verdict", "numbers"],
                 [[f["finding"], f"**{f['verdict']}**", f["numbers"]] for f in found], "findings", align="lll")


def _compare_table(stage: str, cells: list[_CellResults]) -> Table:
    rows = []
    for c in cells:
        variants = [(None, c.eval)] if not c.cfg.multi_objective else list(c.preferences.items())
        for pref, s in variants:
            rows.append([c.name + (f" @ {pref}" if pref else ""), *_mean_ci_cells(s, COMPARE_COLUMNS)])
    return Table(f"Single- against multi-objective agents, stage {stage}",
                 ["agent", *(label for _, label, _ in COMPARE_COLUMNS)], rows, f"compare-{stage}",
                 "Multi-objective cells at the balanced, safety-heavy and speed-heavy preferences; the same suite "
                 "episodes for every row.")


# ----------------------------------------------------------------------------- the report


def write_report(exp_dir: str | Path, out: str | Path | None = None, *, episodes: int = 100,
                 console=None, transfer: bool = False, peers: list[str | Path] = ()) -> list[Path]:
    """Evaluate (or read the cached evaluations of) every trained cell of the experiment in
    ``exp_dir`` and write the report into ``out`` (default ``exp_dir/report``); returns the
    paths of ``index.html``, ``report.md``, ``results.tex`` and ``results.json``.

    ``transfer``: also play each cell's suite in MuJoCo (the ``mujoco`` extra) and give the
    suite table a transfer column (success there and the gap).

    ``peers``: comparisons with a peer's multi-objective learner (``benchmarks/capql_peer.py``'s
    ``--out``, :mod:`morlnav.report.peer`), each a table in the report, and the targets over the
    peer's seeds where several files compare seeds of the peer with one MO-TD3 run."""
    exp_dir = Path(exp_dir)
    exp = read_experiment(exp_dir)
    check_episodes(episodes)
    if transfer:
        from morlnav.evaluate.transfer import check_engine

        check_engine("mujoco")
    stages = sorted({c.config.env.stage for c in exp.cells})
    compared = []
    for path in peers:  # each checked before anything is evaluated
        peer = read_peer(path, stages)
        compared.append((peer, compare_peer(path, peer)))
    pooled_peers = pool_peers(compared)
    out = Path(out) if out is not None else exp_dir / "report"
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} is a file, not a folder")
    trained = [c for c in exp.cells if latest_record(exp_dir / c.name)]
    if not trained:
        raise ConfigError(f"no cell of the experiment in {exp_dir} has a checkpoint yet; run 'morlnav experiment "
                          f"{exp.source} --out {exp_dir}' first")
    results = {}
    for cell in trained:
        if console is not None:
            console.print(f"evaluating {cell.name} ...")
        results[cell.name] = _CellResults(cell, exp_dir / cell.name, episodes, transfer)
    cells = list(results.values())
    figures = out / "figures"
    figures.mkdir(parents=True, exist_ok=True)

    found = findings(cells)
    sections = [Section("The grid").add(_grid_table(exp, results))]
    single = [c for c in cells if not c.cfg.multi_objective]
    curves = Section("Reward during training (the paper's Figs. 5–6)")
    if single:
        for png in reward_curves([c.run for c in single], figures, WINDOW)[::2]:
            stage = png.stem.removeprefix("reward_curves_")
            curves.add(Image(f"figures/{png.name}", f"Stage {stage}: mean reward per {WINDOW} episodes, mean over "
                                                    "seeds, shaded from the lowest to the highest seed."))
        best_episodes_table([c.run for c in single], figures, WINDOW)
    sections.append(curves)
    panels = Section("Training per cell (the paper's Fig. 7)")
    for c in cells:
        png = training_panel(c.run, figures, WINDOW, name=f"panel_{c.name}")
        panels.add(Image(f"figures/{png.name}", f"{c.name}: cumulative outcomes, critic loss, actor loss and reward "
                                                f"per {WINDOW} episodes."))
    sections.append(panels)
    if single:
        sections.append(Section("The four best episodes").add(_best_table(single)))
    pooled = pooled_success(cells)
    sections.append(Section("Evaluation on the suite").add(_suite_table(cells, episodes, transfer))
                    .add(_pooled_table(pooled)))
    sections.append(Section("Training cost").add(_wallclock_table(cells)))
    report_machine = this_machine()
    machines = Section("Machines").add(_machines_table(cells, describe_machine(report_machine)))
    if (note := machines_note(cells)) is not None:
        machines.add(note)
    sections.append(machines)
    checked = Section("The paper's findings, checked").add(_findings_table(found))
    for f in found:
        checked.add(f"**{f['finding']}** ({f['verdict']}), measured as: {f['measure']}.")
    sections.append(checked)
    multi = [c for c in cells if c.cfg.multi_objective]
    claims = {c.name: cell_claims(c, cells) for c in multi}
    if multi:
        sections.append(_multi_section(cells, multi, figures, claims))
    if compared:
        sections.append(peer_section(compared, pooled_peers))

    title = f"morlnav experiment {exp.name}"
    when = datetime.datetime.now().strftime("%Y-%m-%d %H:%M")
    intro = [f"{exp.description or exp.name}. {len(trained)} of {len(exp.cells)} cells trained; written {when} by "
             f"`morlnav report` from `{exp_dir}`.",
             f"The paper's numbers: {paper_results()['source']}"]
    if len(trained) < len(exp.cells):
        intro.append("Not trained yet: " + ", ".join(c.name for c in exp.cells if c not in trained) + ".")
    paths = write_document(out, title, intro, sections, f"{title}: tables ({when})")
    paths.append(write_json({"experiment": exp.name, "episodes": episodes, "machine": report_machine,
                             "findings": found,
                             "pooled_success": pooled, "claims": claims,
                             "peers": [comparison for _, comparison in compared], "peers_pooled": pooled_peers,
                             "cells": {c.name: {"algo": c.algo, "stage": c.stage, "preset": c.cfg.preset,
                                                "episodes": c.done, "env_steps": c.env_steps,
                                                "wall_minutes": c.wall_minutes, "best": best_windows(c.run, WINDOW),
                                                "trained_on": [{"first": a, "last": b, "machine": m}
                                                               for a, b, m in c.trained_on],
                                                "evaluated_on": c.evaluated_on,
                                                "stability": stability(c.run),
                                                "suite": c.eval["across_seeds"],
                                                "suite_iqm": {k: cell_iqm(c.eval, k) for k, _ in IQM_COLUMNS},
                                                **({"transfer": _transfer_json(c)} if transfer else {})}
                                       for c in cells}},
                            out / "results.json"))
    return paths


def _transfer_json(c: _CellResults) -> dict:
    """A cell's suite in MuJoCo and its gap, for results.json."""
    comparison = c.transfer["comparisons"][0]
    return {"mujoco": comparison["mujoco"]["across_seeds"], "gap": comparison["gap"]}


def cell_claims(c: _CellResults, cells: list[_CellResults]) -> dict:
    """The claims of :mod:`morlnav.evaluate.claims` for the multi-objective cell ``c``
    against every single-objective cell of its stage, with both sides' steps per seed."""
    against = [o for o in cells if o.stage == c.stage and not o.cfg.multi_objective]
    claims = front_claims(c.front, {o.name: per_seed_vector_return(o.eval) for o in against})
    for o in against:
        claims["dominance"][o.name]["steps_per_seed"] = o.steps_per_seed
    return {**claims, "steps_per_seed": c.steps_per_seed}


def _pct(agg: dict) -> str:
    return format_mean_ci(agg, percent=True, digits=1)


def _misses(claims: dict) -> list[str]:
    """What a cell's claims missed, in words."""
    out = []
    safe = claims["safety_heavy"]
    if not safe["met"]:
        out.append(f"safety-heavy {_pct(safe['success_rate'])} success / {_pct(safe['collision_rate'])} collisions")
    if not claims["sweep"]["met"]:
        out.append(f"sweep Spearman {_fmt(claims['sweep']['spearman'], 3)}")  # 3: -0.899 is not the target
    out += [f"{name} not dominated ({_fmt(d['margin'], 3)})" for name, d in claims["dominance"].items() if not d["met"]]
    return out


def claims_verdict(claims: dict[str, dict]) -> str:
    """The paper's claim judged over the multi-objective cells ``{name: cell_claims}``, in one sentence."""
    held = [name for name, c in claims.items() if c["met"]]
    missed = [f"{name} ({'; '.join(_misses(c))})" for name, c in claims.items() if not c["met"]]
    head = ("**Verdict**: the paper's claim, that a multi-objective learner gives safer, better trade-offs than a "
            "scalar-reward agent (its safety-heavy preference at most "
            f"{format_number(SAFETY_MAX_COLLISIONS, 0, True)} collisions with at least "
            f"{format_number(SAFETY_MIN_SUCCESS, 0, True)} success, collisions falling with the safety weight, "
            f"Spearman at most {_fmt(SPEARMAN_MAX, 1)}, and its front dominating or meeting every single-objective "
            "cell of its stage), ")
    if not missed:
        return head + f"**holds** for every multi-objective cell ({', '.join(held)})."
    if not held:
        return head + f"**does not hold** for any multi-objective cell: missed by {', '.join(missed)}."
    return head + f"**holds** for {', '.join(held)} and **does not hold** for {', '.join(missed)}."


def _claims_table(stage: str, multi: list[_CellResults], claims: dict[str, dict]) -> Table:
    rows = []
    for c in multi:
        k = claims[c.name]
        safe, sweep, grid = k["safety_heavy"], k["sweep"], k["grid"]
        rows.append([c.name, _fmt(k["steps_per_seed"]), _pct(safe["success_rate"]), _pct(safe["collision_rate"]),
                     "met" if safe["met"] else "**not met**",
                     " → ".join(format_number(x, 1, True) for x in sweep["collision_rate"]),
                     f"{_fmt(sweep['spearman'], 3)} [{_fmt(sweep['spearman_low'], 3)}, "
                     f"{_fmt(sweep['spearman_high'], 3)}] ({'met' if sweep['met'] else '**not met**'})",
                     format_mean_ci(grid["hypervolume"], digits=3), format_mean_ci(grid["expected_utility"], digits=3)])
    w = " → ".join(format_number(x, 1) for x in claims[multi[0].name]["sweep"]["w_safety"])
    return Table(f"Multi-objective claims, stage {stage}",
                 ["agent", "steps per seed", "safety-heavy success", "safety-heavy collisions", "target",
                  f"collisions over the safety sweep (weight {w})", "Spearman [95% CI]", "hypervolume", "EU"],
                 rows, f"claims-{stage}",
                 f"Safety-heavy: the preference (0.1, 0.7, 0.1, 0.1), target at most "
                 f"{format_number(SAFETY_MAX_COLLISIONS, 0, True)} collisions with at least "
                 f"{format_number(SAFETY_MIN_SUCCESS, 0, True)} success; the sweep's target a Spearman rank "
                 f"correlation of at most {_fmt(SPEARMAN_MAX, 1)} (its interval the percentile bootstrap over "
                 f"seeds); hypervolume and expected utility over the "
                 f"{len(weight_grid(CLAIM_GRID))}-preference grid (normalised returns; mean ± 95% CI over seeds).")


def _dominance_table(stage: str, multi: list[_CellResults], claims: dict[str, dict]) -> Table:
    rows = []
    for c in multi:
        for name, d in claims[c.name]["dominance"].items():
            rows.append([c.name, name, _fmt(claims[c.name]["steps_per_seed"]), _fmt(d["steps_per_seed"]),
                         f"{_fmt(d['margin'], 3)} [{_fmt(d['low'], 3)}, {_fmt(d['high'], 3)}]",
                         "yes" if d["met"] else "**no**"])
    return Table(f"Fronts against the single-objective cells, stage {stage}",
                 ["front", "single-objective cell", "front's steps per seed", "cell's steps per seed",
                  "dominance margin [95% CI]", "dominated or met"], rows, f"dominance-{stage}",
                 "Dominance margin: for the front's best point (all its preferences, means over seeds), how far it is "
                 "above the agent in the objective where it is furthest behind, normalised units; at least 0: "
                 "dominated or met. The interval: the bootstrap over both runs' seeds. Equal environment steps only "
                 "where the two step columns agree.")


def _multi_section(cells: list[_CellResults], multi: list[_CellResults], figures: Path,
                   claims: dict[str, dict]) -> Section:
    section = Section("Multi-objective cells").add(claims_verdict(claims))
    for stage in sorted({c.stage for c in multi}):
        on_stage = [c for c in multi if c.stage == stage]
        section.add(_claims_table(stage, on_stage, claims), _dominance_table(stage, on_stage, claims))
    for stage in sorted({c.stage for c in multi}):
        on_stage = [c for c in cells if c.stage == stage]
        section.add(_compare_table(stage, on_stage))
    for c in multi:
        against = [o for o in cells
                   if o.stage == c.stage and not o.cfg.multi_objective and o.cfg.preset == c.cfg.preset]
        png = front_figure(c.front, figures, [(o.name, o.vector_return()) for o in against], name=f"front_{c.name}")[0]
        section.add(Image(f"figures/{png.name}", f"{c.name}: the front over {len(c.front['weights'])} preferences "
                                                 "(mean vector return over seeds) with the single-objective cells of "
                                                 "its stage on it."))
    return section
