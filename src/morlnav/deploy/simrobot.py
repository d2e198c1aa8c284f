"""A simulated TurtleBot3 on a real ROS graph: morlnav's world stepped on ``cmd_vel``.

``python -m morlnav.deploy.simrobot --ros 2 --policy DIR --stage B --episodes 5 --out R.json``
plays the stage's suite episodes (the starts, goals and mover phases of ``morlnav eval``)
and publishes what a TurtleBot3 publishes: ``scan`` (LaserScan, 360 beams, counter-
clockwise from straight ahead, 0.12-3.5 m), ``odom`` (Odometry, frame ``odom``) and, at
each episode's start, ``goal_pose`` (PoseStamped in ``odom``).

- **lockstep** (``--lockstep``): the world advances one control step per command. Each
  (scan, odom) pair is stamped with the episode's simulated time (episode ``e`` starts at
  ``(e + 1) * epoch`` seconds) and the robot waits for the ``TwistStamped`` command stamped
  alike, asking again (the same pair) if it does not come; the 40 beams the policy reads
  (every 9th of 360) are exactly those of the in-process evaluation, so a ROS run of a
  policy reproduces it. After an episode's last step its final pair is sent too (the node
  sees the end), and its command ignored.
- **free-running** (default): the world steps every ``dt`` of wall-clock time with the
  newest command (none for 0.5 s: standing still), as a robot would.

LDS quirks (``--quirks``): ``zeros`` (10% of the beams read 0.0, the LDS-01's invalid
reading), ``varying`` (246-248 beams per scan, the LDS-02), ``5hz`` (a scan every other
step). The results (every episode's outcome, trajectory and the commands received) go to
``--out`` as JSON.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

QUIRKS = ("zeros", "varying", "5hz")
SCAN_BEAMS = 360
ZERO_FRACTION = 0.1
LDS02_BEAMS = (246, 247, 248)
COMMAND_STALE = 0.5  # s: a free-running robot stands still without a newer command
RESEND_AFTER = 0.5  # s: lockstep asks again when no command came
WAIT_LIMIT = 30.0  # s: lockstep gives up when the node never answers


def world_params(meta: dict, stage: str | None = None):
    """The simulator parameters of an exported policy's world (``policy.json`` ``world``), on ``stage``."""
    from morlnav.sim.params import make_params

    world = dict(meta["world"])
    own = world.pop("stage")
    return make_params(stage or own, **world)


