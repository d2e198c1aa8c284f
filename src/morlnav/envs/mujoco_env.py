"""The Gymnasium faces of the MuJoCo world: the same task, with a wheeled TurtleBot3's physics.

``MuJoCoNavEnv`` and ``MOMuJoCoNavEnv`` are :class:`~morlnav.envs.nav_env.NavEnv` and
:class:`~morlnav.envs.nav_env.MONavEnv` with the robot's motion and its LiDAR from MuJoCo
(:mod:`morlnav.physics.mujoco_world`): the same observation, action mapping, reward
variants, outcomes, ``info`` keys, seeding and reset options, so any policy (morlnav's, an
exported one, a Stable-Baselines3 model) runs there unchanged.

What comes from where:

- **Episodes**: the kinematic world's reset (:func:`morlnav.sim.core.reset_state`), so a
  seed, or the suite's ``episode_key``, gives the same start, goal, heading and mover
  phases in both engines; the robot starts at rest there.
- **Motion**: a step's command (:func:`morlnav.sim.core.command`: clipping, ``action_delay``)
  becomes wheel speeds by the differential-drive inverse; MuJoCo integrates ``dt`` in
  physics steps of 2 ms (wheel motors with the XL430's torque and speed limits, friction,
  inertia; movers as mocap bodies on their loops).
- **Outcomes**: the robot's exact clearance to walls, boxes and movers at every physics
  step, the kinematic world's rule (:func:`morlnav.sim.core.stop_point`: the first pose
  below ``collision_threshold`` ends the step there, the class from the nearer kind);
  success, timeout, rewards and ``info`` from :func:`morlnav.sim.core.conclude`, the
  function the kinematic step ends with. Obstacles do not push the robot in MuJoCo:
  touching one ends the episode, as in the kinematic world.
- **LiDAR**: ``mj_multiRay`` from the LiDAR's mounting height, then the kinematic world's
  noise, dropout and scan holding (:func:`morlnav.sim.core.sensed_ranges`) with the same
  keys: step ``t`` of a suite episode draws the same noise in both engines. The first
  observation of a chain-seeded episode draws its noise from the key the kinematic reset
  uses for it too.

Ids (registered on ``import morlnav``; making one without the ``mujoco`` extra is an
``ImportError`` naming it): ``morlnav/MuJoCo-Stage<X>-v0``, ``morlnav/MuJoCo-Stage<X>-Discrete-v0``
and ``morlnav/MO-MuJoCo-Stage<X>-v0`` for every shipped stage.
"""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from morlnav.envs import jitted
from morlnav.envs.nav_env import MONavEnv, NavEnv
from morlnav.physics.mujoco_world import MuJoCoWorld, RobotModel, require_mujoco
from morlnav.sim import core
from morlnav.sim.params import EnvParams
from morlnav.sim.stage import Stage

ROBOTS = ("burger", "idealised")


def robot_model(robot) -> RobotModel:
    """``"burger"`` (the TurtleBot3 Burger's motors and wheels), ``"idealised"`` (what the
    kinematic world assumes) or a :class:`RobotModel`."""
    if isinstance(robot, RobotModel):
        return robot
    if robot == "burger":
        return RobotModel()
    if robot == "idealised":
        return RobotModel.idealised()
    raise ValueError(f"robot must be one of {', '.join(ROBOTS)} or a morlnav.physics.mujoco_world.RobotModel; "
                     f"got {robot!r}")


# ----------------------------------------------------------------------------- jitted pieces
# Each moves one flat float32 array each way, as morlnav.envs.jitted's calls do.


def _reset_state(params: EnvParams, key_bits, episode: bool):
    """key_out(K) | state(S) | obs_key(K): the kinematic reset before its observation."""
    if episode:  # the suite's scheme: the reset from the first half, the noise key handed back
        sub, key = jax.random.split(jitted.unkey(key_bits))
    else:  # the chain: the first half goes on
        key, sub = jax.random.split(jitted.unkey(key_bits))
    state, _, k_obs = core.reset_state(sub, params)
    return jnp.concatenate([jitted.key_to_bits(key), jitted.flatten_state(state), jitted.key_to_bits(k_obs)])


