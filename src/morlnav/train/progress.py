"""What a training process shows while it runs: a progress bar and TensorBoard scalars."""

from __future__ import annotations

from collections import deque
from pathlib import Path

import numpy as np

from morlnav.runs.config import RunConfig
from morlnav.runs.logs import PARETO_COLUMNS, REWARD_COLUMNS, WEIGHT_COLUMNS
from morlnav.runs.rundir import TENSORBOARD
from morlnav.sim.outcomes import SUCCESS
from morlnav.sim.stage import stage_label

EPISODE_SCALARS = ("reward", "steps", "critic_loss", "actor_loss", *REWARD_COLUMNS, "path_length", "min_clearance")


class ProgressBar:
    """A rich progress bar: episodes, success over the last 100, steps/s."""

    def __init__(self, cfg: RunConfig, start: int, enabled: bool):
        self.enabled = enabled
        self.recent = deque(maxlen=100 * len(cfg.seeds))
        if not enabled:
            return
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

        stage = stage_label(cfg.env.stage)
        self.bar = Progress(TextColumn(f"{cfg.algo} {stage} seeds {','.join(map(str, cfg.seeds))}"),
                            BarColumn(), MofNCompleteColumn(), TextColumn("{task.fields[stats]}"),
                            TimeElapsedColumn(), transient=False)
        self.task = self.bar.add_task("train", total=cfg.episodes, completed=start, stats="")
        self.bar.start()

    def update(self, episodes_done: int, rows: list[dict], steps_per_s: float) -> None:
        self.recent.extend(r["outcome"] == SUCCESS for r in rows)
        if self.enabled:
            rate = np.mean(self.recent) if self.recent else 0.0
            self.bar.update(self.task, completed=episodes_done,
                            stats=f"success(100) {rate:5.1%}  {steps_per_s:,.0f} steps/s")

    def close(self) -> None:
        if self.enabled:
            self.bar.stop()


class TensorBoard:
    """Per seed, ``DIR/tb/seed_S``: every episode's scalars, success over the last 100, the
    preference (multi-objective) and the Pareto evaluations."""

    def __init__(self, run_dir: Path, cfg: RunConfig, start: int):
        self.writers = {}
        if not cfg.train.tensorboard:
            return
        from tensorboardX import SummaryWriter

        # purge_step drops events after the checkpoint that a killed run had written.
        self.writers = {s: SummaryWriter(str(run_dir / TENSORBOARD / f"seed_{s}"), purge_step=start + 1)
                        for s in cfg.seeds}
        self.recent = {s: deque(maxlen=100) for s in cfg.seeds}

    def write(self, rows: list[dict]) -> None:
        for r in rows:
            w = self.writers.get(r["seed"])
            if w is None:
                continue
            ep = r["episode"]
            self.recent[r["seed"]].append(r["outcome"] == SUCCESS)
            for name in EPISODE_SCALARS:
                v = float(r[name])
                if not np.isnan(v):
                    w.add_scalar(f"episode/{name}", v, ep)
            w.add_scalar("episode/success_rate_100", float(np.mean(self.recent[r["seed"]])), ep)
            for name in WEIGHT_COLUMNS:
                if name in r:
                    w.add_scalar(f"preference/{name}", float(r[name]), ep)

    def write_pareto(self, rows: list[dict]) -> None:
        for r in rows:
            w = self.writers.get(r["seed"])
            if w is not None:
                for name in PARETO_COLUMNS[3:]:  # the front metrics and outcome rates
                    w.add_scalar(f"pareto/{name}", float(r[name]), r["episode"])

    def close(self) -> None:
        for w in self.writers.values():
            w.flush()
            w.close()
