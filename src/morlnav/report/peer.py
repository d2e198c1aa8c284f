"""A peer's multi-objective learner beside MO-TD3, as a report section.

The comparison itself is made by ``benchmarks/capql_peer.py`` (MORL-Baselines' CAPQL trained on
``morlnav/MO-Stage<X>-v0`` unchanged, in a venv with PyTorch): its ``--out`` JSON holds every
evaluation of the peer's front (steps, training seconds, hypervolume, expected utility, the
safety-heavy point) and MO-TD3's front over its own training, each kept policy scored on the
same suite and preferences. ``morlnav report EXP --peer FILE`` reads that file (:func:`read_peer`)
and adds the issue's table: at each of the peer's evaluations, both fronts at equal environment
steps, and how much sooner MO-TD3 reached the peer's hypervolume (:func:`peer_rows`), with the
verdict on the two targets: MO-TD3 ≥ the peer in hypervolume and EU at equal steps, and ≥ 10×
faster to the same hypervolume. Several files of one MO-TD3 run, each a seed of the peer, are
also pooled (:func:`pool_peers`): the peer's mean over its seeds at each step, and the same
targets against it at the budget.
"""

from __future__ import annotations

import json
from pathlib import Path

from morlnav.evaluate.suite import mean_ci95
from morlnav.report.document import Section, Table
from morlnav.runs.config import ConfigError

SPEED_TARGET = 10.0  # the "≥ 10× faster to the same hypervolume"
PEER_NAME = "CAPQL (MORL-Baselines)"  # files written before capql_peer named its learner

_FRONT = ("hypervolume", "expected_utility", "safety.success_rate", "safety.collision_rate")
_EVALUATION = ("steps", "train_seconds", *_FRONT)
_CURVE = ("episode", "steps_per_seed", "wall_seconds", *_FRONT)


def time_to_hypervolume(curve: list[dict], hypervolume: float) -> float | None:
    """The wall seconds of the first point of ``curve`` (MO-TD3's kept policies, in training
    order) whose front reached ``hypervolume``; None if none did."""
    return next((m["wall_seconds"] for m in curve if m["hypervolume"] >= hypervolume), None)


def _field(record: dict, dotted: str, where: str, path: Path, kind: str = "number"):
    """``record``'s field ``dotted`` (``a.b``), present and of ``kind``: "number" (≥ 0), "list"
    (non-empty) or "any"; else a :class:`ConfigError` naming it (``where`` its parent's place)."""
    value = record
    for part in dotted.split("."):
        if not isinstance(value, dict) or part not in value:
            raise ConfigError(f"--peer {path}: no field '{where}{dotted}'; give a file written by "
                              "benchmarks/capql_peer.py --mo-run RUN ... --out FILE")
        value = value[part]
    if kind == "list" and (not isinstance(value, list) or not value):
        raise ConfigError(f"--peer {path}: '{where}{dotted}' must be a non-empty list; got {value!r}")
    if kind == "number" and (not isinstance(value, (int, float)) or isinstance(value, bool) or value != value
                             or value < 0):
        raise ConfigError(f"--peer {path}: '{where}{dotted}' must be a number ≥ 0; got {value!r}")
    return value


