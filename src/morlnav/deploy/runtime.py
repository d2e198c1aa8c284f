"""morlnav's policy runtime for the robot: NumPy only, one file, no morlnav import.

``morlnav export`` copies this file into the policy folder as ``morlnav_runtime.py``
beside ``policy.npz`` and ``policy.json``; the ROS nodes next to it import it. It runs on
Python >= 3.8 with NumPy >= 1.17 (a TurtleBot3's Ubuntu 22.04 / ROS 2 Humble: Python
3.10, 24.04 / Jazzy: 3.12, or 20.04 / ROS 1 Noetic: 3.8) and needs nothing else.

- :func:`load` reads a policy folder into a :class:`Policy`: ``act(obs, preference)`` is
  the trained greedy policy (the normalised action ``a`` in [-1, 1]^2), ``velocity(a)``
  turns it into ``(v m/s, omega rad/s)``.
- :func:`convert_scan` maps any LaserScan (any beam count, any ``angle_min``) to the
  policy's 40 beams, by angle.
- :func:`observation` builds the 44 values from beams, pose, goal and the previous action
  (and, for a policy trained with ``scan_history > 1``, the scans of the previous ticks, or
  with ``scan_motion`` "changes" each beam's change since then, :func:`scan_changes`).
- :class:`Supervisor` decides when the robot must stand still; :class:`Controller` puts
  it all together for a node: messages in, one command per control tick out.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field

import numpy as np

FORMAT = 1
POLICY_JSON = "policy.json"
POLICY_NPZ = "policy.npz"
REST_ACTION = (-1.0, 0.0)  # the normalised action of a robot at rest (v = 0, omega = 0)
SCAN_MOTIONS = ("scans", "changes")  # what the past scans of a history show (policy.json observation.scan_motion)

# Outcomes a controller reports at an episode's end.
SUCCESS, TIMEOUT, BLOCKED = "success", "timeout", "blocked"


class PolicyFormatError(ValueError):
    """A policy folder this runtime cannot use; the message names the file and field."""


# ----------------------------------------------------------------------------- policy


def _field(data: dict, path: str):
    """``data[a][b]...`` for ``path = "a.b..."``; a :class:`PolicyFormatError` naming it if absent."""
    node = data
    for part in path.split("."):
        if not isinstance(node, dict) or part not in node:
            raise PolicyFormatError(f"{POLICY_JSON}: missing field {path!r}")
        node = node[part]
    return node


@dataclass
class Policy:
    """A trained greedy policy and what it needs to act (see ``policy.json``)."""

    meta: dict
    weights: list  # [(w (fan_in, fan_out) float32, b (fan_out,) float32), ...]
    output: str  # "tanh" (an actor) or "linear" (Q-values)
    kind: str  # "continuous" or "discrete"
    table: np.ndarray | None  # (n_actions, 2) normalised actions of a discrete policy
    v_max: float
    w_max: float
    preference_dim: int
    default_preference: np.ndarray | None
    component_scale: np.ndarray | None  # a multi-objective Q-network's per-objective scales

    @property
    def observation(self) -> dict:
        return self.meta["observation"]

    def _forward(self, x):
        for i, (w, b) in enumerate(self.weights):
            x = x @ w + b
            if i < len(self.weights) - 1:
                x = np.maximum(x, 0.0)
        return np.tanh(x) if self.output == "tanh" else x

    def check_preference(self, preference):
        """The preference to act under: ``preference`` (one number >= 0 per objective,
        normalised to sum 1) or the policy's default; ``None`` for a single-objective policy."""
        if self.preference_dim == 0:
            if preference is not None:
                raise ValueError("this policy is single-objective: it takes no preference")
            return None
        w = self.default_preference if preference is None else np.asarray(preference, np.float64)
        if w.shape != (self.preference_dim,) or not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
            raise ValueError(f"preference must be {self.preference_dim} numbers >= 0, not all 0; got {preference!r}")
        return (w / w.sum()).astype(np.float32)

    def act(self, obs, preference=None) -> np.ndarray:
        """The normalised action ``(a0, a1)`` of ``obs`` (``observation.size`` values, 44 by
        default, or a batch ``(n, size)``)."""
        obs = np.asarray(obs, np.float32)
        w = self.check_preference(preference)
        x = obs if w is None else np.concatenate([obs, np.broadcast_to(w, (*obs.shape[:-1], w.shape[0]))], -1)
        out = self._forward(x)
        if self.kind == "continuous":
            return out.astype(np.float32)
        if w is not None:  # Q-values (..., actions, objectives), scalarised with the raw-unit weights
            q = out.reshape(*out.shape[:-1], -1, self.preference_dim)
            out = np.sum(q * (w / self.component_scale), axis=-1)
        return self.table[np.argmax(out, axis=-1)]

    def velocity(self, action) -> tuple[float, float]:
        """``(v m/s, omega rad/s)`` of a normalised action (clipped to [-1, 1])."""
        a = np.clip(np.nan_to_num(np.asarray(action, np.float64), nan=0.0), -1.0, 1.0)
        return float((a[0] + 1.0) * 0.5 * self.v_max), float(a[1] * self.w_max)


