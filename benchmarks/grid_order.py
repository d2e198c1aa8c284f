"""How long a grid takes on a pool of workers in the grid's order and costliest first.

Replays the measured one-core training time of every cell of an experiment report
(``results.json``'s ``wall_minutes``; default docs/paper-2026-12-24's, the ``paper-morl`` grid under
``tuned``) through a pool of ``--workers`` workers, each cell starting on the first worker
free: once in the grid's order, once in the order ``morlnav experiment`` starts cells
(:func:`morlnav.experiment.runner.longest_first`, from the cells' algorithms alone, as before
training). Prints each order's makespan, and the two lower bounds (the work spread evenly
over the workers; the longest cell). A replay: the cells' times are fixed, shared-machine
noise in them included.

    python benchmarks/grid_order.py [docs/paper-2026-12-24/results.json] [--workers 2 3 5]
"""

from __future__ import annotations

import argparse
import heapq
import json
from pathlib import Path

from morlnav.agents import get_algorithm


def makespan(minutes: list[float], workers: int) -> float:
    """Each cell starts on the worker that is free first; the grid ends with the last cell."""
    free = [0.0] * workers
    for m in minutes:
        heapq.heappush(free, heapq.heappop(free) + m)
    return max(free)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", nargs="?", default="docs/paper-2026-12-24/results.json")
    parser.add_argument("--workers", type=int, nargs="+", default=[2, 3, 5])
    args = parser.parse_args()
    cells = json.loads(Path(args.results).read_text())["cells"]  # in the grid's order
    grid = [(c["wall_minutes"], get_algorithm(c["algo"]).relative_cost * c["episodes"]) for c in cells.values()]
    costliest = sorted(grid, key=lambda c: c[1], reverse=True)  # as longest_first: stable
    total, longest = sum(m for m, _ in grid), max(m for m, _ in grid)
    print(f"{len(grid)} cells, {total:.1f} one-core minutes, the longest {longest:.1f}")
    print("workers | grid order (min) | costliest first (min) | work / workers (min)")
    for w in args.workers:
        print(f"{w:7d} | {makespan([m for m, _ in grid], w):16.1f} | "
              f"{makespan([m for m, _ in costliest], w):21.1f} | {total / w:20.1f}")


if __name__ == "__main__":
    main()
