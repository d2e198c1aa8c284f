"""A hyperparameter study: Optuna's TPE sampler and median pruning over trials that are runs.

A trial is one run of ``seeds`` seeds (the K seeds trained together, as ``morlnav train
--seeds`` does) with the preset's settings, the fixed ``--set`` ones and the values the
sampler drew from the search space (:mod:`.space`); with several stages, one such run per
stage, and its value at each checkpoint the mean of theirs (so the settings chosen must do
well on all of them, not on one). It is trained in ``checkpoints``
segments on the experiment backends (the local process pool or Ray, each segment an
experiment cell that resumes the trial's run); after each segment its newest policy is
evaluated on the fixed suite (``eval_episodes`` per seed, no exploration noise) and the
objective -- the suite's mean success over the seeds, or for a multi-objective algorithm
optionally the front's hypervolume -- is reported to Optuna at that episode count. The
median pruner stops a trial whose value is below the median of the finished trials' at the
same episode count (once ``startup`` trials have finished). Floats are drawn to three
significant digits, so the settings printed are the ones that ran.

The folder::

    DIR/study.db          the Optuna study (SQLite): resumable, and refused for another request
    DIR/trial_NNNN/       one run directory per trial (morlnav.runs); with several stages
                          DIR/trial_NNNN_<stage>/, one per stage
    DIR/trials.csv        every trial: state, value at each checkpoint, settings
    DIR/experiment.yaml   the segment being trained (as morlnav experiment writes it), logs/
    DIR/jax-cache/        XLA's compiled programs, shared by the local workers: a trial's later
                          segments (and trials of the same shapes) skip the compilation

With ``baseline`` the study's first trial runs the preset's own values of the space's settings,
so that its table shows where the search started. The same command again continues: a trial
that was running when the study stopped is resumed from its run's last checkpoint, and trials
are added until the study holds ``trials`` that ended (complete, pruned or failed).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import logging
import shlex
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from rich.console import Console
from rich.markup import escape

from morlnav.agents import get_algorithm
from morlnav.evaluate.run import evaluate_front_run, evaluate_run
from morlnav.evaluate.suite import check_episodes
from morlnav.experiment import EXPERIMENT, Cell, Experiment, GridFailed, run_experiment
from morlnav.experiment.cells import is_finished
from morlnav.files import write_text
from morlnav.runs.config import ConfigError, RunConfig, build_config, config_diff
from morlnav.sim.stage import stage_label
from morlnav.tune.space import Dimension, choice_label, load_space, space_dict

STUDY_FILE = "study.db"
TRIALS_CSV = "trials.csv"
STUDY_NAME = "morlnav"
IDENTITY = "morlnav"  # the study's user attribute that records what it tunes
BASELINE = "baseline"  # the user attribute of the trial that runs the preset's own values
PER_STAGE = "per_stage"  # several stages: the user attribute {checkpoint: {stage: value}}
OBJECTIVES = ("success", "hypervolume")
SIGNIFICANT_DIGITS = 3


def _optuna():
    try:
        import optuna
    except ImportError:  # pragma: no cover - optuna is a dependency
        raise ConfigError("morlnav tune needs Optuna: pip install optuna") from None
    optuna.logging.set_verbosity(logging.WARNING)
    return optuna


@dataclasses.dataclass(frozen=True)
class StudyRequest:
    """What a study tunes and how each trial is trained and scored."""

    algo: str
    # As the trials' configs hold them (a shipped name, or a stage file's absolute path); a
    # trial's value is the mean of its value on each.
    stages: tuple[str, ...]
    stage_sha256s: tuple[str | None, ...]
    preset: str
    seeds: tuple[int, ...]
    episodes: int
    checkpoints: int
    eval_episodes: int
    objective: str
    space: tuple[Dimension, ...]
    settings: dict[str, Any]  # fixed for every trial (--set)
    startup: int  # trials ended before TPE models the space and before pruning starts
    sampler_seed: int

    @property
    def rungs(self) -> list[int]:
        """The episode counts at which each trial is evaluated (the last one its end)."""
        return sorted({max(1, self.episodes * (i + 1) // self.checkpoints) for i in range(self.checkpoints)})

    @property
    def labels(self) -> list[str]:
        """The stages as tables name them (a stage file by its name without folder and suffix)."""
        return [stage_label(s) for s in self.stages]

    def identity(self) -> dict[str, Any]:
        """What must match for a study to be resumed (the trial count may grow). One stage is
        stored as a string, as before studies could have several."""
        one = len(self.stages) == 1
        return {"algo": self.algo, "stage": self.stages[0] if one else list(self.stages),
                "stage_sha256": self.stage_sha256s[0] if one else list(self.stage_sha256s), "preset": self.preset,
                "seeds": list(self.seeds), "episodes": self.episodes, "checkpoints": self.checkpoints,
                "eval_episodes": self.eval_episodes, "objective": self.objective, "space": space_dict(self.space),
                "settings": {k: list(v) if isinstance(v, tuple) else v for k, v in self.settings.items()}}


def parse_stages(stage: str | list[str] | tuple[str, ...]) -> list[str]:
    """``"B"``, ``"B,A"`` or ``["B", "A"]`` as a list of stages (one :class:`ConfigError`
    line for an empty one or a stage named twice)."""
    names = [s.strip() for s in stage.split(",")] if isinstance(stage, str) else [str(s).strip() for s in stage]
    if not names or any(not n for n in names):
        raise ConfigError(f"--stage must name one stage or several, comma-separated (B,A); got {stage!r}")
    labels = [stage_label(n) for n in names]
    twice = sorted({label for label in labels if labels.count(label) > 1})
    if twice:
        raise ConfigError(f"--stage names {', '.join(twice)} twice: each stage once")
    return names


def make_request(algo: str, stage: str | list[str] | tuple[str, ...], *, seeds: int = 3, episodes: int = 4000,
                 checkpoints: int = 4, eval_episodes: int = 100, preset: str = "tuned", objective: str = "success",
                 space: str | Path | None = None, settings: dict[str, Any] | None = None, startup: int = 5,
                 sampler_seed: int = 0) -> StudyRequest:
    """Check a study's request (one :class:`ConfigError` line naming the bad option) and build it.
    ``stage``: one stage, or several (a list, or names separated by commas) to score each trial
    by the mean over them."""
    settings = dict(settings or {})
    stages = parse_stages(stage)
    for name, value, low in (("--seeds", seeds, 1), ("--episodes", episodes, 1), ("--checkpoints", checkpoints, 1),
                             ("--eval-episodes", eval_episodes, 1), ("--startup", startup, 0),
                             ("--sampler-seed", sampler_seed, 0)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise ConfigError(f"{name} must be an integer >= {low}; got {value!r}")
    if checkpoints > episodes:
        raise ConfigError(f"--checkpoints {checkpoints} is more than --episodes {episodes}")
    check_episodes(eval_episodes)
    if objective not in OBJECTIVES:
        raise ConfigError(f"--objective must be one of {', '.join(OBJECTIVES)}; got {objective!r}")
    cfgs = [build_config(algo, s, preset=preset, episodes=episodes, seeds=list(range(seeds)), settings=settings)
            for s in stages]
    cfg = cfgs[0]
    if objective == "hypervolume" and not cfg.multi_objective:
        raise ConfigError(f"--objective hypervolume is for a multi-objective algorithm; {algo} has one objective "
                          "(use success)")
    dims = load_space(algo, space)
    both = sorted({d.key for d in dims} & set(settings))
    if both:
        raise ConfigError(f"{', '.join(both)} is both fixed by --set and in the search space: drop one")
    return StudyRequest(algo, tuple(c.env.stage for c in cfgs), tuple(c.stage_sha256 for c in cfgs), preset,
                        cfg.seeds, episodes, checkpoints,
                        eval_episodes, objective, dims, settings, startup, sampler_seed)


def round_value(dim: Dimension, value):
    """A drawn float to :data:`SIGNIFICANT_DIGITS` significant digits, inside the range."""
    if dim.choices is not None or dim.integer or not isinstance(value, float) or dim.step is not None:
        return value
    return min(max(float(f"{value:.{SIGNIFICANT_DIGITS}g}"), float(dim.low)), float(dim.high))


def trial_settings(request: StudyRequest, trial) -> dict[str, Any]:
    """The settings a trial runs with: the fixed ones, then its draws (recorded on the trial,
    so a resumed trial runs with exactly these)."""
    stored = trial.user_attrs.get("settings")
    if stored is None:
        drawn = {d.key: round_value(d, d.suggest(trial)) for d in request.space}
        stored = {k: list(v) if isinstance(v, tuple) else v for k, v in {**request.settings, **drawn}.items()}
        trial.set_user_attr("settings", stored)
    return dict(stored)


def baseline_params(request: StudyRequest) -> dict[str, Any]:
    """The preset's own values (after the fixed ``--set`` ones) of the space's settings, as the
    Optuna parameters of the trial that measures where the study starts. A value outside its
    range or choices is refused (one line naming the setting): the trial could not be drawn."""
    cfg = trial_config(request, request.settings, request.episodes)
    params: dict[str, Any] = {}
    for d in request.space:
        section, _, name = d.key.partition(".")
        value = getattr(getattr(cfg, section), name)
        where = f"--baseline: preset {request.preset}'s {d.key} {choice_label(value)!r}"
        if d.choices is not None:
            labels = [choice_label(c) for c in d.choices]
            if choice_label(value) not in labels:
                raise ConfigError(f"{where} is not one of the space's choices {labels}: add it, or drop --baseline")
            params[d.key] = choice_label(value)
        elif not d.low <= value <= d.high:
            raise ConfigError(f"{where} lies outside the space's range {d.low}..{d.high}: widen it, or drop "
                              "--baseline")
        else:
            params[d.key] = value
    return params


def baseline_trial(study):
    """The study's trial of the preset's own values (None if it has none)."""
    return next((t for t in study.get_trials(deepcopy=False) if t.user_attrs.get(BASELINE)), None)


def trial_name(number: int, stage: str | None = None) -> str:
    """The run directory of trial ``number`` (on ``stage``: the name of one of a study's
    several stages)."""
    return f"trial_{number:04d}" if stage is None else f"trial_{number:04d}_{stage}"


def trial_runs(request: StudyRequest, number: int) -> list[tuple[str, str]]:
    """``(stage, run directory name)`` of each of a trial's runs: one per stage."""
    if len(request.stages) == 1:
        return [(request.stages[0], trial_name(number))]
    return [(s, trial_name(number, label)) for s, label in zip(request.stages, request.labels, strict=True)]