def read_meta(folder: str) -> dict:
    """``policy.json`` of a policy folder, its format checked."""
    path = os.path.join(folder, POLICY_JSON)
    if not os.path.isfile(path):
        raise PolicyFormatError(f"{path} is missing: is {folder} a folder made by morlnav export?")
    try:
        with open(path) as f:
            meta = json.load(f)
    except (OSError, ValueError) as exc:
        raise PolicyFormatError(f"{path} cannot be read ({exc})") from exc
    if not isinstance(meta, dict):
        raise PolicyFormatError(f"{path} is not a JSON object")
    version = _field(meta, "format")
    if version != FORMAT:
        raise PolicyFormatError(f"{POLICY_JSON}: format {version!r} is not one this runtime reads ({FORMAT}); "
                                "export the policy again with the morlnav that goes with this runtime")
    for name in ("network.layers", "network.output", "observation.size", "observation.beams",
                 "observation.range_min", "observation.range_max", "observation.goal_distance_norm",
                 "actions.kind", "actions.v_max", "actions.w_max", "preference.dim", "robot.collision_distance",
                 "robot.goal_tolerance", "robot.control_period", "robot.timeout"):
        _field(meta, name)
    return meta


def load(folder: str) -> Policy:
    """The policy in ``folder`` (``policy.json`` + ``policy.npz``)."""
    meta = read_meta(folder)
    npz = os.path.join(folder, POLICY_NPZ)
    if not os.path.isfile(npz):
        raise PolicyFormatError(f"{npz} is missing")
    layers = _field(meta, "network.layers")
    if not isinstance(layers, list) or not layers:
        raise PolicyFormatError(f"{POLICY_JSON}: network.layers must list the layers")
    with np.load(npz) as data:
        try:
            weights = [(data[layer["w"]].astype(np.float32), data[layer["b"]].astype(np.float32)) for layer in layers]
        except (KeyError, TypeError) as exc:
            raise PolicyFormatError(f"{POLICY_JSON}: network.layers names an array {POLICY_NPZ} lacks ({exc})") from exc
    sizes = [weights[0][0].shape[0]] + [w.shape[1] for w, _ in weights]
    if any(w.shape[0] != sizes[i] or b.shape != (w.shape[1],) for i, (w, b) in enumerate(weights)):
        raise PolicyFormatError(f"{POLICY_NPZ}: the layers do not chain (sizes {sizes})")
    kind = _field(meta, "actions.kind")
    if kind not in ("continuous", "discrete"):
        raise PolicyFormatError(f"{POLICY_JSON}: actions.kind must be continuous or discrete; got {kind!r}")
    table = np.asarray(_field(meta, "actions.table"), np.float32) if kind == "discrete" else None
    dim = int(_field(meta, "preference.dim"))
    default = np.asarray(_field(meta, "preference.default"), np.float64) if dim else None
    scale = np.asarray(meta["preference"].get("component_scale") or [1.0] * dim, np.float32) if dim else None
    obs_size = int(_field(meta, "observation.size"))
    history, beams = meta["observation"].get("scan_history", 1), _field(meta, "observation.beams")
    for name in ("scan_history", "scan_stride"):
        value = meta["observation"].get(name, 1)
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise PolicyFormatError(f"{POLICY_JSON}: observation.{name} must be an integer >= 1; got {value!r}")
    motion = meta["observation"].get("scan_motion", "scans")
    if motion not in SCAN_MOTIONS:
        raise PolicyFormatError(f"{POLICY_JSON}: observation.scan_motion must be one of {', '.join(SCAN_MOTIONS)}; "
                                f"got {motion!r}")
    if motion == "changes":
        for name in ("change_range", "surface_gap"):
            value = _field(meta, f"observation.{name}")
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
                raise PolicyFormatError(f"{POLICY_JSON}: observation.{name} must be a number > 0; got {value!r}")
    if obs_size != beams * history + 4:
        raise PolicyFormatError(f"{POLICY_JSON}: observation.size {obs_size} is not beams x scan_history + 4 "
                                f"= {beams * history + 4}")
    if sizes[0] != obs_size + dim:
        raise PolicyFormatError(f"{POLICY_NPZ}: the network takes {sizes[0]} inputs; observation.size + "
                                f"preference.dim = {obs_size + dim}")
    output = _field(meta, "network.output")
    if output not in ("tanh", "linear"):
        raise PolicyFormatError(f"{POLICY_JSON}: network.output must be tanh or linear; got {output!r}")
    return Policy(meta, weights, output, kind, table, float(_field(meta, "actions.v_max")),
                  float(_field(meta, "actions.w_max")), dim, default, scale)


