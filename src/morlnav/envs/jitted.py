"""Jitted entry points shared by the Gymnasium faces (single and vector envs).

Each call moves one flat float32 array each way: a jitted call with many small pytree
leaves costs several times more in dispatch than the simulation itself. The layout:

``state``: pos(2) heading(1) goal(2) d0(1) mover_phase(M) time(1) steps(1) prev_action(2)
scan(B per scan held: (k - 1) s with ``scan_history = k``, ``scan_stride = s``; else 1 with
``scan_period > 1``) pending(2D, with ``action_delay = D``)

``output`` of a step: key(K, 16-bit halves as floats) state(S) obs(O: 44, or more with
``scan_history > 1``) reward terminated truncated
outcome goal_distance goal_angle initial_goal_distance min_obstacle_dist v omega
components(N_OBJECTIVES).

Keys use :data:`morlnav.sim.core.PRNG_IMPL` (threefry2x32): it gives the same bits under
``vmap`` as without, so sub-env ``i`` of the vector env replays the single env seeded ``s + i``.

Two key schemes. The *chain* (``reset_flat``, ``step_packed``): each call splits the key it
is given and hands the first half back, so a seed fixes a sequence of episodes. The
*episode key* (``episode_reset_flat``, ``episode_step_packed``), the evaluation suite's:
an episode key is split once into a reset key and a noise key, and step ``t`` draws its
LiDAR noise from ``fold_in(noise_key, t)`` (``t`` the state's step count before the step);
the noise key is handed back unchanged.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from morlnav.sim import core
from morlnav.sim.core import PRNG_IMPL
from morlnav.sim.params import EnvParams
from morlnav.sim.rewards import N_OBJECTIVES

INFO_FIELDS = ("outcome", "goal_distance", "goal_angle", "initial_goal_distance",
               "min_obstacle_dist", "linear_velocity", "angular_velocity")


@functools.cache
def key_size() -> int:
    """Length of the float32 key encoding (shape arithmetic only, nothing runs)."""
    shape = jax.eval_shape(lambda: jax.random.key_data(jax.random.key(0, impl=PRNG_IMPL))).shape
    return 2 * int(shape[-1])


def _option_sizes(params: EnvParams) -> tuple[int, int]:
    scan, pending = core.option_shapes(params)
    return int(np.prod(scan)), int(np.prod(pending))


def state_size(params: EnvParams) -> int:
    return 10 + params.n_movers + sum(_option_sizes(params))


def flatten_state(state: core.EnvState):
    return jnp.concatenate([
        state.pos, state.heading[None], state.goal, state.initial_goal_distance[None],
        state.mover_phase, state.time[None], state.steps.astype(jnp.float32)[None],
        state.prev_action, state.scan, state.pending.reshape(-1),
    ]).astype(jnp.float32)


def unflatten_state(flat, params: EnvParams) -> core.EnvState:
    m = params.n_movers
    n_scan, n_pending = _option_sizes(params)
    o = 10 + m
    return core.EnvState(
        pos=flat[0:2], heading=flat[2], goal=flat[3:5], initial_goal_distance=flat[5],
        mover_phase=flat[6:6 + m], time=flat[6 + m], steps=flat[7 + m].astype(jnp.int32),
        prev_action=flat[8 + m:10 + m], scan=flat[o:o + n_scan],
        pending=flat[o + n_scan:o + n_scan + n_pending].reshape(-1, 2),
    )


def key_to_bits(key):
    """A key's words as exact float32 halves (16 bits each): a bit-cast could meet NaN patterns."""
    data = jax.random.key_data(key)
    return jnp.concatenate([data & 0xFFFF, data >> 16]).astype(jnp.float32)


def pack_output(key, state, obs, reward, terminated, truncated, info):
    """The flat output of a reset or a step (the layout of the module docstring)."""
    scalars = jnp.stack([reward, terminated.astype(jnp.float32), truncated.astype(jnp.float32)]
                        + [jnp.asarray(info[k], jnp.float32) for k in INFO_FIELDS])
    return jnp.concatenate([key_to_bits(key), flatten_state(state), obs, scalars,
                            info["reward_components"]])


def unkey(key_bits):
    """The key of a float32 key encoding (:func:`key_to_bits`'s inverse)."""
    words = key_bits.astype(jnp.uint32)
    n = words.shape[0] // 2
    return jax.random.wrap_key_data(words[:n] | (words[n:] << 16), impl=PRNG_IMPL)


MAX_ENV_SEED = 2**63 - 1  # what JAX's key from an integer seed takes