def read_peer(path: str | Path, stages: list[str] | None = None) -> dict:
    """The comparison in ``path`` (``benchmarks/capql_peer.py``'s ``--out`` with ``--mo-run``),
    checked field by field: a :class:`ConfigError` naming the first missing or bad one, or the
    stage when ``stages`` (the experiment's) does not hold it."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except OSError as e:
        raise ConfigError(f"--peer {path}: cannot read it ({e.strerror or e})") from None
    except ValueError as e:
        raise ConfigError(f"--peer {path}: not JSON ({e})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"--peer {path}: not a comparison (a JSON object with 'capql' and 'mo_td3')")
    for key, kind in (("stage", "any"), ("weights", "list"), ("mo_td3.run", "any"), ("mo_td3.seeds", "list"),
                      *((f"mo_td3.{k}", "number") for k in _FRONT)):
        _field(data, key, "", path, kind)
    evals = data.get("capql")
    if not isinstance(evals, list) or not evals:
        raise ConfigError(f"--peer {path}: 'capql' must be a non-empty list of the peer's evaluations")
    for i, e in enumerate(evals):
        for key in _EVALUATION:
            _field(e, key, f"capql[{i}].", path)
    for name in ("curve", "at_capql_steps"):
        points = data["mo_td3"].get(name, [])
        if not isinstance(points, list):
            raise ConfigError(f"--peer {path}: 'mo_td3.{name}' must be a list; got {points!r}")
        for i, m in enumerate(points):
            for key in _CURVE:
                _field(m, key, f"mo_td3.{name}[{i}].", path)
    matched = data["mo_td3"].get("at_capql_steps", [])
    if matched and len(matched) != len(evals):
        raise ConfigError(f"--peer {path}: 'mo_td3.at_capql_steps' has {len(matched)} points for "
                          f"{len(evals)} evaluations in 'capql'")
    if stages is not None and data["stage"] not in stages:
        raise ConfigError(f"--peer {path}: its stage is {data['stage']!r}; the experiment has no cell on it "
                          f"(stages: {', '.join(stages)})")
    return data


def peer_rows(peer: dict) -> list[dict]:
    """One row per evaluation of the peer's front: the peer, MO-TD3's kept policy nearest it in
    steps per seed, and MO-TD3's seconds to the peer's hypervolume with the speed-ups (the
    seeds trained in one program: together, its wall seconds; per seed, divided by the seeds)."""
    mo = peer["mo_td3"]
    seeds = len(mo["seeds"])
    curve = mo.get("curve", [])
    matched = mo.get("at_capql_steps") or [None] * len(peer["capql"])
    rows = []
    for e, m in zip(peer["capql"], matched, strict=True):
        reach = time_to_hypervolume(curve, e["hypervolume"])
        together = e["train_seconds"] / reach if reach else None
        rows.append({"peer": e, "mo_td3": m, "seconds_together": reach,
                     "seconds_per_seed": reach / seeds if reach is not None else None,
                     "speedup_together": together, "speedup_per_seed": together * seeds if together else None})
    return rows


def peer_verdict(peer: dict, rows: list[dict] | None = None) -> dict:
    """The two targets at the peer's last evaluation (its budget): MO-TD3 at the same steps ≥ the
    peer in hypervolume and EU, and ≥ 10× faster to the peer's hypervolume (per seed and with
    the seeds' time together). None where the file cannot tell (no MO-TD3 curve)."""
    last = (rows or peer_rows(peer))[-1]
    e = last["peer"]
    return {"steps": e["steps"], **_targets(last, e["hypervolume"], e["expected_utility"])}


def _targets(row: dict, hypervolume: float, expected_utility: float) -> dict:
    """The two targets for ``row`` (MO-TD3's front there and the speed-ups) against the peer's
    ``hypervolume`` and ``expected_utility``; None where MO-TD3's side is not measured."""
    m = row["mo_td3"]
    front = None if m is None else (m["hypervolume"] >= hypervolume and m["expected_utility"] >= expected_utility)
    return {"front_at_equal_steps": front,
            **{f"faster_{k}": None if row[f"speedup_{k}"] is None else row[f"speedup_{k}"] >= SPEED_TARGET
               for k in ("together", "per_seed")}}


def compare_peer(path: str | Path, peer: dict) -> dict:
    """The comparison of :func:`read_peer`'s ``peer`` as ``results.json`` keeps it: its file and
    stage, :func:`peer_rows` and :func:`peer_verdict`."""
    rows = peer_rows(peer)
    return {"file": str(path), "stage": peer["stage"], "verdict": peer_verdict(peer, rows), "rows": rows}


def _at_budget(peer: dict) -> bool:
    return peer["capql"][-1]["steps"] >= peer["steps_per_seed"]


def _pooled(rows: list[dict], curve: list[dict], seeds: int) -> dict:
    """:func:`peer_rows` rows of one step, one per peer seed, pooled: the peer's mean (with its 95%
    CI over the seeds), MO-TD3 there, its seconds to the peer's mean hypervolume, the speed-ups."""
    peer = {}
    for key in ("hypervolume", "expected_utility", "train_seconds"):
        mean, half, n = mean_ci95([r["peer"][key] for r in rows])
        peer[key] = {"mean": mean, "ci95": half, "n": n}
    for key in ("success_rate", "collision_rate"):
        mean, half, n = mean_ci95([r["peer"]["safety"][key] for r in rows])
        peer[f"safety_{key}"] = {"mean": mean, "ci95": half, "n": n}
    matched = [r["mo_td3"] for r in rows if r["mo_td3"] is not None]
    mo = None if not matched else {k: sum(m[k] for m in matched) / len(matched)
                                    for k in ("hypervolume", "expected_utility")}
    reach = time_to_hypervolume(curve, peer["hypervolume"]["mean"])
    together = peer["train_seconds"]["mean"] / reach if reach else None
    return {"steps": rows[0]["peer"]["steps"], "seeds": len(rows), "peer": peer, "mo_td3": mo,
            "seconds_together": reach, "seconds_per_seed": None if reach is None else reach / seeds,
            "speedup_together": together, "speedup_per_seed": together * seeds if together else None}