class SuiteWorld:
    """The suite's episodes stepped one control step at a time, exactly as the in-process
    evaluation steps them (:func:`morlnav.evaluate.suite.run_suite`: episode key ``i``
    split into reset and noise keys, step ``t``'s noise from ``fold_in(noise, t)``)."""

    def __init__(self, params, episodes: int, suite_seed: int | None = None):
        import jax

        from morlnav.evaluate.suite import suite_keys
        from morlnav.sim import core

        self.params = params
        self.keys = suite_keys(params, episodes, suite_seed)
        self._reset = jax.jit(lambda k: core.reset(k, params))
        self._step = jax.jit(lambda k, t, s, a: core.step(jax.random.fold_in(k, t), s, a, params))
        self._split = jax.jit(jax.random.split)
        self._movers = jax.jit(lambda s: core.mover_positions(params, s.mover_phase, s.time))
        self._rays = {}
        self.state = self.obs = self.noise_key = None
        self.t = 0

    def reset(self, i: int):
        k_reset, self.noise_key = self._split(self.keys[i])
        self.obs, self.state = self._reset(k_reset)
        self.t = 0
        return np.asarray(self.obs)

    def step(self, action) -> tuple[np.ndarray, str | None, dict]:
        """One step with the normalised ``action``: ``(obs, outcome name or None, info)``."""
        from morlnav.sim.outcomes import NONE, OUTCOME_NAMES

        self.obs, self.state, _, terminated, truncated, info = self._step(
            self.noise_key, np.uint32(self.t), self.state, np.asarray(action, np.float32))
        self.t += 1
        code = int(info["outcome"])
        return np.asarray(self.obs), (None if code == NONE else OUTCOME_NAMES[code]), info

    @property
    def pose(self) -> tuple[float, float, float]:
        return (float(self.state.pos[0]), float(self.state.pos[1]), float(self.state.heading))

    @property
    def goal(self) -> tuple[float, float]:
        return float(self.state.goal[0]), float(self.state.goal[1])

    def scan(self, n: int, rng: np.random.Generator | None = None) -> np.ndarray:
        """``n`` ranges (m) over 360 degrees from straight ahead, counter-clockwise; every
        ``n / 40``-th is the policy's own beam of this step (noise, dropout and held scans
        included) when ``n`` is a multiple of 40, the others true distance plus the world's
        noise (from ``rng``)."""
        import jax
        import jax.numpy as jnp

        from morlnav.sim import core

        p = self.params
        if n not in self._rays:
            angles = np.arange(n) * (2.0 * np.pi / n)

            def cast(pos, heading, movers):
                a = heading + jnp.asarray(angles, jnp.float32)
                return core.ray_distances(p, pos, jnp.stack([jnp.cos(a), jnp.sin(a)], -1), movers)

            self._rays[n] = jax.jit(cast)
        r = np.asarray(self._rays[n](self.state.pos, self.state.heading, self._movers(self.state)), np.float64)
        if rng is not None and p.lidar_noise > 0:
            r = r + p.lidar_noise * rng.standard_normal(n)
        r = np.clip(r, p.lidar_min, p.lidar_max)
        if n % p.n_beams == 0:
            r[:: n // p.n_beams] = np.asarray(self.obs[: p.n_beams], np.float64) * p.lidar_max
        return r.astype(np.float32)


def play_suite(world: SuiteWorld, act, episodes: int) -> list[dict]:
    """The suite's first ``episodes`` episodes played in-process by ``act(obs) -> normalised
    action`` (the same stepping as the simulated robot, no ROS): ``[{"episode", "outcome",
    "steps", "trajectory"}]``, the trajectory the positions at the start and after each step."""
    out = []
    for e in range(episodes):
        obs = world.reset(e)
        traj, outcome, steps = [list(world.pose[:2])], "TIMEOUT", 0
        for _ in range(world.params.timeout_steps):
            obs, end, _ = world.step(act(obs))
            steps += 1
            traj.append(list(world.pose[:2]))
            if end is not None:
                outcome = end
                break
        out.append({"episode": e, "outcome": outcome, "steps": steps, "trajectory": traj})
    return out


def action_of(v: float, omega: float, params) -> np.ndarray:
    """The normalised action of a command ``(v m/s, omega rad/s)`` (the inverse of the
    simulator's mapping; the simulator clips it)."""
    return np.array([2.0 * v / params.v_max - 1.0, omega / params.w_max], np.float32)


@dataclass
class EpisodeRecord:
    episode: int
    outcome: str = "unfinished"
    steps: int = 0
    trajectory: list = field(default_factory=list)  # [x, y] at the start and after each step


@dataclass
class CommandStats:
    count: int = 0
    v_min: float = math.inf
    v_max: float = -math.inf
    omega_abs_max: float = 0.0
    non_finite: int = 0

    def add(self, v: float, omega: float):
        self.count += 1
        if not (math.isfinite(v) and math.isfinite(omega)):
            self.non_finite += 1
            return
        self.v_min, self.v_max = min(self.v_min, v), max(self.v_max, v)
        self.omega_abs_max = max(self.omega_abs_max, abs(omega))


class SimRobot:
    """The robot's side, over a transport (:class:`Ros2Transport`, :class:`Ros1Transport`)."""

    def __init__(self, transport, world: SuiteWorld, episodes: int, *, lockstep: bool, quirks=(), seed: int = 0):
        self.io, self.world, self.episodes, self.lockstep = transport, world, episodes, lockstep
        self.quirks = set(quirks)
        self.rng = np.random.default_rng(seed)
        self.records: list[EpisodeRecord] = []
        self.commands = CommandStats()
        p = world.params
        self.dt_ns = int(round(p.dt * 1e9))
        self.epoch_ns = int(max(1000.0, 2.0 * p.timeout_steps * p.dt + 10.0) * 1e9)

    def _scan(self, step: int):
        if "5hz" in self.quirks and step % 2:
            return None
        n = int(self.rng.choice(LDS02_BEAMS)) if "varying" in self.quirks else SCAN_BEAMS
        r = self.world.scan(n, None if self.lockstep else self.rng)
        if "zeros" in self.quirks:
            r[self.rng.random(n) < ZERO_FRACTION] = 0.0
        return r

    def _publish(self, step: int, stamp_ns: int):
        p = self.world.params
        self.io.publish_odom(*self.world.pose, stamp_ns)
        scan = self._scan(step)
        if scan is not None:
            self.io.publish_scan(scan, 2.0 * math.pi / len(scan), p.lidar_min, p.lidar_max, stamp_ns)

    def run(self) -> dict:
        self.io.wait_ready()
        for e in range(self.episodes):
            self.world.reset(e)
            rec = EpisodeRecord(e, trajectory=[list(self.world.pose[:2])])
            self.records.append(rec)
            t0 = (e + 1) * self.epoch_ns
            self.io.publish_goal(*self.world.goal, t0)
            (self._lockstep_episode if self.lockstep else self._free_episode)(rec, t0)
        return self.result()

    def _command(self, stamp_ns: int, step: int, t0: int):
        """Lockstep: the command stamped ``stamp_ns``, asking again while it does not come."""
        deadline = time.monotonic() + WAIT_LIMIT
        while time.monotonic() < deadline:
            got = self.io.wait_command(stamp_ns, RESEND_AFTER)
            if got is not None:
                return got
            if step == 0:
                self.io.publish_goal(*self.world.goal, t0)
            self._publish(step, stamp_ns)
        raise TimeoutError(f"the policy node sent no command for {WAIT_LIMIT:.0f} s (is it running, in lockstep?)")

    def _lockstep_episode(self, rec: EpisodeRecord, t0: int):
        p = self.world.params
        for step in range(p.timeout_steps + 1):
            stamp = t0 + step * self.dt_ns
            self._publish(step, stamp)
            v, omega = self._command(stamp, step, t0)
            self.commands.add(v, omega)
            if rec.outcome != "unfinished":
                return  # the final pair's command: the episode is over
            _, outcome, _ = self.world.step(action_of(v, omega, p))
            rec.steps += 1
            rec.trajectory.append(list(self.world.pose[:2]))
            if outcome is not None:
                rec.outcome = outcome

    def _free_episode(self, rec: EpisodeRecord, t0: int):
        p = self.world.params
        next_tick = time.monotonic()
        for step in range(p.timeout_steps):
            self._publish(step, self.io.now_ns())
            next_tick += p.dt
            self.io.spin_until(next_tick)
            v, omega, age = self.io.latest_command()
            if age is None or age > COMMAND_STALE:
                v, omega = 0.0, 0.0
            else:
                self.commands.add(v, omega)
            _, outcome, _ = self.world.step(action_of(v, omega, p))
            rec.steps += 1
            rec.trajectory.append(list(self.world.pose[:2]))
            if outcome is not None:
                rec.outcome = outcome
                break
        self._publish(rec.steps, self.io.now_ns())  # the node sees the end

    def result(self) -> dict:
        c = self.commands
        return {"episodes": [vars(r) for r in self.records],
                "commands": {"count": c.count, "v_min": c.v_min if c.count else None,
                             "v_max": c.v_max if c.count else None, "omega_abs_max": c.omega_abs_max,
                             "non_finite": c.non_finite},
                "lockstep": self.lockstep, "quirks": sorted(self.quirks)}


# ----------------------------------------------------------------------------- transports


def _quaternion(yaw: float) -> tuple[float, float, float, float]:
    return 0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)