# ----------------------------------------------------------------------------- LiDAR


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def fill_invalid(ranges: np.ndarray, valid: np.ndarray, fill: float) -> np.ndarray:
    """Invalid beams take the nearest valid beam's range (circular index distance; at equal
    distance the counter-clockwise neighbour ``i + d``), or ``fill`` when none is valid:
    the rule the simulator's ``lidar_dropout`` follows too."""
    n = ranges.shape[0]
    if not valid.any():
        return np.full(n, fill, np.float64)
    if valid.all():
        return ranges.astype(np.float64)
    idx = np.arange(n)
    d = (idx[None, :] - idx[:, None]) % n
    cost = np.where(d <= n - d, 2 * d, 2 * (n - d) + 1)
    cost = np.where(valid[None, :], cost, 4 * n)
    return np.where(valid, ranges, ranges[np.argmin(cost, axis=1)]).astype(np.float64)


@dataclass
class Scan:
    """A scan converted to the policy's beams: ``beams`` (m, clipped to the policy's range),
    and what the supervisor looks at."""

    beams: np.ndarray  # (beams,) m
    nearest: float  # nearest valid raw range, m (inf when none is valid)
    valid_fraction: float  # of the raw beams
    front_missing: float  # fraction of the raw beams within +-front_angle that are missing


def convert_scan(ranges, angle_min: float, angle_increment: float, range_min: float = 0.0,
                 range_max: float = math.inf, *, beams: int = 40, min_range: float = 0.12,
                 max_range: float = 3.5, range_offset: float = 0.0, mode: str = "nearest",
                 front_angle: float = math.radians(30.0)) -> Scan:
    """Raw LaserScan ranges -> the policy's ``beams`` ranges, by angle.

    Beam ``k`` points at ``k * 360 / beams`` degrees (beam 0 straight ahead, counter-clockwise);
    raw beam ``i`` at ``angle_min + i * angle_increment``. ``mode="nearest"`` takes the raw
    beam nearest in angle (as the simulator casts one ray per beam); ``"sector_min"`` the
    minimum over the raw beams within half a beam spacing. NaN, 0, -inf and values below
    ``range_min`` are missing: filled from the nearest valid raw beam (:func:`fill_invalid`),
    else ``max_range``; +inf and values above ``range_max`` are ``max_range`` (no return).
    ``range_offset`` is added to every valid range (the LiDAR's mounting), then ranges are
    clipped to ``[min_range, max_range]``.
    """
    if mode not in ("nearest", "sector_min"):
        raise ValueError(f"mode must be nearest or sector_min; got {mode!r}")
    r = np.asarray(ranges, np.float64).reshape(-1)
    n = r.shape[0]
    if n == 0:
        return Scan(np.full(beams, max_range), math.inf, 0.0, 1.0)
    with np.errstate(invalid="ignore"):
        no_return = np.isposinf(r) | (r > range_max)
        valid = np.isfinite(r) & (r > 0.0) & (r >= range_min) & ~no_return
    r = np.where(valid, r + range_offset, r)
    r = np.where(no_return, max_range, r)
    usable = valid | no_return
    filled = fill_invalid(np.where(usable, r, 0.0), usable, max_range)
    angles = angle_min + angle_increment * np.arange(n)
    targets = np.arange(beams) * (2.0 * np.pi / beams)
    offset = np.abs(_wrap(angles[None, :] - targets[:, None]))  # (beams, n)
    nearest_i = np.argmin(offset, axis=1)
    out = filled[nearest_i]
    if mode == "sector_min":
        sector = offset <= (np.pi / beams) + 1e-9
        out = np.minimum(out, np.min(np.where(sector, filled[None, :], np.inf), axis=1))
    front = np.abs(_wrap(angles)) <= front_angle
    front_missing = float(np.mean(~valid[front] & ~no_return[front])) if front.any() else 1.0
    nearest = float(np.min(r[valid])) if valid.any() else math.inf
    return Scan(np.clip(out, min_range, max_range), nearest, float(np.mean(valid | no_return)), front_missing)


