"""``morlnav ros2 episode`` / ``ros1 episode``: an exported policy drives the simulated
robot on a real ROS graph, each in its own process, as on a robot.

:func:`run_episodes` starts the policy node (the exported ``ros2_node.py`` /
``ros1_node.py``, which imports nothing of morlnav), the simulated robot
(:mod:`morlnav.deploy.simrobot`) and, for ROS 1, a ``rosmaster`` on a free local port; it
waits for the robot's episodes, stops the node (which sends its zero twists), and returns
what happened. In lockstep it also plays the same suite episodes in-process with the same
policy and says whether the ROS run reproduced them (outcome, and the trajectory within
:data:`TRAJECTORY_TOLERANCE`).
"""

from __future__ import annotations

import importlib.util
import json
import os
import random
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from morlnav.deploy import runtime
from morlnav.deploy.simrobot import QUIRKS, SuiteWorld, play_suite, world_params

TRAJECTORY_TOLERANCE = 1e-4  # m
DEBIAN_DIST = Path("/usr/lib/python3/dist-packages")
# Packages named alike in ROS 1 and ROS 2: where the ROS 2 wheels are installed too, ROS 1's
# must come first on the path of a ROS 1 process.
SHARED_NAMES = ("std_msgs", "sensor_msgs", "geometry_msgs", "nav_msgs", "rosgraph_msgs")


class GraphError(RuntimeError):
    """A ROS run that cannot start or did not finish; the message says why."""


def check_ros(ros: int) -> None:
    """Refuse early, naming what to install, when this machine lacks the ROS asked for."""
    if ros == 2:
        if importlib.util.find_spec("rclpy") is None:
            raise GraphError("ROS 2 (rclpy) is not installed here: pip install -e '.[ros2]' (ROS 2 Jazzy wheels), "
                             "or source your ROS 2 installation")
    elif ros == 1:
        if _ros1_path() is None:
            raise GraphError("ROS 1 (rospy) is not installed here: apt install python3-rospy python3-rosmaster "
                             "python3-sensor-msgs python3-geometry-msgs python3-nav-msgs, or source ROS Noetic")
        if shutil.which("rosmaster") is None and not os.environ.get("ROS_MASTER_URI"):
            raise GraphError("rosmaster is not on PATH (apt install python3-rosmaster), and ROS_MASTER_URI is not set")
    else:
        raise GraphError(f"ros must be 1 or 2; got {ros!r}")


def _ros1_path() -> Path | None:
    """Where rospy lives: ``None`` when absent, ``Path()`` when this Python imports it already."""
    if importlib.util.find_spec("rospy") is not None:
        return Path()
    return DEBIAN_DIST if (DEBIAN_DIST / "rospy").is_dir() else None


def ros1_overlay(folder: Path) -> str | None:
    """A ``PYTHONPATH`` entry under which this Python imports ROS 1: symlinks to ROS 1's
    copies of the packages both ROS have (before the ROS 2 wheels), and a ``sitecustomize``
    appending Debian's packages (after this Python's own, so its NumPy wins)."""
    where = _ros1_path()
    if where is None or where == Path():
        return None
    folder.mkdir(parents=True, exist_ok=True)
    for name in SHARED_NAMES:
        if (where / name).is_dir() and not (folder / name).exists():
            (folder / name).symlink_to(where / name)
    (folder / "sitecustomize.py").write_text(f"import sys\nsys.path.append({str(where)!r})\n")
    return str(folder)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_port(port: int, limit: float) -> bool:
    deadline = time.monotonic() + limit
    while time.monotonic() < deadline:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return True
        time.sleep(0.05)
    return False


def _stop(proc: subprocess.Popen | None, sig=signal.SIGINT, wait: float = 10.0) -> None:
    if proc is None or proc.poll() is not None:
        return
    proc.send_signal(sig)
    try:
        proc.wait(wait)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def _param_args(ros: int, params: dict) -> list[str]:
    def text(v):
        return ("true" if v else "false") if isinstance(v, bool) else json.dumps(v) if isinstance(v, list) else str(v)
    if ros == 2:
        return ["--ros-args", *[a for k, v in params.items() for a in ("-p", f"{k}:={text(v)}")]]
    return [f"_{k}:={text(v)}" for k, v in params.items()]


def reference_episodes(policy_dir: str | Path, params, episodes: int, *, suite_seed: int | None = None,
                       preference=None) -> list[dict]:
    """The suite's first ``episodes`` episodes played in-process by the exported policy
    (:func:`~morlnav.deploy.simrobot.play_suite`): outcome, steps, trajectory."""
    policy = runtime.load(str(policy_dir))
    return play_suite(SuiteWorld(params, episodes, suite_seed), lambda obs: policy.act(obs, preference), episodes)


def compare(ros_episodes: list[dict], reference: list[dict]) -> dict:
    """Whether a lockstep ROS run reproduced the in-process episodes."""
    deviations, same = [], True
    for got, ref in zip(ros_episodes, reference, strict=True):
        a, b = np.asarray(got["trajectory"]), np.asarray(ref["trajectory"])
        same &= got["outcome"] == ref["outcome"] and a.shape == b.shape
        deviations.append(float(np.max(np.abs(a - b))) if a.shape == b.shape else float("inf"))
    worst = max(deviations, default=0.0)
    return {"reproduced": bool(same and worst <= TRAJECTORY_TOLERANCE), "max_deviation_m": worst,
            "deviations_m": deviations, "reference_outcomes": [r["outcome"] for r in reference]}


