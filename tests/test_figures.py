"""Figures from run directories: window means, the CSVs behind each figure, the best-episodes table, errors."""

import csv
import math

import numpy as np
import pytest
import yaml
from PIL import Image

from morlnav.report.figures import (
    best_episodes_table,
    load_run,
    plot_runs,
    reward_curves,
    training_panel,
    window_means,
)

COLUMNS = ["seed", "episode", "reward", "outcome", "steps", "total_steps", "sim_seconds", "wall_seconds",
           "replay_size", "critic_loss", "actor_loss", "r_goal", "r_safety", "r_speed", "r_smoothness",
           "path_length", "min_clearance"]
CYCLE = ["COLLISION_WALL", "COLLISION_OBSTACLE", "TIMEOUT", "SUCCESS"]  # episode e gets CYCLE[(e - 1) % 4]


def make_run(root, name, *, algo="td3", preset="reference", stage="B", episodes=250, reward=None, outcome=None,
             critic=None, actor=None, seeds=(0, 1)):
    """A run dir; reward/outcome/critic/actor are functions of (seed, episode).  Rows alternate between seeds."""
    reward = reward or (lambda s, e: float(e * (s + 1)))
    outcome = outcome or (lambda s, e: CYCLE[(e - 1) % 4] if s == 0 else "TIMEOUT")
    critic = critic or (lambda s, e: 1.0)
    actor = actor or (lambda s, e: 0.5)
    run_dir = root / name
    run_dir.mkdir()
    (run_dir / "config.yaml").write_text(yaml.safe_dump(
        {"algo": algo, "preset": preset, "seeds": list(seeds), "env": {"stage": stage, "n_obstacles": 3}}))
    with (run_dir / "episodes.csv").open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(COLUMNS)
        for e in range(1, episodes + 1):
            for s in seeds:
                row = {"seed": s, "episode": e, "reward": reward(s, e), "outcome": outcome(s, e),
                       "critic_loss": critic(s, e), "actor_loss": actor(s, e)}
                writer.writerow([row.get(c, 0) for c in COLUMNS])
    return run_dir


def read_csv(path):
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def assert_png(path):
    assert path.exists()
    with Image.open(path) as img:
        img.verify()
    with Image.open(path) as img:
        assert img.format == "PNG" and img.width > 300 and img.height > 200


def test_window_means_hand_worked():
    values = [1, 2, 3, 4, np.nan, 6, np.nan, np.nan, 9, 10, 11]
    ends, means = window_means(values, window=4)
    assert ends.tolist() == [4, 8, 11]  # the partial block 9..11 has 3 >= 4/2 episodes, so it is kept
    assert means.tolist() == [2.5, 6.0, 10.0]

    ends, means = window_means(values[:9], window=4)  # partial block of 1 < 2 episodes is dropped
    assert ends.tolist() == [4, 8]

    ends, means = window_means([np.nan, np.nan, 1.0, 3.0], window=2)
    assert ends.tolist() == [2, 4]
    assert math.isnan(means[0]) and means[1] == 2.0

    ends, means = window_means(np.arange(1, 6), window=2)  # exactly half a window is kept
    assert ends.tolist() == [2, 4, 5] and means.tolist() == [1.5, 3.5, 5.0]

    assert window_means([], window=100)[0].size == 0
    with pytest.raises(ValueError, match="window"):
        window_means([1.0], window=0)


def test_load_run_orders_interleaved_rows(tmp_path):
    run = load_run(make_run(tmp_path, "r", episodes=5))
    assert (run.algo, run.preset, run.stage, run.seeds) == ("td3", "reference", "B", (0, 1))
    assert run.episodes[1]["reward"].tolist() == [2.0, 4.0, 6.0, 8.0, 10.0]
    assert run.episodes[0]["outcome"].tolist() == CYCLE + ["COLLISION_WALL"]
    assert run.n_episodes == 5