# ----------------------------------------------------------------------------- observation


def goal_polar(x: float, y: float, yaw: float, goal_x: float, goal_y: float) -> tuple[float, float]:
    """Goal distance (m) and angle in the robot frame (rad, in [-pi, pi))."""
    dx, dy = goal_x - x, goal_y - y
    return math.hypot(dx, dy), float(_wrap(math.atan2(dy, dx) - yaw))


def scan_history(meta_obs: dict) -> tuple[int, int]:
    """Scans per observation and control steps between them (policy.json
    ``observation.scan_history`` and ``scan_stride``; 1 and 1 when absent)."""
    return int(meta_obs.get("scan_history", 1)), int(meta_obs.get("scan_stride", 1))


def seen_from(scan, then, now, range_max: float, surface_gap: float):
    """The normalised past ``scan`` (read from pose ``then`` = (x, y, yaw)) seen along the
    beams from pose ``now``: ``(ranges, known)``, as the simulator computes it.

    Neighbouring beam ends whose ranges differ by at most ``surface_gap`` (m) are one
    surface; each beam takes the nearest such segment it crosses, and is not known where
    it crosses none."""
    scan = np.asarray(scan, np.float64)
    n = scan.shape[0]
    r, hit = scan * range_max, scan < 1.0
    base = np.arange(n) * (2.0 * math.pi / n)
    ang = base + then[2]
    ends = np.asarray(then[:2], np.float64) + r[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    c, s = math.cos(now[2]), math.sin(now[2])
    d = ends - np.asarray(now[:2], np.float64)
    a = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=-1)  # the robot frame now
    e = np.roll(a, -1, axis=0) - a  # segment i joins beam ends i and i + 1
    joined = hit & np.roll(hit, -1) & (np.abs(r - np.roll(r, -1)) <= surface_gap)
    u = np.stack([np.cos(base), np.sin(base)], axis=-1)

    def cross(p, q):
        return p[..., 0] * q[..., 1] - p[..., 1] * q[..., 0]

    denom = cross(u[:, None], e[None])  # ray t u meets segment a + f e where t u - f e = a
    ok = np.abs(denom) > 1e-9
    safe = np.where(ok, denom, 1.0)
    t = cross(a[None], e[None]) / safe
    f = cross(a[None], u[:, None]) / safe
    t = np.where(joined[None] & ok & (f >= -1e-6) & (f <= 1.0 + 1e-6) & (t > 0.0), t, np.inf).min(axis=1)
    known = np.isfinite(t)
    return np.where(known, np.clip(t / range_max, 0.0, 1.0), 0.0), known


def scan_changes(meta_obs: dict, scan, past, then, now) -> np.ndarray:
    """Each beam's change since the normalised ``past`` scan (read from pose ``then``), seen
    from pose ``now``: ``(scan - seen) * range_max / change_range`` clipped to [-1, 1], 0
    where not known (:func:`seen_from`; ``meta_obs``: policy.json's ``observation``)."""
    seen, known = seen_from(past, then, now, meta_obs["range_max"], meta_obs["surface_gap"])
    change = np.clip((np.asarray(scan, np.float64) - seen) * (meta_obs["range_max"] / meta_obs["change_range"]),
                     -1.0, 1.0)
    return np.where(known, change, 0.0)


def normalised_scan(meta_obs: dict, beams) -> np.ndarray:
    """The beams as the policy sees them: ``beams / range_max``, clipped to [0, 1]."""
    return np.clip(np.asarray(beams, np.float64) / meta_obs["range_max"], 0.0, 1.0)


