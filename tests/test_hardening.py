"""Bad input, as a hostile but realistic user gives it: every request checked before anything
is written, one writer per run directory, no silent restart or loss, a run that remembers
its world, nothing unbounded, finite numbers only, one error path in the CLI, and outputs
that never collide or mislabel. One test per property, several cases each."""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import jax
import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

import morlnav
from morlnav import api
from morlnav.cli.main import app
from morlnav.runs import RunLock, RunLockedError, read_config
from morlnav.runs import checkpoint as ckpt
from morlnav.sim import core
from morlnav.sim.stage import StageError, load_stage

cli = CliRunner()
TINY = {"agent.hidden": [8, 8], "agent.buffer_size": 300, "agent.batch_size": 8, "agent.warmup_steps": 30,
        "env.timeout": 3.0, "train.tensorboard": False, "train.checkpoint_every": 2, "train.chunk_steps": 32,
        "train.keep_checkpoints": 3}
STAGE = "static"


def cfg_of(episodes: int = 6, seeds=(0,), stage: str = STAGE, **extra):
    return api.build_config("td3", stage, episodes=episodes, seeds=list(seeds), settings={**TINY, **extra})


def train_args(out: Path, episodes: int = 6, stage: str = STAGE, extra=(), settings=None) -> list[str]:
    args = ["train", "--algo", "td3", "--stage", stage, "--episodes", str(episodes), "--no-progress",
            "--out", str(out)]
    for k, v in (settings or TINY).items():
        args += ["--set", f"{k}={json.dumps(v)}"]
    return args + list(extra)


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def rows(run: Path) -> list[dict[str, str]]:
    with open(run / "episodes.csv", newline="") as f:
        return [{k: v for k, v in r.items() if k != "wall_seconds"} for r in csv.DictReader(f)]


def one_line_error(res, *needles: str) -> str:
    assert res.exit_code == 2, res.output
    err = res.stderr.strip()
    assert err.startswith("error: ") and len(err.splitlines()) == 1, err
    assert "Traceback" not in res.output
    for needle in needles:
        assert needle in err, err
    return err


def warnings_of(res) -> list[str]:
    return [line for line in res.stderr.splitlines() if line.startswith("warning: ")]


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    """TD3, 6 then 8 episodes straight: what every repaired or recovered run must equal."""
    root = tmp_path_factory.mktemp("straight")
    six = api.train(cfg_of(6), root / "six", progress=False)
    eight = api.train(cfg_of(8), root / "eight", progress=False)
    return six, eight


@pytest.fixture
def run(straight, tmp_path):
    """A copy of the 6-episode run (checkpoints after 2, 4 and 6)."""
    copy = tmp_path / "run"
    shutil.copytree(straight[0], copy)
    return copy


def bad_stage(tmp_path: Path, name: str, **fields) -> Path:
    data = {"name": name, "arena_half_width": 2.35, **fields}
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


# ----------------------------------------------------------------------------- 1. check, then touch the disk


def test_force_with_a_bad_request_leaves_the_old_run_as_it_was(run, tmp_path):
    before = snapshot(run)
    malformed = tmp_path / "malformed.yaml"
    malformed.write_text("name: [unclosed\n")
    cases = [
        (["--stage", str(malformed)], "malformed.yaml"),
        (["--stage", str(bad_stage(tmp_path, "tiny", arena_half_width=0.3))], "tiny.yaml"),
        (["--set", "env.lidar_noise=-1"], "env.lidar_noise"),
        (["--seed", str(2**31)], "seeds"),
        (["--set", "agent.lr=inf"], "agent.lr"),
        (["--set", "agent.buffer_size=2000000000"], "agent.buffer_size"),  # 700+ GiB of replay
        (["--preset", "fast"], "fast"),
        (["--set", "agent.eps_decay=0.5"], "not a setting of td3"),
    ]
    for extra, needle in cases:
        args = train_args(run)
        if extra[0] == "--stage":
            args[args.index("--stage") + 1] = extra[1]
            extra = []
        res = cli.invoke(app, [*args, *extra, "--force"])
        one_line_error(res, needle)
        assert snapshot(run) == before, extra