def test_load_run_errors_name_the_path(tmp_path):
    with pytest.raises(ValueError, match=str(tmp_path / "nope")):
        load_run(tmp_path / "nope")

    run_dir = make_run(tmp_path, "r", episodes=3)
    (run_dir / "episodes.csv").rename(run_dir / "moved.csv")
    with pytest.raises(ValueError, match=str(run_dir / "episodes.csv")):
        load_run(run_dir)

    header, *rows = (run_dir / "moved.csv").read_text().splitlines()
    (run_dir / "episodes.csv").write_text("\n".join([header.replace("critic_loss", "loss"), *rows]))
    with pytest.raises(ValueError, match=f"{run_dir / 'episodes.csv'}.*critic_loss"):
        load_run(run_dir)

    (run_dir / "config.yaml").unlink()
    with pytest.raises(ValueError, match=str(run_dir / "config.yaml")):
        load_run(run_dir)


def test_load_run_rejects_gaps_and_unknown_seeds(tmp_path):
    run_dir = make_run(tmp_path, "r", episodes=3)
    lines = (run_dir / "episodes.csv").read_text().splitlines()
    (run_dir / "episodes.csv").write_text("\n".join(lines[:1] + lines[3:]))  # drop episode 1 of both seeds
    with pytest.raises(ValueError, match="gaps"):
        load_run(run_dir)
    (run_dir / "config.yaml").write_text(yaml.safe_dump({"algo": "td3", "preset": "reference", "seeds": [0],
                                                          "env": {"stage": "B"}}))
    with pytest.raises(ValueError, match="seed 1"):
        load_run(run_dir)


def test_reward_curve_csv_has_hand_worked_means_and_bands(tmp_path):
    # Seed 0 earns e, seed 1 earns 2e.  Windows 1-100, 101-200, 201-250 (50 >= 100/2, kept).
    # Seed 0's means: 50.5, 150.5, 225.5; seed 1's: twice that.
    runs = [load_run(make_run(tmp_path, "ref")),
            load_run(make_run(tmp_path, "tuned", preset="tuned", seeds=(3,), reward=lambda s, e: -1.0)),
            load_run(make_run(tmp_path, "a", stage="A", episodes=30))]
    paths = reward_curves(runs, tmp_path / "out")
    assert [p.name for p in paths] == ["reward_curves_A.png", "reward_curves_A.csv",
                                       "reward_curves_B.png", "reward_curves_B.csv"]
    rows = read_csv(tmp_path / "out" / "reward_curves_B.csv")
    ref = [r for r in rows if r["preset"] == "reference"]
    assert [int(r["episode_end"]) for r in ref] == [100, 200, 250]
    assert [float(r["mean"]) for r in ref] == [75.75, 225.75, 338.25]
    assert [float(r["low"]) for r in ref] == [50.5, 150.5, 225.5]
    assert [float(r["high"]) for r in ref] == [101.0, 301.0, 451.0]
    assert {r["n_seeds"] for r in ref} == {"2"}
    tuned = [r for r in rows if r["preset"] == "tuned"]
    assert [(r["algo"], r["mean"], r["low"], r["high"], r["n_seeds"]) for r in tuned] == [("td3", "-1.0", "-1.0",
                                                                                          "-1.0", "1")] * 3
    # A 30-episode run still gets a point: the window shrinks to 30.
    short = read_csv(tmp_path / "out" / "reward_curves_A.csv")
    assert [(r["episode_end"], float(r["mean"])) for r in short] == [("30", (15.5 + 31.0) / 2)]
    for path in paths[::2]:
        assert_png(path)