def trial_config(request: StudyRequest, settings: dict[str, Any], episodes: int,
                 stage: str | None = None) -> RunConfig:
    """A trial's run on ``stage`` (default: the study's first)."""
    return build_config(request.algo, stage or request.stages[0], preset=request.preset, episodes=episodes,
                        seeds=list(request.seeds), settings=settings)


def objective_value(run_dir: Path, request: StudyRequest) -> tuple[float, list[float]]:
    """The objective of a trial's newest policy and its value per seed."""
    if request.objective == "hypervolume":
        s = evaluate_front_run(run_dir, grid=2, episodes=request.eval_episodes)
        per_seed = [float(v) for v in s["front"]["per_seed"]["hypervolume"]]
    else:
        s = evaluate_run(run_dir, episodes=request.eval_episodes)
        per_seed = [float(v) for v in s["per_seed"]["success_rate"]]
    return float(np.mean(per_seed)), per_seed


# ----------------------------------------------------------------------------- the folder and its study


def _check_folder(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} is a file, not a folder")
    if (out / STUDY_FILE).is_file() or not out.is_dir():
        return
    if (out / EXPERIMENT).is_file():
        raise ConfigError(f"--out {out} holds an experiment (morlnav experiment), not a study; choose another folder")
    stray = sorted(p.name for p in out.iterdir())[:5]
    if stray:
        raise ConfigError(f"--out {out} holds files but no {STUDY_FILE} ({', '.join(stray)}); choose a new or "
                          "empty folder")


