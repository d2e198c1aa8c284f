"""The ``morlnav`` command line.

Commands: ``demo`` (train, evaluate and plot in a few minutes), ``train``, ``eval``
(``--perturb``: under the sim-to-real options), ``export`` (a policy for the robot),
``ros2 episode`` / ``ros1 episode`` (an exported policy on a ROS graph),
``compare`` and ``pareto`` (multi-objective against single-objective agents), ``plot``,
``experiment`` (a grid of runs, e.g. the paper's comparison, on a process pool or Ray) and
``report`` (its report), ``tune`` (a hyperparameter study: Optuna over runs on the same
backends), ``render`` (record episodes of a scripted policy to a GIF or MP4)
and ``stages`` (list the shipped stages and draw each one).

Every command checks its whole request before it writes, deletes or starts anything
expensive. Every expected failure (bad input, a stage or checkpoint that cannot be read,
a file in the way, no permission, not enough memory) ends in one place
(:class:`ErrorHandlingGroup`): one line ``error: ...`` on stderr and exit code 2, nothing
already written lost; ``morlnav --debug ...`` (or ``MORLNAV_DEBUG=1``) shows the traceback.
Notes on what was recovered or fell back are one line ``warning: ...`` each.
"""

from __future__ import annotations

import contextlib
import os
import sys
import warnings
from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table
from typer.core import TyperGroup

USAGE_ERROR = 2


def _one_line(message) -> str:
    return " ".join(str(message).split())


