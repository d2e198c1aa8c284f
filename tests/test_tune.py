"""``morlnav tune``: a tiny study runs, prunes, resumes from its SQLite file (a trial that was
running when it stopped continues from its run's checkpoint), and prints a preset section
that --set and the presets accept; the search space's and the request's bad inputs."""

from __future__ import annotations

import csv
import math
import shlex
from pathlib import Path

import optuna
import pytest
import yaml
from typer.testing import CliRunner

from morlnav.cli.main import app
from morlnav.experiment import LocalBackend
from morlnav.runs import rundir
from morlnav.runs.config import ConfigError, apply_settings, build_config, load_preset, parse_set
from morlnav.tune import load_space, make_request, open_study, preset_section, run_study, set_options
from morlnav.tune.space import parse_space
from morlnav.tune.study import STUDY_FILE, baseline_params, round_value, summary_lines, trial_name

runner = CliRunner()

TINY = {"agent.warmup_steps": 50, "agent.batch_size": 32, "agent.buffer_size": 2000, "agent.hidden": [16, 16],
        "train.checkpoint_every": 2, "train.num_envs": 2, "train.chunk_steps": 200, "train.tensorboard": False}


def space_file(tmp_path: Path) -> Path:
    path = tmp_path / "space.yaml"
    path.write_text("agent.lr: {low: 1.0e-4, high: 1.0e-2, log: true}\nagent.tau: {choices: [0.005, 0.01]}\n")
    return path


def episodes_of(run_dir: Path) -> list[tuple[str, str]]:
    with (run_dir / "episodes.csv").open() as fh:
        return [(r["seed"], r["episode"]) for r in csv.DictReader(fh)]


def lr_score(run_dir: Path, request):
    """A scorer that is a known function of the trial's settings (1000 x its learning rate), so
    which trial the median rule prunes is known; the real one is the suite (the CLI test)."""
    lr = rundir.read_config(run_dir).agent.lr
    return 1000 * lr, [1000 * lr] * len(request.seeds)


class Interrupted(Exception):
    pass


def test_study_runs_prunes_and_resumes(tmp_path):
    out = tmp_path / "study"
    request = make_request("td3", "empty", seeds=2, episodes=4, checkpoints=2, eval_episodes=2,
                           space=space_file(tmp_path), settings=TINY, startup=1)
    assert request.rungs == [2, 4]
    study = open_study(out, request)
    study.enqueue_trial({"agent.lr": 1e-3, "agent.tau": 0.005})  # finishes: 1.0 at 2 episodes
    study.enqueue_trial({"agent.lr": 1e-4, "agent.tau": 0.01})  # 0.1 < the median 1.0: pruned at 2 episodes
    study = run_study(out, request, 2, backend=LocalBackend(1), live=False, objective_fn=lr_score)
    t0, t1 = study.trials
    assert t0.state == optuna.trial.TrialState.COMPLETE and t0.value == pytest.approx(1.0)
    assert t0.intermediate_values == {2: pytest.approx(1.0), 4: pytest.approx(1.0)}
    assert t1.state == optuna.trial.TrialState.PRUNED and t1.intermediate_values == {2: pytest.approx(0.1)}
    assert len(episodes_of(out / trial_name(0))) == 2 * 4  # two seeds x 4 episodes
    assert len(episodes_of(out / trial_name(1))) == 2 * 2  # stopped at the checkpoint that pruned it
    rows = list(csv.DictReader((out / "trials.csv").open()))
    assert [(r["trial"], r["state"], r["at_2"]) for r in rows] == [("0", "complete", "1.0000"),
                                                                  ("1", "pruned", "0.1000")]

    # A third trial is stopped after its first segment is trained, before it is scored ...
    def stop_on_trial_2(run_dir, req):
        if run_dir.name == trial_name(2):
            raise Interrupted
        return lr_score(run_dir, req)

    before = {n: episodes_of(out / trial_name(n)) for n in (0, 1)}
    with pytest.raises(Interrupted):
        run_study(out, request, 3, backend=LocalBackend(1), live=False, objective_fn=stop_on_trial_2)
    stored = optuna.load_study(study_name="morlnav", storage=f"sqlite:///{out / STUDY_FILE}")
    assert [t.state for t in stored.trials][2] == optuna.trial.TrialState.RUNNING
    settings = stored.trials[2].user_attrs["settings"]
    # ... and the same request again continues it (the same trial, its settings, its run resumed).
    study = run_study(out, request, 3, backend=LocalBackend(1), live=False, objective_fn=lr_score)
    assert len(study.trials) == 3
    t2 = study.trials[2]
    assert t2.state == optuna.trial.TrialState.COMPLETE and t2.user_attrs["settings"] == settings
    assert set(t2.intermediate_values) == {2, 4}
    got = episodes_of(out / trial_name(2))
    assert sorted(got) == sorted({(str(s), str(e)) for s in (0, 1) for e in range(1, 5)})  # each exactly once
    assert {n: episodes_of(out / trial_name(n)) for n in (0, 1)} == before  # the others untouched
    # Finished: the same request again trains nothing.
    study = run_study(out, request, 3, backend=LocalBackend(1), live=False, objective_fn=lr_score)
    assert len(study.trials) == 3