def pool_peers(peers: list[tuple[dict, dict]]) -> list[dict]:
    """The peer's seeds pooled: for each MO-TD3 run (and stage and budget) compared with two or more
    of the peer's runs (each :func:`read_peer`'s dict and its :func:`compare_peer`), at every step
    that two or more of them were evaluated at (``by_step``), the peer's mean (hypervolume, EU,
    safety-heavy point, training seconds, with 95% CIs over its seeds) against MO-TD3 at the same
    steps and MO-TD3's seconds to the peer's mean hypervolume; and, once two or more reached the
    budget, the targets there (``verdict``) with how many of the peer's seeds each holds against
    alone. ``left_out``: the files still training (None ``verdict`` while fewer than two are done)."""
    groups: dict[tuple, list[tuple[dict, dict]]] = {}
    for peer, comparison in peers:
        groups.setdefault((peer["stage"], peer["mo_td3"]["run"], peer["steps_per_seed"]), []).append(
            (peer, comparison))
    pooled = []
    for (stage, run, budget), members in groups.items():
        if len(members) < 2:
            continue
        curve = max((p["mo_td3"].get("curve", []) for p, _ in members), key=len)
        seeds = len(members[0][0]["mo_td3"]["seeds"])
        by_step = []
        for step in sorted({e["steps"] for p, _ in members for e in p["capql"]}):
            at = [r for _, c in members for r in c["rows"] if r["peer"]["steps"] == step]
            if len(at) >= 2:
                by_step.append(_pooled(at, curve, seeds))
        if not by_step:
            continue
        done = [c for p, c in members if _at_budget(p)]
        verdict = None
        if len(done) >= 2:
            last = _pooled([c["rows"][-1] for c in done], curve, seeds)
            verdict = {
                "steps": last["steps"], "seeds": len(done),
                **_targets(last, last["peer"]["hypervolume"]["mean"], last["peer"]["expected_utility"]["mean"]),
                **{f"{k}_seeds_met": sum(c["verdict"][k] is True for c in done)
                   for k in ("front_at_equal_steps", "faster_together", "faster_per_seed")}}
        pooled.append({"stage": stage, "mo_td3_run": run, "budget": budget,
                       "files": [c["file"] for _, c in members], "peer_seeds": [p.get("seed") for p, _ in members],
                       "left_out": [c["file"] for p, c in members if not _at_budget(p)],
                       "by_step": by_step, "verdict": verdict})
    return pooled


def _pair(a: float, b: float, digits: int = 3) -> str:
    return f"{a:.{digits}f} / {b:.{digits}f}"


def _safety(point: dict) -> str:
    s = point["safety"]
    return f"{s['success_rate']:.1%} / {s['collision_rate']:.1%}"


def _times(x: float | None, digits: int = 0) -> str:
    return "—" if x is None else f"{x:,.{digits}f}"


def _speed_cells(row: dict) -> list[str]:
    """A row's MO-TD3 seconds to the peer's hypervolume and its speed-ups, as two table cells."""
    return [f"{_times(row['seconds_together'])} / {_times(row['seconds_per_seed'])}",
            f"{_times(row['speedup_together'], 1)}× / {_times(row['speedup_per_seed'], 1)}×"]


def _yes(flag: bool | None) -> str:
    return {True: "met", False: "not met", None: "not measured"}[flag]


def _mean(stat: dict, digits: int = 3, percent: bool = False) -> str:
    if percent:
        return f"{stat['mean']:.1%}" + ("" if stat["ci95"] is None else f" ± {stat['ci95']:.1%}")
    return f"{stat['mean']:,.{digits}f}" + ("" if stat["ci95"] is None else f" ± {stat['ci95']:,.{digits}f}")


def _pooled_items(pool: dict, name: str, label: str) -> list:
    """The text and table of one :func:`pool_peers` entry."""
    n = len(pool["files"])
    seeds = ", ".join(str(s) for s in pool["peer_seeds"] if s is not None) or "unnamed"
    text = f"Over the peer's {n} runs (seeds {seeds}) against MO-TD3 run `{Path(pool['mo_td3_run']).name}`: "
    v = pool["verdict"]
    if v is None:
        text += f"fewer than two have reached the budget ({pool['budget']:,} steps), so there is no verdict yet."
    else:
        k = v["seeds"]
        text += (f"at the budget ({v['steps']:,} steps, {k} seeds), MO-TD3 ≥ the peer's mean in hypervolume and EU "
                 f"at equal steps: **{_yes(v['front_at_equal_steps'])}** (against "
                 f"{v['front_at_equal_steps_seeds_met']} of {k} seeds alone); ≥ {SPEED_TARGET:.0f}× faster to the "
                 f"peer's mean hypervolume: **{_yes(v['faster_per_seed'])}** seed for seed "
                 f"({v['faster_per_seed_seeds_met']} of {k} seeds alone), **{_yes(v['faster_together'])}** with "
                 f"the seeds' time counted together ({v['faster_together_seeds_met']} of {k}).")
    if pool["left_out"]:
        text += " Still training: " + ", ".join(f"`{Path(f).name}`" for f in pool["left_out"]) + "."
    rows = []
    for r in pool["by_step"]:
        peer, mo = r["peer"], r["mo_td3"]
        rows.append([f"{r['steps']:,}", str(r["seeds"]), _mean(peer["train_seconds"], 0),
                     f"{_mean(peer['hypervolume'])} / {_mean(peer['expected_utility'])}",
                     f"{_mean(peer['safety_success_rate'], percent=True)} / "
                     f"{_mean(peer['safety_collision_rate'], percent=True)}",
                     "—" if mo is None else _pair(mo["hypervolume"], mo["expected_utility"]),
                     *_speed_cells(r)])
    return [text, Table(f"{name} over its seeds against MO-TD3, stage {pool['stage']}",
                        ["peer at steps", "peer seeds", "peer seconds", "peer HV / EU",
                         "peer safety-heavy success / collisions", "MO-TD3 HV / EU at equal steps",
                         "MO-TD3 seconds to the peer's mean HV, together / per seed", "speed-up, together / per seed"],
                        rows, label=label, note="The peer's figures: the mean over its seeds evaluated at those "
                                                "steps ± the 95% CI's half-width.")]


