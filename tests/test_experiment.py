"""Experiments: the spec, the grid through the local and the Ray backend (the same episodes
as ``morlnav train``), resuming after a killed worker, Ctrl-C, a finished grid trains
nothing, a changed grid is refused unless --force, and the bad inputs."""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from morlnav import api
from morlnav.agents.preferences import weight_grid
from morlnav.cli.main import app
from morlnav.evaluate import pareto
from morlnav.evaluate.claims import CLAIM_GRID, CLAIM_SWEEP, claim_weights, per_seed_vector_return, sweep_spearman_ci
from morlnav.evaluate.statistics import iqm_ci
from morlnav.experiment import load_spec, parse_spec, read_experiment, shipped_specs
from morlnav.experiment.cells import read_progress
from morlnav.experiment.runner import longest_first, remaining_work
from morlnav.report.experiment_report import claims_verdict, machines_note
from morlnav.runs import rundir
from morlnav.runs.config import ConfigError
from morlnav.runs.machine import describe_machine, this_machine

runner = CliRunner()

TINY_SETTINGS = {"agent.warmup_steps": 100, "agent.batch_size": 32, "agent.buffer_size": 2000,
                 "agent.hidden": [16, 16], "train.checkpoint_every": 2, "train.num_envs": 2,
                 "train.chunk_steps": 200, "train.tensorboard": False}


def tiny_spec(path: Path, algorithms=("dqn", "td3"), episodes=6, **extra) -> Path:
    spec = {"name": "tiny", "algorithms": list(algorithms), "stages": ["empty"], "seeds": [0, 1],
            "episodes": episodes, "settings": dict(TINY_SETTINGS), **extra}
    path.write_text(yaml.safe_dump(spec))
    return path


def rows_without_wall(path: Path) -> list[dict]:
    with path.open() as fh:
        rows = list(csv.DictReader(fh))
    for r in rows:
        r.pop("wall_seconds")
    return rows


def cli(*args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "morlnav.cli.main", *map(str, args)], capture_output=True,
                          text=True, timeout=600)


# ----------------------------------------------------------------------------- the spec


def test_shipped_paper_grids():
    assert {"paper", "paper-reference", "paper-morl"} <= set(shipped_specs())
    paper = load_spec("paper")
    assert [c.name for c in paper.cells] == ["dqn_A_tuned", "dqn_B_tuned", "ddpg_A_tuned", "ddpg_B_tuned",
                                             "td3_A_tuned", "td3_B_tuned"]
    assert all(c.config.episodes == 4000 and c.config.seeds == (0, 1, 2, 3, 4) for c in paper.cells)
    assert {c.config.preset for c in load_spec("paper-reference").cells} == {"reference"}
    morl = load_spec("paper-morl")
    assert len(morl.cells) == 12 and {"mo-td3_B_tuned", "envelope-dqn_A_tuned"} <= {c.name for c in morl.cells}


def test_spec_overrides_and_stage_files(tmp_path):
    stage = tmp_path / "stages" / "mine.yaml"
    stage.parent.mkdir()
    stage.write_text(Path(api.__file__).with_name("stages").joinpath("empty.yaml").read_text())
    data = {"algorithms": ["dqn", "td3"], "stages": ["empty", "stages/mine.yaml"], "presets": ["tuned", "reference"],
            "seeds": [3, 4], "episodes": 50, "settings": {"agent.gamma": 0.95},
            "overrides": [{"algorithm": "td3", "stage": "empty", "settings": {"agent.policy_delay": 3},
                           "episodes": 70}]}
    exp = parse_spec(data, str(tmp_path / "spec.yaml"), folder=tmp_path)
    assert len(exp.cells) == 8
    cells = {c.name: c for c in exp.cells}
    assert set(cells) >= {"dqn_mine_reference", "td3_empty_tuned"}
    assert cells["td3_empty_tuned"].config.agent.policy_delay == 3
    assert cells["td3_empty_tuned"].config.episodes == 70 and cells["td3_empty_reference"].config.episodes == 70
    assert cells["td3_mine_tuned"].config.agent.policy_delay == 2 and cells["td3_mine_tuned"].config.episodes == 50
    assert all(c.config.agent.gamma == 0.95 and c.config.seeds == (3, 4) for c in exp.cells)
    assert cells["dqn_mine_tuned"].config.env.stage == str(stage.resolve())
    # a cell is what `train` would build from the same request
    assert cells["td3_empty_tuned"].config == api.build_config(
        "td3", "empty", preset="tuned", episodes=70, seeds=[3, 4],
        settings={"agent.gamma": 0.95, "agent.policy_delay": 3})


def test_spec_exclude_leaves_cells_out():
    data = {"algorithms": ["dqn", "td3", "mo-td3"], "stages": ["A", "B"], "seeds": [0], "episodes": 10,
            "exclude": [{"algorithm": "mo-td3", "stage": "A"}, {"algorithm": "dqn", "preset": "tuned"}]}
    exp = parse_spec(data, "spec.yaml")
    assert [c.name for c in exp.cells] == ["td3_A_tuned", "td3_B_tuned", "mo-td3_B_tuned"]