class _Commands:
    """Commands received, by stamp (lockstep) and the newest (free-running)."""

    def __init__(self):
        self.by_stamp: dict[int, tuple[float, float]] = {}
        self.latest = None  # (v, omega, monotonic time)

    def add(self, v: float, omega: float, stamp_ns: int | None):
        if stamp_ns is not None:
            self.by_stamp[stamp_ns] = (v, omega)
        self.latest = (v, omega, time.monotonic())

    def newest(self):
        if self.latest is None:
            return 0.0, 0.0, None
        v, omega, t = self.latest
        return v, omega, time.monotonic() - t


class _Publishing:
    """The messages a TurtleBot3 publishes, the same fields in ROS 1 and ROS 2 (the
    transports set ``msgs``, the publishers and ``_stamp``)."""

    def publish_goal(self, x: float, y: float, stamp_ns: int):
        m = self.msgs["goal"]()
        self._stamp(m.header, stamp_ns, "odom")
        m.pose.position.x, m.pose.position.y, m.pose.orientation.w = x, y, 1.0
        self.goal_pub.publish(m)

    def publish_odom(self, x: float, y: float, yaw: float, stamp_ns: int):
        m = self.msgs["odom"]()
        self._stamp(m.header, stamp_ns, "odom")
        m.child_frame_id = "base_footprint"
        m.pose.pose.position.x, m.pose.pose.position.y = x, y
        o = m.pose.pose.orientation
        o.x, o.y, o.z, o.w = _quaternion(yaw)
        self.odom_pub.publish(m)

    def publish_scan(self, ranges, increment: float, range_min: float, range_max: float, stamp_ns: int):
        m = self.msgs["scan"]()
        self._stamp(m.header, stamp_ns, "base_scan")
        m.angle_min, m.angle_increment = 0.0, float(increment)
        m.angle_max = float(increment * (len(ranges) - 1))
        m.range_min, m.range_max = float(range_min), float(range_max)
        m.ranges = [float(r) for r in ranges]
        self.scan_pub.publish(m)


