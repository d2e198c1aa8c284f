"""The ``morlnav`` command line.

Commands: ``demo`` (train, evaluate and plot in a few minutes), ``train``, ``eval``,
``compare`` and ``pareto`` (multi-objective against single-objective agents), ``plot``,
``render`` (record episodes of a scripted policy to a GIF or MP4) and ``stages``
(list the shipped stages and draw each one). Bad input ends with exit code 2 and one line
``error: ...`` on stderr; nothing already written is lost.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

app = typer.Typer(
    no_args_is_help=True,
    add_completion=False,
    help="Single- and multi-objective RL navigation on a JAX TurtleBot3 simulator.",
)

USAGE_ERROR = 2


def _fail(message: str) -> None:
    """Print one ``error: ...`` line to stderr and exit with code 2."""
    line = " ".join(str(message).split())  # one line, whatever the message holds
    typer.echo(f"error: {line}", err=True)
    raise typer.Exit(USAGE_ERROR)


def _console() -> Console:
    # Wide tables (compare, the front) are cut at 80 columns when output is not a terminal
    # (a pipe, a log file); there, lay them out 200 wide instead (COLUMNS still wins).
    import os
    import sys

    wide = None if sys.stdout.isatty() or "COLUMNS" in os.environ else 200
    return Console(soft_wrap=True, highlight=False, width=wide)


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
    from morlnav.render.video import POLICIES, check_video_suffix, make_policy, record_episodes

    if policy not in POLICIES:
        _fail(f"unknown policy {policy!r}; known policies: {', '.join(POLICIES)}")
    if episodes < 1:
        _fail(f"--episodes must be >= 1, got {episodes}")
    if not fps > 0:
        _fail(f"--fps must be > 0, got {fps}")
    if size < 16:
        _fail(f"--size must be >= 16 pixels, got {size}")
    try:
        check_video_suffix(out)
        from morlnav.envs.nav_env import NavEnv

        env = NavEnv(stage, discrete=discrete, lidar_noise=noise, render_mode="rgb_array")
    except ValueError as exc:  # StageError is a ValueError
        _fail(str(exc))

    console = _console()
    pol = make_policy(policy, env, seed)
    frames, summaries = record_episodes(env, pol, episodes, seed, size=size)
    env.close()
    for s in summaries:
        colour = "green" if s["outcome"] == "SUCCESS" else "red"
        console.print(f"episode {s['episode'] + 1}: [{colour}]{s['outcome']}[/{colour}] "
                      f"steps={s['steps']} return={s['return']:.2f}")
    try:
        from morlnav.render.video import write_video

        path = write_video(frames, out, fps)
    except (ValueError, OSError) as exc:
        _fail(f"cannot write {out}: {exc}")
    console.print(f"wrote {escape(str(path))} ({len(frames)} frames)")


@app.command()
def stages(
    out: Annotated[Path, typer.Option(help="Folder for the stage pictures.")] = Path("stages"),
    size: Annotated[int, typer.Option(help="Picture size in pixels (square).")] = 480,
) -> None:
    """List the shipped stages and draw each one (walls, boxes, movers at t = 0) to a PNG."""
    from morlnav.render.frame import draw_world
    from morlnav.sim.stage import StageError, available_stages, load_stage

    console = _console()
    table = Table(title="shipped stages")
    table.add_column("name", style="bold")
    table.add_column("static boxes", justify="right")
    table.add_column("movers", justify="right")
    table.add_column("description")
    loaded = []
    for name in available_stages():
        try:
            st = load_stage(name)
        except StageError as exc:
            _fail(str(exc))
        loaded.append(st)
        table.add_row(escape(name), str(len(st.static_boxes)), str(len(st.movers)),
                      escape(st.description))
    console.print(table)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        _fail(f"cannot create {out}: {exc}")
    for name, st in zip(available_stages(), loaded, strict=True):
        boxes = np.array([[*b.center, *b.half_size] for b in st.static_boxes], np.float32)
        movers = np.array([m.position(0.0) for m in st.movers], np.float32)
        radius = np.array([m.radius for m in st.movers], np.float32)
        canvas = draw_world(st.arena_half_width, boxes.reshape(-1, 4), movers.reshape(-1, 2),
                            radius, size=size)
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
    algo: Annotated[str, typer.Option(help="Algorithm: dqn, ddpg, td3 (scalar reward) or mo-td3, mo-ddpg, "
                                           "envelope-dqn (vector reward, one model for every preference).")],
    out: Annotated[Path, typer.Option(help="Run directory (config.yaml, episodes.csv, tb/, checkpoints/).")],
    stage: Annotated[str, typer.Option(help="Shipped stage name or path to a stage YAML.")] = "B",
    episodes: Annotated[int, typer.Option(help="Episodes to train (per seed).")] = 4000,
    seed: Annotated[int, typer.Option(help="Seed (ignored when --seeds is given).")] = 0,
    seeds: Annotated[str | None, typer.Option(help="Several seeds trained at once with vmap, e.g. 0,1,2.")] = None,
    preset: Annotated[str, typer.Option(help="Settings: reference (SPEC §4) or tuned.")] = "tuned",
    set_: Annotated[list[str] | None,
                    typer.Option("--set", help="Override a setting: key=value, e.g. agent.lr=1e-3.")] = None,
    resume: Annotated[bool, typer.Option(help="Continue the run in --out from its newest checkpoint.")] = False,
    force: Annotated[bool, typer.Option(help="Replace an existing run in --out.")] = False,
    progress: Annotated[bool, typer.Option(help="Show a progress bar.")] = True,
) -> None:
    """Train an agent, episode by episode, as in the paper."""
    from morlnav.train.checkpoint import CheckpointError
    from morlnav.train.config import ConfigError, build_config, parse_set
    from morlnav.train.runner import train as run_training

    try:
        cfg = build_config(algo, stage, preset=preset, episodes=episodes, seeds=_parse_seeds(seed, seeds),
                           settings=parse_set(set_ or []))
        run_training(cfg, out, resume=resume, force=force, progress=progress)
    except (ConfigError, CheckpointError) as exc:
        _fail(str(exc))
    _console().print(f"trained {cfg.algo} on {cfg.env.stage}: {escape(str(out / 'episodes.csv'))}")


@app.command(name="eval")
def eval_(
    run_dir: Annotated[Path, typer.Argument(help="A training run directory.")],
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
) -> None:
    """Evaluate a trained run on the fixed seeded suite of its stage (no exploration noise)."""
    from morlnav.agents.preferences import parse_weights
    from morlnav.evaluate.pareto import format_front_table
    from morlnav.evaluate.run import evaluate_front_run, evaluate_run, render_run
    from morlnav.evaluate.suite import format_table
    from morlnav.sim.stage import StageError
    from morlnav.train.checkpoint import CheckpointError
    from morlnav.train.config import ConfigError

    console = _console()
    try:
        if weights is not None and weights_grid is not None:
            raise ValueError("--weights and --weights-grid exclude each other: one preference, or a grid of them")
        w = parse_weights(weights) if weights is not None else None
        if weights_grid is not None:
            summary = evaluate_front_run(run_dir, grid=weights_grid, episodes=episodes, stage=stage,
                                         json_out=json_out)
            console.print(format_front_table(summary))
        else:
            summary = evaluate_run(run_dir, episodes, stage=stage, json_out=json_out, weights=w)
            if "preference" in summary:
                console.print("preference (goal, safety, speed, smoothness): "
                              + ", ".join(f"{x:.3f}" for x in summary["preference"]))
            console.print(format_table(summary))
        if json_out is not None:
            console.print(f"wrote {escape(str(json_out))}")
        if render_out is not None:
            path, _ = render_run(run_dir, render_out, render_episodes, stage=stage, weights=w)
            console.print(f"wrote {escape(str(path))}")
    except (ConfigError, CheckpointError, StageError, ValueError, OSError) as exc:
        _fail(str(exc))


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
    from morlnav.evaluate.compare import compare_runs, format_compare_table, write_compare_csv
    from morlnav.evaluate.suite import write_json
    from morlnav.sim.stage import StageError
    from morlnav.train.checkpoint import CheckpointError
    from morlnav.train.config import ConfigError

    console = _console()
    try:
        names = [p.strip() for p in preferences.split(",") if p.strip()]
        result = compare_runs(run_dirs, episodes, stage=stage, preferences=names)
        console.print(format_compare_table(result))
        for path, write in ((json_out, write_json), (csv_out, write_compare_csv)):
            if path is not None:
                write(result, path)
                console.print(f"wrote {escape(str(path))}")
    except (ConfigError, CheckpointError, StageError, ValueError, OSError) as exc:
        _fail(str(exc))


@app.command()
def pareto(
    run_dir: Annotated[Path, typer.Argument(help="A multi-objective training run directory.")],
    against: Annotated[list[Path] | None, typer.Option(
        help="Single-objective runs to draw on the front (repeat the option).")] = None,
    out: Annotated[Path, typer.Option(help="Folder for pareto.json, the figures and their CSVs.")] = Path("pareto"),
    grid: Annotated[int, typer.Option(help="Partitions of the weights grid (3: 20 preferences).")] = 3,
    sweep: Annotated[int, typer.Option(help="Points of the safety-weight sweep (>= 2).")] = 6,
    episodes: Annotated[int, typer.Option(help="Suite episodes per preference and seed.")] = 50,
) -> None:
    """The front with single-objective agents on it, the safety sweep, the hypervolume over training."""
    from morlnav.report.pareto_report import pareto_report
    from morlnav.train.checkpoint import CheckpointError

    try:
        paths = pareto_report(run_dir, against or [], out, grid=grid, sweep=sweep, episodes=episodes,
                              console=_console())
    except (CheckpointError, ValueError, OSError) as exc:
        _fail(str(exc))
    for p in paths:
        _console().print(f"wrote {escape(str(p))}")


@app.command()
def plot(
    run_dirs: Annotated[list[Path], typer.Argument(help="Training run directories.")],
    out: Annotated[Path, typer.Option(help="Folder for the figures and their CSVs.")] = Path("figures"),
    window: Annotated[int, typer.Option(help="Episodes per point (the paper: 100).")] = 100,
) -> None:
    """The paper's figures from your runs: reward curves, the 2x2 training panel, the four best episodes."""
    from morlnav.report.figures import plot_runs

    if window < 1:
        _fail(f"--window must be >= 1, got {window}")
    try:
        from morlnav.report.pareto_figures import hypervolume_figure

        paths = plot_runs(run_dirs, out, window=window) + hypervolume_figure(run_dirs, out)
    except (ValueError, OSError) as exc:
        _fail(str(exc))
    console = _console()
    for p in paths:
        console.print(f"wrote {escape(str(p))}")