@pytest.mark.parametrize("change, field", [
    ({"algorithms": ["dqn", "sac"]}, "algorithms (sac)"),
    ({"stages": ["nowhere"]}, "stages (nowhere)"),
    ({"presets": ["fast"]}, "presets (fast)"),
    ({"settings": {"agent.lrr": 0.1}}, "agent.lrr"),
    ({"settings": {"agent.policy_delay": 2}}, "policy_delay"),  # TD3's, not DQN's
    ({"seeds": [0, 0]}, "seeds"),
    ({"episodes": 0}, "episodes"),
    ({"colour": "red"}, "colour"),
    ({"overrides": [{"algorithm": "ddpg", "settings": {}}]}, "overrides[0].algorithm"),
    ({"overrides": [{"stage": "empty", "speed": 1}]}, "overrides[0]"),
    ({"exclude": [{"algorithm": "ddpg"}]}, "exclude[0].algorithm"),
    ({"exclude": [{"algorithm": "td3", "speed": 1}]}, "exclude[0] has unknown field(s) speed"),
    ({"exclude": [{"preset": "tuned"}]}, "exclude leaves no cell"),
    ({"exclude": "td3"}, "exclude must be a list"),
])
def test_bad_spec_names_the_field_and_the_file(tmp_path, change, field):
    spec = tiny_spec(tmp_path / "grid.yaml")
    data = yaml.safe_load(spec.read_text())
    data.update(change)
    spec.write_text(yaml.safe_dump(data))
    result = runner.invoke(app, ["experiment", str(spec), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2
    line = result.output.strip()
    assert line.startswith("error: ") and "\n" not in line
    assert str(spec.resolve()) in line and field in line
    assert not (tmp_path / "out").exists()  # nothing written


def test_bad_requests(tmp_path, monkeypatch):
    spec = tiny_spec(tmp_path / "grid.yaml")
    out = tmp_path / "out"
    result = runner.invoke(app, ["experiment", str(spec), "--out", str(out), "--workers", "0"])
    assert result.exit_code == 2 and "--workers must be >= 1" in result.output
    result = runner.invoke(app, ["experiment", str(spec), "--out", str(out), "--gpus-per-cell", "1"])
    assert result.exit_code == 2 and "are for --backend ray" in result.output
    result = runner.invoke(app, ["experiment", "nosuchgrid", "--out", str(out)])
    assert result.exit_code == 2 and "paper" in result.output and "nosuchgrid" in result.output
    t0 = time.perf_counter()
    result = runner.invoke(app, ["experiment", str(spec), "--out", str(out), "--backend", "ray",
                                 "--address", "127.0.0.1:9"])
    assert result.exit_code == 2 and "cannot reach the Ray cluster at 127.0.0.1:9" in result.output
    assert time.perf_counter() - t0 < 10
    result = runner.invoke(app, ["report", str(tmp_path)])
    assert result.exit_code == 2 and "holds no experiment" in result.output and "morlnav experiment" in result.output
    monkeypatch.setitem(sys.modules, "ray", None)  # Ray not installed
    result = runner.invoke(app, ["experiment", str(spec), "--out", str(out), "--backend", "ray"])
    assert result.exit_code == 2 and 'pip install -e ".[ray]"' in result.output
    assert not out.exists()


# ----------------------------------------------------------------------------- running grids


@pytest.fixture(scope="module")
def direct(tmp_path_factory):
    """Each cell of the tiny grid trained by `train` itself, in this process."""
    root = tmp_path_factory.mktemp("direct")
    exp = load_spec(tiny_spec(root / "grid.yaml"))
    return {c.name: api.train(c.config, root / c.name, progress=False) / "episodes.csv" for c in exp.cells}


@pytest.fixture(scope="module")
def local_grid(tmp_path_factory):
    root = tmp_path_factory.mktemp("local")
    spec = tiny_spec(root / "grid.yaml")
    done = cli("experiment", spec, "--out", root / "out", "--workers", "2")
    assert done.returncode == 0, done.stderr + done.stdout
    return root, spec, done


def test_local_backend_gives_the_episodes_of_train(local_grid, direct):
    root, _, done = local_grid
    exp = read_experiment(root / "out")
    assert [c.name for c in exp.cells] == ["dqn_empty_tuned", "td3_empty_tuned"]
    for name, path in direct.items():
        ours = rows_without_wall(root / "out" / name / "episodes.csv")
        assert len(ours) == 12 and ours == rows_without_wall(path)
        assert read_progress(root / "out" / name)["episodes"] == 6
    assert "dqn_empty_tuned: done" in done.stdout and "2 trained now" in done.stdout
    # TD3's cell costs more than DQN's: it starts first, though the grid names it second.
    assert done.stdout.index("td3_empty_tuned: started") < done.stdout.index("dqn_empty_tuned: started")


def test_cells_start_costliest_first(tmp_path, direct):
    exp = load_spec(tiny_spec(tmp_path / "grid.yaml", algorithms=("dqn", "td3", "mo-td3"), episodes=12))
    dqn, td3, mo_td3 = exp.cells
    # Nothing trained: seeds (2) x episodes (12) x the algorithm's relative cost (1, 1.5, 5).
    assert [remaining_work(tmp_path, c) for c in exp.cells] == [24.0, 36.0, 120.0]
    assert longest_first(tmp_path, list(exp.cells)) == [mo_td3, td3, dqn]
    # `direct`'s cells hold checkpoints at 6 episodes: half of these cells' 12 is left.
    trained = next(iter(direct.values())).parent.parent
    assert [remaining_work(trained, c) for c in (dqn, td3)] == [12.0, 18.0]
    six = load_spec(tiny_spec(tmp_path / "six.yaml", episodes=6))
    assert [remaining_work(trained, c) for c in six.cells] == [0.0, 0.0]  # finished: nothing left
    twin = dataclasses.replace(dqn, name="twin")
    assert longest_first(tmp_path, [dqn, twin]) == [dqn, twin]  # ties keep the grid's order
    assert longest_first(tmp_path, [twin, dqn]) == [twin, dqn]


def test_a_finished_grid_trains_nothing(local_grid):
    root, spec, _ = local_grid
    csvs = sorted((root / "out").glob("*/episodes.csv"))
    before = [(p.stat().st_mtime_ns, p.read_bytes()) for p in csvs]
    again = cli("experiment", spec, "--out", root / "out")
    assert again.returncode == 0, again.stderr
    assert "0 trained now, 2 finished earlier" in again.stdout and "started" not in again.stdout
    assert [(p.stat().st_mtime_ns, p.read_bytes()) for p in csvs] == before


def test_cells_trained_apart_are_reported_together(local_grid, tmp_path):
    """EXPERIMENTS.md's recipe: cell folders copied into a new folder, the spec holding them all
    run there with --force: both found finished, nothing retrained, the grid recorded."""
    root, spec, _ = local_grid
    out = tmp_path / "together"
    out.mkdir()
    for name in ("dqn_empty_tuned", "td3_empty_tuned"):
        shutil.copytree(root / "out" / name, out / name)
    csvs = sorted(out.glob("*/episodes.csv"))
    before = [p.read_bytes() for p in csvs]
    refused = runner.invoke(app, ["experiment", str(spec), "--out", str(out)])
    assert refused.exit_code == 2 and "holds files but no experiment.yaml" in refused.output
    together = cli("experiment", spec, "--out", out, "--force", "--workers", "1")
    assert together.returncode == 0, together.stderr + together.stdout
    assert "0 trained now, 2 finished earlier" in together.stdout and "started" not in together.stdout
    assert [p.read_bytes() for p in csvs] == before
    assert [c.name for c in read_experiment(out).cells] == ["dqn_empty_tuned", "td3_empty_tuned"]


def test_another_grid_in_the_folder_is_refused_unless_force(local_grid, tmp_path, direct):
    root, spec, _ = local_grid
    out = tmp_path / "out"
    shutil.copytree(root / "out", out)
    changed = tiny_spec(tmp_path / "changed.yaml", overrides=[{"algorithm": "td3", "settings": {"agent.tau": 0.01}}])
    result = runner.invoke(app, ["experiment", str(changed), "--out", str(out)])
    assert result.exit_code == 2
    assert "records another grid" in result.output and "td3_empty_tuned: agent.tau" in result.output
    dqn_before = (out / "dqn_empty_tuned" / "episodes.csv").read_bytes()
    forced = cli("experiment", changed, "--out", out, "--force", "--workers", "1")
    assert forced.returncode == 0, forced.stderr + forced.stdout
    assert "dqn_empty_tuned: finished earlier" in forced.stdout  # its config did not change: kept
    assert (out / "dqn_empty_tuned" / "episodes.csv").read_bytes() == dqn_before
    assert read_experiment(out).cell("td3_empty_tuned").config.agent.tau == 0.01
    assert api.read_config(out / "td3_empty_tuned").agent.tau == 0.01  # retrained under the new config
    assert len(rows_without_wall(out / "td3_empty_tuned" / "episodes.csv")) == 12


def _wait_for(predicate, timeout=300.0):
    end = time.time() + timeout
    while time.time() < end:
        if predicate():
            return
        time.sleep(0.05)
    raise AssertionError("timed out")


def _lock_pid(run_dir: Path) -> int | None:
    """The pid of the worker training into ``run_dir`` (its lock says "pid N on HOST ...")."""
    try:
        found = re.match(r"pid (\d+) ", (run_dir / ".lock").read_text())
    except OSError:
        return None
    return int(found.group(1)) if found else None


def _mid_cell(run_dir: Path, total: int):
    info = read_progress(run_dir)
    return info is not None and 2 <= info["episodes"] < total and _lock_pid(run_dir) is not None


def _grid_in_the_background(tmp_path, algo: str, episodes: int, *args, others=()):
    """A grid (the cell of ``algo``, and of ``others``) started by the command line; returns
    once the cell of ``algo`` is mid-way."""
    spec = tiny_spec(tmp_path / "grid.yaml", algorithms=[algo, *others], episodes=episodes)
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "morlnav.cli.main", "experiment", str(spec), "--out", str(out),
                             *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    run_dir = out / f"{algo}_empty_tuned"
    _wait_for(lambda: _mid_cell(run_dir, episodes))
    return proc, spec, out, run_dir


def test_a_killed_worker_then_the_same_command_completes_the_grid(tmp_path, direct):
    proc, spec, out, run_dir = _grid_in_the_background(tmp_path, "td3", 12, "--retries", "0", others=["dqn"])
    os.kill(_lock_pid(run_dir), signal.SIGKILL)
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 2
    assert "1 of 2 cells failed: td3_empty_tuned (the worker was killed by SIGKILL)" in stderr
    assert "dqn_empty_tuned: done" in stdout  # the other cell finished
    assert len(rows_without_wall(out / "dqn_empty_tuned" / "episodes.csv")) == 24
    assert "--- attempt 1" in (out / "logs" / "td3_empty_tuned.log").read_text()
    again = cli("experiment", spec, "--out", out)
    assert again.returncode == 0, again.stderr + again.stdout
    assert "dqn_empty_tuned: finished earlier" in again.stdout and "td3_empty_tuned: started" in again.stdout
    rows = rows_without_wall(run_dir / "episodes.csv")
    assert sorted((r["seed"], int(r["episode"])) for r in rows) == sorted(
        (str(s), e) for s in (0, 1) for e in range(1, 13))  # every episode exactly once
    straight = api.train(api.build_config("td3", "empty", episodes=12, seeds=[0, 1], settings=TINY_SETTINGS),
                         tmp_path / "straight", progress=False)
    assert rows == rows_without_wall(straight / "episodes.csv")  # and the very episodes of a run never killed


def test_a_killed_worker_is_retried(tmp_path):
    proc, _, _, run_dir = _grid_in_the_background(tmp_path, "dqn", 12, "--retries", "1")
    os.kill(_lock_pid(run_dir), signal.SIGKILL)
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0, stderr
    assert "killed by SIGKILL; retrying (1 of 1 retries)" in stdout and "started (attempt 2)" in stdout
    episodes = [(r["seed"], r["episode"]) for r in rows_without_wall(run_dir / "episodes.csv")]
    assert len(episodes) == len(set(episodes)) == 24


def test_ctrl_c_stops_at_the_segment_and_keeps_every_episode(tmp_path):
    proc, spec, out, run_dir = _grid_in_the_background(tmp_path, "td3", 16, "--workers", "1", others=["dqn"])
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 130 and "stopping: each running cell finishes" in stdout
    assert "td3_empty_tuned: stopped" in stdout and "run the same command again" in stderr
    assert not (out / "dqn_empty_tuned").exists()  # queued: not started
    done = read_progress(run_dir)["episodes"]
    assert 2 <= done < 16
    rows = rows_without_wall(run_dir / "episodes.csv")
    assert len(rows) == 2 * done  # every completed segment is in the log, with its checkpoint
    assert api.read_config(run_dir).episodes == 16
    again = cli("experiment", spec, "--out", out)
    assert again.returncode == 0, again.stderr
    assert len(rows_without_wall(run_dir / "episodes.csv")) == 32
    assert len(rows_without_wall(out / "dqn_empty_tuned" / "episodes.csv")) == 32


def test_a_stop_file_stops_the_grid_and_says_so(tmp_path):
    proc, spec, out, run_dir = _grid_in_the_background(tmp_path, "td3", 16, "--workers", "1", others=["dqn"])
    (out / ".stop").touch()  # what a first Ctrl-C does, asked from outside (another shell, a scheduler)
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 130, stderr
    assert "td3_empty_tuned: stopped" in stdout
    # The queued cell is not launched only to see the file and stop (as after a first Ctrl-C).
    assert "dqn_empty_tuned: started" not in stdout and not (out / "dqn_empty_tuned").exists()
    assert "0 cells done" in stdout and "2 stopped (their completed segments kept" in stdout
    assert 2 <= read_progress(run_dir)["episodes"] < 16 and not (out / ".stop").exists()
    again = cli("experiment", spec, "--out", out)
    assert again.returncode == 0 and "2 cells done (2 trained now" in again.stdout, again.stderr


def test_ray_backend_gives_the_episodes_of_train(tmp_path, direct):
    pytest.importorskip("ray")
    spec = tiny_spec(tmp_path / "grid.yaml")
    import ray

    from morlnav.experiment import RayBackend, run_experiment

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level="ERROR")
    try:
        results = run_experiment(load_spec(spec), tmp_path / "out", backend=RayBackend(), live=False)
    finally:
        ray.shutdown()
    assert [(r.name, r.status) for r in results] == [("dqn_empty_tuned", "done"), ("td3_empty_tuned", "done")]
    for name, path in direct.items():
        assert rows_without_wall(tmp_path / "out" / name / "episodes.csv") == rows_without_wall(path)


def test_spec_errors_name_the_file(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("algorithms: [dqn\n")
    with pytest.raises(ConfigError, match="bad.yaml is not valid YAML"):
        load_spec(bad)
    bad.write_text("- just a list\n")
    with pytest.raises(ConfigError, match="bad.yaml is not a grid spec"):
        load_spec(bad)
    bad.write_text(yaml.safe_dump({"algorithms": ["dqn"], "stages": ["empty"], "seeds": [0]}))
    with pytest.raises(ConfigError, match=r"bad.yaml: missing field\(s\) episodes"):
        load_spec(bad)


# ----------------------------------------------------------------------------- the report

CHROMIUM = next((c for c in ("chromium", "chromium-browser", "google-chrome") if shutil.which(c)), None)
# Appended to a copy of the page: after load, it records JS errors, images that did not
# decode and any resource fetched from outside the page into the document's title.
PROBE = """<script>
var errors = [];
window.addEventListener("error", function (e) { errors.push("error: " + (e.message || e.target.src)); }, true);
window.addEventListener("load", function () {
  var imgs = Array.from(document.images);
  imgs.forEach(function (im) { if (!im.complete || im.naturalWidth === 0) errors.push("image " + im.alt); });
  performance.getEntriesByType("resource").forEach(function (r) { errors.push("fetched " + r.name); });
  document.title = "PROBE images=" + imgs.length + " errors=" + JSON.stringify(errors);
});
</script>"""


def test_the_report_warns_when_cells_ran_on_different_machines():
    class Cell:  # what machines_note reads of a report's cell
        def __init__(self, trained, evaluated):
            self.trained_on, self.evaluated_on = trained, evaluated

    a = {"cpu": "A", "features": "avx2", "cores": 1, "device": "cpu", "jax": "1"}
    b, c = {**a, "cpu": "B"}, {**a, "features": "avx2 avx512f"}
    one = [Cell([(1, 40, a)], {**a, "cores": 2}), Cell([(1, 20, None), (21, 40, a)], None)]
    assert machines_note(one) is None  # the cores and unrecorded stretches do not make another machine
    note = machines_note([*one, Cell([(1, 40, a)], b)])  # evaluated elsewhere
    assert note.startswith("**These cells ran on 2 machines.**") and "Compare cells of one machine" in note
    assert machines_note([Cell([(1, 10, a), (11, 40, c)], a), Cell([(1, 40, b)], b)]).startswith(
        "**These cells ran on 3 machines.**")


@pytest.fixture(scope="module")
def report(tmp_path_factory, local_grid):
    """The local grid with a multi-objective cell added (--force: the two trained cells are
    kept), then its report."""
    root = tmp_path_factory.mktemp("report")
    out = root / "out"
    shutil.copytree(local_grid[0] / "out", out)
    spec = tiny_spec(root / "grid.yaml", algorithms=["dqn", "td3", "mo-td3"])
    done = cli("experiment", spec, "--out", out, "--force", "--report")
    assert done.returncode == 0, done.stderr + done.stdout
    assert "1 trained now, 2 finished earlier" in done.stdout
    return out, done


def test_report_has_every_figure_and_table(report):
    out, done = report
    folder = out / "report"
    for name in ("index.html", "report.md", "results.tex", "results.json"):
        assert (folder / name).is_file() and f"wrote {folder / name}" in done.stdout
    figures = {p.name for p in (folder / "figures").glob("*.png")}
    assert figures == {"reward_curves_empty.png", "panel_dqn_empty_tuned.png", "panel_td3_empty_tuned.png",
                       "panel_mo-td3_empty_tuned.png", "front_mo-td3_empty_tuned.png"}
    md = (folder / "report.md").read_text()
    for title in ("The grid", "Reward during training (the paper's Figs. 5–6)",
                  "Training per cell (the paper's Fig. 7)", "The four best episodes beside the paper's",
                  "Suite results", "Training cost",
                  "The paper's findings, checked", "Single- against multi-objective agents, stage empty",
                  "Success over the stages", "success IQM [95% CI]"):
        assert title in md
    for finding in ("DDPG > TD3 > DQN in best reward on both stages", "stage B scores higher than stage A",
                    "collisions stay frequent for all three", "TD3's curve is the most stable"):
        assert finding in md
    for png in figures:
        assert f"(figures/{png})" in md
    assert "mo-td3_empty_tuned @ safety" in md and "mo-td3_empty_tuned @ speed" in md
    tex = (folder / "results.tex").read_text()
    assert tex.count("\\begin{tabular}") == tex.count("\\bottomrule") == 10
    assert "\\toprule" in tex and "td3\\_empty\\_tuned" in tex and "$\\pm$" in tex
    results = json.loads((folder / "results.json").read_text())
    assert set(results["cells"]) == {"dqn_empty_tuned", "td3_empty_tuned", "mo-td3_empty_tuned"}
    assert results["cells"]["td3_empty_tuned"]["episodes"] == 6
    # every cell trained and evaluated here: named in a table, with no warning of mixed machines
    here = this_machine()
    assert results["machine"] == here and f"this report ran on {describe_machine(here)}" in md
    for name, cell in results["cells"].items():  # trained by a worker pinned to its share of the cores
        (stretch,) = cell["trained_on"]
        assert (stretch["first"], stretch["last"]) == (1, cell["episodes"]), name
        assert {**stretch["machine"], "cores": here["cores"]} == here and 1 <= stretch["machine"]["cores"]
        assert cell["evaluated_on"] == here
    assert "## Machines" in md and "| cell | trained on | evaluated on |" in md
    assert "machines.**" not in md
    # the IQM columns are the IQM of the per-seed suite scores, pooled per algorithm over its stages
    per_seed = json.loads((out / "td3_empty_tuned" / "eval.json").read_text())["per_seed"]["success_rate"]
    assert results["cells"]["td3_empty_tuned"]["suite_iqm"]["success_rate"] == iqm_ci(per_seed)
    assert results["pooled_success"]["td3 (tuned)"] == {"stages": ["empty"], "seeds": 2, **iqm_ci([per_seed])}
    # the claims: the front cached beside the run, at the claims' preferences, against both single-objective cells
    front = json.loads((out / "mo-td3_empty_tuned" / "front.json").read_text())
    assert np.allclose(front["weights"], claim_weights())
    claims = results["claims"]["mo-td3_empty_tuned"]
    assert set(claims["dominance"]) == {"dqn_empty_tuned", "td3_empty_tuned"}
    td3 = json.loads((out / "td3_empty_tuned" / "eval.json").read_text())
    want = pareto.dominance_margin(pareto.mean_points(front), per_seed_vector_return(td3).mean(axis=0))
    assert claims["dominance"]["td3_empty_tuned"]["margin"] == pytest.approx(want)
    assert claims["dominance"]["td3_empty_tuned"]["met"] == (want >= 0)
    assert claims["steps_per_seed"] == results["cells"]["mo-td3_empty_tuned"]["env_steps"] / 2
    n_grid = len(weight_grid(CLAIM_GRID))  # the sweep's Spearman and its interval from the front's per-seed rates
    swept = front["preferences"][n_grid:n_grid + CLAIM_SWEEP]
    want = sweep_spearman_ci(claims["sweep"]["w_safety"], np.array([p["per_seed"]["collision_rate"] for p in swept]).T)
    assert [claims["sweep"][k] for k in ("spearman", "spearman_low", "spearman_high")] == pytest.approx(
        [want["spearman"], want["low"], want["high"]], nan_ok=True)
    assert "| Spearman [95% CI] |" in md
    verdict = claims_verdict(results["claims"])
    assert verdict.startswith("**Verdict**") and ("**does not hold**" in verdict) == (not claims["met"])
    assert verdict.split("), ")[-1].split(" (")[0] in md  # "**holds** for ..." or "**does not hold** for ..."
    for title in ("Multi-objective claims, stage empty", "Fronts against the single-objective cells, stage empty"):
        assert title in md
    # the evaluations are cached beside the runs and reused while the checkpoint is the same
    cache = out / "td3_empty_tuned" / "eval.json"
    stamp = cache.stat().st_mtime_ns
    again = cli("report", out, "--episodes", "5")  # another suite size: evaluated again
    assert again.returncode == 0 and cache.stat().st_mtime_ns != stamp
    stamp = cache.stat().st_mtime_ns
    assert cli("report", out, "--episodes", "5").returncode == 0
    assert cache.stat().st_mtime_ns == stamp


def peer_file(path: Path, **change) -> Path:
    """A peer comparison as benchmarks/capql_peer.py writes it, with hand-picked numbers."""

    def front(hv, eu, success, collisions, **more):
        return {"hypervolume": hv, "expected_utility": eu,
                "safety": {"success_rate": success, "collision_rate": collisions}, **more}

    curve = [front(0.25, 0.62, 0.3, 0.4, episode=10, steps_per_seed=90.0, wall_seconds=40.0),
             front(0.45, 0.75, 0.6, 0.2, episode=15, steps_per_seed=150.0, wall_seconds=80.0),
             front(0.55, 0.82, 0.9, 0.05, episode=20, steps_per_seed=210.0, wall_seconds=120.0)]
    data = {"peer": "CAPQL (morl-baselines 1.3.0)", "seed": 3, "stage": "empty", "steps_per_seed": 200,
            "weights": [[1, 0, 0, 0], [0, 1, 0, 0]],
            "capql": [front(0.2, 0.6, 0.5, 0.3, steps=100, train_seconds=1000.0),
                      front(0.5, 0.8, 0.8, 0.1, steps=200, train_seconds=2000.0)],
            "mo_td3": front(0.55, 0.82, 0.9, 0.05, run="/somewhere/mo-td3-run", seeds=[0, 1],
                            curve=curve, at_capql_steps=[curve[0], curve[2]])}
    for dotted, value in change.items():
        *parents, last = dotted.split("__")
        target = data
        for key in parents:
            target = target[int(key)] if isinstance(target, list) else target[key]
        if value is None:
            del target[last]
        else:
            target[last] = value
    path.write_text(json.dumps(data))
    return path


def test_report_peer_section_against_hand_worked_numbers(report, tmp_path):
    from morlnav.report.experiment_report import write_report
    from morlnav.report.peer import peer_rows, read_peer

    out, _ = report
    peer = peer_file(tmp_path / "B_vs.json")
    # MO-TD3's curve first reaches 0.2 at 40 s (its two seeds' program: 20 s per seed) and 0.5
    # at 120 s (60 s per seed): 1000/40 = 25x and 2000/120 = 16.7x together, twice that per seed.
    rows = peer_rows(read_peer(peer))
    assert [r["seconds_together"] for r in rows] == [40.0, 120.0]
    assert [r["seconds_per_seed"] for r in rows] == [20.0, 60.0]
    assert rows[0]["speedup_together"] == 25.0 and rows[0]["speedup_per_seed"] == 50.0
    assert rows[1]["speedup_together"] == pytest.approx(2000 / 120)
    write_report(out, tmp_path / "rep", episodes=2, peers=[peer])
    md = (tmp_path / "rep" / "report.md").read_text()
    section = md[md.index("## A peer's multi-objective learner"):]
    assert "| 100 | 1,000 | 0.200 / 0.600 | 50.0% / 30.0% | 10 (90) | 0.250 / 0.620 | 30.0% / 40.0% " \
           "| 40 / 20 | 25.0× / 50.0× |" in section
    assert "| 200 | 2,000 | 0.500 / 0.800 | 80.0% / 10.0% | 20 (210) | 0.550 / 0.820 | 90.0% / 5.0% " \
           "| 120 / 60 | 16.7× / 33.3× |" in section
    assert "hypervolume and EU at equal steps: **met**" in section
    assert "**met** seed for seed, **met** with the seeds' time counted together" in section
    assert "`mo-td3-run` (2 seeds in one program)" in section and "/somewhere" not in section
    assert "CAPQL (morl-baselines 1.3.0) trained on `morlnav/MO-Stageempty-v0` unchanged, seed 3, 200 environment " \
           "steps" in section
    verdict = json.loads((tmp_path / "rep" / "results.json").read_text())["peers"][0]["verdict"]
    assert verdict == {"steps": 200, "front_at_equal_steps": True, "faster_together": True, "faster_per_seed": True}
    assert "s multi-objective learner</h2>" in (tmp_path / "rep" / "index.html").read_text()
    # The peer's front ahead in EU at the budget, and MO-TD3 only 8x sooner counting its seeds together.
    behind = peer_file(tmp_path / "behind.json", capql__1__expected_utility=0.83, capql__1__train_seconds=960.0,
                       steps_per_seed=300, seed=None, peer=None)
    write_report(out, tmp_path / "rep2", episodes=2, peers=[behind])
    section = (tmp_path / "rep2" / "report.md").read_text()
    assert "hypervolume and EU at equal steps: **not met**" in section
    assert "**met** seed for seed, **not met** with the seeds' time counted together" in section
    assert "| 8.0× / 16.0× |" in section
    assert "CAPQL (MORL-Baselines) trained on `morlnav/MO-Stageempty-v0` unchanged, one seed, 200 of its planned " \
           "300 environment steps (still training)" in section


def test_report_pools_the_peers_seeds_against_hand_worked_numbers(report, tmp_path):
    from morlnav.report.experiment_report import write_report

    out, _ = report
    # Three of the peer's seeds at the budget (200 steps) against one MO-TD3 run, a fourth still training.
    files = [peer_file(tmp_path / "s3.json"),  # HV / EU 0.5 / 0.8 in 2000 s, safety-heavy 80% / 10%
             peer_file(tmp_path / "s4.json", seed=4, capql__1__hypervolume=0.4, capql__1__expected_utility=0.7,
                       capql__1__train_seconds=1000.0, capql__1__safety={"success_rate": 0.6, "collision_rate": 0.3}),
             peer_file(tmp_path / "s5.json", seed=5, capql__1__hypervolume=0.6, capql__1__expected_utility=0.9,
                       capql__1__train_seconds=3000.0, capql__1__safety={"success_rate": 0.7, "collision_rate": 0.2}),
             peer_file(tmp_path / "s6.json", seed=6, capql__1__steps=150)]
    write_report(out, tmp_path / "rep", episodes=2, peers=files)
    md = (tmp_path / "rep" / "report.md").read_text()
    section = md[md.index("## A peer's multi-objective learner"):]
    # At 100 steps all four seeds: 0.2 / 0.6 in 1000 s each, MO-TD3 there 0.25 / 0.62, at 0.2 after 40 s.
    assert "| 100 | 4 | 1,000 ± 0 | 0.200 ± 0.000 / 0.600 ± 0.000 | 50.0% ± 0.0% / 30.0% ± 0.0% | 0.250 / 0.620 " \
           "| 40 / 20 | 25.0× / 50.0× |" in section
    assert "| 150 |" not in section[section.index("over its seeds against MO-TD3"):]  # one seed only: s6
    # At the budget (200) three: means 0.5 / 0.8 / 2000 s, sample deviations 0.1 / 0.1 / 1000 s, so
    # half-widths t(0.975, 2) = 4.303 times 0.1 / sqrt(3) = 0.248 and 1000 / sqrt(3) = 2,484. MO-TD3
    # at 200 steps (0.55 / 0.82) meets the mean and seeds 3 and 4 (not 5: 0.6); its curve reaches 0.5
    # at 120 s: 2000 / 120 = 16.7x, 33.3x per seed (its 2 seeds); seed 4's 0.4 at 80 s (12.5x), 5's never.
    assert "| 200 | 3 | 2,000 ± 2,484 | 0.500 ± 0.248 / 0.800 ± 0.248 | 70.0% ± 24.8% / 20.0% ± 24.8% " \
           "| 0.550 / 0.820 | 120 / 60 | 16.7× / 33.3× |" in section
    assert "Over the peer's 4 runs (seeds 3, 4, 5, 6) against MO-TD3 run `mo-td3-run`: at the budget (200 steps, " \
           "3 seeds), MO-TD3 ≥ the peer's mean in hypervolume and EU at equal steps: **met** (against 2 of 3 seeds " \
           "alone); ≥ 10× faster to the peer's mean hypervolume: **met** seed for seed (2 of 3 seeds alone), " \
           "**met** with the seeds' time counted together (2 of 3). Still training: `s6.json`." in section
    (pool,) = json.loads((tmp_path / "rep" / "results.json").read_text())["peers_pooled"]
    assert pool["verdict"] == {"steps": 200, "seeds": 3, "front_at_equal_steps": True, "faster_together": True,
                               "faster_per_seed": True, "front_at_equal_steps_seeds_met": 2,
                               "faster_together_seeds_met": 2, "faster_per_seed_seeds_met": 2}
    assert [r["steps"] for r in pool["by_step"]] == [100, 200] and [r["seeds"] for r in pool["by_step"]] == [4, 3]
    assert pool["by_step"][1]["peer"]["hypervolume"] == pytest.approx(
        {"mean": 0.5, "ci95": 4.302653 * 0.1 / 3 ** 0.5, "n": 3})
    assert pool["files"] == [str(f) for f in files] and pool["left_out"] == [str(files[3])]
    # Two seeds, neither at the budget: their steps pooled, no verdict yet.
    seven = peer_file(tmp_path / "s7.json", seed=7, capql__1__steps=150)
    write_report(out, tmp_path / "rep4", episodes=2, peers=[files[3], seven])
    (pool,) = json.loads((tmp_path / "rep4" / "results.json").read_text())["peers_pooled"]
    assert pool["verdict"] is None and [r["steps"] for r in pool["by_step"]] == [100, 150]
    assert "fewer than two have reached the budget (200 steps), so there is no verdict yet. Still training: " \
           "`s6.json`, `s7.json`." in (tmp_path / "rep4" / "report.md").read_text()
    # The peer's mean ahead in EU (0.8 + 0.7 + 0.99 over 3 = 0.83 > 0.82): the front target is not met.
    ahead = peer_file(tmp_path / "s5b.json", seed=5, capql__1__expected_utility=0.99)
    write_report(out, tmp_path / "rep2", episodes=2, peers=[files[0], files[1], ahead])
    (pool,) = json.loads((tmp_path / "rep2" / "results.json").read_text())["peers_pooled"]
    assert pool["verdict"]["front_at_equal_steps"] is False and pool["verdict"]["front_at_equal_steps_seeds_met"] == 2
    # One file, or files of different MO-TD3 runs: nothing to pool.
    other = peer_file(tmp_path / "other.json", mo_td3__run="/elsewhere/mo-td3-other")
    write_report(out, tmp_path / "rep3", episodes=2, peers=[files[0], other])
    assert json.loads((tmp_path / "rep3" / "results.json").read_text())["peers_pooled"] == []
    assert "over its seeds" not in (tmp_path / "rep3" / "report.md").read_text()


@pytest.mark.parametrize("change, message", [
    ({"capql__0__hypervolume": None}, "no field 'capql[0].hypervolume'"),
    ({"capql": []}, "'capql' must be a non-empty list"),
    ({"mo_td3__seeds": []}, "'mo_td3.seeds' must be a non-empty list"),
    ({"capql__1__train_seconds": "slow"}, "'capql[1].train_seconds' must be a number"),
    ({"mo_td3__curve__2__safety": {"success_rate": 0.9}}, "no field 'mo_td3.curve[2].safety.collision_rate'"),
    ({"mo_td3__at_capql_steps": []}, None),  # no matched points: the table says so with dashes
    ({"stage": "A"}, "its stage is 'A'; the experiment has no cell on it (stages: empty)"),
])
def test_report_refuses_a_bad_peer_file(report, tmp_path, change, message):
    out, _ = report
    peer = peer_file(tmp_path / "peer.json", **change)
    result = runner.invoke(app, ["report", str(out), "--out", str(tmp_path / "rep"), "--episodes", "2",
                                 "--peer", str(peer)])
    if message is None:
        assert result.exit_code == 0, result.output
        assert "hypervolume and EU at equal steps: **not measured**" in (tmp_path / "rep" / "report.md").read_text()
        return
    assert result.exit_code == 2 and message in result.output and str(peer) in result.output
    assert len(result.output.strip().splitlines()) == 1 and not (tmp_path / "rep").exists()


def test_report_refuses_a_peer_file_that_is_not_one(report, tmp_path):
    out, _ = report
    for text, message in (("{", "not JSON"), ("[1, 2]", "not a comparison")):
        (tmp_path / "bad.json").write_text(text)
        result = runner.invoke(app, ["report", str(out), "--out", str(tmp_path / "rep"), "--peer",
                                     str(tmp_path / "bad.json")])
        assert result.exit_code == 2 and message in result.output
    result = runner.invoke(app, ["report", str(out), "--out", str(tmp_path / "rep"), "--peer",
                                 str(tmp_path / "missing.json")])
    assert result.exit_code == 2 and "cannot read it" in result.output and not (tmp_path / "rep").exists()


def test_report_page_is_self_contained(report, tmp_path):
    out, _ = report
    page = (out / "report" / "index.html").read_text()
    refs = re.findall(r'(?:src|href)="([^"]*)"', page)
    assert refs and all(r.startswith(("data:image/png;base64,", "#")) for r in refs)
    assert page.count("<img") == 5 and "<link" not in page and "url(" not in page
    if CHROMIUM is None:
        pytest.skip("Chromium is not installed")
    probe = tmp_path / "probe.html"  # away from the figures folder: any file reference would fail
    probe.write_text(page.replace("</body>", PROBE + "</body>"))
    dom = subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                          "--virtual-time-budget=5000", "--dump-dom", probe.as_uri()],
                         capture_output=True, text=True, timeout=120).stdout
    assert "PROBE images=5 errors=[]" in dom