def test_every_command_checks_its_request_before_it_writes(run, tmp_path):
    out = tmp_path / "out"
    cases = [
        (["eval", str(run), "--json", str(out / "e.txt")], ".json"),
        (["eval", str(run), "--render", str(out / "e.avi")], ".gif or .mp4"),
        (["eval", str(run), "--episodes", "0"], "episodes"),
        (["eval", str(run), "--weights", "safety"], "single-objective"),
        (["eval", str(run), "--stage", "nowhere"], "nowhere"),
        (["eval", str(run), "--weights-grid", "40", "--episodes", "100"], "limit is 200,000"),
        (["eval", str(tmp_path / "no-run")], "no config.yaml"),
        (["compare", str(run), "--csv", str(out / "c.json")], ".csv"),
        (["compare", str(run), "--preferences", "bold"], "bold"),
        (["compare", str(run), str(tmp_path / "no-run")], "no config.yaml"),
        (["plot", str(run), str(tmp_path / "no-run"), "--out", str(out)], "no-run"),
        (["plot", str(run), "--window", "0", "--out", str(out)], "--window"),
        (["pareto", str(run), "--out", str(out)], "single-objective"),
        (["render", "--out", str(out / "r.avi")], ".avi"),
        (["render", "--stage", "nowhere", "--out", str(out / "r.gif")], "nowhere"),
        (["render", "--seed", "-1", "--out", str(out / "r.gif")], "--seed"),
        (["stages", "--size", "5", "--out", str(out)], "--size"),
    ]
    before = snapshot(run)
    for args, needle in cases:
        one_line_error(cli.invoke(app, args), needle)
        assert not out.exists(), args
    assert snapshot(run) == before


# ----------------------------------------------------------------------------- 2. one writer per run directory


def test_a_held_lock_refuses_a_second_writer_naming_the_holder(run):
    before = snapshot(run)
    with RunLock(run) as lock:
        assert str(os.getpid()) in lock.holder()
        with pytest.raises(RunLockedError, match=f"in use by another training process \\(pid {os.getpid()}"):
            api.train(cfg_of(8), run, resume=True, progress=False)
        res = cli.invoke(app, [*train_args(run, 8), "--resume"])
        one_line_error(res, "in use", f"pid {os.getpid()}")
        res = cli.invoke(app, [*train_args(run, 8), "--force"])  # --force does not delete under a holder
        one_line_error(res, "in use")
    assert not (run / ".lock").exists()  # released and removed
    assert snapshot(run) == before


def test_two_processes_one_run_directory(run, straight, tmp_path):
    """A training process holds the lock; a second one refuses, naming it; the first is
    killed; the lock goes with it and a resume completes the run exactly."""
    code = textwrap.dedent(f"""
        from morlnav import api
        cfg = api.build_config("td3", {STAGE!r}, episodes=2000, seeds=[0], settings={TINY!r})
        api.train(cfg, {str(run)!r}, resume=True, progress=False)
    """)
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while not (run / ".lock").exists() or str(proc.pid) not in (run / ".lock").read_text(errors="replace"):
            assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
            assert time.monotonic() < deadline, "the training process never took the lock"
            time.sleep(0.05)
        res = cli.invoke(app, [*train_args(run, 2000), "--resume"])
        one_line_error(res, "in use by another training process", f"pid {proc.pid}")
        res = cli.invoke(app, [*train_args(run, 2000), "--force"])
        one_line_error(res, f"pid {proc.pid}")
        assert (run / "config.yaml").exists()
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
    api.train(cfg_of(8), run, resume=True, progress=False)  # the kernel released the lock with the process
    got = rows(run)
    assert len({(r["seed"], r["episode"]) for r in got}) == len(got)
    assert got[:8] == rows(straight[1])


# ----------------------------------------------------------------------------- 3. no silent restart, no silent loss


def test_missing_latest_json_recovers_from_the_newest_checkpoint_that_verifies(run, straight):
    (run / "checkpoints" / "latest.json").unlink()
    newest = run / "checkpoints" / "ckpt-00000006.npz"
    newest.write_bytes(newest.read_bytes()[:-100])  # and the newest is damaged: the one before answers
    res = cli.invoke(app, [*train_args(run, 8), "--resume"])
    assert res.exit_code == 0, res.output
    (warning,) = warnings_of(res)
    assert "latest.json is missing" in warning and "ckpt-00000004.npz" in warning
    assert "ckpt-00000006.npz did not verify" in warning
    assert rows(run) == rows(straight[1])


