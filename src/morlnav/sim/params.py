"""Static simulator parameters as a JAX pytree.

Arrays (boxes, mover loops) are pytree leaves; scalar settings are static metadata, so a
jitted ``step`` specialises on them (and recompiles when they change). Build them with
:func:`make_params`, which validates every setting.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from morlnav.sim.stage import (
    MIN_GOAL_DISTANCE,
    START_MOVER_MARGIN,
    START_STATIC_MARGIN,
    Stage,
    free_start_goal,
    load_stage,
)

REWARD_VARIANTS = ("paper", "reference")

# Robot and sensor facts of the TurtleBot3 Burger and the reference project (docs/WORLD.md).
V_MAX = 0.22
W_MAX = 2.0
N_BEAMS = 40
LIDAR_MIN = 0.12
LIDAR_MAX = 3.5
GOAL_DISTANCE_NORM = 5.94
COLLISION_THRESHOLD = 0.13
GOAL_THRESHOLD = 0.20
OBSTACLE_PENALTY_DISTANCE = 0.22
# The longest distance the robot may move between two collision checks. Below the
# collision threshold, so a step can never carry the robot through a wall or a box.
MAX_SUBSTEP_TRAVEL = 0.05
# Limits that keep one step and one episode bounded: a dt above MAX_SUBSTEPS * 0.05 / 0.22
# (~7.3 s) or an episode of more than MAX_EPISODE_STEPS steps would compile and run for hours.
MAX_SUBSTEPS = 32
MAX_EPISODE_STEPS = 20_000
# The sim-to-real options' bounds: beyond them a setting is a mistake, not a robot.
MAX_SCAN_PERIOD = 100
MAX_ACTION_DELAY = 50
MAX_SCAN_HISTORY = 8
MAX_SCAN_STRIDE = 20
# What the past scans of a history show (``scan_motion``): "scans", the scans as they were
# read; "changes", each beam's change since then, the past scan seen from today's pose.
SCAN_MOTIONS = ("scans", "changes")
# "changes": a change of CHANGE_RANGE metres or more reads +-1. A mover moves 4-7 cm in
# 0.5 s, the LiDAR's noise is 1 cm: in metres / 3.5 m they would be 0.01-0.02 of the
# input range, too small for a network whose other inputs span [0, 1].
CHANGE_RANGE = 0.2
# "changes": two neighbouring beam ends are one surface (the segment between them is
# seen from the new pose) when their ranges differ by at most this much (m); a larger
# step is an edge: the ray through the gap has no past range, and reads no change.
SURFACE_GAP = 0.25


@dataclasses.dataclass(frozen=True)
class EnvParams:
    # --- array leaves ---------------------------------------------------------------
    boxes: jax.Array  # (B, 4) rows (cx, cy, hx, hy)
    mover_times: jax.Array  # (M, K) keyframe times, padded past the period
    mover_rate: jax.Array  # (M, K-1) 1 / segment duration (a multiply per step, not a divide)
    mover_x: jax.Array  # (M, K) keyframe x, padded with the last one
    mover_y: jax.Array  # (M, K) keyframe y, likewise
    mover_period: jax.Array  # (M,)
    mover_radius: jax.Array  # (M,)
    # --- static settings --------------------------------------------------------------
    stage_name: str = "B"
    arena_half_width: float = 2.35
    reward_variant: str = "paper"
    dt: float = 0.1
    timeout_steps: int = 500
    lidar_noise: float = 0.01
    random_mover_phase: bool = True
    # Sim-to-real options (0, 1, 0: off, today's world exactly).
    lidar_dropout: float = 0.0  # probability that a beam reads invalid (then filled as the robot fills it)
    scan_period: int = 1  # control steps between LiDAR refreshes (2: a 5 Hz scan at 10 Hz control)
    action_delay: int = 0  # control steps between a command and its effect
    # Scans in the observation: the newest, then the k - 1 the policy saw before it (1: the
    # 44 values of the reference; more shows the movers' motion, which one scan cannot).
    scan_history: int = 1
    # Control steps between the scans of the history: per step a mover moves about 1 cm,
    # the LiDAR's noise is 1 cm, so consecutive scans barely show the motion.
    scan_stride: int = 1
    # What the past scans show: "scans" (as read) or "changes" (each beam's change since
    # then, seen from the current pose: the world that stands still cancels, the movers stay).
    scan_motion: str = "scans"
    n_substeps: int = 1
    v_max: float = V_MAX
    w_max: float = W_MAX
    n_beams: int = N_BEAMS
    lidar_min: float = LIDAR_MIN
    lidar_max: float = LIDAR_MAX
    goal_distance_norm: float = GOAL_DISTANCE_NORM
    collision_threshold: float = COLLISION_THRESHOLD
    goal_threshold: float = GOAL_THRESHOLD
    obstacle_penalty_distance: float = OBSTACLE_PENALTY_DISTANCE
    start_static_margin: float = START_STATIC_MARGIN
    start_mover_margin: float = START_MOVER_MARGIN
    min_goal_distance: float = MIN_GOAL_DISTANCE
    # A valid (start, goal) of the stage, used if reset's bounded random search finds none.
    fallback_start: tuple[float, float] = (0.0, 0.0)
    fallback_goal: tuple[float, float] = (0.0, 0.0)

    @property
    def n_movers(self) -> int:
        return int(self.mover_radius.shape[0])

    @property
    def n_boxes(self) -> int:
        return int(self.boxes.shape[0])

    @property
    def observation_size(self) -> int:
        """Values in an observation: the beams of ``scan_history`` scans, the goal (2) and the
        previous action (2); 44 by default."""
        return observation_size(self.n_beams, self.scan_history)


def observation_size(n_beams: int = N_BEAMS, scan_history: int = 1) -> int:
    """Values in an observation of ``scan_history`` scans of ``n_beams`` beams."""
    return n_beams * scan_history + 4


# x and y are separate (M, K) arrays, not one (M, K, 2): XLA's CPU runtime runs a jitted
# call in the calling thread only while every buffer is <= 512 bytes, and a single env
# step was ~3x slower on 2 cores once stage B's (6, 12, 2) keyframes crossed that line.
_ARRAY_FIELDS = ["boxes", "mover_times", "mover_rate", "mover_x", "mover_y", "mover_period", "mover_radius"]
jax.tree_util.register_dataclass(
    EnvParams,
    data_fields=_ARRAY_FIELDS,
    meta_fields=[f.name for f in dataclasses.fields(EnvParams) if f.name not in _ARRAY_FIELDS],
)


def _stage_arrays(stage: Stage):
    boxes = np.array([[*b.center, *b.half_size] for b in stage.static_boxes], np.float32).reshape(-1, 4)
    m = len(stage.movers)
    k = max((len(mv.keyframes) for mv in stage.movers), default=1)
    times = np.zeros((m, k), np.float32)
    xy = np.zeros((m, k, 2), np.float32)
    for i, mv in enumerate(stage.movers):
        kf = np.asarray(mv.keyframes, np.float32)
        n = len(kf)
        times[i, :n] = kf[:, 0]
        xy[i, :n] = kf[:, 1:]
        # Pad with strictly increasing times beyond the period so jnp.interp stays valid;
        # the clock is taken modulo the period, so the padding is never reached.
        times[i, n:] = mv.period + 1.0 + np.arange(k - n, dtype=np.float32)
        xy[i, n:] = kf[-1, 1:]
    period = np.array([mv.period for mv in stage.movers], np.float32)
    radius = np.array([mv.radius for mv in stage.movers], np.float32)
    return boxes, times, xy[..., 0], xy[..., 1], period, radius


def _is_real(value) -> bool:
    """A real number, NumPy scalars included; booleans are not numbers here."""
    return isinstance(value, (numbers.Real, np.floating, np.integer)) and not isinstance(value, (bool, np.bool_))


def make_params(
    stage: str | Path | Stage = "B",
    *,
    reward: str = "paper",
    dt: float = 0.1,
    timeout: float = 50.0,
    lidar_noise: float = 0.01,
    random_mover_phase: bool = True,
    lidar_dropout: float = 0.0,
    scan_period: int = 1,
    action_delay: int = 0,
    scan_history: int = 1,
    scan_stride: int = 1,
    scan_motion: str = "scans",
) -> EnvParams:
    """Build validated simulator parameters.

    Args:
        stage: a shipped stage name (see :func:`morlnav.available_stages`), a path to a
            stage YAML/JSON file, or a :class:`~morlnav.sim.stage.Stage`.
        reward: ``"paper"`` (the seed paper's formulas) or ``"reference"`` (the reference
            code's: no 1/2 on the distance term, no 2 on the linear-velocity term).
        dt: control step in simulated seconds, > 0.
        timeout: episode length limit in simulated seconds, > 0; the episode is truncated
            after ``round(timeout / dt)`` steps.
        lidar_noise: standard deviation of the Gaussian range noise in metres, >= 0.
        random_mover_phase: start each mover at a random point of its loop (True) or at
            the loop's start (False).
        lidar_dropout: probability in [0, 1) that a beam reads invalid at a scan; an
            invalid beam takes the nearest valid beam's range, as the robot's runtime does.
        scan_period: the LiDAR refreshes every ``scan_period`` control steps (an integer
            in [1, 100]); in between the policy sees the last scan.
        action_delay: control steps (an integer in [0, 50]) between a command and its
            effect on the robot.
        scan_history: the scans in each observation (an integer in [1, 8]): the newest,
            then ``scan_history - 1`` earlier ones (see ``scan_stride``), appended after the
            usual 44 values (which stay as they are). 1 is the reference's observation.
        scan_stride: control steps between the scans of the history (an integer in
            [1, 20]): the past scans are those of ``stride, 2 * stride, ...`` steps before.
        scan_motion: what the past scans show (with ``scan_history > 1``): ``"scans"``, the
            normalised ranges as they were read, or ``"changes"``: for each beam, today's
            range minus the past scan's surface seen along that beam from today's pose
            (odometry; the beam ends joined where neighbours are one surface), over
            ``CHANGE_RANGE`` (0.2 m) and clipped to [-1, 1]; the world that stands still
            reads 0 and only what moved (the movers) stays. 0 where the past scan saw no
            surface along the beam.
    """
    if reward not in REWARD_VARIANTS:
        raise ValueError(f"reward must be one of {', '.join(REWARD_VARIANTS)}; got {reward!r}")
    for name, value in (("dt", dt), ("timeout", timeout)):
        if not _is_real(value) or not math.isfinite(value) or value <= 0:
            raise ValueError(f"{name} must be a finite number > 0 (seconds); got {value!r}")
    if not _is_real(lidar_noise) or not math.isfinite(lidar_noise) or lidar_noise < 0:
        raise ValueError(f"lidar_noise must be a finite number >= 0 (metres); got {lidar_noise!r}")
    if not _is_real(lidar_dropout) or not 0.0 <= lidar_dropout < 1.0:
        raise ValueError(f"lidar_dropout must be a probability in [0, 1); got {lidar_dropout!r}")
    for name, value, lo, hi in (("scan_period", scan_period, 1, MAX_SCAN_PERIOD),
                                ("action_delay", action_delay, 0, MAX_ACTION_DELAY),
                                ("scan_history", scan_history, 1, MAX_SCAN_HISTORY),
                                ("scan_stride", scan_stride, 1, MAX_SCAN_STRIDE)):
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or not lo <= value <= hi:
            unit = "scans" if name == "scan_history" else "control steps"
            raise ValueError(f"{name} must be an integer in [{lo}, {hi}] ({unit}); got {value!r}")
    if scan_motion not in SCAN_MOTIONS:
        raise ValueError(f"scan_motion must be one of {', '.join(SCAN_MOTIONS)}; got {scan_motion!r}")
    if scan_motion != "scans" and scan_history < 2:
        raise ValueError(f"scan_motion {scan_motion!r} needs scan_history >= 2 (past scans to compare); "
                         f"got scan_history {scan_history}")
    n_substeps = max(1, math.ceil(V_MAX * float(dt) / MAX_SUBSTEP_TRAVEL - 1e-9))
    if n_substeps > MAX_SUBSTEPS:
        raise ValueError(f"dt must be <= {MAX_SUBSTEPS * MAX_SUBSTEP_TRAVEL / V_MAX:.2f} s (at most {MAX_SUBSTEPS} "
                         f"collision checks of {MAX_SUBSTEP_TRAVEL} m per step); got {dt!r}")
    timeout_steps = max(1, int(round(float(timeout) / float(dt))))
    if timeout_steps > MAX_EPISODE_STEPS:
        raise ValueError(f"timeout / dt must be <= {MAX_EPISODE_STEPS} steps per episode; got {timeout!r} / {dt!r} "
                         f"= {timeout_steps} steps")
    st = load_stage(stage)
    fallback_start, fallback_goal = free_start_goal(st)
    boxes, times, xs, ys, period, radius = _stage_arrays(st)
    return EnvParams(
        boxes=jnp.asarray(boxes),
        mover_times=jnp.asarray(times),
        mover_rate=jnp.asarray(1.0 / np.diff(times, axis=1)),
        mover_x=jnp.asarray(xs),
        mover_y=jnp.asarray(ys),
        mover_period=jnp.asarray(period),
        mover_radius=jnp.asarray(radius),
        stage_name=st.name,
        arena_half_width=float(st.arena_half_width),
        reward_variant=reward,
        dt=float(dt),
        timeout_steps=timeout_steps,
        lidar_noise=float(lidar_noise),
        random_mover_phase=bool(random_mover_phase),
        lidar_dropout=float(lidar_dropout),
        scan_period=int(scan_period),
        action_delay=int(action_delay),
        scan_history=int(scan_history),
        scan_stride=int(scan_stride),
        scan_motion=str(scan_motion),
        n_substeps=n_substeps,
        fallback_start=fallback_start,
        fallback_goal=fallback_goal,
    )