def stages_text(stage: str | list[str] | tuple[str, ...]) -> str:
    """``stage B`` or ``stages B + A``, as messages name a study's stages (one stage as a
    string, or a list as a study's identity stores several)."""
    labels = [stage_label(str(s)) for s in ([stage] if isinstance(stage, str) else stage)]
    return f"stage {labels[0]}" if len(labels) == 1 else "stages " + " + ".join(labels)


def _mismatch(out: Path, stored: dict, wanted: dict) -> str:
    where = out / STUDY_FILE
    if (stored.get("algo"), stored.get("stage")) != (wanted["algo"], wanted["stage"]):
        return (f"{where} is a study of {stored.get('algo')} on {stages_text(stored.get('stage') or '?')}; this "
                f"asks for {wanted['algo']} on {stages_text(wanted['stage'])}: give another --out (or the "
                "study's --algo and --stage to resume it)")
    diff = config_diff(stored, wanted)
    shown = "; ".join(diff[:3]) + (f"; and {len(diff) - 3} more" if len(diff) > 3 else "")
    return (f"{where} was started with other options (the study's vs this one: {shown}); run it with its own "
            "options to resume it, or give another --out")


def open_study(out: str | Path, request: StudyRequest):
    """The study in ``out`` (created, or loaded if it is this request's; refused otherwise)."""
    optuna = _optuna()
    out = Path(out)
    _check_folder(out)
    out.mkdir(parents=True, exist_ok=True)
    storage = optuna.storages.RDBStorage(f"sqlite:///{(out / STUDY_FILE).resolve()}")
    sampler = optuna.samplers.TPESampler(n_startup_trials=max(1, request.startup), seed=request.sampler_seed)
    pruner = optuna.pruners.MedianPruner(n_startup_trials=request.startup, n_warmup_steps=0)
    names = [s.study_name for s in optuna.get_all_study_summaries(storage)]
    if names and STUDY_NAME not in names:
        raise ConfigError(f"{out / STUDY_FILE} holds another program's Optuna study ({', '.join(names)}); choose "
                          "another --out")
    study = optuna.create_study(storage=storage, study_name=STUDY_NAME, direction="maximize", sampler=sampler,
                                pruner=pruner, load_if_exists=True)
    wanted = json.loads(json.dumps(request.identity()))
    stored = study.user_attrs.get(IDENTITY)
    if stored is None:
        study.set_user_attr(IDENTITY, wanted)
    elif stored != wanted:
        raise ConfigError(_mismatch(out, stored, wanted))
    return study