def test_no_checkpoint_that_verifies_is_refused_and_nothing_changes(run):
    (run / "checkpoints" / "latest.json").unlink()
    for p in (run / "checkpoints").glob("ckpt-*.npz"):
        p.write_bytes(b"garbage")
    before = snapshot(run)
    one_line_error(cli.invoke(app, [*train_args(run, 8), "--resume"]), "no checkpoint", "verifies", "--force")
    shutil.rmtree(run / "checkpoints")
    one_line_error(cli.invoke(app, [*train_args(run, 8), "--resume"]), "logged episodes but no checkpoint")
    assert {k: v for k, v in snapshot(run).items() if not k.startswith("checkpoints")} == {
        k: v for k, v in before.items() if not k.startswith("checkpoints")}


def test_a_log_cut_short_resumes_from_an_older_checkpoint_or_is_refused(run, straight):
    log = run / "episodes.csv"
    text = log.read_text()
    log.write_text(text[: len(text) - 7])  # the last row (episode 6) cut in its last number
    res = cli.invoke(app, [*train_args(run, 8), "--resume"])
    assert res.exit_code == 0, res.output
    (warning,) = warnings_of(res)
    assert "episodes.csv holds episodes 1..5 only" in warning and "ckpt-00000004.npz" in warning
    assert rows(run) == rows(straight[1])  # repaired: no gap, no duplicate

    header, first, *_ = log.read_text().splitlines()
    log.write_text(f"{header}\n{first}\n")  # episode 1 only: older than every checkpoint kept
    before = snapshot(run)
    one_line_error(cli.invoke(app, [*train_args(run, 10), "--resume"]), "episodes.csv holds episodes 1..1 only")
    assert snapshot(run) == before


def test_resume_refuses_no_run_and_fewer_episodes(run, tmp_path):
    nothing = tmp_path / "nothing"
    one_line_error(cli.invoke(app, [*train_args(nothing), "--resume"]), "no config.yaml")
    assert not nothing.exists()
    before = snapshot(run)
    one_line_error(cli.invoke(app, [*train_args(run, 4), "--resume"]), "6 episodes done", "--episodes 4")
    assert snapshot(run) == before
    res = cli.invoke(app, [*train_args(run, 6), "--resume"])  # exactly done: nothing to do
    assert res.exit_code == 0 and snapshot(run) == before


def test_resume_may_keep_another_number_of_checkpoints_and_nothing_else_changes(run, straight):
    one_line_error(cli.invoke(app, [*train_args(run, 8, settings={**TINY, "agent.lr": 0.01}), "--resume"]),
                   "agent.lr")  # a learning setting: refused, as before
    res = cli.invoke(app, [*train_args(run, 8, settings={**TINY, "train.keep_checkpoints": 1}), "--resume"])
    assert res.exit_code == 0, res.output
    assert rows(run) == rows(straight[1])  # the same run as the one that never stopped
    assert read_config(run).train.keep_checkpoints == 1
    assert sorted(p.name for p in (run / "checkpoints").glob("ckpt-*.npz")) == ["ckpt-00000008.npz"]
    assert len(list((run / "policies").iterdir())) == 1
    res = cli.invoke(app, [*train_args(run, 10), "--resume"])  # and back to 3: the saves from now on are kept
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in (run / "checkpoints").glob("ckpt-*.npz")) == ["ckpt-00000008.npz",
                                                                                 "ckpt-00000010.npz"]