def observation(meta_obs: dict, beams, goal_distance: float, goal_angle: float, prev_action,
                past=()) -> np.ndarray:
    """The policy's values: beams / range_max, goal distance / its norm (clipped to 1),
    goal angle / pi, the previous normalised action (44 values), then ``past``: the
    normalised scans (:func:`normalised_scan`) of the observations ``s, 2s, ...`` ticks
    before (``scan_history - 1`` of them, ``s = scan_stride``), newest first, or their
    :func:`scan_changes` (``meta_obs``: policy.json's ``observation``)."""
    scan = normalised_scan(meta_obs, beams)
    d = min(max(goal_distance / meta_obs["goal_distance_norm"], 0.0), 1.0)
    return np.concatenate([scan, [d, goal_angle / np.pi], np.asarray(prev_action, np.float64),
                           *[np.asarray(p, np.float64) for p in past]]).astype(np.float32)


def yaw_of(qx: float, qy: float, qz: float, qw: float) -> float:
    """The yaw of a quaternion (rad)."""
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


# ----------------------------------------------------------------------------- supervisor


@dataclass
class SupervisorSettings:
    """When the robot must stand still; see :class:`Supervisor`."""

    stale_after: float = 0.5  # s: scan or odometry older than this stops the robot
    collision_distance: float = 0.13  # m: the simulator's collision distance (centre to surface)
    margin: float = 0.05  # m: stop this much before it
    proximity_stop: bool = True  # False: leave collisions to the world (a simulator in lockstep)
    front_angle: float = math.radians(30.0)  # rad: the front sector, +-
    front_missing_limit: float = 0.5  # stop when more than this fraction of the front is missing
    goal_tolerance: float = 0.20  # m
    timeout: float = 50.0  # s from the goal's arrival
    v_min: float = 0.0
    v_max: float = 0.22
    w_max: float = 2.0
    shutdown_zeros: int = 5  # zero twists sent on shutdown


class Supervisor:
    """Decides, each control tick, whether the policy may drive.

    :meth:`check` returns ``None`` (drive) or the reason to stand still: ``no_goal``,
    ``estop``, ``no_scan``, ``no_odom``, ``stale_scan``, ``stale_odom``, ``no_valid_beam``,
    ``front_blind`` (wait: the robot drives again once they clear), or an episode's end,
    ``success`` (within ``goal_tolerance``), ``timeout`` (``timeout`` seconds after the
    goal), ``blocked`` (the nearest valid range under ``collision_distance + margin``): the
    robot then stays still until a new goal. :meth:`clamp` bounds every command."""

    ENDS = (SUCCESS, TIMEOUT, BLOCKED)

    def __init__(self, settings: SupervisorSettings | None = None):
        self.s = settings or SupervisorSettings()

    def check(self, now: float, *, goal_time: float | None, estop: bool, scan_time: float | None,
              odom_time: float | None, scan: Scan | None, goal_distance: float | None) -> str | None:
        s = self.s
        if goal_time is None:
            return "no_goal"
        if estop:
            return "estop"
        if scan_time is None or scan is None:
            return "no_scan"
        if odom_time is None or goal_distance is None:
            return "no_odom"
        if now - scan_time > s.stale_after:
            return "stale_scan"
        if now - odom_time > s.stale_after:
            return "stale_odom"
        if goal_distance < s.goal_tolerance:
            return SUCCESS
        if now - goal_time >= s.timeout:
            return TIMEOUT
        if scan.valid_fraction == 0.0:
            return "no_valid_beam"
        if s.proximity_stop and scan.nearest < s.collision_distance + s.margin:
            return BLOCKED
        if scan.front_missing > s.front_missing_limit:
            return "front_blind"
        return None

    def clamp(self, v: float, omega: float) -> tuple[float, float]:
        """``v`` in [v_min, v_max], ``omega`` in [-w_max, w_max]; NaN -> 0."""
        v = 0.0 if not math.isfinite(v) else v
        omega = 0.0 if not math.isfinite(omega) else omega
        return min(max(v, self.s.v_min), self.s.v_max), min(max(omega, -self.s.w_max), self.s.w_max)


# ----------------------------------------------------------------------------- controller


@dataclass
class Command:
    """One control tick's output: the twist to publish, why it is zero (``reason``, ``None``
    when the policy drives) and, at an episode's end, its ``outcome``."""

    v: float
    omega: float
    reason: str | None = None
    outcome: str | None = None
    action: tuple[float, float] | None = None  # the policy's normalised action, when it drove