def ended(study) -> list:
    optuna = _optuna()
    states = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED, optuna.trial.TrialState.FAIL)
    return study.get_trials(deepcopy=False, states=states)


def write_trials_csv(out: Path, study) -> Path:
    """``DIR/trials.csv``: one row per trial (number, state, whether it is the preset's own
    values, value, the value at each checkpoint, with several stages each stage's value at
    the trial's last checkpoint, the settings as JSON)."""
    trials = study.get_trials(deepcopy=False)
    steps = sorted({s for t in trials for s in t.intermediate_values})
    labels = list(dict.fromkeys(k for t in trials for k in last_per_stage(t)))
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["trial", "state", "baseline", "value", *[f"at_{s}" for s in steps],
                *[f"value_{label}" for label in labels], "settings"])
    for t in trials:
        per_stage = last_per_stage(t)
        w.writerow([t.number, t.state.name.lower(), "yes" if t.user_attrs.get(BASELINE) else "",
                    "" if t.value is None else f"{t.value:.4f}",
                    *["" if s not in t.intermediate_values else f"{t.intermediate_values[s]:.4f}" for s in steps],
                    *["" if label not in per_stage else f"{per_stage[label]:.4f}" for label in labels],
                    json.dumps(t.user_attrs.get("settings", {}), sort_keys=True)])
    return write_text(out / TRIALS_CSV, buf.getvalue())


# ----------------------------------------------------------------------------- running it


def last_per_stage(trial) -> dict[str, float]:
    """A trial's value on each of the study's stages at its last checkpoint ({} with one stage)."""
    per = trial.user_attrs.get(PER_STAGE) or {}
    return dict(per[max(per, key=int)]) if per else {}


def _median_at(study, step: int) -> float | None:
    optuna = _optuna()
    done = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
    values = [t.intermediate_values[step] for t in done if step in t.intermediate_values]
    return float(np.median(values)) if values else None


def _resumed_trials(study) -> list:
    """Trials that were running when the study last stopped, as live trials to continue."""
    optuna = _optuna()
    running = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,))
    return [optuna.Trial(study, t._trial_id) for t in running]