def _split_chain(key_bits):
    """key_out(K) | obs_key(K) of one split (the observation of a state built from options)."""
    key, sub = jax.random.split(jitted.unkey(key_bits))
    return jnp.concatenate([jitted.key_to_bits(key), jitted.key_to_bits(sub)])


def _observe(params: EnvParams, packed):
    """key_out(K) | obs_key(K) | state(S) | distances(B) -> the flat output of a reset."""
    k, s = jitted.key_size(), jitted.state_size(params)
    state = jitted.unflatten_state(packed[2 * k:2 * k + s], params)
    obs, state = core.observe(jitted.unkey(packed[k:2 * k]), params, state, None, packed[2 * k + s:])
    zero = jnp.array(False)
    return jitted.pack_output(jitted.unkey(packed[:k]), state, obs, jnp.float32(0.0), zero, zero,
                              core.reset_info(params, state))


def _command(params: EnvParams, packed):
    """state(S) | action(2) -> a(2) | v | omega | pending(2D)."""
    s = jitted.state_size(params)
    a, v, omega, pending = core.command(params, jitted.unflatten_state(packed[:s], params), packed[s:s + 2])
    return jnp.concatenate([a, v[None], omega[None], pending.reshape(-1)])


def _finish(params: EnvParams, packed, episode: bool, physics_steps: int):
    """The end of a step from MuJoCo's trace:
    key(K) | state(S) | command(4 + 2D) | positions(2P) | headings(P) | h(P) | distances(B) | cast_at(1)
    -> stop index | the flat output of a step (as ``morlnav.envs.jitted``'s)."""
    k, s, p, b = jitted.key_size(), jitted.state_size(params), physics_steps, params.n_beams
    d = params.action_delay
    o = 0
    key_bits = packed[o:o + k]
    o += k
    state = jitted.unflatten_state(packed[o:o + s], params)
    o += s
    a, v, omega = packed[o:o + 2], packed[o + 2], packed[o + 3]
    pending = packed[o + 4:o + 4 + 2 * d].reshape(-1, 2)
    o += 4 + 2 * d
    positions = packed[o:o + 2 * p].reshape(p, 2)
    headings = packed[o + 2 * p:o + 3 * p]
    hs = packed[o + 3 * p:o + 4 * p]
    distances = packed[o + 4 * p:o + 4 * p + b]
    if episode:  # noise of step t from fold_in(noise key, t); the key handed back unchanged
        key = jitted.unkey(key_bits)
        sub = jax.random.fold_in(key, state.steps.astype(jnp.uint32))
    else:
        key, sub = jax.random.split(jitted.unkey(key_bits))
    stop = core.stop_point(params, state, positions, headings, hs)
    obs, new_state, reward, terminated, truncated, info = core.conclude(sub, params, state, a, v, omega, pending,
                                                                        stop, distances)
    out = jitted.pack_output(key, new_state, obs, reward, terminated, truncated, info)
    return jnp.concatenate([stop.index.astype(jnp.float32)[None], out])


_reset_state_jit = jax.jit(_reset_state, static_argnums=2)
_split_chain_jit = jax.jit(_split_chain)
_observe_jit = jax.jit(_observe)
_command_jit = jax.jit(_command)
_finish_jit = jax.jit(_finish, static_argnums=(2, 3))