def stage_lr_score(run_dir: Path, request):
    """lr_score, plus 0.2 on the stage ``static``: a trial's value on two stages is known."""
    value, per_seed = lr_score(run_dir, request)
    bonus = 0.2 if rundir.read_config(run_dir).env.stage == "static" else 0.0
    return value + bonus, [v + bonus for v in per_seed]


def test_a_study_on_two_stages_trains_each_trial_on_both_and_scores_the_mean(tmp_path):
    out = tmp_path / "study"
    request = make_request("td3", "empty,static", seeds=1, episodes=2, checkpoints=1, eval_episodes=2,
                           space=space_file(tmp_path), settings=TINY, startup=1)
    assert request.stages == ("empty", "static") and request.labels == ["empty", "static"]
    study = open_study(out, request)
    study.enqueue_trial({"agent.lr": 1e-3, "agent.tau": 0.005})
    study = run_study(out, request, 1, backend=LocalBackend(2), live=False, objective_fn=stage_lr_score)
    (t0,) = study.trials
    # empty: 1000 x 0.001 = 1.0; static: 1.0 + 0.2 = 1.2; the trial's value: their mean, 1.1
    assert t0.state == optuna.trial.TrialState.COMPLETE and t0.value == pytest.approx(1.1)
    for stage in ("empty", "static"):
        run = out / trial_name(0, stage)
        assert rundir.read_config(run).env.stage == stage and len(episodes_of(run)) == 2
    assert not (out / trial_name(0)).exists()
    rows = list(csv.DictReader((out / "trials.csv").open()))
    assert [(r["value"], r["value_empty"], r["value_static"]) for r in rows] == [("1.1000", "1.0000", "1.2000")]
    lines = summary_lines(study, request)
    assert lines[0].startswith("study of td3 on stages empty + static: 1 trials (1 complete)")
    assert "(the mean over the stages)" in lines[0]
    assert "best: trial 0, success 1.100 (single-objective, empty 1.000, static 1.200)" in lines[1]
    # The same folder for one of the stages alone is another study.
    with pytest.raises(ConfigError, match="is a study of td3 on stages empty [+] static; this asks for td3 on stage "
                                          "empty"):
        open_study(out, make_request("td3", "empty", seeds=1, episodes=2, checkpoints=1, eval_episodes=2,
                                     space=space_file(tmp_path), settings=TINY, startup=1))


def test_bad_stage_lists_are_refused_naming_them(tmp_path):
    space = space_file(tmp_path)
    with pytest.raises(ConfigError, match="--stage names B twice: each stage once"):
        make_request("td3", "B,A,B", space=space)
    with pytest.raises(ConfigError, match="--stage must name one stage or several"):
        make_request("td3", "B,", space=space)
    with pytest.raises(ConfigError, match="nope"):
        make_request("td3", "B,nope", space=space)
    res = runner.invoke(app, ["tune", "--algo", "td3", "--stage", "B,B", "--out", str(tmp_path / "s"), "--trials",
                              "1"])
    assert res.exit_code != 0 and "--stage names B twice" in res.output and not (tmp_path / "s").exists()