DEMO_EPISODES = 400


@app.command()
def demo(
    out: Annotated[Path, typer.Option(help="Folder for the run, its evaluation and figures.")] = Path("morlnav-demo"),
    episodes: Annotated[int, typer.Option(help="Training episodes.")] = DEMO_EPISODES,
    seed: Annotated[int, typer.Option(help="Seed.")] = 0,
    force: Annotated[bool, typer.Option(help="Replace an earlier demo in --out.")] = True,
) -> None:
    """Train TD3 (tuned) on stage B, evaluate it on the suite, plot, and say where it all is."""
    from morlnav.evaluate.run import evaluate_run, render_run
    from morlnav.evaluate.suite import format_table
    from morlnav.report.figures import plot_runs
    from morlnav.train.checkpoint import CheckpointError
    from morlnav.train.config import ConfigError, build_config
    from morlnav.train.runner import train as run_training

    console = _console()
    run_dir, fig_dir = out / "run", out / "figures"
    try:
        cfg = build_config("td3", "B", preset="tuned", episodes=episodes, seeds=[seed])
        console.print(f"training TD3 (tuned) on stage B for {episodes} episodes ...")
        run_training(cfg, run_dir, force=force)
        console.print("evaluating on stage B's suite (100 episodes, no exploration noise) ...")
        summary = evaluate_run(run_dir, 100, json_out=out / "eval.json")
        console.print(format_table(summary))
        figures = plot_runs([run_dir], fig_dir, window=50)  # a short run: points every 50 episodes
        video, _ = render_run(run_dir, out / "episodes.gif", 3)
    except (ConfigError, CheckpointError, ValueError, OSError) as exc:
        _fail(str(exc))
    console.print(f"run:        {escape(str(run_dir))} (config.yaml, episodes.csv, tb/, checkpoints/)")
    console.print(f"evaluation: {escape(str(out / 'eval.json'))}")
    console.print(f"figures:    {escape(str(fig_dir))} ({len(figures)} files)")
    console.print(f"video:      {escape(str(video))}")
    console.print(f"TensorBoard: tensorboard --logdir {escape(str(run_dir / 'tb'))}")


def main() -> None:  # pragma: no cover - for ``python -m morlnav.cli.main``
    app()


if __name__ == "__main__":  # pragma: no cover
    main()