class MuJoCoNavEnv(NavEnv):
    """TurtleBot3 navigation in MuJoCo, as a Gymnasium environment (the module docstring
    says what comes from where).

    Args:
        stage: shipped stage name or a stage file path (validated by the same loader).
        robot: ``"burger"`` (default), ``"idealised"`` or a
            :class:`~morlnav.physics.mujoco_world.RobotModel`.
        The other arguments are :class:`~morlnav.envs.nav_env.NavEnv`'s.
    """

    def __init__(self, stage: str | Path | Stage = "B", *, robot="burger", **kwargs):
        require_mujoco()  # first: without the extra, the error names it
        self.robot = robot_model(robot)
        super().__init__(stage, **kwargs)
        self._kwargs["robot"] = robot
        self.world = MuJoCoWorld(stage, self.robot)
        ts = self.world.model.opt.timestep
        self.physics_steps = max(1, int(round(self.params.dt / ts)))
        if abs(self.physics_steps * ts - self.params.dt) > 1e-9:
            raise ValueError(f"dt must be a multiple of the physics step {ts} s; got {self.params.dt}")
        self._k = jitted.key_size()
        self._s = jitted.state_size(self.params)

    # The kinematic env's reset gives the episode; MuJoCo gives the first scan.
    def _reset_output(self, episode_bits, options):
        p = self.params
        if episode_bits is not None:
            keys = np.asarray(_reset_state_jit(p, episode_bits, True))
        elif options:  # the chain's next episode, placed by the options; one more split for the scan
            out = np.asarray(jitted.reset_flat(p, self._key_bits))
            split = np.asarray(_split_chain_jit(out[self._layout.key]))
            keys = np.concatenate([split[:self._k], self._options_state(out, options), split[self._k:]])
        else:
            keys = np.asarray(_reset_state_jit(p, self._key_bits, False))
        k, s = self._k, self._s
        key_out, flat, obs_key = keys[:k], keys[k:k + s], keys[k + s:]
        state = jitted.unflatten_state(flat, p)
        self.world.reset(state.pos, float(state.heading), phase=state.mover_phase, time=float(state.time))
        packed = np.concatenate([key_out, obs_key, flat, self.world.distances(p.n_beams)]).astype(np.float32)
        return np.asarray(_observe_jit(p, packed))

    def _step_output(self, a, episode: bool):
        p = self.params
        key_bits = self._noise_bits if episode else self._key_bits
        flat = self._flat_state
        cmd = np.asarray(_command_jit(p, np.concatenate([flat, a]).astype(np.float32)))
        start_time = float(jitted.unflatten_state(flat, p).time)
        self.world.time = start_time
        trace = self.world.drive(float(cmd[2]), float(cmd[3]), self.physics_steps * self.world.model.opt.timestep)
        head = np.concatenate([key_bits, flat, cmd, trace.positions.reshape(-1), trace.headings, trace.h])
        cast_at = self.physics_steps - 1
        while True:
            packed = np.concatenate([head, self.world.distances(p.n_beams), [cast_at]]).astype(np.float32)
            out = np.asarray(_finish_jit(p, packed, episode, self.physics_steps))
            stop = int(out[0])
            if stop == cast_at:
                return out[1:]
            # A collision before the step's end: back to the pose where it stopped, scan there.
            self.world.rewind(trace, stop, start_time)
            cast_at = stop

    # Pickling: NavEnv's, plus MuJoCo's state.
    def __getstate__(self):
        d = super().__getstate__()
        w = self.world
        d["mujoco"] = {"qpos": w.data.qpos.copy(), "qvel": w.data.qvel.copy(), "ctrl": w.data.ctrl.copy(),
                       "time": w.time, "phase": w.phase.copy()}
        return d

    def __setstate__(self, d):
        super().__setstate__(d)
        m, w = d["mujoco"], self.world
        w.phase, w.time = m["phase"], m["time"]
        w.data.qpos[:], w.data.qvel[:], w.data.ctrl[:] = m["qpos"], m["qvel"], m["ctrl"]
        w._place_movers()
        w.mujoco.mj_forward(w.model, w.data)


class MOMuJoCoNavEnv(MuJoCoNavEnv, MONavEnv):
    """The multi-objective face of :class:`MuJoCoNavEnv`: the vector reward of
    :class:`~morlnav.envs.nav_env.MONavEnv` and its ``reward_space``."""