@dataclass
class Controller:
    """A policy behind its supervisor, fed by a node's callbacks.

    Times are seconds on one clock (the node's, or the message stamps in lockstep); the
    node calls :meth:`tick` at its control rate and publishes the returned twist."""

    policy: Policy
    settings: SupervisorSettings = field(default_factory=SupervisorSettings)
    preference: object = None
    scan_mode: str = "nearest"
    range_offset: float = 0.0
    odom_frame: str = "odom"

    def __post_init__(self):
        self.supervisor = Supervisor(self.settings)
        self.preference = self.policy.check_preference(self.preference)
        self.goal = None  # (x, y)
        self.goal_time = None
        self.ended = None  # the outcome of the current goal's episode, once it ended
        self.estop = False
        self.scan = None
        self.scan_time = None
        self.pose = None  # (x, y, yaw)
        self.odom_time = None
        self.prev_action = REST_ACTION
        # The normalised scans of the (scan_history - 1) * scan_stride ticks before this one,
        # newest first, each with the pose it was read from (scan_history > 1);
        # None after a standstill or a new goal: the next observation starts its history, as
        # an episode's first observation does in training (its past is its own scan).
        self.past = None
        self.episodes = []  # [(outcome, seconds)] of ended episodes

    @classmethod
    def from_folder(cls, folder: str, **kwargs) -> Controller:
        """A controller of the policy in ``folder``, the supervisor set from its ``robot`` section."""
        policy = load(folder)
        robot = policy.meta["robot"]
        settings = kwargs.pop("settings", None) or SupervisorSettings(
            collision_distance=robot["collision_distance"], goal_tolerance=robot["goal_tolerance"],
            timeout=robot["timeout"], v_max=policy.v_max, w_max=policy.w_max)
        return cls(policy, settings, **kwargs)

    def set_goal(self, x: float, y: float, frame: str, now: float) -> str | None:
        """A new goal (a new episode); the error to log if it is refused (another frame)."""
        if frame != self.odom_frame:
            return (f"goal refused: it is in frame {frame!r}; this node takes goals in the odometry frame "
                    f"{self.odom_frame!r} (set the odom_frame parameter, or send the goal in {self.odom_frame!r})")
        if not (math.isfinite(x) and math.isfinite(y)):
            return f"goal refused: its position ({x}, {y}) is not finite"
        if self.goal is not None and self.ended is None:  # the last episode had not ended here
            self.episodes.append(("replaced", now - self.goal_time))
        self.goal, self.goal_time, self.ended = (float(x), float(y)), float(now), None
        self.prev_action, self.past = REST_ACTION, None
        return None

    def set_scan(self, ranges, angle_min, angle_increment, range_min, range_max, stamp: float) -> None:
        obs = self.policy.observation
        self.scan = convert_scan(ranges, angle_min, angle_increment, range_min, range_max,
                                 beams=int(obs["beams"]), min_range=float(obs["range_min"]),
                                 max_range=float(obs["range_max"]), range_offset=self.range_offset,
                                 mode=self.scan_mode, front_angle=self.settings.front_angle)
        self.scan_time = float(stamp)

    def set_odom(self, x: float, y: float, yaw: float, stamp: float) -> None:
        self.pose = (float(x), float(y), float(yaw))
        self.odom_time = float(stamp)

    def tick(self, now: float) -> Command:
        """The command for this control tick."""
        if self.ended is not None:
            return Command(0.0, 0.0, self.ended)
        distance = angle = None
        if self.goal is not None and self.pose is not None:
            distance, angle = goal_polar(*self.pose, *self.goal)
        reason = self.supervisor.check(now, goal_time=self.goal_time, estop=self.estop, scan_time=self.scan_time,
                                       odom_time=self.odom_time, scan=self.scan, goal_distance=distance)
        if reason is not None:
            self.prev_action, self.past = REST_ACTION, None  # the robot was told to stand still
            outcome = None
            if reason in Supervisor.ENDS:
                self.ended = outcome = reason
                self.episodes.append((reason, now - self.goal_time))
            return Command(0.0, 0.0, reason, outcome)
        meta_obs = self.policy.observation
        past = ()
        k, stride = scan_history(meta_obs)
        if k > 1:
            entry = (normalised_scan(meta_obs, self.scan.beams), self.pose)
            held = self.past if self.past is not None else [entry] * ((k - 1) * stride)
            picked = held[stride - 1::stride]  # the scans of stride, 2 stride, ... ticks before
            if meta_obs.get("scan_motion", "scans") == "changes":
                past = [scan_changes(meta_obs, entry[0], p, then, self.pose) for p, then in picked]
            else:
                past = [p for p, _ in picked]
            self.past = [entry, *held][:(k - 1) * stride]
        obs = observation(meta_obs, self.scan.beams, distance, angle, self.prev_action, past)
        a = np.clip(self.policy.act(obs, self.preference), -1.0, 1.0)
        v, omega = self.supervisor.clamp(*self.policy.velocity(a))
        self.prev_action = (float(a[0]), float(a[1]))
        return Command(v, omega, None, None, self.prev_action)

    def shutdown_commands(self) -> list[Command]:
        """The zero twists to send when the node stops."""
        return [Command(0.0, 0.0, "shutdown") for _ in range(max(1, self.settings.shutdown_zeros))]