def run_study(out: str | Path, request: StudyRequest, trials: int, *, backend=None, parallel: int | None = None,
              retries: int = 1, console: Console | None = None, live: bool | None = None,
              objective_fn: Callable[[Path, StudyRequest], tuple[float, list[float]]] = objective_value,
              baseline: bool = False):
    """Run the study in ``out`` until it holds ``trials`` ended trials (see the module docstring).

    Trials train in rounds: each of up to ``parallel`` trials (default: the backend's workers,
    else 1) one segment further, together; a trial that completes, is pruned or fails frees its
    place for a new trial in the next round. ``objective_fn`` scores a trial's run (the suite,
    by default). With ``baseline``, the next trial (the first, in a new study) runs the preset's
    own values of the space's settings, unless the study has such a trial already: it counts
    among ``trials``, and :func:`summary_lines` sets the best beside it. Returns the study."""
    if isinstance(trials, bool) or not isinstance(trials, int) or trials < 1:
        raise ConfigError(f"--trials must be an integer >= 1; got {trials!r}")
    if parallel is not None and parallel < 1:
        raise ConfigError(f"--parallel must be >= 1; got {parallel}")
    optuna = _optuna()
    out = Path(out)
    console = console or Console()
    params = baseline_params(request) if baseline else None  # refused before the folder is made
    study = open_study(out, request)
    if params is not None and baseline_trial(study) is None:
        study.enqueue_trial(params, user_attrs={BASELINE: True})
    parallel = parallel or getattr(backend, "workers", None) or 1
    active: list = []
    while True:
        # Fill the free places: first trials a stopped study left running, then new ones, so a
        # place freed by a pruned trial is used in the next round, not after the others end.
        taken = {t.number for t in active}
        left = [t for t in _resumed_trials(study) if t.number not in taken]
        todo = trials - len(ended(study)) - len(active) - len(left)
        while len(active) < parallel and left:
            active.append(left.pop(0))
        while len(active) < parallel and todo > 0:
            active.append(study.ask())
            todo -= 1
        if not active:
            break
        active = _run_round(out, study, request, active, backend, retries, console, live, objective_fn, optuna)
        write_trials_csv(out, study)
    write_trials_csv(out, study)
    return study


def _run_round(out, study, request, active, backend, retries, console, live, objective_fn, optuna) -> list:
    """Train each of ``active`` one segment further (to its next checkpoint), together on the
    backend; then score each, report it and prune. Returns the trials that go on."""
    frozen = {ft.number: ft for ft in study.get_trials(deepcopy=False)}
    reached = {t.number: max(frozen[t.number].intermediate_values, default=0) for t in active}  # resumed: > 0
    last = request.rungs[-1]
    for t in active:
        if reached[t.number] >= last:  # stopped between its last report and its tell: complete
            study.tell(t, frozen[t.number].intermediate_values[reached[t.number]])
    active = [t for t in active if reached[t.number] < last]
    if not active:
        return []
    target = {t.number: next(r for r in request.rungs if r > reached[t.number]) for t in active}
    settings = {t.number: trial_settings(request, t) for t in active}
    runs = {t.number: trial_runs(request, t.number) for t in active}
    cells = tuple(Cell(name, trial_config(request, settings[t.number], target[t.number], stage), settings[t.number])
                  for t in active for stage, name in runs[t.number])
    what = ", ".join(f"{name} to {target[t.number]}" for t in active for _, name in runs[t.number])
    grid = Experiment(f"study {out.name}", f"{request.algo} trials: {what} episodes", str(out / STUDY_FILE), cells)
    try:
        run_experiment(grid, out, backend=backend, retries=retries, force=True, console=console, live=live)
    except GridFailed as exc:
        console.print(f"[yellow]{escape(str(exc))}[/yellow]")
    going = []
    by_name = {cell.name: cell for cell in cells}
    for t in active:
        rung = target[t.number]
        names = [name for _, name in runs[t.number]]
        if not all(is_finished(out / name, by_name[name].config) for name in names):
            study.tell(t, state=optuna.trial.TrialState.FAIL)
            console.print(f"trial {t.number}: failed before {rung} episodes (see {escape(str(out / 'logs'))})")
            continue
        scored = [objective_fn(out / name, request) for name in names]
        value = float(np.mean([v for v, _ in scored]))
        if len(names) > 1:
            per_stage = dict(t.user_attrs.get(PER_STAGE) or {})
            per_stage[str(rung)] = {label: v for label, (v, _) in zip(request.labels, scored, strict=True)}
            t.set_user_attr(PER_STAGE, per_stage)
        t.report(value, rung)
        seeds = ["seeds " + " ".join(f"{v:.3f}" for v in per_seed) for _, per_seed in scored]
        if len(names) > 1:
            seeds = [f"{label} {v:.3f}: {text}" for label, (v, _), text in zip(request.labels, scored, seeds,
                                                                                strict=True)]
        line = f"trial {t.number}: {request.objective} {value:.3f} at {rung} episodes (" + "; ".join(seeds) + ")"
        if rung == request.rungs[-1]:
            study.tell(t, value)
            line += " -- complete"
        elif t.should_prune():
            line += f" -- pruned (median of finished trials {_median_at(study, rung):.3f})"
            study.tell(t, state=optuna.trial.TrialState.PRUNED)
        else:
            going.append(t)
        console.print(line)
    return going