def test_report_transfer_column(report, tmp_path):
    pytest.importorskip("mujoco", reason="the transfer column needs the mujoco extra: pip install -e '.[mujoco]'")
    from morlnav.report.experiment_report import write_report

    out, _ = report
    write_report(out, tmp_path / "rep", episodes=2, transfer=True)
    md = (tmp_path / "rep" / "report.md").read_text()
    suite = md[md.index("Suite results"):]
    header = next(line for line in suite.splitlines() if line.startswith("| cell"))
    assert header.rstrip(" |").endswith("success in MuJoCo | transfer gap")
    results = json.loads((tmp_path / "rep" / "results.json").read_text())
    for name, cell in results["cells"].items():
        cached = json.loads((out / name / "transfer.json").read_text())
        (c,) = cached["comparisons"]  # one preference per cell: balanced for the multi-objective one
        assert cell["transfer"]["gap"] == c["gap"] and cell["transfer"]["mujoco"] == c["mujoco"]["across_seeds"]
        assert (c["preference"] == "given") == (name == "mo-td3_empty_tuned")
    # without --transfer, no column
    write_report(out, tmp_path / "plain", episodes=2)
    assert "success in MuJoCo" not in (tmp_path / "plain" / "report.md").read_text()
    # The report's caches are evaluations of the run: without the run they do not count as one
    # (a new run may start there), and replacing the run (--force) deletes them with it.
    caches = ("eval.json", "eval_preferences.json", "front.json", "transfer.json")
    cell = out / "mo-td3_empty_tuned"
    only_caches, copy = tmp_path / "caches", tmp_path / "cell"
    only_caches.mkdir()
    for name in caches:
        shutil.copy(cell / name, only_caches / name)
    cfg = rundir.read_config(cell)
    assert rundir.plan_run(only_caches, cfg).mode == "new"
    shutil.copytree(cell, copy)
    rundir.clear_run(copy)
    assert [name for name in caches if (copy / name).exists()] == []