def _message(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.strerror:
        where = f": {exc.filename}" if exc.filename else ""
        return f"{exc.strerror}{where}"
    return _one_line(exc) or type(exc).__name__


def _expected(exc: BaseException) -> bool:
    """The failures a user can meet and fix: answered with one line, not a traceback."""
    from morlnav.deploy.graph import GraphError
    from morlnav.runs import CheckpointError

    if isinstance(exc, (ValueError, OSError, MemoryError, CheckpointError, GraphError)):
        return True
    return "RESOURCE_EXHAUSTED" in str(exc)  # XLA out of memory


@contextlib.contextmanager
def _warnings_as_lines():
    """morlnav's warnings as one ``warning: ...`` line each on stderr."""
    from morlnav.runs import RunWarning

    with warnings.catch_warnings():
        warnings.simplefilter("always", RunWarning)
        show = warnings.showwarning

        def one_line(message, category, *args, **kwargs):
            if issubclass(category, RunWarning):
                typer.echo(f"warning: {_one_line(message)}", err=True)
            else:
                show(message, category, *args, **kwargs)

        warnings.showwarning = one_line
        yield


class ErrorHandlingGroup(TyperGroup):
    """The one error path of the command line (see the module docstring)."""

    def invoke(self, ctx):
        debug = bool(ctx.params.get("debug")) or os.environ.get("MORLNAV_DEBUG", "0") == "1"
        try:
            with _warnings_as_lines():
                return super().invoke(ctx)
        except (typer.Exit, typer.Abort, KeyboardInterrupt):
            raise
        except Exception as exc:
            from typer import _click

            if debug or isinstance(exc, _click.ClickException) or not _expected(exc):
                raise
            typer.echo(f"error: {_message(exc)}", err=True)
            raise typer.Exit(USAGE_ERROR) from None


app = typer.Typer(
    cls=ErrorHandlingGroup,
    no_args_is_help=True,
    add_completion=False,
    help="Single- and multi-objective RL navigation on a JAX TurtleBot3 simulator.",
)


@app.callback()
def _main(debug: Annotated[bool, typer.Option("--debug", help="Show the traceback of an error.")] = False) -> None:
    """Single- and multi-objective RL navigation on a JAX TurtleBot3 simulator."""


def _fail(message: str) -> None:
    """Stop with one ``error: ...`` line on stderr and exit code 2."""
    typer.echo(f"error: {_one_line(message)}", err=True)
    raise typer.Exit(USAGE_ERROR)


def _console() -> Console:
    # Wide tables (compare, the front) are cut at 80 columns when output is not a terminal
    # (a pipe, a log file); there, lay them out 200 wide instead (COLUMNS still wins).
    wide = None if sys.stdout.isatty() or "COLUMNS" in os.environ else 200
    return Console(soft_wrap=True, highlight=False, width=wide)


def _check_output(path: Path | None, option: str, suffixes: tuple[str, ...]) -> None:
    """Refuse an output file with the wrong suffix, or one that is a folder."""
    if path is None:
        return
    if path.is_dir():
        _fail(f"{option} {path} is a folder; give a file name")
    if path.suffix.lower() not in suffixes:
        _fail(f"{option} {path}: the file must end in {' or '.join(suffixes)}")


def _check_folder(path: Path, option: str) -> None:
    if path.exists() and not path.is_dir():
        _fail(f"{option} {path} is a file, not a folder")


def _algorithm_help() -> str:
    from morlnav.agents import ALGORITHMS

    single = [n for n, a in ALGORITHMS.items() if not a.multi_objective]
    multi = [n for n, a in ALGORITHMS.items() if a.multi_objective]
    return (f"Algorithm: {', '.join(single)} (scalar reward) or {', '.join(multi)} "
            "(vector reward, one model for every preference).")


@app.command()
def render(
    stage: Annotated[str, typer.Option(help="Shipped stage name or path to a stage YAML.")] = "B",
    policy: Annotated[str, typer.Option(help="Policy: random or goal (scripted).")] = "random",
    episodes: Annotated[int, typer.Option(help="Number of episodes to record (>= 1).")] = 1,
    out: Annotated[Path, typer.Option(help="Output video (.gif or .mp4).")] = Path("episode.gif"),
    seed: Annotated[int, typer.Option(help="Seed of the episodes and the random policy.")] = 0,
    fps: Annotated[float, typer.Option(help="Frames per second of the video.")] = 10.0,
    discrete: Annotated[bool, typer.Option(help="Use the 5 discrete actions.")] = False,
    noise: Annotated[float, typer.Option(help="LiDAR range noise (std, metres).")] = 0.01,
    size: Annotated[int, typer.Option(help="Frame size in pixels (square).")] = 480,
) -> None:
    """Record episodes of a policy on a stage and write them as a GIF or MP4."""
    from morlnav.envs.nav_env import NavEnv
    from morlnav.render.video import POLICIES, check_video_suffix, make_policy, record_episodes, write_video
    from morlnav.runs.config import MAX_SEED

    if policy not in POLICIES:
        _fail(f"unknown policy {policy!r}; known policies: {', '.join(POLICIES)}")
    if not 1 <= episodes <= 1000:
        _fail(f"--episodes must be in [1, 1000] (every frame is kept in memory), got {episodes}")
    if not 0 < fps <= 1000:
        _fail(f"--fps must be in (0, 1000], got {fps}")
    if not 16 <= size <= 4096:
        _fail(f"--size must be in [16, 4096] pixels, got {size}")
    if not 0 <= seed <= MAX_SEED:
        _fail(f"--seed must be in [0, {MAX_SEED}], got {seed}")
    check_video_suffix(out)
    _check_output(out, "--out", (".gif", ".mp4"))
    env = NavEnv(stage, discrete=discrete, lidar_noise=noise, render_mode="rgb_array")

    console = _console()
    frames, summaries = record_episodes(env, make_policy(policy, env, seed), episodes, seed, size=size)
    env.close()
    for s in summaries:
        colour = "green" if s["outcome"] == "SUCCESS" else "red"
        console.print(f"episode {s['episode'] + 1}: [{colour}]{s['outcome']}[/{colour}] "
                      f"steps={s['steps']} return={s['return']:.2f}")
    path = write_video(frames, out, fps)
    console.print(f"wrote {escape(str(path))} ({len(frames)} frames)")


@app.command()
def stages(
    out: Annotated[Path, typer.Option(help="Folder for the stage pictures.")] = Path("stages"),
    size: Annotated[int, typer.Option(help="Picture size in pixels (square).")] = 480,
) -> None:
    """List the shipped stages and draw each one (walls, boxes, movers at t = 0) to a PNG."""
    from morlnav.render.frame import draw_world
    from morlnav.sim.stage import available_stages, load_stage

    if not 16 <= size <= 4096:
        _fail(f"--size must be in [16, 4096] pixels, got {size}")
    _check_folder(out, "--out")
    console = _console()
    table = Table(title="shipped stages")
    table.add_column("name", style="bold")
    table.add_column("static boxes", justify="right")
    table.add_column("movers", justify="right")
    table.add_column("description")
    loaded = [load_stage(name) for name in available_stages()]
    for name, st in zip(available_stages(), loaded, strict=True):
        table.add_row(escape(name), str(len(st.static_boxes)), str(len(st.movers)), escape(st.description))
    console.print(table)
    out.mkdir(parents=True, exist_ok=True)
    for name, st in zip(available_stages(), loaded, strict=True):
        boxes = np.array([[*b.center, *b.half_size] for b in st.static_boxes], np.float32)
        movers = np.array([m.position(0.0) for m in st.movers], np.float32)
        radius = np.array([m.radius for m in st.movers], np.float32)
        canvas = draw_world(st.arena_half_width, boxes.reshape(-1, 4), movers.reshape(-1, 2), radius, size=size)
        path = out / f"{name}.png"
        canvas.image.save(path)
        console.print(f"wrote {escape(str(path))}")


# ----------------------------------------------------------------------------- learning


def _parse_seeds(seed: int, seeds: str | None) -> list[int]:
    if seeds is None:
        return [seed]
    try:
        out = [int(s) for s in seeds.split(",") if s.strip()]
    except ValueError:
        _fail(f"--seeds must be comma-separated integers, e.g. 0,1,2; got {seeds!r}")
    if not out:
        _fail(f"--seeds must list at least one seed; got {seeds!r}")
    return out


@app.command()
def train(
    algo: Annotated[str, typer.Option(help=_algorithm_help())],
    out: Annotated[Path, typer.Option(help="Run directory (config.yaml, episodes.csv, tb/, checkpoints/).")],
    stage: Annotated[str, typer.Option(help="Shipped stage name or path to a stage YAML.")] = "B",
    episodes: Annotated[int, typer.Option(help="Episodes to train (per seed).")] = 4000,
    seed: Annotated[int, typer.Option(help="Seed (ignored when --seeds is given).")] = 0,
    seeds: Annotated[str | None, typer.Option(help="Several seeds trained at once with vmap, e.g. 0,1,2.")] = None,
    preset: Annotated[str, typer.Option(help="Settings: reference (the reference code's) or tuned (ours; "
                                             "docs/TUNING.md).")] = "tuned",
    set_: Annotated[list[str] | None,
                    typer.Option("--set", help="Override a setting: key=value, e.g. agent.lr=1e-3.")] = None,
    resume: Annotated[bool, typer.Option(help="Continue the run in --out from its newest checkpoint.")] = False,
    force: Annotated[bool, typer.Option(help="Replace an existing run in --out.")] = False,
    progress: Annotated[bool, typer.Option(help="Show a progress bar.")] = True,
) -> None:
    """Train an agent, episode by episode, as in the paper."""
    from morlnav import api

    cfg = api.build_config(algo, stage, preset=preset, episodes=episodes, seeds=_parse_seeds(seed, seeds),
                           settings=api.parse_set(set_ or []))
    api.train(cfg, out, resume=resume, force=force, progress=progress)
    _console().print(f"trained {cfg.algo} on {cfg.env.stage}: {escape(str(out / 'episodes.csv'))}")


@app.command(name="eval")
def eval_(
    run_dirs: Annotated[list[Path], typer.Argument(
        help="A training run directory, or several runs of one cell trained apart (other seeds): "
             "their seeds are evaluated as one run's.")],
    episodes: Annotated[int, typer.Option(help="Episodes of the fixed suite (per seed, per preference).")] = 100,
    json_out: Annotated[Path | None, typer.Option("--json", help="Write the summary as JSON here.")] = None,
    render_out: Annotated[Path | None, typer.Option("--render", help="Also record episodes to a GIF/MP4.")] = None,
    render_episodes: Annotated[int, typer.Option(help="Episodes to record with --render.")] = 3,
    stage: Annotated[str | None, typer.Option(help="Evaluate on another stage than the trained one.")] = None,
    weights: Annotated[str | None, typer.Option(
        help="Multi-objective runs: the preference (goal, safety, speed, smoothness), e.g. 0.1,0.6,0.2,0.1 "
             "(normalised to sum to 1), or a name: balanced, safety, speed, goal, smooth. Default balanced.")] = None,
    weights_grid: Annotated[int | None, typer.Option(
        help="Multi-objective runs: evaluate the front over the simplex grid with N partitions "
             "(2: 10 preferences, 3: 20, 4: 35); hypervolume, expected utility, cardinality.")] = None,
    perturb: Annotated[bool, typer.Option(
        help="Also under the sim-to-real options, each alone and all together: lidar_dropout=0.1, "
             "scan_period=2 (a 5 Hz scan), action_delay=1 (a command one step late).")] = False,
    engine: Annotated[str, typer.Option(
        help="jax (the kinematic simulator) or mujoco: the same suite in MuJoCo with a wheeled TurtleBot3, "
             "reported beside the kinematic result (the transfer gap; needs pip install -e '.\\[mujoco]').")] = "jax",
    robot: Annotated[str, typer.Option(
        help="--engine mujoco: burger (the TurtleBot3 Burger's motors and wheels) or idealised "
             "(strong motors, no speed limit: what the kinematic world assumes).")] = "burger",
) -> None:
    """Evaluate a trained run on the fixed seeded suite of its stage (no exploration noise).

    Several runs of one cell, trained apart on other seeds, are evaluated as one run of all
    their seeds (each seed plays the suite it plays alone)."""
    from morlnav import api
    from morlnav.agents.preferences import parse_weights, weight_grid
    from morlnav.evaluate.pareto import format_front_table
    from morlnav.evaluate.run import check_stage
    from morlnav.evaluate.suite import check_episodes, format_table
    from morlnav.runs.config import check_suite_size

    # The whole request first: nothing is evaluated or written before it is all valid.
    if len(run_dirs) > 1:
        one_run = [name for name, given in (("--engine mujoco", engine == "mujoco"), ("--perturb", perturb),
                                            ("--render", render_out is not None)) if given]
        if one_run:
            _fail(f"{one_run[0]} evaluates one run; {len(run_dirs)} were given: pool runs only for the suite "
                  "(--weights) or the front (--weights-grid)")
    run_dir = run_dirs[0] if len(run_dirs) == 1 else run_dirs
    if weights is not None and weights_grid is not None:
        _fail("--weights and --weights-grid exclude each other: one preference, or a grid of them")
    if perturb and weights_grid is not None:
        _fail("--perturb evaluates one policy (one preference), not a front: drop --weights-grid")
    from morlnav.envs.registration import ENGINES

    if engine not in ENGINES:
        _fail(f"--engine must be {' or '.join(ENGINES)}; got {engine!r}")
    if engine == "mujoco":
        from morlnav.envs.mujoco_env import ROBOTS

        if perturb or weights_grid is not None:
            _fail("--engine mujoco compares the suite in both engines at one preference per row: drop "
                  + ("--perturb" if perturb else "--weights-grid"))
        if robot not in ROBOTS:
            _fail(f"--robot must be one of {', '.join(ROBOTS)}; got {robot!r}")
        _check_transfer("--engine mujoco")
    elif robot != "burger":
        _fail("--robot is for --engine mujoco")
    w = parse_weights(weights) if weights is not None else None
    check_episodes(episodes)
    seeds = sum(len(api.read_config(d).seeds) for d in run_dirs)
    check_suite_size(len(weight_grid(weights_grid)) if weights_grid is not None else 1, seeds, episodes,
                     "--weights-grid and --episodes")
    check_stage(stage)
    _check_output(json_out, "--json", (".json",))
    if render_out is not None:
        _check_output(render_out, "--render", (".gif", ".mp4"))
        if not 1 <= render_episodes <= 1000:
            _fail(f"--render-episodes must be in [1, 1000], got {render_episodes}")

    console = _console()
    if engine == "mujoco":
        from morlnav.evaluate.transfer import evaluate_transfer_run, format_transfer_table

        result = evaluate_transfer_run(run_dir, episodes, stage=stage, weights=w, robot=robot, json_out=json_out)
        console.print(format_transfer_table(result))
    elif perturb:
        from morlnav.evaluate.run import evaluate_perturbed_run, format_perturbed_table

        result = evaluate_perturbed_run(run_dir, episodes, stage=stage, json_out=json_out, weights=w)
        console.print(format_perturbed_table(result))
    elif weights_grid is not None:
        summary = api.evaluate_front_run(run_dir, grid=weights_grid, episodes=episodes, stage=stage, json_out=json_out)
        console.print(format_front_table(summary))
    else:
        summary = api.evaluate_run(run_dir, episodes, stage=stage, json_out=json_out, weights=w)
        if "preference" in summary:
            console.print("preference (goal, safety, speed, smoothness): "
                          + ", ".join(f"{x:.3f}" for x in summary["preference"]))
        console.print(format_table(summary))
    if json_out is not None:
        console.print(f"wrote {escape(str(json_out))}")
    if render_out is not None:
        path, _ = api.render_run(run_dir, render_out, render_episodes, stage=stage, weights=w, engine=engine)
        console.print(f"wrote {escape(str(path))}")


@app.command()
def compare(
    run_dirs: Annotated[list[Path], typer.Argument(help="Training run directories, single- and multi-objective.")],
    episodes: Annotated[int, typer.Option(help="Episodes of the fixed suite (per seed).")] = 100,
    stage: Annotated[str | None, typer.Option(help="The suite's stage (default: the first run's).")] = None,
    preferences: Annotated[str, typer.Option(
        help="Named preferences for the multi-objective runs, comma-separated.")] = "balanced,safety,speed",
    json_out: Annotated[Path | None, typer.Option("--json", help="Write the comparison as JSON here.")] = None,
    csv_out: Annotated[Path | None, typer.Option("--csv", help="Write the table as CSV here.")] = None,
) -> None:
    """Single-objective agents against multi-objective ones at balanced, safety- and speed-heavy preferences."""
    from morlnav import api
    from morlnav.evaluate.compare import format_compare_table, write_compare_csv
    from morlnav.evaluate.suite import write_json

    for d in run_dirs:
        api.read_config(d)  # every run readable before anything is evaluated
    _check_output(json_out, "--json", (".json",))
    _check_output(csv_out, "--csv", (".csv",))
    names = [p.strip() for p in preferences.split(",") if p.strip()]
    result = api.compare_runs(run_dirs, episodes, stage=stage, preferences=names)
    console = _console()
    console.print(format_compare_table(result))
    for path, write in ((json_out, write_json), (csv_out, write_compare_csv)):
        if path is not None:
            write(result, path)
            console.print(f"wrote {escape(str(path))}")


@app.command()
def pareto(
    run_dirs: Annotated[list[Path], typer.Argument(
        help="A multi-objective training run directory; or several runs of one cell trained apart (seeds 0-4, "
             "then 5-9: the same config but the seeds), evaluated as one run of all their seeds (needs --out).")],
    against: Annotated[list[Path] | None, typer.Option(
        help="Single-objective runs to draw on the front (repeat the option).")] = None,
    out: Annotated[Path | None, typer.Option(
        help="Folder for pareto.json, the figures and their CSVs (default: RUN_DIR/pareto).")] = None,
    grid: Annotated[int, typer.Option(help="Partitions of the weights grid (3: 20 preferences).")] = 3,
    sweep: Annotated[int, typer.Option(help="Points of the safety-weight sweep (>= 2).")] = 6,
    episodes: Annotated[int, typer.Option(help="Suite episodes per preference and seed.")] = 50,
) -> None:
    """The front with single-objective agents on it, the safety sweep, the hypervolume over training."""
    from morlnav import api

    paths = api.pareto_report(run_dirs, against or [], out, grid=grid, sweep=sweep, episodes=episodes,
                              console=_console())
    for p in paths:
        _console().print(f"wrote {escape(str(p))}")


@app.command()
def plot(
    run_dirs: Annotated[list[Path], typer.Argument(help="Training run directories.")],
    out: Annotated[Path, typer.Option(help="Folder for the figures and their CSVs.")] = Path("figures"),
    window: Annotated[int, typer.Option(help="Episodes per point (the paper: 100).")] = 100,
) -> None:
    """The paper's figures from your runs: reward curves, the 2x2 training panel, the four best episodes."""
    from morlnav import api
    from morlnav.report.figures import load_run
    from morlnav.report.pareto_figures import hypervolume_figure

    if window < 1:
        _fail(f"--window must be >= 1, got {window}")
    _check_folder(out, "--out")
    for d in run_dirs:
        load_run(d)  # every run readable before anything is drawn
    paths = api.plot_runs(run_dirs, out, window=window) + hypervolume_figure(run_dirs, out)
    console = _console()
    for p in paths:
        console.print(f"wrote {escape(str(p))}")


# ----------------------------------------------------------------------------- experiments


def _spec_help() -> str:
    from morlnav.experiment.spec import shipped_specs

    return f"A shipped grid ({', '.join(shipped_specs())}) or a YAML spec file (docs/EXPERIMENTS.md)."


@app.command()
def experiment(
    spec: Annotated[str, typer.Argument(help=_spec_help())],
    out: Annotated[Path, typer.Option(help="Experiment folder: experiment.yaml, one run directory per cell, logs/.")],
    backend: Annotated[str, typer.Option(help="local (a process pool on this machine) or ray.")] = "local",
    workers: Annotated[int | None, typer.Option(help="local: cells trained at once (default: one per CPU).")] = None,
    retries: Annotated[int, typer.Option(help="Times a cell whose worker died is tried again.")] = 2,
    address: Annotated[str | None, typer.Option(
        help="ray: HOST:PORT of a cluster started with 'ray start --head' (default: a Ray started here).")] = None,
    cpus_per_cell: Annotated[float, typer.Option(help="ray: CPUs each cell's task asks for.")] = 1.0,
    gpus_per_cell: Annotated[float, typer.Option(help="ray: GPUs each cell's task asks for.")] = 0.0,
    force: Annotated[bool, typer.Option(help="Run this grid in --out although it records another (cells whose "
                                             "config changed start over).")] = False,
    report: Annotated[bool, typer.Option(help="Then write the report to OUT/report (morlnav report).")] = False,
    transfer: Annotated[bool, typer.Option(
        help="With --report: the transfer column (each cell's suite in MuJoCo; the mujoco extra).")] = False,
) -> None:
    """Train a grid of runs (the paper's comparison, or your own), resumable; then, with --report, the report."""
    from morlnav.experiment import load_spec, run_experiment

    runner = _backend(backend, workers, address, cpus_per_cell, gpus_per_cell)
    if transfer:
        if not report:
            _fail("--transfer is a column of the report: give --report too")
        _check_transfer()
    grid = load_spec(spec)
    _check_folder(out, "--out")
    console = _console()
    try:
        results = run_experiment(grid, out, backend=runner, retries=retries, force=force, console=console)
    except KeyboardInterrupt:
        typer.echo(f"stopped: every completed segment is kept; run the same command again to continue {out}",
                   err=True)
        raise typer.Exit(130) from None
    done = [r for r in results if r.status == "done"]
    trained = sum(r.attempts > 0 for r in done)
    stopped = len(results) - len(done)  # asked to stop (DIR/.stop) before they finished
    cells = "cell" if len(done) == 1 else "cells"
    console.print(f"experiment {escape(grid.name)}: {len(done)} {cells} done ({trained} trained now, "
                  f"{len(done) - trained} finished earlier)"
                  + (f", {stopped} stopped (their completed segments kept; run the same command again to "
                     "continue)" if stopped else "") + f" in {escape(str(out))}")
    if stopped:
        raise typer.Exit(130)
    if report:
        _write_report(out, out / "report", console, transfer=transfer)


def _backend(backend: str, workers: int | None, address: str | None, cpus_per_cell: float, gpus_per_cell: float):
    """The experiment backend of ``--backend`` and its options (one-line errors)."""
    from morlnav.experiment import LocalBackend, RayBackend

    if backend not in ("local", "ray"):
        _fail(f"--backend must be local or ray, got {backend!r}")
    if workers is not None and backend == "ray":
        _fail("--workers is for --backend local; with ray, give --cpus-per-cell")
    if backend != "ray" and (address is not None or cpus_per_cell != 1.0 or gpus_per_cell != 0.0):
        _fail("--address, --cpus-per-cell and --gpus-per-cell are for --backend ray")
    return LocalBackend(workers) if backend == "local" else RayBackend(address, cpus_per_cell, gpus_per_cell)


@app.command()
def tune(
    algo: Annotated[str, typer.Option(help=_algorithm_help())],
    out: Annotated[Path, typer.Option(help="Study folder: study.db (Optuna, SQLite), trial_NNNN/ runs, trials.csv.")],
    trials: Annotated[int, typer.Option(help="Trials the study holds when done (the same command again resumes "
                                             "it; a larger number adds trials).")],
    stage: Annotated[str, typer.Option(help="Shipped stage name or path to a stage YAML; several, comma-separated "
                                            "(B,A): each trial trains on each, scored by the mean.")] = "B",
    seeds: Annotated[int, typer.Option(help="Seeds per trial (0..K-1), trained together.")] = 3,
    episodes: Annotated[int, typer.Option(help="Episodes per trial (per seed).")] = 4000,
    checkpoints: Annotated[int, typer.Option(help="Suite evaluations per trial, evenly spaced; the median pruner "
                                                  "may stop a trial at each but the last.")] = 4,
    eval_episodes: Annotated[int, typer.Option(help="Suite episodes per seed at each checkpoint.")] = 100,
    objective: Annotated[str, typer.Option(help="success (the suite's mean success over the seeds) or, for a "
                                                "multi-objective algorithm, hypervolume (of its front).")] = "success",
    space: Annotated[Path | None, typer.Option(help="Search space YAML (section.key: {low, high[, log]} or "
                                                    "{choices: [...]}); default: the one shipped for --algo.")] = None,
    preset: Annotated[str, typer.Option(help="The settings the trials start from: tuned or reference.")] = "tuned",
    set_: Annotated[list[str] | None,
                    typer.Option("--set", help="A setting fixed for every trial: key=value.")] = None,
    startup: Annotated[int, typer.Option(help="Trials that end before the sampler models the space (random "
                                              "until then) and before pruning starts.")] = 5,
    sampler_seed: Annotated[int, typer.Option(help="Seed of the TPE sampler.")] = 0,
    baseline: Annotated[bool, typer.Option(help="Make the next trial (a new study's first) the preset's own "
                                                "values of the space's settings, unless the study has it "
                                                "already; it counts among --trials.")] = False,
    parallel: Annotated[int | None, typer.Option(help="Trials trained at once (default: local, one per CPU; "
                                                      "ray, 1).")] = None,
    backend: Annotated[str, typer.Option(help="local (a process pool on this machine) or ray.")] = "local",
    address: Annotated[str | None, typer.Option(help="ray: HOST:PORT of a cluster (default: a Ray started "
                                                     "here).")] = None,
    cpus_per_cell: Annotated[float, typer.Option(help="ray: CPUs each trial's task asks for.")] = 1.0,
    gpus_per_cell: Annotated[float, typer.Option(help="ray: GPUs each trial's task asks for.")] = 0.0,
) -> None:
    """Search an algorithm's settings (Optuna TPE, median pruning on the suite), resumable; prints the best as a
    preset section."""
    from morlnav.experiment.backends import available_cpus
    from morlnav.runs.config import parse_set
    from morlnav.tune import make_request, run_study, summary_lines

    if trials < 1:
        _fail(f"--trials must be >= 1, got {trials}")
    if parallel is not None and parallel < 1:
        _fail(f"--parallel must be >= 1, got {parallel}")
    request = make_request(algo, stage, seeds=seeds, episodes=episodes, checkpoints=checkpoints,
                           eval_episodes=eval_episodes, preset=preset, objective=objective, space=space,
                           settings=parse_set(set_ or []), startup=startup, sampler_seed=sampler_seed)
    parallel = parallel or (len(available_cpus()) if backend == "local" else 1)
    runner = _backend(backend, parallel if backend == "local" else None, address, cpus_per_cell, gpus_per_cell)
    console = _console()
    try:
        study = run_study(out, request, trials, backend=runner, parallel=parallel, console=console,
                          baseline=baseline)
    except KeyboardInterrupt:
        typer.echo(f"stopped: the study and every completed segment are kept; run the same command again to "
                   f"continue {out}", err=True)
        raise typer.Exit(130) from None
    for line in summary_lines(study, request):
        console.print(escape(line), highlight=False)


@app.command()
def export(
    run_dir: Annotated[Path, typer.Argument(help="A training run directory.")],
    out: Annotated[Path, typer.Option(help="The folder to write: policy.npz, policy.json, morlnav_runtime.py, "
                                           "ros2_node.py, ros1_node.py (and policy.onnx).")],
    seed_index: Annotated[int, typer.Option(help="Which of the run's seeds (0: its first).")] = 0,
    weights: Annotated[str | None, typer.Option(
        help="Multi-objective runs: the default preference (goal, safety, speed, smoothness), e.g. 0.1,0.7,0.1,0.1, "
             "or a name: balanced, safety, speed, goal, smooth. Default balanced.")] = None,
    onnx: Annotated[bool, typer.Option(help="Also write policy.onnx (needs the onnx package).")] = False,
) -> None:
    """Export a trained policy for the robot: NumPy-only runtime and ROS 2 / ROS 1 nodes (docs/DEPLOY.md)."""
    from morlnav.agents.preferences import parse_weights
    from morlnav.deploy.export import export_policy

    w = parse_weights(weights) if weights is not None else None
    folder = export_policy(run_dir, out, seed_index=seed_index, weights=w, onnx=onnx)
    console = _console()
    for name in sorted(p.name for p in folder.iterdir() if p.is_file()):
        console.print(f"wrote {escape(str(folder / name))}")


def _ros_episode(ros: int, policy: Path, stage: str | None, episodes: int, lockstep: bool, quirks: str | None,
                 weights: str | None, json_out: Path | None) -> None:
    import json

    from morlnav.agents.preferences import parse_weights
    from morlnav.deploy.graph import run_episodes
    from morlnav.evaluate.run import check_stage
    from morlnav.files import write_text

    check_stage(stage)
    _check_output(json_out, "--json", (".json",))
    w = parse_weights(weights) if weights is not None else None
    names = [q.strip() for q in (quirks or "").split(",") if q.strip()]
    if names and lockstep:
        _fail("--quirks needs --free-running: lockstep reproduces the in-process evaluation, quirks change the scan")
    result = run_episodes(ros, policy, stage, episodes, lockstep=lockstep, quirks=names, preference=w)
    console = _console()
    mode = ("lockstep" if lockstep else "free-running") + (f", quirks {', '.join(names)}" if names else "")
    table = Table(title=f"ROS {ros}: {policy} on stage {result['stage']}, {mode}")
    for col in ("episode", "outcome", "steps", *(["in-process", "max deviation (m)"] if lockstep else [])):
        table.add_column(col)
    comparison = result.get("comparison")
    for i, e in enumerate(result["episodes"]):
        extra = [comparison["reference_outcomes"][i], f"{comparison['deviations_m'][i]:.2e}"] if comparison else []
        table.add_row(str(e["episode"]), e["outcome"], str(e["steps"]), *extra)
    console.print(table)
    c = result["commands"]
    if c["count"]:
        console.print(f"commands: {c['count']}, v in [{c['v_min']:.3f}, {c['v_max']:.3f}] m/s, "
                      f"|omega| <= {c['omega_abs_max']:.3f} rad/s")
    if comparison:
        verdict = "reproduced" if comparison["reproduced"] else "NOT reproduced"
        console.print(f"lockstep: the in-process evaluation is {verdict} (max deviation "
                      f"{comparison['max_deviation_m']:.2e} m)")
    if json_out is not None:
        write_text(json_out, json.dumps(result, indent=1))
        console.print(f"wrote {escape(str(json_out))}")
    if comparison and not comparison["reproduced"]:
        raise typer.Exit(1)


def _ros_app(ros: int) -> typer.Typer:
    sub = typer.Typer(no_args_is_help=True,
                      help=f"An exported policy on a ROS {ros} graph with a simulated robot.")

    @sub.command()
    def episode(
        policy: Annotated[Path, typer.Option(help="An exported policy folder (morlnav export).")],
        stage: Annotated[str | None, typer.Option(help="The stage (default: the policy's own).")] = None,
        episodes: Annotated[int, typer.Option(help="Suite episodes to play.")] = 5,
        free_running: Annotated[bool, typer.Option(
            help="Step the robot in real time on the newest command (as a robot), instead of lockstep "
                 "(one step per command, reproducing the in-process evaluation).")] = False,
        quirks: Annotated[str | None, typer.Option(
            help="With --free-running, LDS quirks: zeros (invalid beams as 0.0), varying (246-248 beams), "
                 "5hz (a scan every other step), comma-separated.")] = None,
        weights: Annotated[str | None, typer.Option(help="Multi-objective policies: the preference.")] = None,
        json_out: Annotated[Path | None, typer.Option("--json", help="Write every episode (trajectories too).")] = None,
    ) -> None:
        """Run the policy node and the simulated robot on a real ROS graph; print the outcomes."""
        _ros_episode(ros, policy, stage, episodes, not free_running, quirks, weights, json_out)

    return sub


app.add_typer(_ros_app(2), name="ros2")
app.add_typer(_ros_app(1), name="ros1")


def _check_transfer(option: str = "--transfer") -> None:
    """Refuse ``option`` (MuJoCo's) without the mujoco extra, naming it."""
    from morlnav.evaluate.transfer import check_engine

    try:
        check_engine("mujoco")
    except ImportError as exc:
        _fail(f"{option}: {exc}")


def _write_report(exp_dir: Path, report_out: Path, console, episodes: int = 100, transfer: bool = False,
                  peers: list[Path] = ()) -> None:
    from morlnav.report.experiment_report import write_report

    for p in write_report(exp_dir, report_out, episodes=episodes, console=console, transfer=transfer, peers=peers):
        console.print(f"wrote {escape(str(p))}")


@app.command(name="report")
def report_(
    exp_dir: Annotated[Path, typer.Argument(help="An experiment folder (morlnav experiment ... --out DIR).")],
    out: Annotated[Path | None, typer.Option(help="Report folder (default: DIR/report).")] = None,
    episodes: Annotated[int, typer.Option(help="Suite episodes per seed of each cell's evaluation.")] = 100,
    transfer: Annotated[bool, typer.Option(
        help="A transfer column: each cell's suite also in MuJoCo with a wheeled TurtleBot3 (success there, "
             "and the gap); needs pip install -e '.\\[mujoco]'.")] = False,
    peer: Annotated[list[Path] | None, typer.Option(
        help="A peer's multi-objective learner against MO-TD3: the JSON that benchmarks/capql_peer.py "
             "--mo-run RUN ... --out FILE wrote (a table per file; repeat for more).")] = None,
) -> None:
    """The experiment's report: index.html, report.md with its figures, results.tex (tables for a paper)."""
    from morlnav.experiment import read_experiment

    if transfer:
        _check_transfer()
    read_experiment(exp_dir)  # an experiment there, before anything is evaluated
    report_out = out if out is not None else exp_dir / "report"
    _check_folder(report_out, "--out")
    _write_report(exp_dir, report_out, _console(), episodes, transfer, peer or [])


DEMO_EPISODES = 1000  # ~2 minutes of training on 2 cores with the tuned preset (16 environments)
DEMO_MARK = ".morlnav-demo"  # in --out: this folder is demo's, it may replace what is there


@app.command()
def demo(
    out: Annotated[Path, typer.Option(help="Folder for the run, its evaluation and figures.")] = Path("morlnav-demo"),
    episodes: Annotated[int, typer.Option(help="Training episodes.")] = DEMO_EPISODES,
    seed: Annotated[int, typer.Option(help="Seed.")] = 0,
    force: Annotated[bool, typer.Option(help="Replace an earlier demo in --out.")] = True,
) -> None:
    """Train TD3 (tuned) on stage B, evaluate it on the suite, plot, and say where it all is."""
    from morlnav import api
    from morlnav.files import write_text

    _check_folder(out, "--out")
    ours = (out / DEMO_MARK).is_file()
    if out.is_dir() and any(out.iterdir()) and not ours:
        _fail(f"--out {out} holds files that demo did not write; choose another --out (a new or empty folder)")
    if ours and (out / "run").exists() and not force:
        _fail(f"--out {out} holds an earlier demo; give --force to replace it, or another --out")
    cfg = api.build_config("td3", "B", preset="tuned", episodes=episodes, seeds=[seed])
    console = _console()
    run_dir, fig_dir = out / "run", out / "figures"
    write_text(out / DEMO_MARK, "written by morlnav demo; demo replaces what is in this folder\n")
    console.print(f"training TD3 (tuned) on stage B for {episodes} episodes ...")
    api.train(cfg, run_dir, force=True)
    console.print("evaluating on stage B's suite (100 episodes, no exploration noise) ...")
    summary = api.evaluate_run(run_dir, 100, json_out=out / "eval.json")
    from morlnav.evaluate.suite import format_table

    console.print(format_table(summary))
    figures = api.plot_runs([run_dir], fig_dir, window=50)  # a short run: points every 50 episodes
    video, _ = api.render_run(run_dir, out / "episodes.gif", 3)
    from morlnav.runs.rundir import existing_run_files

    files = ", ".join(n + ("/" if (run_dir / n).is_dir() else "") for n in existing_run_files(run_dir))
    console.print(f"run:        {escape(str(run_dir))} ({escape(files)})")
    console.print(f"evaluation: {escape(str(out / 'eval.json'))}")
    console.print(f"figures:    {escape(str(fig_dir))} ({len(figures)} files)")
    console.print(f"video:      {escape(str(video))}")
    console.print(f"TensorBoard: tensorboard --logdir {escape(str(run_dir / 'tb'))}")


def main() -> None:  # pragma: no cover - for ``python -m morlnav.cli.main``
    app()


if __name__ == "__main__":  # pragma: no cover
    main()