def run_episodes(ros: int, policy_dir: str | Path, stage: str | None = None, episodes: int = 5, *,
                 lockstep: bool = True, quirks=(), suite_seed: int | None = None, preference=None,
                 domain_id: int | None = None, limit: float = 600.0, node_params: dict | None = None,
                 workdir: str | Path | None = None) -> dict:
    """Run ``episodes`` suite episodes of ``stage`` (the policy's own by default) with the
    policy node and the simulated robot on a ROS ``ros`` (1 or 2) graph; see the module doc.

    Returns the robot's results (:mod:`morlnav.deploy.simrobot`), ``node_log`` (what the
    node logged) and, in lockstep, ``comparison`` (:func:`compare`)."""
    policy_dir = Path(policy_dir).resolve()
    meta = runtime.read_meta(str(policy_dir))
    script = policy_dir / ("ros2_node.py" if ros == 2 else "ros1_node.py")
    if not script.is_file():
        raise GraphError(f"{script} is missing: export the policy again (morlnav export RUN --out {policy_dir})")
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise GraphError(f"episodes must be an integer >= 1; got {episodes!r}")
    bad = sorted(set(quirks) - set(QUIRKS))
    if bad:
        raise GraphError(f"unknown quirk {bad[0]!r}; valid: {', '.join(QUIRKS)}")
    params = world_params(meta, stage)  # a bad stage is refused here, before anything starts
    check_ros(ros)
    work = Path(workdir or tempfile.mkdtemp(prefix="morlnav-ros-"))
    work.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ)
    env.pop("ROS_NAMESPACE", None)
    master = None
    if ros == 2:
        env["ROS_DOMAIN_ID"] = str(domain_id if domain_id is not None else random.randint(1, 100))
        env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        env["ROS_LOG_DIR"] = str(work / "log")
    else:
        overlay = ros1_overlay(work / "ros1path")
        if overlay:
            env["PYTHONPATH"] = os.pathsep.join(p for p in (overlay, env.get("PYTHONPATH")) if p)
        env["ROS_IP"] = env["ROS_HOSTNAME"] = "127.0.0.1"
        env["ROS_HOME"] = str(work / "ros_home")
        port = _free_port()
        env["ROS_MASTER_URI"] = f"http://127.0.0.1:{port}"
        master = subprocess.Popen(["rosmaster", "--core", "-p", str(port)], env=env, stdout=subprocess.DEVNULL,
                                  stderr=subprocess.DEVNULL, start_new_session=True)
        if not _wait_port(port, 15.0):
            _stop(master, signal.SIGTERM)
            raise GraphError(f"rosmaster did not start on port {port}")
    params_node = {"lockstep": lockstep, "twist_stamped": lockstep, "proximity_stop": not lockstep,
                   **(node_params or {})}
    if preference is not None:
        params_node["preference"] = [float(x) for x in preference]
    out = work / "robot.json"
    node = robot = None
    node_log = work / "node.log"
    try:
        with open(node_log, "w") as log:
            node = subprocess.Popen([sys.executable, str(script), *_param_args(ros, params_node)], env=env,
                                    stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
            cmd = [sys.executable, "-m", "morlnav.deploy.simrobot", "--ros", str(ros), "--policy", str(policy_dir),
                   "--episodes", str(episodes), "--out", str(out)]
            cmd += ["--stage", stage] if stage else []
            cmd += ["--suite-seed", str(suite_seed)] if suite_seed is not None else []
            cmd += ["--lockstep"] if lockstep else []
            cmd += ["--quirks", ",".join(quirks)] if quirks else []
            robot = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                     start_new_session=True)
            try:
                robot_output, _ = robot.communicate(timeout=limit)
            except subprocess.TimeoutExpired:
                _stop(robot, signal.SIGINT)
                raise GraphError(f"the episodes did not finish within {limit:.0f} s") from None
            _stop(node, signal.SIGINT)
    finally:
        _stop(robot, signal.SIGKILL)
        _stop(node, signal.SIGKILL)
        _stop(master, signal.SIGTERM)
    log_text = node_log.read_text()
    if not out.is_file():
        raise GraphError(f"the simulated robot ended without results (exit {robot.returncode}):\n"
                         f"{robot_output[-2000:]}\nnode log:\n{log_text[-2000:]}")
    result = json.loads(out.read_text())
    result["node_log"] = log_text
    result["node_exit"] = node.returncode
    result["ros"] = ros
    result["stage"] = params.stage_name
    if "error" in result:
        raise GraphError(f"{result['error']}\nnode log:\n{log_text[-2000:]}")
    if lockstep:
        w = runtime.load(str(policy_dir)).check_preference(preference)
        result["comparison"] = compare(result["episodes"], reference_episodes(
            policy_dir, params, episodes, suite_seed=suite_seed, preference=w))
    return result
