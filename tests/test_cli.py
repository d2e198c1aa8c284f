"""The ``morlnav`` command line: render, stages and its errors."""

from __future__ import annotations

import re

import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

from morlnav.cli.main import app
from morlnav.sim.stage import available_stages

runner = CliRunner()


def invoke(*args: str):
    return runner.invoke(app, list(args))


def episode_lines(text: str) -> list[str]:
    return [line for line in text.splitlines() if line.startswith("episode ")]


def test_render_gif_goal_policy_succeeds_on_empty(tmp_path):
    out = tmp_path / "sub" / "ep.gif"  # the parent folder is created
    res = invoke("render", "--stage", "empty", "--policy", "goal", "--episodes", "1",
                 "--out", str(out), "--seed", "3")
    assert res.exit_code == 0, res.output
    lines = episode_lines(res.stdout)
    assert len(lines) == 1
    assert "SUCCESS" in lines[0], res.stdout
    steps = int(re.search(r"steps=(\d+)", lines[0]).group(1))
    assert 1 <= steps < 500
    assert str(out) in res.stdout
    assert out.is_file()
    with Image.open(out) as im:
        assert im.format == "GIF"
        assert im.n_frames > 1
        assert im.size == (480, 480)
    assert [p.name for p in out.parent.iterdir()] == ["ep.gif"]  # no temp file left


def test_render_mp4_discrete(tmp_path):
    out = tmp_path / "ep.mp4"
    res = invoke("render", "--stage", "empty", "--policy", "goal", "--episodes", "1",
                 "--discrete", "--out", str(out), "--size", "97")  # odd size: padded to even
    assert res.exit_code == 0, res.output
    assert "SUCCESS" in episode_lines(res.stdout)[0]
    assert out.is_file() and out.stat().st_size > 0
    assert out.read_bytes()[4:8] == b"ftyp"  # an MP4 container


def test_render_random_policy_and_stage_path(tmp_path):
    from importlib import resources

    stage_file = tmp_path / "my_stage.yaml"
    stage_file.write_text((resources.files("morlnav") / "stages" / "empty.yaml").read_text())
    out = tmp_path / "r.gif"
    res = invoke("render", "--stage", str(stage_file), "--policy", "random", "--episodes", "1",
                 "--out", str(out), "--size", "64", "--noise", "0")
    assert res.exit_code == 0, res.output
    assert re.search(r"episode 1: \w+ steps=\d+ return=-?\d+\.\d\d", res.stdout)
    assert out.is_file()


def test_stages_draws_one_png_per_stage(tmp_path):
    out = tmp_path / "pics"
    res = invoke("stages", "--out", str(out))
    assert res.exit_code == 0, res.output
    names = available_stages()
    assert sorted(p.name for p in out.iterdir()) == sorted(f"{n}.png" for n in names)
    for n in names:
        assert n in res.stdout
        with Image.open(out / f"{n}.png") as im:
            assert im.format == "PNG" and im.size == (480, 480)
            arr = np.asarray(im.convert("RGB"))
        assert (arr == (60, 60, 60)).all(axis=-1).any()  # the walls are drawn


def assert_one_line_error(res, *needles: str) -> None:
    assert res.exit_code == 2, res.output
    err = res.stderr.strip()
    assert err.startswith("error: ")
    assert len(err.splitlines()) == 1, err
    assert "Traceback" not in res.output
    for needle in needles:
        assert needle in err, err


def test_unknown_stage_lists_known_stages(tmp_path):
    out = tmp_path / "x.gif"
    res = invoke("render", "--stage", "no_such_stage", "--out", str(out))
    assert_one_line_error(res, "no_such_stage", *available_stages())
    assert not out.exists()


def test_bad_video_suffix(tmp_path):
    out = tmp_path / "x.avi"
    res = invoke("render", "--stage", "empty", "--out", str(out))
    assert_one_line_error(res, ".avi", ".gif, .mp4")
    assert list(tmp_path.iterdir()) == []


def test_bad_policy():
    res = invoke("render", "--stage", "empty", "--policy", "smart")
    assert_one_line_error(res, "smart", "random, goal")


@pytest.mark.parametrize("episodes", ["0", "-1"])
def test_episodes_must_be_positive(episodes):
    res = invoke("render", "--stage", "empty", "--episodes", episodes)
    assert_one_line_error(res, "--episodes")


def test_bad_noise():
    res = invoke("render", "--stage", "empty", "--noise", "-1")
    assert_one_line_error(res, "lidar_noise")


def test_no_args_shows_help():
    res = invoke()
    assert "render" in res.output and "stages" in res.output


def test_every_option_help_is_shown_whole():
    """Rich reads ``[word]`` in a help text as markup and drops it (``pip install -e
    '.[mujoco]'`` showed as ``'.'``): each option's help must appear in ``--help`` as written,
    a ``\\[`` escape shown as ``[``."""
    import typer

    commands = []
    for name, command in typer.main.get_command(app).commands.items():
        subs = getattr(command, "commands", {})  # a group (ros2, ros1): its commands
        commands += [([name, sub], c) for sub, c in subs.items()] if subs else [([name], command)]
    for name, command in commands:
        res = runner.invoke(app, [*name, "--help"], env={"COLUMNS": "100", "NO_COLOR": "1", "TERM": "dumb"})
        assert res.exit_code == 0, res.output
        shown = " ".join(re.sub(r"[│╭╮╰╯─]", " ", res.output).split())
        for param in command.params:
            help_text = getattr(param, "help", None) or ""
            assert " ".join(help_text.replace("\\[", "[").split()) in shown, (name, param.name)


def test_write_video_rejects_suffix_and_cleans_up(tmp_path):
    from morlnav.render.video import write_video

    with pytest.raises(ValueError, match=r"\.webm.*\.gif, \.mp4"):
        write_video([np.zeros((8, 8, 3), np.uint8)] * 2, tmp_path / "a.webm", 10)
    with pytest.raises(ValueError):
        write_video([np.zeros((8, 8, 3), np.uint8), np.zeros((9, 8, 3), np.uint8)],
                    tmp_path / "a.gif", 10)
    assert list(tmp_path.iterdir()) == []


def test_random_policy_is_seeded():
    from morlnav.envs.nav_env import NavEnv
    from morlnav.render.video import random_policy

    env = NavEnv("empty")
    a = [random_policy(env, 5)(None) for _ in range(2)]
    assert np.array_equal(a[0], a[1])
    env_d = NavEnv("empty", discrete=True)
    pol = random_policy(env_d, 1)
    assert all(0 <= int(pol(None)) < 5 for _ in range(20))
