"""Stages as data: the arena, static boxes and moving-obstacle loops of one world.

A stage is a YAML (or JSON) file::

    name: B
    description: six moving cylinders
    arena_half_width: 2.35          # walls' inner faces at +-2.35 m
    static_boxes:                   # axis-aligned boxes (optional)
      - {center: [0.0, 1.8], half_size: [0.1, 0.55]}
    movers:                         # cylinders on looping keyframe paths (optional)
      - name: mover1
        radius: 0.16
        period: 160.0
        keyframes: [[0.0, 2.0, 2.0], [10.0, 1.5, 1.0], ...]   # [t, x, y]

Keyframe times start at 0, increase strictly and end at or before ``period``; the
mover moves linearly between keyframes and, after the last one, back to the first at
``period``. Shipped stages live in this package's ``stages/`` folder and load by name;
any other file loads by path.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np
import yaml


class StageError(ValueError):
    """A stage name is unknown or a stage file is malformed."""


# Where an episode may start and end (the simulator's reset samples these): the start at
# least START_STATIC_MARGIN from walls and boxes and START_MOVER_MARGIN from every mover,
# the goal at least START_STATIC_MARGIN from walls and boxes and MIN_GOAL_DISTANCE from
# the start.
START_STATIC_MARGIN = 0.35
START_MOVER_MARGIN = 0.5
MIN_GOAL_DISTANCE = 1.0
FREE_SPACE_GRID = 0.1  # m, the lattice on which a stage's free space is checked when it is loaded


@dataclass(frozen=True)
class Box:
    center: tuple[float, float]
    half_size: tuple[float, float]


@dataclass(frozen=True)
class Mover:
    name: str
    radius: float
    period: float
    keyframes: tuple[tuple[float, float, float], ...]  # (t, x, y), closed loop

    def position(self, t: float) -> tuple[float, float]:
        """Centre at time ``t`` (seconds on the mover's own clock), in NumPy."""
        x, y = self.positions(float(t))
        return float(x), float(y)

    def positions(self, t) -> np.ndarray:
        """Centres ``(..., 2)`` at the times ``t`` (any shape; the mover's own clock): linear
        between keyframes, looping."""
        kf = np.asarray(self.keyframes, dtype=np.float64)
        tau = np.asarray(t, np.float64) % self.period
        return np.stack([np.interp(tau, kf[:, 0], kf[:, 1]), np.interp(tau, kf[:, 0], kf[:, 2])], axis=-1)


@dataclass(frozen=True)
class Stage:
    name: str
    description: str = ""
    arena_half_width: float = 2.35
    static_boxes: tuple[Box, ...] = field(default_factory=tuple)
    movers: tuple[Mover, ...] = field(default_factory=tuple)
    source: str = "<memory>"


_TOP_KEYS = {"name", "description", "arena_half_width", "static_boxes", "movers"}
_BOX_KEYS = {"center", "half_size"}
_MOVER_KEYS = {"name", "radius", "period", "keyframes"}


def _stages_dir():
    return resources.files("morlnav") / "stages"


def stage_label(stage: str) -> str:
    """A stage as tables and figures name it: a shipped name, or a stage file's name without
    its folder and suffix."""
    return Path(stage).stem if str(stage).endswith((".yaml", ".yml", ".json")) else str(stage)


def available_stages() -> list[str]:
    """Names of the stages shipped with the package, sorted."""
    return sorted(p.name[: -len(".yaml")] for p in _stages_dir().iterdir() if p.name.endswith(".yaml"))


def _number(value, where: str, src: str, *, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise StageError(f"{src}: field '{where}' must be a finite number, got {value!r}")
    if positive and value <= 0:
        raise StageError(f"{src}: field '{where}' must be > 0, got {value!r}")
    return float(value)


def _pair(value, where: str, src: str, *, positive: bool = False) -> tuple[float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise StageError(f"{src}: field '{where}' must be a list of two numbers, got {value!r}")
    return (
        _number(value[0], f"{where}[0]", src, positive=positive),
        _number(value[1], f"{where}[1]", src, positive=positive),
    )


def _check_keys(obj, allowed: set[str], required: set[str], where: str, src: str) -> None:
    if not isinstance(obj, dict):
        raise StageError(f"{src}: field '{where}' must be a mapping, got {type(obj).__name__}")
    unknown = sorted(set(obj) - allowed)
    if unknown:
        raise StageError(
            f"{src}: unknown field '{where}.{unknown[0]}' (allowed: {', '.join(sorted(allowed))})"
            if where
            else f"{src}: unknown field '{unknown[0]}' (allowed: {', '.join(sorted(allowed))})"
        )
    missing = sorted(required - set(obj))
    if missing:
        prefix = f"{where}." if where else ""
        raise StageError(f"{src}: missing field '{prefix}{missing[0]}'")


def _list_field(data: dict, key: str, src: str) -> list:
    """An optional list field (missing or null: empty)."""
    value = data.get(key) or []
    if not isinstance(value, list):
        raise StageError(f"{src}: field '{key}' must be a list")
    return value


def stage_from_dict(data, source: str = "<memory>") -> Stage:
    """Validate a parsed stage mapping and build a :class:`Stage`.

    Raises :class:`StageError` naming the offending field and the file.
    """
    src = source
    _check_keys(data, _TOP_KEYS, {"name"}, "", src)
    name = data["name"]
    if not isinstance(name, str) or not name:
        raise StageError(f"{src}: field 'name' must be a non-empty string, got {name!r}")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise StageError(f"{src}: field 'description' must be a string")
    half = _number(data.get("arena_half_width", 2.35), "arena_half_width", src, positive=True)

    boxes = []
    for i, b in enumerate(_list_field(data, "static_boxes", src)):
        where = f"static_boxes[{i}]"
        _check_keys(b, _BOX_KEYS, _BOX_KEYS, where, src)
        c = _pair(b["center"], f"{where}.center", src)
        h = _pair(b["half_size"], f"{where}.half_size", src, positive=True)
        if abs(c[0]) + h[0] > half or abs(c[1]) + h[1] > half:
            raise StageError(f"{src}: field '{where}' reaches outside the arena (half width {half})")
        boxes.append(Box(c, h))

    movers = []
    for i, m in enumerate(_list_field(data, "movers", src)):
        where = f"movers[{i}]"
        _check_keys(m, _MOVER_KEYS, {"radius", "period", "keyframes"}, where, src)
        radius = _number(m["radius"], f"{where}.radius", src, positive=True)
        period = _number(m["period"], f"{where}.period", src, positive=True)
        kfs = m["keyframes"]
        if not isinstance(kfs, list) or len(kfs) < 1:
            raise StageError(f"{src}: field '{where}.keyframes' must be a non-empty list of [t, x, y]")
        frames = []
        for j, kf in enumerate(kfs):
            kw = f"{where}.keyframes[{j}]"
            if not isinstance(kf, (list, tuple)) or len(kf) != 3:
                raise StageError(f"{src}: field '{kw}' must be [t, x, y], got {kf!r}")
            t, x, y = (_number(v, kw, src) for v in kf)
            if abs(x) + radius > half or abs(y) + radius > half:
                raise StageError(f"{src}: field '{kw}' puts the mover outside the arena")
            frames.append((t, x, y))
        if frames[0][0] != 0.0:
            raise StageError(f"{src}: field '{where}.keyframes[0]' must start at t = 0")
        for j in range(1, len(frames)):
            if frames[j][0] <= frames[j - 1][0]:
                raise StageError(
                    f"{src}: field '{where}.keyframes[{j}]' time must be greater than the one before"
                )
        if frames[-1][0] > period:
            raise StageError(f"{src}: field '{where}.keyframes' ends after the period {period}")
        if frames[-1][0] < period:  # close the loop: back to the first keyframe at `period`
            frames.append((period, frames[0][1], frames[0][2]))
        movers.append(Mover(str(m.get("name", f"mover{i + 1}")), radius, period, tuple(frames)))

    _check_overlaps(boxes, movers, src)
    stage = Stage(name, description, half, tuple(boxes), tuple(movers), source)
    free_start_goal(stage)  # a stage that cannot host an episode fails here, not in a reset loop
    return stage


def _segment_box_distance(p, q, box: Box) -> float:
    """Exact distance from the segment ``p``-``q`` to an axis-aligned box: 0 when the segment
    meets it (slab clipping), else the smallest distance from a segment end to the box or
    from a box corner to the segment (two disjoint convex polygons are nearest at a vertex)."""
    p, q = np.asarray(p, np.float64), np.asarray(q, np.float64)
    c, h = np.asarray(box.center, np.float64), np.asarray(box.half_size, np.float64)
    d = q - p
    lo, hi = 0.0, 1.0
    for axis in range(2):
        a, b = c[axis] - h[axis] - p[axis], c[axis] + h[axis] - p[axis]
        if d[axis] == 0.0:
            if a > 0.0 or b < 0.0:
                lo, hi = 1.0, 0.0  # parallel to the slab and outside it
                break
            continue
        t1, t2 = sorted((a / d[axis], b / d[axis]))
        lo, hi = max(lo, t1), min(hi, t2)
    if lo <= hi:
        return 0.0

    def point_box(x):
        return float(np.linalg.norm(np.maximum(np.abs(x - c) - h, 0.0)))

    def point_segment(x):
        u = 0.0 if not d.any() else float(np.clip(np.dot(x - p, d) / np.dot(d, d), 0.0, 1.0))
        return float(np.linalg.norm(x - (p + u * d)))

    corners = [c + h * np.array([sx, sy]) for sx in (-1.0, 1.0) for sy in (-1.0, 1.0)]
    return min(point_box(p), point_box(q), *(point_segment(x) for x in corners))


def _check_overlaps(boxes: list[Box], movers: list[Mover], src: str) -> None:
    """Static boxes must not overlap (touching is fine) and no mover's loop may pass through
    a box: such geometry has no single answer to "which obstacle did the robot hit", and a
    physics engine (MuJoCo) cannot hold it either. :class:`StageError` naming the fields."""
    for j, b in enumerate(boxes):
        for i in range(j):
            a = boxes[i]
            gap = np.abs(np.subtract(a.center, b.center)) - np.add(a.half_size, b.half_size)
            if np.all(gap < -1e-9):
                raise StageError(f"{src}: field 'static_boxes[{j}]' overlaps static_boxes[{i}]; boxes may touch "
                                 "but not overlap")
    for i, m in enumerate(movers):
        frames = np.asarray(m.keyframes, np.float64)[:, 1:]
        for j in range(len(frames) - 1):
            for k, b in enumerate(boxes):
                if _segment_box_distance(frames[j], frames[j + 1], b) < m.radius - 1e-9:
                    raise StageError(f"{src}: field 'movers[{i}].keyframes[{j}]' moves the mover (radius "
                                     f"{m.radius:g} m) through static_boxes[{k}] on its way to the next keyframe")


def _static_clearance(points: np.ndarray, stage: Stage) -> np.ndarray:
    """Clearance of ``points`` (N, 2) to the walls and the static boxes, in NumPy."""
    clear = stage.arena_half_width - np.max(np.abs(points), axis=1)
    for b in stage.static_boxes:
        d = np.abs(points - np.asarray(b.center)) - np.asarray(b.half_size)
        outside = np.linalg.norm(np.maximum(d, 0.0), axis=1)
        clear = np.minimum(clear, outside + np.minimum(np.max(d, axis=1), 0.0))
    return clear


def free_start_goal(stage: Stage) -> tuple[tuple[float, float], tuple[float, float]]:
    """A valid (start, goal) pair of ``stage`` (movers at their t = 0 positions), found on a
    lattice of :data:`FREE_SPACE_GRID`; :class:`StageError` naming the stage's file when its
    free space holds none. The simulator's reset falls back to this pair if its bounded
    random search finds no valid one."""
    half = stage.arena_half_width - START_STATIC_MARGIN
    if half < 0:
        raise StageError(f"{stage.source}: the arena (half width {stage.arena_half_width} m) is too small to hold "
                         f"a start {START_STATIC_MARGIN} m from its walls")
    axis = np.arange(-half, half + 1e-9, FREE_SPACE_GRID)
    pts = np.stack(np.meshgrid(axis, axis, indexing="ij"), axis=-1).reshape(-1, 2)
    clear = _static_clearance(pts, stage)
    goal_ok = clear >= START_STATIC_MARGIN - 1e-9
    start_ok = goal_ok.copy()
    for m in stage.movers:
        start_ok &= np.linalg.norm(pts - np.asarray(m.position(0.0)), axis=1) - m.radius >= START_MOVER_MARGIN
    goals, goal_clear = pts[goal_ok], clear[goal_ok]
    # The pair with the most room: starts by clearance, then the roomiest goal far enough away.
    for i in np.argsort(-clear[start_ok], kind="stable"):
        start = pts[start_ok][i]
        far = np.linalg.norm(goals - start, axis=1) >= MIN_GOAL_DISTANCE
        if far.any():
            j = int(np.argmax(np.where(far, goal_clear, -np.inf)))
            return (float(start[0]), float(start[1])), (float(goals[j, 0]), float(goals[j, 1]))
    raise StageError(f"{stage.source}: the free space cannot hold a start and a goal (a start needs "
                     f"{START_STATIC_MARGIN} m to walls and boxes and {START_MOVER_MARGIN} m to movers, a goal "
                     f"{START_STATIC_MARGIN} m to walls and boxes and {MIN_GOAL_DISTANCE} m to the start)")


def load_stage(stage: str | Path | Stage) -> Stage:
    """Load a stage by shipped name (``"A"``, ``"B"``, ...) or by path to a YAML/JSON file."""
    if isinstance(stage, Stage):
        return stage
    text_path = str(stage)
    known = available_stages()
    if text_path in known:
        res = _stages_dir() / f"{text_path}.yaml"
        return stage_from_dict(yaml.safe_load(res.read_text()), source=f"{text_path}.yaml")
    path = Path(text_path)
    if path.suffix.lower() in {".yaml", ".yml", ".json"} or path.exists():
        if not path.is_file():
            raise StageError(f"stage file not found: {path}")
        try:
            raw = path.read_text()
            data = json.loads(raw) if path.suffix.lower() == ".json" else yaml.safe_load(raw)
        except (json.JSONDecodeError, yaml.YAMLError) as exc:
            raise StageError(f"{path}: cannot parse stage file: {exc}".splitlines()[0]) from exc
        return stage_from_dict(data, source=str(path))
    raise StageError(f"unknown stage {text_path!r}; known stages: {', '.join(known)} (or a path to a .yaml file)")
