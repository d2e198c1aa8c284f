"""A stage in MuJoCo with a wheeled TurtleBot3 Burger: the physics behind the kinematic world.

:func:`build_mjcf` turns any stage into an MJCF model: the arena's four walls (inner faces
at ``±arena_half_width``), the static boxes, the movers as mocap cylinders (moved along
their keyframe loops by :class:`MuJoCoWorld` at every physics step), and the robot: a base
on a free joint, two driven wheels on hinges with velocity actuators, a frictionless
caster, and the LiDAR site at its mounting height. :class:`MuJoCoWorld` sets poses,
drives the wheels from ``(v, omega)`` by the differential-drive inverse, and casts the
LiDAR with ``mj_multiRay``.

The robot's numbers (:class:`RobotModel`, sources in docs/WORLD.md "MuJoCo"): wheel radius
0.033 m and track 0.160 m (TurtleBot3 Burger specification), mass 1.0 kg, LiDAR at
0.17 m; the motors are Dynamixel XL430-W250-T: stall torque 1.5 N·m and no-load speed
61 rpm (6.39 rad/s) at 12 V, modelled as a velocity loop of gain stall / no-load speed
(0.235 N·m per rad/s) on a target capped at the no-load speed, torque within ±stall: at
a full-speed command the torque falls linearly from stall at rest to zero at the no-load
speed, as a DC motor's does, and a wheel never turns faster than 6.39 rad/s (0.211 m/s
at the rim) where the kinematic world allows 0.22 m/s. :meth:`RobotModel.idealised` is the
robot the kinematic world assumes: strong motors, no speed limit, grippy wheels.

The Gymnasium faces are :mod:`morlnav.envs.mujoco_env`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np

from morlnav.sim.stage import Stage, load_stage

OBSTACLE_HEIGHT = 0.4  # m: walls, boxes and movers; taller than the LiDAR
WALL_THICKNESS = 0.05  # m
OBSTACLES = 0  # geom group of what the LiDAR sees (walls, boxes, movers)
FLOOR, ROBOT = 1, 3  # geom groups the LiDAR does not see
# Wheel-floor contact stiffer than MuJoCo's default (time constant 4 ms, not 20 ms, at least
# twice the physics step): with the default the soft contact slips under every
# acceleration and the idealised robot fell 1.8 cm behind the kinematic one in 6 s; here 0.9 cm.
CONTACT_SOLREF = "0.004 1"


def require_mujoco():
    """The ``mujoco`` module, or an error naming the extra that installs it."""
    try:
        import mujoco
    except ImportError as exc:
        raise ImportError("the MuJoCo engine needs the mujoco package: pip install -e '.[mujoco]'") from exc
    return mujoco


@dataclasses.dataclass(frozen=True)
class RobotModel:
    """A TurtleBot3 Burger in MuJoCo (see the module docstring for the sources)."""

    wheel_radius: float = 0.033  # m
    track: float = 0.160  # m, between the wheels' contact points
    mass: float = 1.0  # kg, the whole robot
    wheel_mass: float = 0.03  # kg each (part of mass)
    stall_torque: float = 1.5  # N·m per wheel at rest
    no_load_speed: float = 61.0 * 2.0 * math.pi / 60.0  # rad/s; math.inf: no limit
    gain: float = 1.5 / (61.0 * 2.0 * math.pi / 60.0)  # N·m per rad/s of speed error: stall / no-load
    armature: float = 0.002  # kg·m², the geared rotor's inertia seen at the wheel
    friction: float = 1.0  # wheel-floor sliding friction
    lidar_height: float = 0.17  # m above the floor
    timestep: float = 0.002  # s, physics step

    @classmethod
    def idealised(cls) -> RobotModel:
        """Strong motors without a speed limit, grippy wheels: what the kinematic world assumes."""
        return cls(stall_torque=50.0, no_load_speed=math.inf, gain=5.0, armature=0.01, friction=3.0)

    def wheel_speeds(self, v: float, omega: float) -> tuple[float, float]:
        """The differential-drive inverse: (left, right) wheel speeds (rad/s) of ``(v, omega)``."""
        half = 0.5 * self.track * omega
        return (v - half) / self.wheel_radius, (v + half) / self.wheel_radius


def _f(x: float) -> str:
    return f"{float(x):.9g}"


def build_mjcf(stage: Stage, robot: RobotModel | None = None) -> str:
    """The MJCF model of ``stage`` with ``robot`` (a valid stage: the loader checks it)."""
    r = robot or RobotModel()
    half, t, h = stage.arena_half_width, WALL_THICKNESS, OBSTACLE_HEIGHT
    solid = f'group="{OBSTACLES}" contype="2" conaffinity="2"'
    walls = [(half + t, 0.0, t, half + 2 * t), (-half - t, 0.0, t, half + 2 * t),
             (0.0, half + t, half + 2 * t, t), (0.0, -half - t, half + 2 * t, t)]
    geoms = [f'<geom name="wall{i}" type="box" pos="{_f(x)} {_f(y)} {_f(h / 2)}" size="{_f(sx)} {_f(sy)} {_f(h / 2)}" '
             f'{solid}/>' for i, (x, y, sx, sy) in enumerate(walls)]
    geoms += [f'<geom name="box{i}" type="box" pos="{_f(b.center[0])} {_f(b.center[1])} {_f(h / 2)}" '
              f'size="{_f(b.half_size[0])} {_f(b.half_size[1])} {_f(h / 2)}" {solid}/>'
              for i, b in enumerate(stage.static_boxes)]
    movers = [f'<body name="mover{i}" mocap="true" pos="0 0 {_f(h / 2)}"><geom type="cylinder" '
              f'size="{_f(m.radius)} {_f(h / 2)}" {solid}/></body>' for i, m in enumerate(stage.movers)]
    rw = r.wheel_radius
    base_mass = r.mass - 2 * r.wheel_mass
    limit = r.no_load_speed if math.isfinite(r.no_load_speed) else 1e6
    wheel = ('<body name="wheel_{s}" pos="0 {y} 0"><joint name="wheel_{s}" type="hinge" axis="0 1 0" '
             f'armature="{_f(r.armature)}"/><geom type="cylinder" size="{_f(rw)} 0.009" euler="90 0 0" '
             f'group="{ROBOT}" contype="1" conaffinity="1" condim="6" solref="{CONTACT_SOLREF}" '
             f'friction="{_f(r.friction)} 0.005 0.0001" '
             f'mass="{_f(r.wheel_mass)}"/></body>')
    actuators = "".join(
        f'<velocity name="{s}" joint="wheel_{s}" kv="{_f(r.gain)}" ctrlrange="{_f(-limit)} {_f(limit)}" '
        f'forcerange="{_f(-r.stall_torque)} {_f(r.stall_torque)}"/>' for s in ("left", "right"))
    return f"""<mujoco model="morlnav-{stage.name}">
  <option timestep="{_f(r.timestep)}" integrator="implicitfast"/>
  <worldbody>
    <geom name="floor" type="plane" size="{_f(half + 1)} {_f(half + 1)} 0.1" group="{FLOOR}" contype="1"
          conaffinity="1" solref="{CONTACT_SOLREF}" friction="{_f(r.friction)} 0.005 0.0001"/>
    {"".join(geoms)}
    {"".join(movers)}
    <body name="base" pos="0 0 {_f(rw)}">
      <freejoint name="root"/>
      <inertial pos="-0.03 0 0.05" mass="{_f(base_mass)}" diaginertia="0.006 0.006 0.005"/>
      <geom name="chassis" type="box" pos="-0.03 0 0.06" size="0.07 0.07 0.04" group="{ROBOT}" contype="0"
            conaffinity="0" mass="0"/>
      <site name="lidar" pos="0 0 {_f(r.lidar_height - rw)}"/>
      <geom name="caster" type="sphere" pos="-0.08 0 {_f(-rw + 0.005)}" size="0.005" group="{ROBOT}" contype="1"
            conaffinity="1" condim="1" priority="1" friction="0 0 0" mass="0"/>
      {wheel.format(s="left", y=_f(r.track / 2))}
      {wheel.format(s="right", y=_f(-r.track / 2))}
    </body>
  </worldbody>
  <actuator>{actuators}</actuator>
