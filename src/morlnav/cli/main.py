"""The ``morlnav`` command line.

Commands: ``render`` (record episodes of a policy to a GIF or MP4) and ``stages`` (list
the shipped stages and draw each one). Bad input ends with exit code 2 and one line
``error: ...`` on stderr.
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
    return Console(soft_wrap=True, highlight=False)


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


def main() -> None:  # pragma: no cover - for ``python -m morlnav.cli.main``
    app()


if __name__ == "__main__":  # pragma: no cover
    main()