def test_findings_against_hand_made_curves():
    from types import SimpleNamespace

    from morlnav.report.experiment_report import findings, stability
    from morlnav.report.figures import Run

    def cell(algo, stage, rewards, collide=0):
        n = len(rewards)
        outcome = np.array(["COLLISION_OBSTACLE"] * collide + ["SUCCESS"] * (n - collide))
        cols = {"episode": np.arange(1, n + 1), "reward": np.asarray(rewards, float), "outcome": outcome}
        run = Run(Path(f"{algo}_{stage}"), algo, "tuned", stage, (0,), {0: cols})
        metrics = {"success_rate": {"mean": 0.9}, "collision_rate": {"mean": 0.1}}
        return SimpleNamespace(algo=algo, stage=stage, run=run, eval={"across_seeds": metrics},
                               cfg=SimpleNamespace(multi_objective=False))

    def curve(*window_means):  # 100 episodes per value
        return np.repeat(window_means, 100)

    cells = [cell("ddpg", "B", curve(-3000, -1000, -1200, -1100)), cell("td3", "B", curve(-3000, -1500, -1500, -1500)),
             cell("dqn", "B", curve(-3000, -2000, -2400, -2100)), cell("ddpg", "A", curve(-3000, -2500, -2600, -2700)),
             cell("td3", "A", curve(-3000, -2000, -2000, -2000), collide=160),
             cell("dqn", "A", curve(-3000, -2900, -3000, -3100))]
    order, stages, collisions, stable = findings(cells)
    assert order["verdict"] == "partly holds"  # B: DDPG > TD3 > DQN; A: TD3 > DDPG > DQN
    assert "stage A: TD3 > DDPG > DQN" in order["numbers"] and "stage B: DDPG > TD3 > DQN" in order["numbers"]
    assert "DDPG −1000" in order["numbers"] and "paper: DDPG −2322" in order["numbers"]
    assert stages["verdict"] == "holds" and "DDPG: B −1000 vs A −2500" in stages["numbers"]
    assert collisions["verdict"] == "partly holds" and "TD3 A: 40% in training" in collisions["numbers"]
    assert stable["verdict"] == "holds" and "TD3 0" in stable["numbers"]
    # the second half of 400 episodes: windows 300 and 400; DDPG's -1200, -1100 -> std 70.7
    assert stability(cells[0].run) == pytest.approx(np.std([-1200, -1100], ddof=1))


