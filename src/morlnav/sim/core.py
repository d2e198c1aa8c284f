"""The simulator: pure ``reset`` and ``step`` functions, ``jit``- and ``vmap``-able.

``reset(key, params) -> (obs, state)`` and
``step(key, state, action, params) -> (obs, state, reward, terminated, truncated, info)``
follow gymnax. ``action`` is the normalised continuous action ``a in [-1, 1]^2``
(``v = (a0 + 1) / 2 * v_max``, ``omega = a1 * w_max``); values outside are clipped and NaN
is read as 0 (the Gymnasium layer rejects NaN before it gets here). ``reward`` is the
scalar reward of ``params.reward_variant``; ``info["reward_components"]`` is the vector.

The robot integrates the unicycle exactly over the step. Collisions are checked at
``params.n_substeps`` points along the arc (each at most 5 cm apart), and the robot stops
at the first point whose clearance is below the threshold, so it never tunnels through a
wall, a box or a mover, whatever ``dt``.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import jax.scipy.special
import numpy as np

from morlnav.sim import geometry as geo
from morlnav.sim.outcomes import COLLISION_OBSTACLE, COLLISION_WALL, NONE, SUCCESS, TIMEOUT
from morlnav.sim.params import CHANGE_RANGE, SURFACE_GAP, EnvParams
from morlnav.sim.rewards import N_OBJECTIVES, reward_terms, reward_vector, scalar_reward

OBS_SIZE = 44  # the reference's observation; params.observation_size with scan_history > 1
# Normalised action of a robot at rest (v = 0, omega = 0): the "previous action" at reset.
REST_ACTION = (-1.0, 0.0)
# Discrete actions (DQN), in normalised units (a0, a1). A NumPy constant: a JAX array made at
# import would start JAX's backend for whoever imports morlnav.
DISCRETE_ACTIONS = np.array([[0.3, -1.0], [0.3, -0.5], [1.0, 0.0], [0.3, 0.5], [0.3, 1.0]], dtype=np.float32)
N_DISCRETE = DISCRETE_ACTIONS.shape[0]
# Keys are threefry2x32, JAX's default: it gives the same bits with and without vmap, so a
# batched env or evaluation replays the single one (rbg / unsafe_rbg dispatch faster but differ).
PRNG_IMPL = "threefry2x32"
_START_CANDIDATES = 16  # (start, goal) candidates per round of the reset's search
_START_ROUNDS = 64  # rounds before the reset falls back to the stage's known valid pair


class EnvState(NamedTuple):
    pos: jax.Array  # (2,) robot centre, m
    heading: jax.Array  # () rad
    goal: jax.Array  # (2,)
    initial_goal_distance: jax.Array  # ()
    mover_phase: jax.Array  # (M,) s, each mover's clock offset
    time: jax.Array  # () simulated seconds since reset
    steps: jax.Array  # () int32
    prev_action: jax.Array  # (2,) normalised: the last command (what the policy sees)
    # The sim-to-real options' state; zero-sized when the option is off, so that the default
    # world carries nothing more (and checkpoints written before the options still load).
    # The scans the state holds, flat: with scan_history > 1 those of the previous
    # (scan_history - 1) * scan_stride observations, newest first (the newest is the scan a
    # scan_period > 1 holds), each followed by the pose it was read from (x, y, heading)
    # with scan_motion "changes"; else, with scan_period > 1, the held scan; (0,) when both
    # options are off. One leaf, so checkpoints keep their layout.
    scan: jax.Array
    pending: jax.Array  # (action_delay, 2) commands not yet in effect, oldest first, else (0, 2)


# ----------------------------------------------------------------------------- world


def mover_positions(params: EnvParams, mover_phase, time):
    """Mover centres ``(M, 2)`` at simulated time ``time``, linear between keyframes."""
    if params.n_movers == 0:
        return jnp.zeros((0, 2), jnp.float32)
    tau = jnp.mod(mover_phase + time, params.mover_period)[:, None]  # (M, 1)
    times, xs, ys = params.mover_times, params.mover_x, params.mover_y
    # The path is continuous and piecewise linear, so the position is the first keyframe
    # plus each segment's displacement times the fraction of it already travelled (1 for
    # past segments, 0 for future ones). No search and no gather: cheap under vmap.
    frac = jnp.clip((tau - times[:, :-1]) * params.mover_rate, 0.0, 1.0)  # (M, K-1)
    x = xs[:, 0] + jnp.sum(frac * (xs[:, 1:] - xs[:, :-1]), axis=1)
    y = ys[:, 0] + jnp.sum(frac * (ys[:, 1:] - ys[:, :-1]), axis=1)
    return jnp.stack([x, y], axis=-1)


# The privileged critic's inputs per mover (:func:`mover_features`): its position and its
# velocity in the robot's frame.
MOVER_FEATURES = 4
# Velocities are divided by this (m/s) before clipping to [-1, 1]: stage B's movers are
# slower than the robot's 0.22 m/s nearly always, and never reach 0.5.
MOVER_SPEED_NORM = 0.5


def mover_features(params: EnvParams, state: EnvState):
    """What a privileged critic sees of the movers, ``(M * MOVER_FEATURES,)``: per mover its
    centre relative to the robot (over ``lidar_max``) and its velocity (over
    ``MOVER_SPEED_NORM``), both in the robot's frame (x ahead, y to the left), clipped to
    [-1, 1]. The velocity is the mean over the next control step, where its loop takes it.

    Simulation only: no robot senses this. The training loop gives it to the critics of
    agents trained with ``critic_movers`` (their actors, and so their exported policies,
    see the observation alone)."""
    if params.n_movers == 0:
        return jnp.zeros((0,), jnp.float32)
    now = mover_positions(params, state.mover_phase, state.time)
    ahead = mover_positions(params, state.mover_phase, state.time + params.dt)
    c, s = jnp.cos(state.heading), jnp.sin(state.heading)

    def robot_frame(v):  # rotate world vectors by -heading
        return jnp.stack([c * v[:, 0] + s * v[:, 1], -s * v[:, 0] + c * v[:, 1]], axis=-1)

    where = robot_frame(now - state.pos) / params.lidar_max
    velocity = robot_frame((ahead - now) / params.dt) / MOVER_SPEED_NORM
    return jnp.clip(jnp.concatenate([where, velocity], axis=-1), -1.0, 1.0).reshape(-1).astype(jnp.float32)


def static_clearance(params: EnvParams, point):
    """Clearance from a point to the walls and static boxes (the "wall" class)."""
    return jnp.minimum(geo.clearance_arena(point, params.arena_half_width),
                       geo.clearance_boxes(point, params.boxes))


def mover_clearance(params: EnvParams, point, movers):
    """Clearance from a point to the moving obstacles (the "obstacle" class)."""
    return geo.clearance_circles(point, movers, params.mover_radius)


def beam_angles(params: EnvParams):
    """Beam angles in the robot frame: beam 0 straight ahead, counter-clockwise."""
    return jnp.arange(params.n_beams, dtype=jnp.float32) * (2.0 * jnp.pi / params.n_beams)


def ray_distances(params: EnvParams, pos, dirs, movers):
    """Distance from ``pos`` along each unit direction ``dirs`` ``(N, 2)`` to the first wall,
    box or mover (no clipping, no noise)."""
    dist = jnp.minimum(geo.ray_arena(pos, dirs, params.arena_half_width), geo.ray_boxes(pos, dirs, params.boxes))
    return jnp.minimum(dist, geo.ray_circles(pos, dirs, movers, params.mover_radius))


def lidar_ranges(key, params: EnvParams, pos, heading, movers, distances=None):
    """The 40 LiDAR ranges (m): true distance, clipped to [min, max], plus Gaussian noise.

    ``distances``: the true distances along the beams when another engine cast them (the
    MuJoCo world, :mod:`morlnav.envs.mujoco_env`); else they are cast here."""
    if distances is None:
        # Rotate the fixed beam directions by the heading: 2 trig calls instead of 80.
        base = beam_angles(params)
        c, s = jnp.cos(heading), jnp.sin(heading)
        bc, bs = jnp.cos(base), jnp.sin(base)  # constants under jit
        dirs = jnp.stack([c * bc - s * bs, s * bc + c * bs], axis=-1)
        distances = ray_distances(params, pos, dirs, movers)
    dist = jnp.clip(distances, params.lidar_min, params.lidar_max)
    if params.lidar_noise > 0:
        noise = params.lidar_noise * _normal16(key, dist.shape[0])
        dist = jnp.clip(dist + noise, params.lidar_min, params.lidar_max)
    return dist


def fill_invalid(ranges, valid, fill):
    """Invalid beams take the range of the nearest valid beam (circular index distance; at
    equal distance the counter-clockwise one, index ``i + d``), or ``fill`` when no beam is
    valid: the rule of the deployment runtime (:mod:`morlnav.deploy.runtime`), so that a
    policy trained with ``lidar_dropout`` sees what it will see on the robot."""
    n = ranges.shape[0]
    idx = jnp.arange(n)
    d = (idx[None, :] - idx[:, None]) % n  # counter-clockwise offset from beam i to beam j
    cost = jnp.where(d <= n - d, 2 * d, 2 * (n - d) + 1)
    cost = jnp.where(valid[None, :], cost, 4 * n)
    nearest = jnp.argmin(cost, axis=1)
    return jnp.where(jnp.any(valid), jnp.where(valid, ranges, ranges[nearest]), jnp.full_like(ranges, fill))


def sensed_ranges(key, params: EnvParams, state: EnvState, movers, distances=None):
    """The normalised ranges the policy sees at ``state``: a fresh scan (noise, then dropout
    filled as the robot's runtime fills it), or, with ``scan_period = k > 1``, the scan of
    the last step count that is a multiple of ``k`` (``state.scan``). ``distances``: as
    :func:`lidar_ranges`."""
    if params.lidar_dropout > 0:
        key, k_drop = jax.random.split(key)
    ranges = lidar_ranges(key, params, state.pos, state.heading, movers, distances)
    if params.lidar_dropout > 0:
        valid = jax.random.uniform(k_drop, ranges.shape) >= params.lidar_dropout
        ranges = fill_invalid(ranges, valid, params.lidar_max)
    fresh = jnp.clip(ranges / params.lidar_max, 0.0, 1.0)
    if params.scan_period > 1:
        return jnp.where(state.steps % params.scan_period == 0, fresh, state.scan[:params.n_beams])
    return fresh


def _normal16(key, n):
    """``n`` standard normals from 16 random bits each (inverse CDF).

    Half the PRNG work of ``jax.random.normal``, whose 32-bit draws were the largest cost
    of a batched step. The tails stop at |z| = 4.4 (4.4 cm at the default noise)."""
    words = jax.random.bits(key, ((n + 1) // 2,), jnp.uint32)
    halves = jnp.concatenate([words & 0xFFFF, words >> 16])[:n]
    u = (halves.astype(jnp.float32) + 0.5) * (2.0 / 65536.0) - 1.0
    return jnp.sqrt(2.0) * jax.scipy.special.erfinv(u)


def discrete_action(index):
    """The normalised continuous action of discrete action ``index`` (a traced int is fine)."""
    return jnp.asarray(DISCRETE_ACTIONS)[index]


def goal_polar(pos, heading, goal):
    """Goal distance (m) and angle in the robot frame (rad, in [-pi, pi))."""
    delta = goal - pos
    dist = jnp.linalg.norm(delta)
    angle = geo.wrap_angle(jnp.arctan2(delta[1], delta[0]) - heading)
    return dist, angle


def seen_from(params: EnvParams, scan, then, now):
    """The normalised past ``scan`` (read from pose ``then`` = (x, y, heading)) seen along
    today's beams from pose ``now``, and where it is known: ``(ranges (n,), known (n,))``.

    Neighbouring beam ends whose ranges differ by at most ``SURFACE_GAP`` are joined into
    one surface (a straight wall between two beam ends is exact); each of today's beams takes
    the nearest such segment it crosses. A beam that crosses none (no past surface there:
    an edge, an occlusion, or nothing within range) is not known."""
    r = scan * params.lidar_max
    hit = scan < 1.0  # a beam at range_max saw nothing
    ang = beam_angles(params) + then[2]
    ends = then[:2] + r[:, None] * jnp.stack([jnp.cos(ang), jnp.sin(ang)], axis=-1)
    c, s = jnp.cos(now[2]), jnp.sin(now[2])
    d = ends - now[:2]
    a = jnp.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=-1)  # today's robot frame
    b = jnp.roll(a, -1, axis=0)  # segment i joins beam ends i and i + 1
    joined = hit & jnp.roll(hit, -1) & (jnp.abs(r - jnp.roll(r, -1)) <= SURFACE_GAP)
    base = beam_angles(params)
    u = jnp.stack([jnp.cos(base), jnp.sin(base)], axis=-1)  # (n, 2) today's beam directions
    e = b - a  # (n, 2)

    def cross(p, q):
        return p[..., 0] * q[..., 1] - p[..., 1] * q[..., 0]

    # The ray t u (beam j) meets the segment a + s e (segment i) where t u - s e = a.
    denom = cross(u[:, None], e[None])  # (beams, segments)
    safe = jnp.where(jnp.abs(denom) > 1e-9, denom, 1.0)
    t = cross(a[None], e[None]) / safe
    frac = cross(a[None], u[:, None]) / safe
    crosses = joined[None] & (jnp.abs(denom) > 1e-9) & (frac >= -1e-6) & (frac <= 1.0 + 1e-6) & (t > 0.0)
    t = jnp.min(jnp.where(crosses, t, jnp.inf), axis=1)
    known = jnp.isfinite(t)
    return jnp.where(known, jnp.clip(t / params.lidar_max, 0.0, 1.0), 0.0), known


def scan_changes(params: EnvParams, scan, past, then, now):
    """The ``"changes"`` values: ``(scan - past seen from now) * lidar_max / CHANGE_RANGE``,
    clipped to [-1, 1]; 0 where the past is not known along the beam (:func:`seen_from`)."""
    seen, known = seen_from(params, past, then, now)
    change = jnp.clip((scan - seen) * (params.lidar_max / CHANGE_RANGE), -1.0, 1.0)
    return jnp.where(known, change, 0.0)


def observe(key, params: EnvParams, state: EnvState, movers=None, distances=None):
    """``(obs, state)``: the float32 observation of ``state`` (44 values; with ``scan_history =
    k > 1`` the scans of the observations ``s, 2s, ..., (k - 1) s`` steps before follow,
    ``s = scan_stride``, newest first, or with ``scan_motion = "changes"`` each beam's change
    since then, :func:`scan_changes`) and the
    state with the scans it holds updated (``movers``: their positions at ``state.time``
    when the caller has them already; ``distances``: the beams' true distances, as
    :func:`lidar_ranges`)."""
    if movers is None:
        movers = mover_positions(params, state.mover_phase, state.time)
    scan = sensed_ranges(key, params, state, movers, distances)
    past = []
    if params.scan_history > 1:
        n, stride = params.n_beams, params.scan_stride
        changes = params.scan_motion == "changes"
        pose = jnp.concatenate([state.pos, state.heading[None]]).astype(jnp.float32)
        entry = jnp.concatenate([scan, pose]) if changes else scan  # what is kept of this observation
        before = state.scan.reshape((params.scan_history - 1) * stride, entry.shape[0])
        # A fresh episode has seen nothing before: its past scans are its first (no motion).
        before = jnp.where(state.steps == 0, entry[None], before)
        # Newest first: the first is also the scan a scan_period > 1 holds (sensed_ranges).
        state = state._replace(scan=jnp.concatenate([entry, before[:-1].reshape(-1)]))
        picked = before[stride - 1::stride]  # the scans of stride, 2 stride, ... steps before
        if changes:
            past = [jax.vmap(lambda p: scan_changes(params, scan, p[:n], p[n:], pose))(picked).reshape(-1)]
        else:
            past = [picked.reshape(-1)]
    elif params.scan_period > 1:
        state = state._replace(scan=scan)
    dist, angle = goal_polar(state.pos, state.heading, state.goal)
    obs = jnp.concatenate([
        scan,
        jnp.clip(dist / params.goal_distance_norm, 0.0, 1.0)[None],
        (angle / jnp.pi)[None],
        state.prev_action,
        *past,
    ]).astype(jnp.float32)
    return obs, state


def observation(key, params: EnvParams, state: EnvState, movers=None):
    """The float32 observation of ``state`` (see :func:`observe`)."""
    return observe(key, params, state, movers)[0]


def option_shapes(params: EnvParams) -> tuple[tuple[int], tuple[int, int]]:
    """The shapes of ``EnvState.scan`` and ``EnvState.pending``: zero-sized when the option
    is off."""
    width = params.n_beams
    if params.scan_history > 1:  # the last observations' scans, the held one among them
        scans = (params.scan_history - 1) * params.scan_stride
        width += 3 * (params.scan_motion == "changes")  # and the pose each was read from
    else:
        scans = 1 if params.scan_period > 1 else 0
    return (width * scans,), (params.action_delay, 2)


def option_state(params: EnvParams):
    """``(scan, pending)`` of a fresh episode: no held scan yet, and ``action_delay`` rest
    commands queued (the robot starts at rest)."""
    scan_shape, pending_shape = option_shapes(params)
    scan = jnp.zeros(scan_shape, jnp.float32)
    pending = jnp.broadcast_to(jnp.asarray(REST_ACTION, jnp.float32), pending_shape)
    return scan, pending


def unicycle(pos, heading, v, omega, h):
    """Exact unicycle pose after ``h`` seconds at constant (v, omega)."""
    half_turn = 0.5 * omega * h
    # chord length v*h*sinc(omega*h/2) along heading + omega*h/2; jnp.sinc(x) = sin(pi x)/(pi x)
    chord = v * h * jnp.sinc(half_turn / jnp.pi)
    mid = heading + half_turn
    new_pos = pos + chord * jnp.stack([jnp.cos(mid), jnp.sin(mid)])
    return new_pos, geo.wrap_angle(heading + omega * h)


def action_to_velocity(params: EnvParams, action):
    """Normalised action -> (v m/s, omega rad/s), clipping to [-1, 1] and NaN -> 0."""
    a = jnp.clip(jnp.nan_to_num(jnp.asarray(action, jnp.float32), nan=0.0), -1.0, 1.0)
    return a, (a[0] + 1.0) * 0.5 * params.v_max, a[1] * params.w_max


# ----------------------------------------------------------------------------- reset


def _sample_start_goal(key, params: EnvParams, movers):
    """A valid (start, goal) pair by rejection sampling.

    One batch of candidates nearly always holds a valid pair (the while loop's body then
    never runs, which matters under ``vmap``, where every env pays for any env's retry).
    The search is bounded: after ``_START_ROUNDS`` rounds without a valid pair (movers
    crowding the free space) it returns the stage's pair found when it was loaded
    (``params.fallback_start`` / ``fallback_goal``), so a reset always ends."""
    half = params.arena_half_width - params.start_static_margin

    def candidates(k):
        pts = jax.random.uniform(k, (2 * _START_CANDIDATES, 2), minval=-half, maxval=half)
        starts, goals = pts[:_START_CANDIDATES], pts[_START_CANDIDATES:]
        s_ok = jax.vmap(lambda p: (static_clearance(params, p) >= params.start_static_margin)
                        & (mover_clearance(params, p, movers) >= params.start_mover_margin))(starts)
        i = jnp.argmax(s_ok)  # the first valid start
        g_ok = jax.vmap(lambda p: static_clearance(params, p) >= params.start_static_margin)(goals)
        g_ok &= jnp.linalg.norm(goals - starts[i], axis=-1) >= params.min_goal_distance
        j = jnp.argmax(g_ok)  # the first valid goal far enough from it
        return s_ok[i] & g_ok[j], starts[i], goals[j]

    def body(carry):
        k, _, _, _, rounds = carry
        k, sub = jax.random.split(k)
        ok, start, goal = candidates(sub)
        # The last round takes the stage's known valid pair if it found none (inside the loop,
        # which nearly never runs, so that the usual path computes exactly what it did).
        last = rounds + 1 >= _START_ROUNDS
        start = jnp.where(last & ~ok, jnp.asarray(params.fallback_start, jnp.float32), start)
        goal = jnp.where(last & ~ok, jnp.asarray(params.fallback_goal, jnp.float32), goal)
        return k, ok | last, start, goal, rounds + 1

    k0, k1 = jax.random.split(key)
    init = (k0, *candidates(k1), jnp.int32(1))
    _, _, start, goal, _ = jax.lax.while_loop(lambda c: ~c[1], body, init)
    return start, goal


def reset(key, params: EnvParams):
    """A new episode: random start, goal, heading and mover phases. Returns (obs, state)."""
    state, movers, k_obs = reset_state(key, params)
    return observe(k_obs, params, state, movers)


def reset_state(key, params: EnvParams):
    """``(state, movers, obs_key)`` of :func:`reset` before its observation: the episode's
    start, goal, heading and mover phases, the movers' positions, and the key of the first
    observation's noise (another engine casts the first scan with it)."""
    k_phase, k_pose, k_head, k_obs = jax.random.split(key, 4)
    if params.random_mover_phase and params.n_movers > 0:
        phase = jax.random.uniform(k_phase, (params.n_movers,)) * params.mover_period
    else:
        phase = jnp.zeros((params.n_movers,), jnp.float32)
    movers = mover_positions(params, phase, jnp.float32(0.0))
    start, goal = _sample_start_goal(k_pose, params, movers)
    heading = jax.random.uniform(k_head, (), minval=-jnp.pi, maxval=jnp.pi)
    scan, pending = option_state(params)
    state = EnvState(
        pos=start,
        heading=heading,
        goal=goal,
        initial_goal_distance=jnp.linalg.norm(goal - start),
        mover_phase=phase,
        time=jnp.float32(0.0),
        steps=jnp.int32(0),
        prev_action=jnp.array(REST_ACTION, jnp.float32),
        scan=scan,
        pending=pending,
    )
    return state, movers, k_obs


def state_at(params: EnvParams, pos, heading, goal, *, mover_phase=None, time=0.0, steps=0,
             prev_action=REST_ACTION):
    """Build a state from explicit values (scripted tests and scenarios)."""
    pos = jnp.asarray(pos, jnp.float32)
    goal = jnp.asarray(goal, jnp.float32)
    if mover_phase is None:
        mover_phase = jnp.zeros((params.n_movers,), jnp.float32)
    scan, pending = option_state(params)
    return EnvState(
        pos=pos,
        heading=jnp.float32(heading),
        goal=goal,
        initial_goal_distance=jnp.linalg.norm(goal - pos),
        mover_phase=jnp.asarray(mover_phase, jnp.float32),
        time=jnp.float32(time),
        steps=jnp.int32(steps),
        prev_action=jnp.asarray(prev_action, jnp.float32),
        scan=scan,
        pending=pending,
    )


# ----------------------------------------------------------------------------- step


def command(params: EnvParams, state: EnvState, action):
    """``(a, v, omega, pending)``: the clipped normalised command ``a``, the velocity the robot
    moves by in this step, and the queue of commands not yet in effect after it. With
    ``action_delay = d > 0`` the robot moves by the command of ``d`` steps ago (the rest
    command in an episode's first ``d`` steps)."""
    a, v, omega = action_to_velocity(params, action)
    pending = state.pending
    if params.action_delay > 0:
        _, v, omega = action_to_velocity(params, pending[0])
        pending = jnp.concatenate([pending[1:], a[None]], axis=0)
    return a, v, omega, pending


class StopPoint(NamedTuple):
    """Where a step ends: the first of its candidate poses that collides, else the last."""

    pos: jax.Array  # (2,)
    heading: jax.Array  # ()
    h: jax.Array  # () seconds into the step
    c_static: jax.Array  # () clearance to walls and boxes there
    c_mover: jax.Array  # () clearance to movers there
    movers: jax.Array  # (M, 2) mover centres then
    index: jax.Array  # () int32, among the candidates


def stop_point(params: EnvParams, state: EnvState, positions, headings, hs) -> StopPoint:
    """The :class:`StopPoint` among the poses ``positions`` ``(K, 2)``, ``headings`` ``(K,)``
    reached ``hs`` ``(K,)`` seconds into the step (increasing; the last is the step's end)."""
    def clearances(p, h):
        movers = mover_positions(params, state.mover_phase, state.time + h)
        return static_clearance(params, p), mover_clearance(params, p, movers), movers

    if hs.shape[0] == 1:
        cs, cm, movers = clearances(positions[0], hs[0])
        return StopPoint(positions[0], headings[0], hs[0], cs, cm, movers, jnp.int32(0))
    cs, cm, ms = jax.vmap(clearances)(positions, hs)
    hit = jnp.minimum(cs, cm) < params.collision_threshold
    i = jnp.where(jnp.any(hit), jnp.argmax(hit), hs.shape[0] - 1).astype(jnp.int32)
    return StopPoint(positions[i], headings[i], hs[i], cs[i], cm[i], ms[i], i)


def step(key, state: EnvState, action, params: EnvParams):
    """Advance one control step. Returns (obs, state, reward, terminated, truncated, info).

    The command is :func:`command`'s (with ``action_delay`` the robot moves by an older
    one); the observation's previous action is always the newest command."""
    a, v, omega, pending = command(params, state, action)
    # Poses at n_substeps points along the arc; stop at the first collision.
    n = params.n_substeps
    hs = params.dt * jnp.arange(1, n + 1, dtype=jnp.float32) / n
    positions, headings = jax.vmap(lambda h: unicycle(state.pos, state.heading, v, omega, h))(hs)
    stop = stop_point(params, state, positions, headings, hs)
    return conclude(key, params, state, a, v, omega, pending, stop)


def conclude(key, params: EnvParams, state: EnvState, a, v, omega, pending, stop: StopPoint, distances=None):
    """The rest of a step once the robot is at ``stop``: outcome, rewards, the next state and
    its observation (``distances``: the beams' true distances from another engine, as
    :func:`lidar_ranges`). Returns what :func:`step` returns. The kinematic world and the
    MuJoCo world (:mod:`morlnav.envs.mujoco_env`) share it, so they score alike."""
    pos, heading, movers = stop.pos, stop.heading, stop.movers
    clearance = jnp.minimum(stop.c_static, stop.c_mover)
    dist, angle = goal_polar(pos, heading, state.goal)
    steps = state.steps + 1
    collided = clearance < params.collision_threshold
    outcome = jnp.where(
        dist < params.goal_threshold, SUCCESS,
        jnp.where(collided, jnp.where(stop.c_static <= stop.c_mover, COLLISION_WALL, COLLISION_OBSTACLE),
                  jnp.where(steps >= params.timeout_steps, TIMEOUT, NONE)),
    ).astype(jnp.int32)

    terms = reward_terms(params.reward_variant, v, omega, angle, dist, state.initial_goal_distance,
                         clearance, outcome, params.obstacle_penalty_distance, params.v_max)
    components = reward_vector(terms).astype(jnp.float32)
    reward = scalar_reward(components)

    new_state = state._replace(pos=pos, heading=heading, time=state.time + stop.h, steps=steps,
                               prev_action=a, pending=pending)
    obs, new_state = observe(key, params, new_state, movers, distances)
    terminated = (outcome == SUCCESS) | (outcome == COLLISION_WALL) | (outcome == COLLISION_OBSTACLE)
    truncated = outcome == TIMEOUT
    info = {
        "outcome": outcome,
        "is_success": outcome == SUCCESS,
        "goal_distance": dist,
        "goal_angle": angle,
        "initial_goal_distance": state.initial_goal_distance,
        "min_obstacle_dist": clearance,
        "linear_velocity": v,
        "angular_velocity": omega,
        "reward_components": components,
    }
    return obs, new_state, reward, terminated, truncated, info


def reset_info(params: EnvParams, state: EnvState):
    """The ``info`` of a freshly reset state (same keys as :func:`step`'s)."""
    movers = mover_positions(params, state.mover_phase, state.time)
    dist, angle = goal_polar(state.pos, state.heading, state.goal)
    clearance = jnp.minimum(static_clearance(params, state.pos),
                            mover_clearance(params, state.pos, movers))
    return {
        "outcome": jnp.int32(NONE),
        "is_success": jnp.array(False),
        "goal_distance": dist,
        "goal_angle": angle,
        "initial_goal_distance": state.initial_goal_distance,
        "min_obstacle_dist": clearance,
        "linear_velocity": jnp.float32(0.0),
        "angular_velocity": jnp.float32(0.0),
        "reward_components": jnp.zeros(N_OBJECTIVES, jnp.float32),
    }