class Ros2Transport(_Publishing):
    """The simulated robot's ROS 2 (rclpy) publishers and subscription."""

    def __init__(self, stamped: bool):
        import rclpy
        from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
        from nav_msgs.msg import Odometry
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
        from sensor_msgs.msg import LaserScan

        self.msgs = {"scan": LaserScan, "odom": Odometry, "goal": PoseStamped}
        rclpy.init()
        self.rclpy = rclpy
        self.node = rclpy.create_node("morlnav_sim_robot")
        reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.scan_pub = self.node.create_publisher(LaserScan, "scan", qos_profile_sensor_data)
        self.odom_pub = self.node.create_publisher(Odometry, "odom", reliable)
        self.goal_pub = self.node.create_publisher(PoseStamped, "goal_pose", reliable)
        self.cmds = _Commands()
        self.stamped = stamped

        def on_cmd(m):
            twist = m.twist if stamped else m
            stamp = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec if stamped else None
            self.cmds.add(float(twist.linear.x), float(twist.angular.z), stamp)

        self.node.create_subscription(TwistStamped if stamped else Twist, "cmd_vel", on_cmd, reliable)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)

    def _stamp(self, header, stamp_ns: int, frame: str):
        header.stamp.sec, header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
        header.frame_id = frame

    def now_ns(self) -> int:
        return self.node.get_clock().now().nanoseconds

    def wait_ready(self, limit: float = 60.0):
        deadline = time.monotonic() + limit
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
            if (min(self.scan_pub.get_subscription_count(), self.odom_pub.get_subscription_count(),
                    self.goal_pub.get_subscription_count()) > 0 and self.node.count_publishers("cmd_vel") > 0):
                return
        raise TimeoutError(f"no policy node on the graph after {limit:.0f} s")

    def wait_command(self, stamp_ns: int, limit: float):
        deadline = time.monotonic() + limit
        while time.monotonic() < deadline:
            if stamp_ns in self.cmds.by_stamp:
                return self.cmds.by_stamp.pop(stamp_ns)
            self.executor.spin_once(timeout_sec=0.005)
        return self.cmds.by_stamp.pop(stamp_ns, None)

    def spin_until(self, t: float):
        while (left := t - time.monotonic()) > 0:
            self.executor.spin_once(timeout_sec=min(left, 0.01))

    def latest_command(self):
        return self.cmds.newest()

    def close(self):
        self.node.destroy_node()
        self.rclpy.shutdown()