# ----------------------------------------------------------------------------- nodes

# The nodes' parameters, name: (default, meaning); the same for ROS 2 and ROS 1.
# Times in seconds, distances in metres.
PARAMETERS = {
    "policy_dir": ("", "the exported folder (empty: the node script's own folder)"),
    "preference": ([0.0], "multi-objective policies: one weight per objective ([0.0]: the exported default)"),
    "control_rate": (10.0, "Hz; the policy was trained at 1 / policy.json robot.control_period"),
    "twist_stamped": (False, "publish geometry_msgs/TwistStamped instead of Twist"),
    "odom_frame": ("odom", "goals must be in this frame"),
    "base_frame": ("base_footprint", "the frame_id of stamped commands"),
    "scan_mode": ("nearest", "nearest | sector_min: how raw beams become the policy's beams"),
    "range_offset": (0.0, "added to every valid range (the LiDAR's mounting)"),
    "stale_after": (0.5, "stand still while scan or odometry is older than this"),
    "margin": (0.05, "stop this far beyond the collision distance"),
    "proximity_stop": (True, "stop, ending the episode, when an obstacle is that close"),
    "front_missing_limit": (0.5, "stand still while more than this fraction of the front +-30 deg is missing"),
    "timeout": (0.0, "episode timeout after a goal (0: the policy's)"),
    "shutdown_zeros": (5, "zero twists sent on shutdown"),
    "lockstep": (False, "answer each (scan, odom) pair of equal stamps instead of a timer (simulated robots)"),
}


def controller_from_parameters(p: dict, default_dir: str) -> Controller:
    """The controller a node's parameters ``p`` (every name of :data:`PARAMETERS`) describe."""
    policy = load(p["policy_dir"] or default_dir)
    robot = policy.meta["robot"]
    settings = SupervisorSettings(
        stale_after=float(p["stale_after"]), collision_distance=robot["collision_distance"], margin=float(p["margin"]),
        proximity_stop=bool(p["proximity_stop"]), front_missing_limit=float(p["front_missing_limit"]),
        goal_tolerance=robot["goal_tolerance"], timeout=float(p["timeout"]) or robot["timeout"],
        v_max=policy.v_max, w_max=policy.w_max, shutdown_zeros=int(p["shutdown_zeros"]))
    preference = [float(x) for x in p["preference"]]
    preference = None if not preference or preference == [0.0] else preference
    return Controller(policy, settings, preference=preference, scan_mode=str(p["scan_mode"]),
                      range_offset=float(p["range_offset"]), odom_frame=str(p["odom_frame"]))


def _guarded(method):
    """A node callback that cannot crash the node: an error is logged and the robot told to
    stand still (a crashed node would leave the last command in force)."""
    def call(self, *args, **kwargs):
        try:
            return method(self, *args, **kwargs)
        except Exception as exc:  # noqa: BLE001 - any error: stop the robot, keep the node
            self.log("error", f"{method.__name__} failed ({type(exc).__name__}: {exc}); standing still")
            self.publish(Command(0.0, 0.0, "error"), None)
    call.__name__ = method.__name__
    call.__doc__ = method.__doc__
    return call