def test_panel_csv_counts_outcomes_and_ignores_nan_losses(tmp_path):
    # Seed 0 has no updates in its first 100 episodes; afterwards its critic loss is 1, seed 1's always 3.
    run = load_run(make_run(tmp_path, "r", critic=lambda s, e: 3.0 if s else (np.nan if e <= 100 else 1.0)))
    png = training_panel(run, tmp_path / "out")
    assert png.name == "panel_td3_reference_B.png"
    assert_png(png)
    rows = read_csv(png.with_suffix(".csv"))

    def series(name):
        return {int(r["episode"]): float(r["value"]) for r in rows if r["series"] == name}

    # By episode 10, seed 0 (cycling) has 3 wall, 3 obstacle, 2 timeout, 2 success; seed 1 has 10 timeouts.
    # By 250: success = 62 multiples of 4, wall 1,5,..,249 = 63, obstacle 2,..,250 = 63, timeout 62 + 250.
    expected = {"SUCCESS": (2, 62), "COLLISION_WALL": (3, 63), "COLLISION_OBSTACLE": (3, 63), "TIMEOUT": (12, 312)}
    for outcome, (at_10, at_250) in expected.items():
        counts = series(f"cumulative_{outcome}")
        assert len(counts) == 250 and (counts[10], counts[250]) == (at_10, at_250)
    assert series("critic_loss") == {100: 3.0, 200: 2.0, 250: 2.0}
    assert series("actor_loss") == {100: 0.5, 200: 0.5, 250: 0.5}
    assert series("reward") == {100: 75.75, 200: 225.75, 250: 338.25}


def test_panel_for_dqn_has_nan_actor_series(tmp_path):
    run = load_run(make_run(tmp_path, "r", algo="dqn", episodes=40, actor=lambda s, e: np.nan))
    png = training_panel(run, tmp_path / "out", window=20)
    assert_png(png)
    actor = [r for r in read_csv(png.with_suffix(".csv")) if r["series"] == "actor_loss"]
    assert [(r["episode"], r["value"], r["n_seeds"]) for r in actor] == [("20", "nan", "0"), ("40", "nan", "0")]


def test_best_episodes_table_picks_best_windows_beside_paper(tmp_path):
    # Window 50, per-block rewards chosen out of order; seed 1 earns 10 more than seed 0 everywhere.
    blocks = [-500.0, -100.0, -300.0, -200.0, -400.0]
    td3 = make_run(tmp_path, "td3", reward=lambda s, e: blocks[(e - 1) // 50] + 10 * s)
    other = make_run(tmp_path, "mo", algo="mo-td3", stage="empty", episodes=120)
    table = best_episodes_table([load_run(td3), load_run(other)], tmp_path / "out", window=50)
    rows = read_csv(table)
    ours = [r for r in rows if r["run"] == "td3"]
    assert [(int(r["rank"]), int(r["episode"]), float(r["reward"])) for r in ours] == [
        (1, 100, -95.0), (2, 200, -195.0), (3, 150, -295.0), (4, 250, -395.0)]
    # The paper's (B, td3) numbers as printed, including the 2064 its notes flag.
    assert [(r["paper_episode"], r["paper_reward"]) for r in ours] == [
        ("3600", "-1637"), ("3500", "-1766"), ("3300", "2064"), ("3400", "-2103")]
    mo = [r for r in rows if r["run"] == "mo"]
    assert [r["episode"] for r in mo] == ["100", "50", "", ""]  # 120 episodes: windows 50 and 100 only
    assert {(r["paper_episode"], r["paper_reward"]) for r in mo} == {("", "")}

    md = (tmp_path / "out" / "best_episodes.md").read_text()
    assert "| td3 (reference) | B | 1 | 100 | -95.0 | 3600 | -1637 |" in md
    assert "| mo-td3 (reference) | empty | 3 |  |  |  |  |" in md
    assert "most likely -2064" in md


def test_plot_runs_writes_everything(tmp_path):
    dirs = [make_run(tmp_path, "td3"), make_run(tmp_path, "dqn", algo="dqn", stage="A", actor=lambda s, e: np.nan)]
    out = tmp_path / "deep" / "out"
    paths = plot_runs(dirs, out)
    assert sorted(p.name for p in paths) == sorted([
        "reward_curves_A.png", "reward_curves_A.csv", "reward_curves_B.png", "reward_curves_B.csv",
        "panel_td3_reference_B.png", "panel_td3_reference_B.csv", "panel_dqn_reference_A.png",
        "panel_dqn_reference_A.csv", "best_episodes.csv", "best_episodes.md"])
    assert all(p.parent == out and p.stat().st_size > 0 for p in paths)
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in paths)  # no temp files left behind
    for path in paths:
        if path.suffix == ".png":
            assert_png(path)
    with pytest.raises(ValueError, match="no run"):
        plot_runs([], out)