def test_document_writers(tmp_path):
    from morlnav.report.document import Image, Section, Table, tex_escape, to_html, to_latex, to_markdown

    assert tex_escape("td3_B 50% & 1 ± 2 — **yes**") == r"td3\_B 50\% \& 1 $\pm$ 2 --- \textbf{yes}"
    table = Table("T", ["a", "b|c"], [["x_1", "−2"]], "t", note="n")
    (tmp_path / "f.png").write_bytes(b"\x89PNG fake")
    sections = [Section("S").add("para **bold**", table, Image("f.png", "cap <1>"))]
    md = to_markdown("Title", ["intro"], sections)
    assert "| a | b\\|c |\n|:---|---:|\n| x_1 | −2 |" in md and "![cap <1>](f.png)" in md
    page = to_html("Title", ["intro"], sections, tmp_path)
    assert "<strong>bold</strong>" in page and "cap &lt;1&gt;" in page
    assert 'src="data:image/png;base64,iVBORyBmYWtl"' in page
    tex = to_latex([table], "pre")
    assert "\\begin{tabular}{lr}\n\\toprule\na & b|c \\\\\n\\midrule\nx\\_1 & $-$2 \\\\\n\\bottomrule" in tex


def test_workers_share_the_cpus_without_overlap(monkeypatch):
    from morlnav.experiment import backends

    monkeypatch.setattr(backends, "available_cpus", lambda: [0, 1, 2, 3, 4])
    slots, threads = backends.LocalBackend(2)._cpus(2)
    assert threads == 2 and slots == [[0, 1], [2, 3]]
    slots, threads = backends.LocalBackend(5)._cpus(5)
    assert threads == 1 and slots == [[0], [1], [2], [3], [4]]
    assert backends.LocalBackend(8)._cpus(8) == ([None] * 8, 1)  # more workers than CPUs: not pinned
    env = backends.thread_env(1)
    assert env["OMP_NUM_THREADS"] == "1" and "--xla_cpu_multi_thread_eigen=false" in env["XLA_FLAGS"]
    assert "eigen" not in backends.thread_env(2)["XLA_FLAGS"]
    assert backends.default_workers(1) == 1 and backends.default_workers(99) == 5