def test_a_pruned_trials_place_goes_to_a_new_trial_in_the_next_round(tmp_path, monkeypatch):
    import morlnav.tune.study as study_module

    rounds = []

    def recording(grid, out, **kwargs):
        rounds.append([(c.name, c.config.episodes) for c in grid.cells])
        return run_experiment(grid, out, **kwargs)

    run_experiment = study_module.run_experiment
    monkeypatch.setattr(study_module, "run_experiment", recording)
    out = tmp_path / "study"
    request = make_request("td3", "empty", seeds=1, episodes=4, checkpoints=2, eval_episodes=2,
                           space=space_file(tmp_path), settings=TINY, startup=1)
    study = open_study(out, request)
    for lr in (1e-3, 2e-3, 1e-4, 3e-3, 4e-3):  # scores 1, 2, 0.1 (below the median 1.5: pruned at 2), 3, 4
        study.enqueue_trial({"agent.lr": lr, "agent.tau": 0.005})
    study = run_study(out, request, 5, backend=LocalBackend(2), live=False, objective_fn=lr_score)
    names = [trial_name(n) for n in range(5)]
    assert rounds == [[(names[0], 2), (names[1], 2)], [(names[0], 4), (names[1], 4)],
                      [(names[2], 2), (names[3], 2)],
                      [(names[3], 4), (names[4], 2)],  # trial 2's place, freed at 2 episodes, goes to trial 4
                      [(names[4], 4)]]
    assert [t.state.name for t in study.trials] == ["COMPLETE", "COMPLETE", "PRUNED", "COMPLETE", "COMPLETE"]


def test_the_baseline_trial_runs_the_presets_own_values_once(tmp_path):
    out = tmp_path / "study"
    request = make_request("td3", "empty", seeds=1, episodes=2, checkpoints=1, eval_episodes=2,
                           space=space_file(tmp_path), settings=TINY, startup=1)
    assert baseline_params(request) == {"agent.lr": 0.0003, "agent.tau": 0.005}  # tuned's TD3
    study = run_study(out, request, 2, backend=LocalBackend(1), live=False, objective_fn=lr_score, baseline=True)
    t0, t1 = study.trials
    assert t0.user_attrs["baseline"] is True and "baseline" not in t1.user_attrs
    assert {k: t0.user_attrs["settings"][k] for k in ("agent.lr", "agent.tau")} == {"agent.lr": 0.0003,
                                                                                   "agent.tau": 0.005}
    assert rundir.read_config(out / trial_name(0)).agent.lr == 0.0003
    assert t0.value == pytest.approx(0.3)  # 1000 x lr
    rows = list(csv.DictReader((out / "trials.csv").open()))
    assert [(r["trial"], r["baseline"]) for r in rows] == [("0", "yes"), ("1", "")]
    # Resumed with --baseline again: the study has its baseline, so nothing is queued or trained.
    study = run_study(out, request, 2, backend=LocalBackend(1), live=False, objective_fn=lr_score, baseline=True)
    assert len(study.trials) == 2
    lines = summary_lines(study, request)
    assert "baseline (preset tuned's own values): trial 0, success 0.300" in lines
    top = max(t.value for t in study.trials)
    assert f"{top - 0.3:+.3f} over the baseline" in "\n".join(lines)