def test_demo_never_replaces_what_it_did_not_make(run, tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("mine")
    one_line_error(cli.invoke(app, ["demo", "--out", str(mine), "--episodes", "1"]), "demo did not write")
    assert [p.name for p in mine.iterdir()] == ["notes.txt"]
    holder = tmp_path / "holder"
    shutil.copytree(run, holder / "run")
    before = snapshot(holder)
    one_line_error(cli.invoke(app, ["demo", "--out", str(holder), "--episodes", "1"]), "demo did not write")
    assert snapshot(holder) == before


# ----------------------------------------------------------------------------- 4. a run remembers its world


def test_a_run_remembers_its_stage_file(tmp_path, monkeypatch):
    stage = yaml.safe_load((Path(morlnav.__file__).parent / "stages" / "static.yaml").read_text())
    stage["name"] = "mine"
    (tmp_path / "worlds").mkdir()
    (tmp_path / "worlds" / "mine.yaml").write_text(yaml.safe_dump(stage))
    monkeypatch.chdir(tmp_path)
    res = cli.invoke(app, train_args(Path("run"), 2, stage="worlds/mine.yaml"))
    assert res.exit_code == 0, res.output
    cfg = read_config(tmp_path / "run")
    assert cfg.env.stage == str(tmp_path / "worlds" / "mine.yaml") and len(cfg.stage_sha256) == 64

    monkeypatch.chdir(tmp_path / "worlds")  # a relative path of another folder: the run knows its file
    res = cli.invoke(app, ["eval", str(tmp_path / "run"), "--episodes", "2"])
    assert res.exit_code == 0 and not warnings_of(res), res.output

    stage["static_boxes"][0]["center"] = [1.0, 0.6]  # the world moves
    (tmp_path / "worlds" / "mine.yaml").write_text(yaml.safe_dump(stage))
    before = snapshot(tmp_path / "run")
    res = cli.invoke(app, [*train_args(tmp_path / "run", 4, stage=str(tmp_path / "worlds" / "mine.yaml")),
                           "--resume"])
    one_line_error(res, "mine.yaml", "has changed since the run started")
    assert snapshot(tmp_path / "run") == before
    res = cli.invoke(app, ["eval", str(tmp_path / "run"), "--episodes", "2"])
    assert res.exit_code == 0 and "has changed since it was trained" in warnings_of(res)[0]


# ----------------------------------------------------------------------------- 5. nothing unbounded


def test_a_stage_without_room_fails_when_loaded_within_seconds(tmp_path):
    tiny = bad_stage(tmp_path, "tiny", arena_half_width=0.3)
    covered = bad_stage(tmp_path, "covered", static_boxes=[{"center": [0.0, 0.0], "half_size": [2.2, 2.2]}])
    sliver = bad_stage(tmp_path, "sliver", arena_half_width=0.6)  # starts exist, but no goal 1 m away
    for path in (tiny, covered, sliver):
        t0 = time.monotonic()
        with pytest.raises(StageError, match=path.name):
            load_stage(path)
        with pytest.raises(StageError, match="cannot hold a start and a goal|too small"):
            morlnav.NavEnv(path)
        assert time.monotonic() - t0 < 5
    t0 = time.monotonic()
    one_line_error(cli.invoke(app, ["train", "--algo", "td3", "--stage", str(covered), "--out", str(tmp_path / "r"),
                                    "--no-progress"]), "covered.yaml")
    one_line_error(cli.invoke(app, ["render", "--stage", str(tiny), "--out", str(tmp_path / "r.gif")]), "tiny.yaml")
    assert time.monotonic() - t0 < 30 and not (tmp_path / "r").exists()


def test_the_reset_search_is_bounded_and_falls_back_to_a_valid_pair():
    params = morlnav.make_params("B", lidar_noise=0.0)
    hopeless = dataclasses.replace(params, start_mover_margin=100.0)  # no start is ever 100 m from a mover
    t0 = time.monotonic()
    _, state = jax.jit(lambda k: core.reset(k, hopeless))(jax.random.key(3))
    assert time.monotonic() - t0 < 60
    np.testing.assert_allclose(np.asarray(state.pos), hopeless.fallback_start)
    np.testing.assert_allclose(np.asarray(state.goal), hopeless.fallback_goal)
    start, goal = (np.asarray(p, np.float32) for p in (hopeless.fallback_start, hopeless.fallback_goal))
    assert np.linalg.norm(goal - start) >= params.min_goal_distance
    for p in (start, goal):
        assert float(core.static_clearance(params, p)) >= params.start_static_margin
    _, usual = core.reset(jax.random.key(3), params)  # the usual case is untouched
    assert not np.allclose(np.asarray(usual.pos), start)


@pytest.mark.parametrize(("args", "needles"), [
    (["--set", "env.dt=10"], ["env.dt", "<= 7.27"]),
    (["--set", "env.timeout=3000"], ["env.timeout / env.dt", "20000"]),
    (["--set", "train.pareto_every=2", "--algo", "mo-td3", "--set", "train.pareto_grid=40"],
     ["train.pareto_grid", "limit is 200,000"]),
    (["--set", "train.chunk_steps=1000000"], ["train.chunk_steps", "<= 100000"]),
])
def test_requests_that_would_run_for_hours_are_refused_with_the_limit(args, needles, tmp_path):
    base = ["train", "--algo", "td3", "--stage", "empty", "--out", str(tmp_path / "r"), "--no-progress"]
    if "--algo" in args:
        i = args.index("--algo")
        base[base.index("--algo") + 1] = args[i + 1]
        args = args[:i] + args[i + 2:]
    one_line_error(cli.invoke(app, [*base, *args]), *needles)
    with pytest.raises(ValueError, match="dt must be <="):
        morlnav.make_params("empty", dt=10.0)


# ----------------------------------------------------------------------------- 6. finite numbers only


@pytest.mark.parametrize(("options", "needle"), [
    ({"start": [float("nan"), 0.0]}, "'start' must be finite"),
    ({"goal": [0.0, float("inf")]}, "'goal' must be finite"),
    ({"start": [1e40, 0.0]}, "'start' must be finite"),
    ({"heading": float("nan")}, "'heading' must be finite"),
    ({"start": [2.5, 0.0]}, "'start' = [2.5, 0.0] is outside the arena"),
    ({"goal": [0.2, -0.1]}, "'goal' = [0.2, -0.1] is inside a static box"),
    ({"start": [1.1, 0.6]}, "'start' = [1.1, 0.6] is inside a static box"),
    ({"start": [1.0]}, "'start' must be (x, y)"),
    ({"start": "here"}, "'start' must be (x, y)"),
])
def test_reset_options_are_checked(options, needle):
    env = morlnav.NavEnv("static", lidar_noise=0.0)
    with pytest.raises(ValueError) as info:
        env.reset(seed=0, options=options)
    assert needle in str(info.value)
    obs, _ = env.reset(seed=0, options={"start": [-1.5, -1.5], "goal": [1.5, 1.5]})
    assert np.isfinite(obs).all()


def test_mover_phases_and_seeds_are_checked():
    env = morlnav.NavEnv("B")
    for phase, needle in (([0.0] * 5, "one value per mover (6)"), ([float("nan")] * 6, "finite")):
        with pytest.raises(ValueError, match=needle.replace("(", r"\(").replace(")", r"\)")):
            env.reset(seed=0, options={"mover_phase": phase})
    for seed in (-1, 2**64, 1.5):
        with pytest.raises(ValueError, match=r"seed must be an integer in \[0, 2\*\*63 - 1\]"):
            env.reset(seed=seed)
    vec = morlnav.NavVectorEnv(2, "B")
    with pytest.raises(ValueError, match="seed must be"):
        vec.reset(seed=2**63 - 1)  # its second sub-env would be 2**63


@pytest.mark.parametrize(("args", "needle"), [
    (["--seeds", "0,2147483648"], "[0, 2147483647]"),
    (["--seeds", "0,-1"], "[0, 2147483647]"),
    (["--set", "agent.lr=1e400"], "agent.lr must be a finite number"),
    (["--set", "agent.gamma=nan"], "agent.gamma must be a finite number"),
    (["--set", "env.dt=-inf"], "env.dt must be a finite number"),
    (["--set", "agent.warmup_steps=-5"], "agent.warmup_steps must be >= 0"),
])
def test_numbers_out_of_range_are_refused(args, needle, tmp_path):
    res = cli.invoke(app, ["train", "--algo", "td3", "--stage", "empty", "--out", str(tmp_path / "r"),
                           "--no-progress", *args])
    one_line_error(res, needle)


def test_weights_that_overflow_are_refused(tmp_path):
    from morlnav.agents.preferences import PreferenceError, check_weights

    for bad, needle in (([1e308, 1e308, 1.0, 1.0], "overflows"), ([float("inf"), 0, 0, 0], "finite")):
        with pytest.raises(PreferenceError, match=needle):
            check_weights(bad)


# ----------------------------------------------------------------------------- 7. one error path in the CLI


def test_file_and_permission_problems_are_one_line_errors(run, tmp_path, monkeypatch):
    a_file = tmp_path / "a-file"
    a_file.write_text("x")
    one_line_error(cli.invoke(app, train_args(a_file, 2)), "is a file, not a run directory")
    one_line_error(cli.invoke(app, train_args(a_file / "run", 2)), "is a file")
    one_line_error(cli.invoke(app, ["plot", str(run), "--out", str(a_file)]), "is a file")
    one_line_error(cli.invoke(app, ["eval", str(run), "--json", str(tmp_path)]), "is a folder")
    monkeypatch.setattr(os, "access", lambda *a, **k: False)  # a read-only --out (root ignores chmod)
    one_line_error(cli.invoke(app, train_args(tmp_path / "ro" / "run", 2)), "permission denied")
    monkeypatch.undo()

    from morlnav.files import atomic_write

    def read_only(path, *args, **kwargs):
        raise PermissionError(13, "Permission denied", str(path))

    monkeypatch.setattr("morlnav.runs.rundir.atomic_write", read_only)
    one_line_error(cli.invoke(app, train_args(tmp_path / "denied", 2)), "Permission denied", "config.yaml")
    assert atomic_write  # the real writer is untouched elsewhere


def test_out_of_memory_is_a_one_line_error_before_anything_is_written(run):
    before = snapshot(run)
    res = cli.invoke(app, [*train_args(run, settings={**TINY, "agent.buffer_size": 2_000_000_000}), "--force"])
    one_line_error(res, "replay buffers need", "GiB", "lower agent.buffer_size")
    assert snapshot(run) == before


def test_debug_shows_the_traceback(tmp_path, monkeypatch):
    args = ["train", "--algo", "td3", "--stage", "nowhere", "--out", str(tmp_path / "r")]
    res = cli.invoke(app, ["--debug", *args])
    assert res.exit_code != 2 and isinstance(res.exception, ValueError) and "nowhere" in str(res.exception)
    monkeypatch.setenv("MORLNAV_DEBUG", "1")
    res = cli.invoke(app, args)
    assert isinstance(res.exception, ValueError)
    monkeypatch.delenv("MORLNAV_DEBUG")
    one_line_error(cli.invoke(app, args), "nowhere")


# ----------------------------------------------------------------------------- 8. outputs that never collide


def test_runs_are_named_by_their_directories(straight, tmp_path):
    a, b = tmp_path / "a" / "run", tmp_path / "b" / "run"  # the same algorithm, preset, stage and folder name
    shutil.copytree(straight[0], a)
    shutil.copytree(straight[1], b)
    out = tmp_path / "figs"
    res = cli.invoke(app, ["plot", str(a), str(b), "--out", str(out), "--window", "2"])
    assert res.exit_code == 0, res.output
    panels = sorted(p.name for p in out.glob("panel_*.png"))
    assert panels == ["panel_td3_tuned_static_a-run.png", "panel_td3_tuned_static_b-run.png"]
    with open(out / "reward_curves_static.csv", newline="") as f:
        assert {r["run"] for r in csv.DictReader(f)} == {"a/run", "b/run"}
    res = cli.invoke(app, ["compare", str(a), str(b), "--episodes", "2", "--json", str(tmp_path / "c.json")])
    assert res.exit_code == 0, res.output
    labels = [r["name"] for r in json.loads((tmp_path / "c.json").read_text())["rows"]]
    assert labels == ["a/run", "b/run"] and "td3 [a/run]" in res.stdout and "td3 [b/run]" in res.stdout


def test_eval_labels_seeds_by_their_values(tmp_path):
    run = api.train(cfg_of(2, seeds=(3, 5)), tmp_path / "run", progress=False)
    res = cli.invoke(app, ["eval", str(run), "--episodes", "2", "--json", str(tmp_path / "e.json")])
    assert res.exit_code == 0, res.output
    assert "seed 3" in res.stdout and "seed 5" in res.stdout and "seed 0" not in res.stdout
    summary = json.loads((tmp_path / "e.json").read_text())
    assert summary["seeds"] == [3, 5] and len(summary["per_seed"]["success_rate"]) == 2
    assert ckpt.latest(run / "checkpoints")["episodes"] == 2
