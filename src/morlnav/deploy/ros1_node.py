#!/usr/bin/env python3
"""morlnav policy node for ROS 1 (rospy: Noetic): a trained policy drives the robot.

Run it with the robot's own ROS 1, from the exported folder (it needs only NumPy and the
``morlnav_runtime.py`` beside it)::

    python3 ros1_node.py _preference:="[0.1, 0.7, 0.1, 0.1]"

Topics and behaviour as the ROS 2 node: subscribes ``scan``, ``odom``, ``goal_pose``
(PoseStamped in the odometry frame), ``estop``; publishes ``cmd_vel`` (Twist, or
TwistStamped with ``_twist_stamped:=true``) at ``control_rate`` Hz. Parameters are private
(``~name``), as ``morlnav_runtime.PARAMETERS``; names remap as usual (``scan:=/base_scan``).
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import morlnav_runtime as rt  # noqa: E402
import rospy  # noqa: E402
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from sensor_msgs.msg import LaserScan  # noqa: E402
from std_msgs.msg import Bool  # noqa: E402


def stamp_ns(stamp) -> int:
    return int(stamp.secs) * 1_000_000_000 + int(stamp.nsecs)


class PolicyNode:
    """The ROS 1 adapter of ``morlnav_runtime.NodeCore``; rospy calls back on several
    threads, so one lock serialises them."""

    def __init__(self):
        self.lock = threading.Lock()
        self.p = {name: rospy.get_param("~" + name, default) for name, (default, _) in rt.PARAMETERS.items()}
        controller = rt.controller_from_parameters(self.p, HERE)
        self.core = rt.NodeCore(controller, lockstep=self.p["lockstep"], publish=self.publish, log=self.log,
                                now=self.now, stamp_ns=stamp_ns)
        self.stamped = bool(self.p["twist_stamped"])
        self.pub = rospy.Publisher("cmd_vel", TwistStamped if self.stamped else Twist, queue_size=10,
                                   tcp_nodelay=True)
        rospy.Subscriber("scan", LaserScan, self.locked(self.core.on_scan_msg), queue_size=5, tcp_nodelay=True)
        rospy.Subscriber("odom", Odometry, self.locked(self.core.on_odom_msg), queue_size=10, tcp_nodelay=True)
        rospy.Subscriber("goal_pose", PoseStamped, self.locked(self.core.on_goal_msg), queue_size=10)
        rospy.Subscriber("estop", Bool, self.locked(lambda m: self.core.on_estop(m.data)), queue_size=10)
        if not self.p["lockstep"]:
            rospy.Timer(rospy.Duration(1.0 / float(self.p["control_rate"])),
                        self.locked(lambda _: self.core.on_timer(self.now())))
        meta = controller.policy.meta
        mode = "lockstep" if self.p["lockstep"] else f"{self.p['control_rate']} Hz"
        self.log("info", f"policy {meta['algo']} (stage {meta['stage']}, {meta['episodes_trained']} episodes), {mode}")

    def locked(self, fn):
        def call(msg):
            with self.lock:
                fn(msg)
        return call

    @staticmethod
    def now() -> float:
        return rospy.get_time()

    @staticmethod
    def log(level: str, text: str):
        {"info": rospy.loginfo, "warn": rospy.logwarn, "error": rospy.logerr}[level](text)

    def publish(self, cmd, t_ns):
        msg = TwistStamped() if self.stamped else Twist()
        twist = msg.twist if self.stamped else msg
        twist.linear.x, twist.angular.z = float(cmd.v), float(cmd.omega)
        if self.stamped:
            msg.header.frame_id = self.p["base_frame"]
            msg.header.stamp = rospy.Time.now() if t_ns is None else rospy.Time(*divmod(int(t_ns), 1_000_000_000))
        self.pub.publish(msg)


def main() -> int:
    rospy.init_node("morlnav_policy", disable_signals=True)  # SIGINT: zero twists first
    try:
        node = PolicyNode()
    except (rt.PolicyFormatError, ValueError, OSError) as exc:
        rospy.logfatal(str(exc))
        return 2
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    while not stop.is_set() and not rospy.is_shutdown():
        stop.wait(0.05)
    with node.lock:
        node.core.shutdown()
    time.sleep(0.2)  # let the zero twists go out
    rospy.signal_shutdown("stopped")
    return 0


if __name__ == "__main__":
    sys.exit(main())
