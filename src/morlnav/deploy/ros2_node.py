#!/usr/bin/env python3
"""morlnav policy node for ROS 2 (rclpy: Humble, Jazzy): a trained policy drives the robot.

Run it with the robot's own ROS 2, from the exported folder (it needs only NumPy and the
``morlnav_runtime.py`` beside it)::

    python3 ros2_node.py --ros-args -p preference:="[0.1, 0.7, 0.1, 0.1]"

Subscribes ``scan`` (sensor_msgs/LaserScan, sensor-data QoS), ``odom`` (nav_msgs/Odometry),
``goal_pose`` (geometry_msgs/PoseStamped in the odometry frame, as RViz's "2D Goal Pose"
sends it) and ``estop`` (std_msgs/Bool); publishes ``cmd_vel`` (geometry_msgs/Twist, or
TwistStamped with ``twist_stamped:=true``) at ``control_rate`` Hz. Names resolve in the
node's namespace (``/scan`` ... by default) and remap as usual (``-r scan:=/base_scan``).
The parameters are ``morlnav_runtime.PARAMETERS`` (docs/DEPLOY.md lists them).
"""

from __future__ import annotations

import os
import signal
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import morlnav_runtime as rt  # noqa: E402
import rclpy  # noqa: E402
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rcl_interfaces.msg import ParameterDescriptor  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data  # noqa: E402
from sensor_msgs.msg import LaserScan  # noqa: E402
from std_msgs.msg import Bool  # noqa: E402

try:
    from rclpy.executors import ExternalShutdownException
except ImportError:  # an rclpy without it
    ExternalShutdownException = KeyboardInterrupt


def stamp_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


class PolicyNode:
    """The ROS 2 adapter of ``morlnav_runtime.NodeCore``."""

    def __init__(self, node):
        self.node = node
        # Dynamic typing: "-p margin:=0" (an integer) or "-p preference:=[1, 0, 0, 0]" is read, not refused.
        self.p = {name: node.declare_parameter(name, default, ParameterDescriptor(description=text,
                                                                                   dynamic_typing=True)).value
                  for name, (default, text) in rt.PARAMETERS.items()}
        controller = rt.controller_from_parameters(self.p, HERE)
        self.core = rt.NodeCore(controller, lockstep=self.p["lockstep"], publish=self.publish, log=self.log,
                                now=self.now, stamp_ns=stamp_ns)
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.stamped = bool(self.p["twist_stamped"])
        self.pub = node.create_publisher(TwistStamped if self.stamped else Twist, "cmd_vel", reliable)
        node.create_subscription(LaserScan, "scan", self.core.on_scan_msg, qos_profile_sensor_data)
        node.create_subscription(Odometry, "odom", self.core.on_odom_msg, reliable)
        node.create_subscription(PoseStamped, "goal_pose", self.core.on_goal_msg, reliable)
        node.create_subscription(Bool, "estop", lambda m: self.core.on_estop(m.data), reliable)
        if not self.p["lockstep"]:
            node.create_timer(1.0 / float(self.p["control_rate"]), lambda: self.core.on_timer(self.now()))
        meta = controller.policy.meta
        mode = "lockstep" if self.p["lockstep"] else f"{self.p['control_rate']} Hz"
        self.log("info", f"policy {meta['algo']} (stage {meta['stage']}, {meta['episodes_trained']} episodes), {mode}")

    def now(self) -> float:
        return self.node.get_clock().now().nanoseconds * 1e-9

    def log(self, level: str, text: str):
        logger = self.node.get_logger()  # one call site per severity: rclpy insists
        if level == "error":
            logger.error(text)
        elif level == "warn":
            logger.warning(text)
        else:
            logger.info(text)

    def publish(self, cmd, t_ns):
        msg = TwistStamped() if self.stamped else Twist()
        twist = msg.twist if self.stamped else msg
        twist.linear.x, twist.angular.z = float(cmd.v), float(cmd.omega)
        if self.stamped:
            msg.header.frame_id = self.p["base_frame"]
            if t_ns is None:
                msg.header.stamp = self.node.get_clock().now().to_msg()
            else:
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(t_ns), 1_000_000_000)
        self.pub.publish(msg)


def main(argv=None) -> int:
    try:  # SIGINT is ours: zero twists first, then shutdown
        from rclpy.signals import SignalHandlerOptions

        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except ImportError:  # an rclpy before Humble
        rclpy.init(args=argv)
    node = rclpy.create_node("morlnav_policy")
    try:
        policy_node = PolicyNode(node)
    except (rt.PolicyFormatError, ValueError, OSError) as exc:
        node.get_logger().fatal(str(exc))
        rclpy.shutdown()
        return 2
    stop = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.append(1))
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while not stop and rclpy.ok():
            executor.spin_once(timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    if rclpy.ok():
        policy_node.core.shutdown()
        executor.spin_once(timeout_sec=0.2)  # let the zero twists go out
        node.destroy_node()
        rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