def test_local_workers_share_the_grids_compilation_cache(monkeypatch, tmp_path):
    from morlnav.experiment import backends

    class Launched(Exception):
        pass

    def launch(out, cell, attempt, env, replace):
        raise Launched(env[backends.CACHE_VARIABLE])

    monkeypatch.setattr(backends, "_launch", launch)
    monkeypatch.delenv(backends.CACHE_VARIABLE, raising=False)
    with pytest.raises(Launched) as launched:
        backends.LocalBackend(1).run(tmp_path, ["cell"], retries=0, replace=False, monitor=None,
                                     interrupted=lambda: 0)
    assert Path(str(launched.value)) == (tmp_path / "jax-cache").resolve()
    monkeypatch.setenv(backends.CACHE_VARIABLE, str(tmp_path / "elsewhere"))  # one the user named wins
    assert backends.cache_env(tmp_path) == {backends.CACHE_VARIABLE: str(tmp_path / "elsewhere")}


def test_ray_workers_share_the_grids_compilation_cache(monkeypatch, tmp_path):
    ray = pytest.importorskip("ray")
    from morlnav.experiment import backends

    class Submitted(Exception):
        pass

    class Task:
        def options(self, **kwargs):
            raise Submitted(kwargs["runtime_env"]["env_vars"])

    monkeypatch.setattr(ray, "remote", lambda function: Task())
    monkeypatch.delenv(backends.CACHE_VARIABLE, raising=False)
    with pytest.raises(Submitted) as submitted:
        backends.RayBackend(cpus_per_cell=2).run(tmp_path, ["cell"], retries=0, replace=False, monitor=None,
                                                 interrupted=lambda: 0)
    env = submitted.value.args[0]
    assert Path(env[backends.CACHE_VARIABLE]) == (tmp_path / "jax-cache").resolve() and env["OMP_NUM_THREADS"] == "2"