def peer_section(peers: list[tuple[dict, dict]], pooled: list[dict] = ()) -> Section:
    """The report's section on ``peers`` (each :func:`read_peer`'s dict and its
    :func:`compare_peer`): a table per file and the verdict on the issue's two targets, then
    those over the peer's seeds (``pooled``, :func:`pool_peers` of ``peers``)."""
    section = Section("A peer's multi-objective learner")
    for i, (peer, comparison) in enumerate(peers, 1):
        name = peer.get("peer") or PEER_NAME
        mo = peer["mo_td3"]
        seeds = len(mo["seeds"])
        rows, verdict = comparison["rows"], comparison["verdict"]
        trained = peer["capql"][-1]["steps"]
        budget = f"{trained:,} environment steps" if trained >= peer["steps_per_seed"] else \
            f"{trained:,} of its planned {peer['steps_per_seed']:,} environment steps (still training)"
        seed = f"seed {peer['seed']}" if isinstance(peer.get("seed"), int) else "one seed"
        section.add(
            f"{name} trained on `morlnav/MO-Stage{peer['stage']}-v0` unchanged, {seed}, {budget} "
            f"(`{Path(comparison['file']).name}`, from benchmarks/capql_peer.py). "
            f"Each front is scored on this stage's suite: hypervolume and expected utility over "
            f"{len(peer['weights'])} preferences, and the safety-heavy point; against MO-TD3 run "
            f"`{Path(mo['run']).name}` ({seeds} seed{'s' if seeds > 1 else ''} in one program), each kept "
            "policy scored the same way. Seconds are training seconds; MO-TD3's are its program's (all seeds) "
            "and per seed (divided by the seeds).",
            f"At the peer's last evaluation ({verdict['steps']:,} steps): MO-TD3 ≥ the peer in hypervolume and "
            f"EU at equal steps: **{_yes(verdict['front_at_equal_steps'])}**; ≥ {SPEED_TARGET:.0f}× faster to "
            f"its hypervolume: **{_yes(verdict['faster_per_seed'])}** seed for seed, "
            f"**{_yes(verdict['faster_together'])}** with the seeds' time counted together.")
        table_rows = []
        for r in rows:
            e, m = r["peer"], r["mo_td3"]
            table_rows.append([
                f"{e['steps']:,}", f"{e['train_seconds']:,.0f}",
                _pair(e["hypervolume"], e["expected_utility"]), _safety(e),
                "—" if m is None else f"{m['episode']} ({m['steps_per_seed']:,.0f})",
                "—" if m is None else _pair(m["hypervolume"], m["expected_utility"]),
                "—" if m is None else _safety(m),
                *_speed_cells(r)])
        section.add(Table(
            f"{name} against MO-TD3, stage {peer['stage']}",
            ["peer at steps", "peer seconds", "peer HV / EU", "peer safety-heavy success / collisions",
             "MO-TD3 episode (steps per seed)", "MO-TD3 HV / EU", "MO-TD3 safety-heavy success / collisions",
             "MO-TD3 seconds to the peer's HV, together / per seed", "speed-up, together / per seed"],
            table_rows, label=f"peer-{peer['stage']}-{i}",
            note=f"MO-TD3 at its budget: {_pair(mo['hypervolume'], mo['expected_utility'])} (HV / EU), "
                 f"safety-heavy {_safety(mo)}."))
    for j, pool in enumerate(pooled, 1):
        first = next(p for p, c in peers if c["file"] == pool["files"][0])
        section.add(*_pooled_items(pool, first.get("peer") or PEER_NAME, f"peer-{pool['stage']}-pooled-{j}"))
    return section