class NodeCore:
    """What a ROS node does, whichever ROS: the adapters turn messages into these calls and
    publish what ``publish(command, stamp_ns or None)`` is given; ``log(level, text)`` logs.

    Stamps are integer nanoseconds. On a timer (the default) a message counts from when it
    arrived (``now``), which is robust to a robot whose clock differs from the node's; in
    ``lockstep`` the stamps are the clock, and each (scan, odom) pair of equal stamps gets
    one command stamped alike (a pair asked again gets the same command again)."""

    def __init__(self, controller: Controller, *, lockstep: bool, publish, log, now=None, stamp_ns=None):
        self.ctl, self.lockstep, self.publish, self.log = controller, bool(lockstep), publish, log
        # For the message forms: the node's clock (seconds) and a header stamp in nanoseconds.
        self.now, self.stamp_ns = now, stamp_ns
        self.scan_ns = self.odom_ns = self.goal_ns = self.acted_ns = None
        self.last = Command(0.0, 0.0, "start")
        self.reason = None
        self.timeout_ns = int(round(controller.settings.timeout * 1e9))

    def _t(self, stamp_ns: int, now: float) -> float:
        return stamp_ns * 1e-9 if self.lockstep else now

    @_guarded
    def on_scan(self, ranges, angle_min, angle_increment, range_min, range_max, stamp_ns: int, now: float):
        self.ctl.set_scan(ranges, angle_min, angle_increment, range_min, range_max, self._t(stamp_ns, now))
        self.scan_ns = stamp_ns
        self._try_lockstep()

    @_guarded
    def on_odom(self, x, y, qx, qy, qz, qw, stamp_ns: int, now: float):
        self.ctl.set_odom(x, y, yaw_of(qx, qy, qz, qw), self._t(stamp_ns, now))
        self.odom_ns = stamp_ns
        self._try_lockstep()

    @_guarded
    def on_goal(self, x, y, frame: str, stamp_ns: int, now: float):
        error = self.ctl.set_goal(x, y, frame, self._t(stamp_ns, now))
        if error:
            self.log("error", error)
            return
        self.goal_ns = stamp_ns
        self.log("info", f"goal ({x:.2f}, {y:.2f}) in {frame}: episode {len(self.ctl.episodes) + 1}")
        self._try_lockstep()

    # The message forms, the subscriptions' callbacks: LaserScan, Odometry and PoseStamped have
    # the same fields in ROS 1 and ROS 2; only their stamps differ (``stamp_ns`` reads them).

    @_guarded
    def on_scan_msg(self, m):
        self.on_scan(m.ranges, m.angle_min, m.angle_increment, m.range_min, m.range_max,
                     self.stamp_ns(m.header.stamp), self.now())

    @_guarded
    def on_odom_msg(self, m):
        p, q = m.pose.pose.position, m.pose.pose.orientation
        self.on_odom(p.x, p.y, q.x, q.y, q.z, q.w, self.stamp_ns(m.header.stamp), self.now())

    @_guarded
    def on_goal_msg(self, m):
        self.on_goal(m.pose.position.x, m.pose.position.y, m.header.frame_id, self.stamp_ns(m.header.stamp),
                     self.now())

    @_guarded
    def on_estop(self, on: bool):
        self.ctl.estop = bool(on)
        self.log("warn", "e-stop ON: standing still" if on else "e-stop released")

    @_guarded
    def on_timer(self, now: float):
        if not self.lockstep:
            self.publish(self._step(now), None)

    def _try_lockstep(self):
        if not self.lockstep or self.scan_ns is None or self.scan_ns != self.odom_ns or self.goal_ns is None:
            return
        t = self.scan_ns
        if t == self.acted_ns:  # asked again: the command was lost
            self.publish(self.last, t)
        elif self.goal_ns <= t <= self.goal_ns + self.timeout_ns:  # else a pair of the next episode: wait for its goal
            self.acted_ns = t
            self.publish(self._step(t * 1e-9), t)

    def _step(self, now: float) -> Command:
        cmd = self.ctl.tick(now)
        if cmd.outcome is not None:
            outcome, seconds = self.ctl.episodes[-1]
            self.log("info", f"episode {len(self.ctl.episodes)}: {outcome} after {seconds:.1f} s")
        elif cmd.reason != self.reason and cmd.reason not in (None, "no_goal") and cmd.reason not in Supervisor.ENDS:
            self.log("warn", f"standing still: {cmd.reason}")
        self.reason = cmd.reason
        self.last = cmd
        return cmd

    def shutdown(self):
        for cmd in self.ctl.shutdown_commands():
            self.publish(cmd, self.acted_ns)
        done = ", ".join(f"{o} ({s:.1f} s)" for o, s in self.ctl.episodes) or "none"
        self.log("info", f"stopped; episodes: {done}")