def key_bits_from_seed(seed: int) -> np.ndarray:
    """The float32 key encoding used by the flat calls, for an integer seed in
    ``[0, 2**63)`` (``ValueError`` naming the range otherwise)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= int(seed) <= MAX_ENV_SEED:
        raise ValueError(f"seed must be an integer in [0, 2**63 - 1]; got {seed!r}")
    return key_bits_from_data(jax.random.key_data(jax.random.key(int(seed), impl=PRNG_IMPL)))


def key_bits_from_data(data) -> np.ndarray:
    """The float32 key encoding of a key's raw uint32 words (``jax.random.key_data``)."""
    data = np.asarray(data, np.uint32)
    return np.concatenate([data & 0xFFFF, data >> 16]).astype(np.float32)


def _reset_flat(params: EnvParams, key_bits):
    key, sub = jax.random.split(unkey(key_bits))
    obs, state = core.reset(sub, params)
    info = core.reset_info(params, state)
    zero = jnp.array(False)
    return pack_output(key, state, obs, jnp.float32(0.0), zero, zero, info)


def _step_flat(params: EnvParams, key_bits, flat_state, action):
    key, sub = jax.random.split(unkey(key_bits))
    state = unflatten_state(flat_state, params)
    obs, new_state, reward, terminated, truncated, info = core.step(sub, state, action, params)
    return pack_output(key, new_state, obs, reward, terminated, truncated, info)


def _episode_reset_flat(params: EnvParams, episode_key_bits):
    """The reset of an episode key (the suite's scheme): ``core.reset`` on the first half of
    its split; the second half, the episode's noise key, is handed back."""
    k_reset, k_noise = jax.random.split(unkey(episode_key_bits))
    obs, state = core.reset(k_reset, params)
    info = core.reset_info(params, state)
    zero = jnp.array(False)
    return pack_output(k_noise, state, obs, jnp.float32(0.0), zero, zero, info)


def _episode_step_packed(params: EnvParams, packed):
    """A step of an episode-key episode, noise key(K) | state(S) | action(2): the LiDAR noise
    of step ``t`` (the state's step count) from ``fold_in(noise_key, t)``; the noise key is
    handed back unchanged."""
    k = key_size()
    s = state_size(params)
    noise_key = unkey(packed[:k])
    state = unflatten_state(packed[k:k + s], params)
    sub = jax.random.fold_in(noise_key, state.steps.astype(jnp.uint32))
    obs, new_state, reward, terminated, truncated, info = core.step(sub, state, packed[k + s:k + s + 2], params)
    return pack_output(noise_key, new_state, obs, reward, terminated, truncated, info)


def _observe_flat(params: EnvParams, key_bits, flat_state):
    """Observation and info of an explicitly built state (reset with options)."""
    key, sub = jax.random.split(unkey(key_bits))
    state = unflatten_state(flat_state, params)
    obs = core.observation(sub, params, state)
    info = core.reset_info(params, state)
    zero = jnp.array(False)
    return pack_output(key, state, obs, jnp.float32(0.0), zero, zero, info)


def _step_packed(params: EnvParams, packed):
    """``_step_flat`` with one input array, key(K) | state(S) | action(2): every extra
    host array of a call costs a transfer, and the single env pays it each step."""
    k = key_size()
    s = state_size(params)
    return _step_flat(params, packed[:k], packed[k:k + s], packed[k + s:k + s + 2])


reset_flat = jax.jit(_reset_flat)
step_packed = jax.jit(_step_packed)
observe_flat = jax.jit(_observe_flat)
episode_reset_flat = jax.jit(_episode_reset_flat)
episode_step_packed = jax.jit(_episode_step_packed)


def _vector_step_flat(params: EnvParams, key_bits, flat_states, actions, needs_reset):
    """Batched step with Gymnasium's next-step autoreset: envs flagged in ``needs_reset``
    are reset (their action ignored, reward 0, not done) instead of stepped."""
    stepped = jax.vmap(_step_flat, in_axes=(None, 0, 0, 0))(params, key_bits, flat_states, actions)
    fresh = jax.vmap(_reset_flat, in_axes=(None, 0))(params, key_bits)
    return jnp.where(needs_reset[:, None], fresh, stepped)


vector_reset_flat = jax.jit(jax.vmap(_reset_flat, in_axes=(None, 0)))
vector_step_flat = jax.jit(_vector_step_flat)


class Layout:
    """Slices of the flat output for a given number of movers."""

    def __init__(self, params: EnvParams):
        k = key_size()
        s = state_size(params)
        self.key = slice(0, k)
        self.state = slice(k, k + s)
        o = k + s
        self.obs = slice(o, o + params.observation_size)
        o += params.observation_size
        self.reward, self.terminated, self.truncated = o, o + 1, o + 2
        self.info = {name: o + 3 + i for i, name in enumerate(INFO_FIELDS)}
        o += 3 + len(INFO_FIELDS)
        self.components = slice(o, o + N_OBJECTIVES)
        self.size = o + N_OBJECTIVES
