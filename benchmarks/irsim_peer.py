"""Peer benchmark: single-environment step rate of IR-SIM on a stage-B-like world.

IR-SIM (PyPI ``ir-sim``) is an optional dependency of this benchmark only::

    pip install 'ir-sim==2.12.0'

World (generated as YAML in a temporary directory at run time):

* arena 4.7 m x 4.7 m centred on the origin: four static rectangle walls whose
  inner faces are at +-2.35 m (world extent [-2.5, 2.5]^2 via ``offset``);
* one differential-drive robot (circle r = 0.105 m, v in [0, 0.22] m/s,
  omega in [-2, 2] rad/s), step time 0.1 s, driven by a uniformly random action
  every step (actions are drawn before the timer starts);
* a ``lidar2d`` on the robot: 40 beams spaced 9 deg over the full circle,
  range 0.12-3.5 m, Gaussian range noise sigma = 0.01 m;
* 6 moving circular obstacles (r = 0.16 m, omni kinematics, 0.15 m/s per axis)
  using IR-SIM's ``dash`` behaviour with ``loop: true`` over fixed waypoints, the
  closest analogue of our looping keyframe movers.

Collisions: IR-SIM's default ``collision_mode: stop`` freezes every object that
touches anything, which would stall the movers after their first contact.  We use
``unobstructed_obstacles`` (obstacles pass through each other and never stop;
collision checks still run for everything) and, when the robot collides, we
respawn it at a random free pose, as an RL environment would auto-reset.  The
respawn cost is included in the timing.  Rendering is fully disabled
(``headless=True``: no figure is created; ``MPLBACKEND=Agg`` as a safeguard).
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import statistics
import tempfile
import time

IRSIM_PIN = "2.12.0"

HALF = 2.35  # walls' inner faces at +-HALF
WALL_T = 0.1  # wall thickness
ROBOT_R = 0.105
OBST_R = 0.16
STEP_TIME = 0.1

# Six looping waypoint paths (start point first), all inside the arena.
_MOVER_PATHS = [
    [(-1.6, 1.6), (1.6, 1.6)],
    [(1.6, -1.6), (-1.6, -1.6)],
    [(-1.6, -1.0), (-1.6, 1.0)],
    [(1.6, 1.0), (1.6, -1.0)],
    [(-0.8, 0.8), (0.8, 0.8), (0.8, -0.8), (-0.8, -0.8)],
    [(0.6, 0.0), (0.0, 0.6), (-0.6, 0.0), (0.0, -0.6)],
]

WORLD_DESCRIPTION = (
    "4.7x4.7 m walled arena, 1 diff-drive robot (r=0.105, v<=0.22, |w|<=2, dt=0.1) "
    "with lidar2d 40 beams/360 deg 0.12-3.5 m noise 0.01, 6 omni movers r=0.16 "
    "'dash'+loop waypoints at 0.15 m/s, collision_mode unobstructed_obstacles, "
    "random actions, robot respawn on collision, headless"
)


def _world_yaml() -> str:
    """Return the IR-SIM world description as YAML text."""
    ext = HALF + WALL_T  # outer face of the walls
    mid = HALF + WALL_T / 2  # wall centre line
    span = 2 * ext
    walls = [
        (0.0, mid, span, WALL_T),
        (0.0, -mid, span, WALL_T),
        (mid, 0.0, WALL_T, span),
        (-mid, 0.0, WALL_T, span),
    ]
    # 40 distinct beams 9 deg apart: IR-SIM spaces beams over [-a/2, a/2]
    # inclusive, so a = 2*pi*(n-1)/n avoids a duplicated beam at +-180 deg.
    n_beams = 40
    angle_range = 2 * math.pi * (n_beams - 1) / n_beams

    lines = [
        "world:",
        f"  height: {2 * 2.5}",
        f"  width: {2 * 2.5}",
        "  offset: [-2.5, -2.5]",
        f"  step_time: {STEP_TIME}",
        f"  sample_time: {STEP_TIME}",
        "  control_mode: auto",
        "  collision_mode: unobstructed_obstacles",
        "",
        "robot:",
        "  - number: 1",
        "    kinematics: {name: diff}",
        f"    shape: {{name: circle, radius: {ROBOT_R}}}",
        "    state: [0.0, 0.0, 0.0]",
        "    vel_min: [0.0, -2.0]",
        "    vel_max: [0.22, 2.0]",
        "    sensors:",
        "      - name: lidar2d",
        "        range_min: 0.12",
        "        range_max: 3.5",
        f"        angle_range: {angle_range!r}",
        f"        number: {n_beams}",
        "        noise: true",
        "        std: 0.01",
        "        angle_std: 0.0",
        "",
        "obstacle:",
    ]
    for x, y, length, width in walls:
        lines += [
            "  - number: 1",
            "    kinematics: {name: static}",
            f"    shape: {{name: rectangle, length: {length}, width: {width}}}",
            f"    state: [{x}, {y}, 0.0]",
        ]
    for path in _MOVER_PATHS:
        (sx, sy), goals = path[0], path[1:] + path[:1]
        goal_txt = ", ".join(f"[{gx}, {gy}, 0.0]" for gx, gy in goals)
        lines += [
            "  - number: 1",
            "    kinematics: {name: omni}",
            f"    shape: {{name: circle, radius: {OBST_R}}}",
            f"    state: [{sx}, {sy}, 0.0]",
            f"    goal: [{goal_txt}]",
            "    vel_min: [-0.15, -0.15]",
            "    vel_max: [0.15, 0.15]",
            "    goal_threshold: 0.05",
            "    behavior: {name: dash, loop: true}",
        ]
    return "\n".join(lines) + "\n"


def _import_irsim():
    os.environ.setdefault("MPLBACKEND", "Agg")
    try:
        import matplotlib  # noqa: PLC0415

        # Importing irsim.env calls matplotlib.use() on TkAgg/Qt5Agg/Agg in turn and
        # prints every failure; silence that and put the headless backend back.
        with contextlib.redirect_stdout(io.StringIO()):
            import irsim  # noqa: PLC0415
        matplotlib.use(os.environ["MPLBACKEND"])
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(f"ir-sim is not installed: pip install 'ir-sim=={IRSIM_PIN}'") from exc
    return irsim


def _respawn(robot, obstacles, rng) -> None:
    """Move the robot to a random pose clear of walls and movers."""
    import numpy as np  # noqa: PLC0415

    centres = [o.state[:2, 0] for o in obstacles if not o.static]
    lim = HALF - ROBOT_R - 0.05
    for _ in range(100):
        p = rng.uniform(-lim, lim, size=2)
        if all(np.hypot(*(p - c)) > ROBOT_R + OBST_R + 0.1 for c in centres):
            break
    robot.set_state([float(p[0]), float(p[1]), float(rng.uniform(-np.pi, np.pi))])
    robot.stop_flag = False
    robot.collision_flag = False


def _run_once(irsim, world_file: str, n_steps: int, seed: int) -> float:
    import numpy as np  # noqa: PLC0415

    env = irsim.make(world_file, display=False, headless=True, log_level="ERROR", seed=seed)
    try:
        robot = env.robot
        obstacles = list(env.obstacle_list)
        rng = np.random.default_rng(seed)
        actions = np.stack(
            [rng.uniform(0.0, 0.22, n_steps), rng.uniform(-2.0, 2.0, n_steps)], axis=1
        )[:, :, None]  # (n, 2, 1): IR-SIM's column-vector action
        t0 = time.perf_counter()
        for k in range(n_steps):
            env.step(actions[k])
            env.get_lidar_scan()  # read the observation, as an RL env would
            if robot.collision_flag:
                _respawn(robot, obstacles, rng)
        elapsed = time.perf_counter() - t0
    finally:
        env.end(ending_time=0.0)
    return n_steps / elapsed


def irsim_steps_per_second(n_steps: int = 2000, repeats: int = 3) -> dict:
    """Median single-env IR-SIM steps/s over ``repeats`` runs of ``n_steps`` steps.

    World construction is excluded from the timing; each repeat builds a fresh env.
    """
    irsim = _import_irsim()
    version = getattr(irsim, "__version__", None)
    if version is None:  # pragma: no cover
        from importlib.metadata import version as _v  # noqa: PLC0415

        version = _v("ir-sim")
    rates = []
    with tempfile.TemporaryDirectory(prefix="irsim_peer_") as tmp:
        world_file = os.path.join(tmp, "irsim_peer_stage_b.yaml")
        with open(world_file, "w", encoding="utf-8") as fh:
            fh.write(_world_yaml())
        _run_once(irsim, world_file, min(50, n_steps), seed=12345)  # warm-up (imports, caches)
        for r in range(repeats):
            rates.append(_run_once(irsim, world_file, n_steps, seed=r))
    return {
        "steps_per_second": statistics.median(rates),
        "all": rates,
        "version": str(version),
        "world": WORLD_DESCRIPTION,
    }


if __name__ == "__main__":
    import json

    print(json.dumps(irsim_steps_per_second(), indent=2))