</mujoco>"""


def mover_positions(stage: Stage, phase, time) -> np.ndarray:
    """Mover centres ``(M, 2)`` at ``time``, or ``(K, M, 2)`` at each of ``K`` times (NumPy;
    the kinematic world's :func:`morlnav.sim.core.mover_positions`: linear between
    keyframes, looping)."""
    times = np.asarray(time, np.float64)
    if not stage.movers:
        return np.zeros(times.shape + (0, 2))
    return np.stack([m.positions(float(phase[i]) + times) for i, m in enumerate(stage.movers)], axis=-2)


def headings(quaternions) -> np.ndarray:
    """Yaw angles (rad) of unit quaternions ``(..., 4)`` (w, x, y, z)."""
    w, x, y, z = np.moveaxis(np.asarray(quaternions, np.float64), -1, 0)
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


class Trace(NamedTuple):
    """The physics steps of one :meth:`MuJoCoWorld.drive`: after step ``k`` (``k = 0..K-1``)."""

    h: np.ndarray  # (K,) seconds since the drive began
    positions: np.ndarray  # (K, 2) the robot's centre
    headings: np.ndarray  # (K,)
    qpos: np.ndarray  # (K, nq) to rewind to
    qvel: np.ndarray  # (K, nv)


class MuJoCoWorld:
    """One stage in MuJoCo with the robot: poses in, physics stepped, LiDAR out."""

    def __init__(self, stage: str | Stage, robot: RobotModel | None = None):
        self.mujoco = mj = require_mujoco()
        self.stage = load_stage(stage)
        self.robot = robot or RobotModel()
        self.model = mj.MjModel.from_xml_string(build_mjcf(self.stage, self.robot))
        self.data = mj.MjData(self.model)
        self.phase = np.zeros(len(self.stage.movers))
        self.time = 0.0
        self._lidar = self.model.site("lidar").id
        self._groups = np.zeros(6, np.uint8)
        self._groups[OBSTACLES] = 1

    def reset(self, pos, heading: float, *, phase=None, time: float = 0.0) -> None:
        """Put the robot at rest at ``pos`` facing ``heading``; movers at their loop phases."""
        d = self.data
        self.mujoco.mj_resetData(self.model, d)
        d.qpos[0:3] = [float(pos[0]), float(pos[1]), self.robot.wheel_radius]
        d.qpos[3:7] = [math.cos(heading / 2), 0.0, 0.0, math.sin(heading / 2)]
        self.phase = np.zeros(len(self.stage.movers)) if phase is None else np.asarray(phase, np.float64)
        self.time = float(time)
        self._place_movers()
        self.mujoco.mj_forward(self.model, d)

    def _place_movers(self):
        for i, (x, y) in enumerate(mover_positions(self.stage, self.phase, self.time)):
            self.data.mocap_pos[i] = [x, y, OBSTACLE_HEIGHT / 2]

    def pose(self) -> tuple[float, float, float]:
        """``(x, y, heading)`` of the robot's centre (between the wheels)."""
        q = self.data.qpos
        return float(q[0]), float(q[1]), float(headings(q[3:7]))

    def movers(self) -> np.ndarray:
        return mover_positions(self.stage, self.phase, self.time)

    def distances(self, n: int = 40) -> np.ndarray:
        """The true distances (m) along ``n`` LiDAR beams over 360° (beam 0 straight ahead,
        counter-clockwise) from the LiDAR site, horizontal, to the first wall, box or mover;
        ``inf`` where a beam hits nothing within 10 m. No clipping, no noise."""
        x, y, heading = self.pose()
        origin = np.array([x, y, self.data.site_xpos[self._lidar][2]])
        a = heading + np.arange(n) * (2.0 * np.pi / n)
        vec = np.stack([np.cos(a), np.sin(a), np.zeros(n)], axis=-1).reshape(-1)
        geom = np.zeros(n, np.int32)
        dist = np.zeros(n)
        self.mujoco.mj_multiRay(self.model, self.data, origin, vec, self._groups, 1, -1, geom, dist, None, n, 10.0)
        return np.where(dist < 0, np.inf, dist)

    def ranges(self, n: int = 40, min_range: float = 0.12, max_range: float = 3.5) -> np.ndarray:
        """:meth:`distances` clipped to ``[min_range, max_range]`` (no return: max)."""
        return np.clip(self.distances(n), min_range, max_range)

    def drive(self, v: float, omega: float, duration: float) -> Trace:
        """Command ``(v, omega)`` for ``duration`` seconds of physics (movers moving with the
        clock); the :class:`Trace` of every physics step."""
        self.data.ctrl[:] = self.robot.wheel_speeds(v, omega)
        ts = self.model.opt.timestep
        steps = max(1, int(round(duration / ts)))
        h = ts * np.arange(1, steps + 1)
        track = mover_positions(self.stage, self.phase, self.time + h)  # (K, M, 2)
        qpos = np.empty((steps, self.model.nq))
        qvel = np.empty((steps, self.model.nv))
        d, mj_step, z = self.data, self.mujoco.mj_step, OBSTACLE_HEIGHT / 2
        for k in range(steps):
            if track.shape[1]:
                d.mocap_pos[:, :2] = track[k]
                d.mocap_pos[:, 2] = z
            mj_step(self.model, d)
            qpos[k] = d.qpos
            qvel[k] = d.qvel
        self.time += float(h[-1])
        return Trace(h, qpos[:, 0:2].copy(), headings(qpos[:, 3:7]), qpos, qvel)

    def rewind(self, trace: Trace, k: int, start_time: float) -> None:
        """Back to the state after physics step ``k`` of ``trace`` (a drive that began at
        ``start_time``): the robot's pose and velocities, the movers, the clock."""
        self.data.qpos[:] = trace.qpos[k]
        self.data.qvel[:] = trace.qvel[k]
        self.time = float(start_time + trace.h[k])
        self._place_movers()
        self.mujoco.mj_forward(self.model, self.data)