# ----------------------------------------------------------------------------- the result


def preset_section(algo: str, settings: dict[str, Any]) -> str:
    """``settings`` (``section.key: value``) as a preset's section for ``algo`` (YAML), to
    paste under ``algo:`` in a preset file (src/morlnav/presets/*.yaml)."""
    nested: dict[str, dict[str, Any]] = {}
    for key, value in settings.items():
        section, _, name = key.partition(".")
        nested.setdefault(section, {})[name] = list(value) if isinstance(value, tuple) else value
    return yaml.safe_dump({algo: nested}, sort_keys=False, default_flow_style=None)


def set_options(settings: dict[str, Any]) -> str:
    """``settings`` as ``--set`` options for ``morlnav train`` / ``experiment`` settings."""
    def text(v):
        return json.dumps(list(v) if isinstance(v, tuple) else v, separators=(",", ":"))

    return " ".join(f"--set {shlex.quote(f'{k}={text(v)}')}" for k, v in settings.items())


def best(study) -> dict[str, Any] | None:
    """The best complete trial: ``{"number", "value", "settings", "per_checkpoint"}`` (None if none)."""
    optuna = _optuna()
    done = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
    if not done:
        return None
    t = max(done, key=lambda t: (t.value, -t.number))
    return {"number": t.number, "value": float(t.value), "settings": dict(t.user_attrs.get("settings", {})),
            "per_checkpoint": {int(k): float(v) for k, v in t.intermediate_values.items()},
            "per_stage": last_per_stage(t)}


def summary_lines(study, request: StudyRequest) -> list[str]:
    """What ``morlnav tune`` prints at the end: the counts, the best trial, its preset section."""
    trials = study.get_trials(deepcopy=False)
    counts: dict[str, int] = {}
    for t in trials:
        counts[t.state.name.lower()] = counts.get(t.state.name.lower(), 0) + 1
    several = len(request.stages) > 1
    lines = [f"study of {request.algo} on {stages_text(request.stages)}: "
             f"{len(trials)} trials (" + ", ".join(f"{n} {s}" for s, n in sorted(counts.items()))
             + f"), {len(request.seeds)} seeds x {request.episodes} episodes each"
             + (" on each stage" if several else "") + f", {request.objective} on {request.eval_episodes} suite "
             "episodes" + (" (the mean over the stages)" if several else "")]
    top = best(study)
    base = baseline_trial(study)
    if base is not None:
        if base.value is not None:
            at = f"{request.objective} {base.value:.3f}"
        elif base.intermediate_values:
            last = max(base.intermediate_values)
            at = (f"{base.state.name.lower()}, {request.objective} {base.intermediate_values[last]:.3f} at {last} "
                  "episodes")
        else:
            at = base.state.name.lower()
        lines.append(f"baseline (preset {request.preset}'s own values): trial {base.number}, {at}")
    if top is None:
        lines.append("no trial completed (all pruned or failed): nothing to recommend yet")
        return lines
    what = "multi-objective" if get_algorithm(request.algo).multi_objective else "single-objective"
    over = "" if base is None or base.value is None else f", {top['value'] - base.value:+.3f} over the baseline"
    if top["per_stage"]:
        over = ", " + ", ".join(f"{label} {v:.3f}" for label, v in top["per_stage"].items()) + over
    lines.append(f"best: trial {top['number']}, {request.objective} {top['value']:.3f} ({what}{over}); as a "
                 f"preset's section (it was measured over preset {request.preset}):")
    lines.append(preset_section(request.algo, top["settings"]).rstrip())
    lines.append(f"or: {set_options(top['settings'])}")
    return lines