class Ros1Transport(_Publishing):
    """The simulated robot's ROS 1 (rospy) publishers and subscription."""

    def __init__(self, stamped: bool):
        import rospy
        from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
        from nav_msgs.msg import Odometry
        from sensor_msgs.msg import LaserScan

        self.rospy = rospy
        self.msgs = {"scan": LaserScan, "odom": Odometry, "goal": PoseStamped}
        rospy.init_node("morlnav_sim_robot", disable_signals=True)
        self.scan_pub = rospy.Publisher("scan", LaserScan, queue_size=100, tcp_nodelay=True)
        self.odom_pub = rospy.Publisher("odom", Odometry, queue_size=100, tcp_nodelay=True)
        self.goal_pub = rospy.Publisher("goal_pose", PoseStamped, queue_size=10, tcp_nodelay=True)
        self.cmds = _Commands()
        import threading

        self.cv = threading.Condition()

        def on_cmd(m):
            twist = m.twist if stamped else m
            stamp = m.header.stamp.secs * 1_000_000_000 + m.header.stamp.nsecs if stamped else None
            with self.cv:
                self.cmds.add(float(twist.linear.x), float(twist.angular.z), stamp)
                self.cv.notify_all()

        self.cmd_sub = rospy.Subscriber("cmd_vel", TwistStamped if stamped else Twist, on_cmd, queue_size=100,
                                        tcp_nodelay=True)

    def _stamp(self, header, stamp_ns: int, frame: str):
        header.stamp = self.rospy.Time(*divmod(int(stamp_ns), 1_000_000_000))
        header.frame_id = frame

    def now_ns(self) -> int:
        return self.rospy.Time.now().to_nsec()

    def wait_ready(self, limit: float = 60.0):
        deadline = time.monotonic() + limit
        while time.monotonic() < deadline:
            if (min(self.scan_pub.get_num_connections(), self.odom_pub.get_num_connections(),
                    self.goal_pub.get_num_connections()) > 0 and self.cmd_sub.get_num_connections() > 0):
                time.sleep(0.2)  # the node's subscriptions are up on its side too
                return
            time.sleep(0.05)
        raise TimeoutError(f"no policy node on the graph after {limit:.0f} s")

    def wait_command(self, stamp_ns: int, limit: float):
        with self.cv:
            self.cv.wait_for(lambda: stamp_ns in self.cmds.by_stamp, limit)
            return self.cmds.by_stamp.pop(stamp_ns, None)

    def spin_until(self, t: float):
        time.sleep(max(0.0, t - time.monotonic()))

    def latest_command(self):
        with self.cv:
            return self.cmds.newest()

    def close(self):
        self.rospy.signal_shutdown("done")


# ----------------------------------------------------------------------------- main


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m morlnav.deploy.simrobot", description=__doc__.split("\n\n")[0])
    ap.add_argument("--ros", choices=("1", "2"), required=True)
    ap.add_argument("--policy", required=True, help="an exported policy folder (its world settings)")
    ap.add_argument("--stage", default=None)
    ap.add_argument("--episodes", type=int, default=5)
    ap.add_argument("--suite-seed", type=int, default=None)
    ap.add_argument("--lockstep", action="store_true")
    ap.add_argument("--twist-stamped", action="store_true")
    ap.add_argument("--quirks", default="", help=f"comma-separated: {', '.join(QUIRKS)}")
    ap.add_argument("--seed", type=int, default=0, help="of the quirks and the free-running noise")
    ap.add_argument("--out", required=True)
    a = ap.parse_args(argv)
    quirks = [q for q in a.quirks.split(",") if q]
    from morlnav.deploy import runtime

    world = SuiteWorld(world_params(runtime.read_meta(a.policy), a.stage), a.episodes, a.suite_seed)
    transport = (Ros2Transport if a.ros == "2" else Ros1Transport)(a.twist_stamped or a.lockstep)
    robot = SimRobot(transport, world, a.episodes, lockstep=a.lockstep, quirks=quirks, seed=a.seed)
    try:
        result = robot.run()
    except TimeoutError as exc:
        result = {**robot.result(), "error": str(exc)}
    finally:
        transport.close()
    Path(a.out).write_text(json.dumps(result))
    for r in result["episodes"]:
        print(f"episode {r['episode']}: {r['outcome']} after {r['steps']} steps", flush=True)
    return 1 if "error" in result else 0


if __name__ == "__main__":
    sys.exit(main())