def test_a_baseline_outside_the_space_is_refused(tmp_path):
    narrow = tmp_path / "narrow.yaml"
    narrow.write_text("agent.lr: {low: 1.0e-3, high: 1.0e-2, log: true}\n")
    with pytest.raises(ConfigError, match=r"--baseline: preset tuned's agent.lr 0.0003 lies outside the space's "
                                          r"range 0.001..0.01: widen it"):
        baseline_params(make_request("td3", "empty", space=narrow))
    choices = tmp_path / "choices.yaml"
    choices.write_text("agent.tau: {choices: [0.01, 0.02]}\n")
    with pytest.raises(ConfigError, match=r"--baseline: preset tuned's agent.tau 0.005 is not one of the space's "
                                          r"choices \[0.01, 0.02\]"):
        baseline_params(make_request("td3", "empty", space=choices))
    out = tmp_path / "s"
    res = runner.invoke(app, ["tune", "--algo", "td3", "--stage", "empty", "--out", str(out), "--trials", "1",
                              "--space", str(narrow), "--baseline"])
    assert res.exit_code == 2 and "--baseline: preset tuned's agent.lr 0.0003 lies outside" in res.output
    assert not out.exists()  # refused before the study's folder is made


def test_cli_study_prints_a_preset_section_that_set_and_presets_accept(tmp_path):
    out = tmp_path / "study"
    args = ["tune", "--algo", "td3", "--stage", "empty", "--out", str(out), "--trials", "1", "--seeds", "2",
            "--episodes", "2", "--checkpoints", "1", "--eval-episodes", "2", "--space", str(space_file(tmp_path)),
            "--parallel", "1", *[a for k, v in TINY.items() for a in ("--set", f"{k}={v}")]]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    text = res.output
    assert "best: trial 0, success" in text
    section = text[text.index("\ntd3:") + 1:text.index("\nor: ")]
    preset = yaml.safe_load(section)
    drawn = optuna.load_study(study_name="morlnav", storage=f"sqlite:///{out / STUDY_FILE}").trials[0]
    settings = drawn.user_attrs["settings"]
    assert math.isclose(preset["td3"]["agent"]["lr"], settings["agent.lr"])
    # The section is a preset's: merged over the tuned preset's td3 section, it builds the trial's config.
    sections = {"env": {}, "agent": {}, "train": {}}
    apply_settings("td3", sections, {f"{s}.{k}": v for s, keys in preset["td3"].items() for k, v in keys.items()})
    assert set(preset["td3"]) <= set(load_preset("tuned")["td3"]) | {"train"}
    from_section = build_config("td3", "empty", settings={f"{s}.{k}": v for s, keys in preset["td3"].items()
                                                          for k, v in keys.items()})
    # ... and the --set line gives the same config.
    line = text[text.index("\nor: ") + 5:].strip().splitlines()[0]
    parts = shlex.split(line)
    from_set = build_config("td3", "empty", settings=parse_set(parts[1::2]))
    assert parts[::2] == ["--set"] * (len(parts) // 2)
    assert from_set == from_section
    assert from_set.agent.lr == settings["agent.lr"] and from_set.agent.hidden == (16, 16)
    assert (out / STUDY_FILE).is_file() and (out / trial_name(0) / "config.yaml").is_file()


def test_preset_section_and_set_options_round_trip():
    settings = {"agent.lr": 0.00123, "agent.hidden": (256, 256), "train.num_envs": 16, "agent.double_dqn": True}
    section = yaml.safe_load(preset_section("dqn", settings))
    assert section == {"dqn": {"agent": {"lr": 0.00123, "hidden": [256, 256], "double_dqn": True},
                               "train": {"num_envs": 16}}}
    parsed = parse_set(shlex.split(set_options(settings))[1::2])
    assert parsed == {"agent.lr": 0.00123, "agent.hidden": [256, 256], "train.num_envs": 16,
                      "agent.double_dqn": True}


def test_drawn_floats_are_rounded_inside_the_range():
    (lr,) = parse_space("td3", {"agent.lr": {"low": 3e-4, "high": 3e-3, "log": True}}, "test")
    assert round_value(lr, 0.00123456) == 0.00123
    assert round_value(lr, 0.0029996) == 0.003
    assert round_value(lr, 0.000300049) == 0.0003
    (n,) = parse_space("td3", {"agent.policy_delay": {"low": 1, "high": 4}}, "test")
    assert n.integer and round_value(n, 3) == 3


def test_shipped_spaces_load_for_every_algorithm():
    from morlnav.agents import ALGORITHMS

    for algo in ALGORITHMS:
        dims = load_space(algo)
        assert dims and all("." in d.key for d in dims)


@pytest.mark.parametrize("text, message", [
    ("agent.lrr: {low: 0.001, high: 0.01}", "unknown setting 'agent.lrr'"),
    ("agent.eps_decay: {low: 0.99, high: 0.999}", "'agent.eps_decay' is not a setting of td3"),
    ("agent.lr: {low: 0.01, high: 0.001}", "agent.lr has an empty range (low 0.01 >= high 0.001)"),
    ("agent.lr: {low: 0.01, high: 0.01}", "agent.lr has an empty range"),
    ("agent.hidden: {choices: []}", "agent.hidden has no choices"),
    ("agent.lr: {low: -1.0, high: 0.001}", "agent.lr: -1.0 is not a value it takes"),
    ("agent.critic_loss: {choices: [mse, l1]}", "agent.critic_loss: 'l1' is not a value it takes"),
    ("agent.lr: {low: 0.0001, high: 0.01, log: true, step: 0.001}", "a log range needs low > 0 and no step"),
    ("agent.lr: {low: 0.0001, hi: 0.01}", "unknown field(s) hi"),
    ("{}", "the search space is empty"),
])
def test_bad_search_space_names_the_setting(tmp_path, text, message):
    path = tmp_path / "space.yaml"
    path.write_text(text + "\n")
    with pytest.raises(ConfigError) as info:
        make_request("td3", "empty", space=path)
    assert message in str(info.value) and str(path) in str(info.value)
    assert "\n" not in str(info.value)


def test_bad_requests(tmp_path):
    space = space_file(tmp_path)
    res = runner.invoke(app, ["tune", "--algo", "td3", "--out", str(tmp_path / "s"), "--trials", "0"])
    assert res.exit_code == 2 and "--trials must be >= 1, got 0" in res.output
    assert not (tmp_path / "s").exists()
    for kwargs, message in [({"seeds": 0}, "--seeds must be an integer >= 1"),
                            ({"checkpoints": 9, "episodes": 4}, "--checkpoints 9 is more than --episodes 4"),
                            ({"objective": "hypervolume"}, "--objective hypervolume is for a multi-objective"),
                            ({"settings": {"agent.lr": 0.001}}, "agent.lr is both fixed by --set and in the search")]:
        with pytest.raises(ConfigError, match=message.replace("+", r"\+")):
            make_request("td3", "empty", space=space, **kwargs)
    with pytest.raises(ConfigError, match="--trials must be an integer >= 1"):
        run_study(tmp_path / "s", make_request("td3", "empty", space=space), 0)


def test_a_study_of_another_algorithm_or_stage_is_refused(tmp_path):
    out = tmp_path / "study"
    space = space_file(tmp_path)
    study = open_study(out, make_request("td3", "empty", seeds=2, space=space))
    study.enqueue_trial({"agent.lr": 1e-3, "agent.tau": 0.005})
    with pytest.raises(ConfigError, match=r"is a study of td3 on stage empty; this asks for ddpg on stage empty"):
        open_study(out, make_request("ddpg", "empty", seeds=2, space=space))
    with pytest.raises(ConfigError, match=r"is a study of td3 on stage empty; this asks for td3 on stage A"):
        open_study(out, make_request("td3", "A", seeds=2, space=space))
    with pytest.raises(ConfigError, match=r"started with other options .*seeds: \[0, 1\] vs \[0, 1, 2\]"):
        open_study(out, make_request("td3", "empty", seeds=3, space=space))
    assert len(open_study(out, make_request("td3", "empty", seeds=2, space=space)).trials) == 1  # kept
    (tmp_path / "exp").mkdir()
    (tmp_path / "exp" / "experiment.yaml").write_text("{}\n")
    with pytest.raises(ConfigError, match="holds an experiment .*not a study"):
        open_study(tmp_path / "exp", make_request("td3", "empty", seeds=2, space=space))
