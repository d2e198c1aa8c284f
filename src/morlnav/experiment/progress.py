"""The grid's progress: one live table on a terminal, one plain line per event otherwise.

Each row is a cell: its state, episodes done / total, success over the last 100 episodes
(all seeds), environment steps per second and the time left at its current pace, read
from the ``progress.json`` its worker writes at each segment's end.
"""

from __future__ import annotations

import time
from pathlib import Path

from rich.console import Console
from rich.live import Live
from rich.table import Table

from morlnav.experiment.backends import Monitor
from morlnav.experiment.cells import episodes_done, read_progress
from morlnav.experiment.spec import Cell

REFRESH_SECONDS = 1.0
PLAIN_STEP = 0.1  # without a terminal, a line each time a cell passes another tenth of its episodes


def _duration(seconds: float | None) -> str:
    if seconds is None:
        return "—"
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    return f"{h}:{rest // 60:02d}:{rest % 60:02d}" if h else f"{rest // 60}:{rest % 60:02d}"


class _Row:
    def __init__(self, cell: Cell, run_dir: Path):
        self.cell, self.run_dir = cell, run_dir
        self.state = "waiting"
        self.done = episodes_done(run_dir)
        self.success = self.rate = None
        self.pace: tuple[float, int] | None = None  # (time, episodes) when first seen running
        self.eta = None
        self.reported = int(self.done / cell.config.episodes / PLAIN_STEP)

    def poll(self) -> None:
        info = read_progress(self.run_dir)
        if info is None:
            return
        self.done = max(self.done, int(info.get("episodes", 0)))
        self.success, self.rate = info.get("success_100"), info.get("steps_per_s")
        if self.state in ("running", "submitted"):
            now = time.time()
            if self.pace is None:
                self.pace = (now, self.done)
            elif self.done > self.pace[1]:
                per_episode = (now - self.pace[0]) / (self.done - self.pace[1])
                self.eta = per_episode * (self.cell.config.episodes - self.done)


class GridProgress(Monitor):
    """The live table (``live``) or plain event lines of a grid's run."""

    def __init__(self, out: Path, cells: list[Cell], console: Console, live: bool | None = None):
        self.console = console
        self.live_mode = console.is_terminal if live is None else live
        self.rows = {c.name: _Row(c, out / c.name) for c in cells}
        self.started = time.time()
        self.last_draw = 0.0
        self.live = Live(self._table(), console=console, auto_refresh=False) if self.live_mode else None

    def __enter__(self):
        if self.live is not None:
            self.live.start()
        return self

    def __exit__(self, *exc):
        if self.live is not None:
            self.live.update(self._table(), refresh=True)
            self.live.stop()

    def skipped(self, name: str) -> None:
        self.rows[name].state = "finished earlier"
        self._line(name, "finished earlier: nothing to train")

    def event(self, cell: str, what: str) -> None:
        if cell in self.rows:
            row = self.rows[cell]
            row.state = "running" if what.startswith("started") else what.split(":")[0]
            if row.state in ("running", "submitted"):  # submitted: a Ray task, queued or running
                row.pace = None
            row.poll()
        self._line(cell, what)

    def _line(self, cell: str, what: str) -> None:
        if self.live is not None:
            self.live.console.print(f"[dim]{time.strftime('%H:%M:%S')}[/dim] {cell}: {what}", highlight=False)
            self.live.refresh()
        else:
            self.console.print(f"{time.strftime('%H:%M:%S')} {cell}: {what}", highlight=False, soft_wrap=True)

    def tick(self) -> None:
        now = time.time()
        if now - self.last_draw < REFRESH_SECONDS:
            return
        self.last_draw = now
        for name, row in self.rows.items():
            if row.state not in ("running", "submitted"):
                continue
            row.poll()
            step = int(row.done / row.cell.config.episodes / PLAIN_STEP)
            if self.live is None and step > row.reported:
                row.reported = step
                self._line(name, self._summary(row))
        if self.live is not None:
            self.live.update(self._table(), refresh=True)

    def _summary(self, row: _Row) -> str:
        success = "—" if row.success is None else f"{row.success:.0%}"
        rate = "—" if row.rate is None else f"{row.rate:,.0f}"
        return (f"{row.done}/{row.cell.config.episodes} episodes, success(100) {success}, {rate} steps/s, "
                f"ETA {_duration(row.eta)}")

    def _table(self) -> Table:
        table = Table(title=f"experiment: {len(self.rows)} cells, {_duration(time.time() - self.started)} elapsed")
        for column, justify in (("cell", "left"), ("state", "left"), ("episodes", "right"),
                                ("success(100)", "right"), ("steps/s", "right"), ("ETA", "right")):
            table.add_column(column, justify=justify)
        for name, row in self.rows.items():
            success = "—" if row.success is None else f"{row.success:.0%}"
            active = row.state in ("running", "submitted")
            rate = "—" if row.rate is None or not active else f"{row.rate:,.0f}"
            eta = _duration(row.eta) if active else "—"
            table.add_row(name, row.state, f"{row.done}/{row.cell.config.episodes}", success, rate, eta)
        return table
