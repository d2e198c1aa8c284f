"""Gymnasium and MO-Gymnasium faces of the simulator.

``NavEnv`` is a ``gymnasium.Env``: continuous actions ``Box(-1, 1, (2,))`` (clipped to
the box; ``v = (a0 + 1) / 2 * 0.22`` m/s, ``omega = a1 * 2.0`` rad/s) or, with
``discrete=True``, ``Discrete(5)`` (the reference project's five actions). ``MONavEnv`` is
the same world with the 4-component vector reward as a NumPy array and a
``reward_space``, following MO-Gymnasium.

Every step's ``info`` has: ``outcome`` (``"NONE"``, ``"SUCCESS"``, ``"COLLISION_WALL"``,
``"COLLISION_OBSTACLE"``, ``"TIMEOUT"``), ``is_success``, ``goal_distance``,
``goal_angle`` (rad, robot frame), ``initial_goal_distance``, ``min_obstacle_dist`` (m,
exact clearance), ``linear_velocity`` and ``angular_velocity`` (the commanded v and omega
of the step) and ``reward_components`` (the vector reward, float32 ``(4,)``).

Seeding: ``reset(seed=s)`` starts the environment's key chain from ``s``; a later
``reset()`` continues that chain, so one seed fixes a whole sequence of episodes.
``reset(options={"episode_key": key})`` plays instead the episode of one key in the
evaluation suite's scheme (:mod:`morlnav.evaluate.suite`): the start, goal, heading and
mover phases from ``split(key)[0]``, the LiDAR noise of step ``t`` from
``fold_in(split(key)[1], t)``; such an episode neither uses nor advances the key chain.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import jax
import numpy as np

from morlnav.envs import jitted
from morlnav.envs.dispatch import prefer_synchronous_dispatch
from morlnav.render.frame import draw_frame
from morlnav.sim import core
from morlnav.sim.outcomes import OUTCOME_NAMES
from morlnav.sim.params import N_BEAMS, make_params, observation_size
from morlnav.sim.rewards import OBJECTIVES, reward_bounds
from morlnav.sim.stage import Stage

N_DISCRETE = core.N_DISCRETE
DISCRETE_ACTIONS = core.DISCRETE_ACTIONS


def observation_space(scan_history: int = 1, scan_motion: str = "scans") -> gym.spaces.Box:
    """44 float32 values: 40 beams and the goal distance in [0, 1], the goal angle and the
    previous action in [-1, 1]; with ``scan_history = k > 1`` the 40 beams of each of the
    previous ``k - 1`` observations follow, in [0, 1] (with ``scan_motion="changes"`` each
    beam's change since then, in [-1, 1])."""
    past_low = -1.0 if scan_motion == "changes" else 0.0
    past = np.full(N_BEAMS * (scan_history - 1), past_low)
    low = np.concatenate([np.zeros(41), -np.ones(3), past]).astype(np.float32)
    high = np.ones(observation_size(N_BEAMS, scan_history), np.float32)
    return gym.spaces.Box(low, high, dtype=np.float32)


def action_space(discrete: bool) -> gym.spaces.Space:
    if discrete:
        return gym.spaces.Discrete(N_DISCRETE)
    return gym.spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)


def to_normalised_action(action, discrete: bool, num_envs: int | None = None) -> np.ndarray:
    """Validate a user action and return the normalised continuous action, float32 ``(2,)``
    (or ``(num_envs, 2)`` for a batch of actions).

    Continuous actions outside [-1, 1] are clipped (by the simulator, which clips every
    action); NaN raises ``ValueError``; a discrete action must be an integer in [0, 5).
    """
    lead = () if num_envs is None else (num_envs,)
    if discrete:
        idx = np.asarray(action)
        if (idx.shape != lead or not np.issubdtype(idx.dtype, np.integer)
                or (idx < 0).any() or (idx >= N_DISCRETE).any()):
            what = "an integer" if num_envs is None else f"{num_envs} integers"
            raise ValueError(f"discrete action must be {what} in [0, {N_DISCRETE}), got {action!r}")
        return DISCRETE_ACTIONS[idx]
    arr = np.asarray(action, dtype=np.float32)
    if arr.shape != lead + (2,):
        raise ValueError(f"continuous action must have shape {lead + (2,)} (a0, a1 in [-1, 1]), "
                         f"got shape {arr.shape}")
    if np.isnan(arr).any():
        raise ValueError(f"action contains NaN: {action!r}; actions must be numbers in [-1, 1]")
    return arr


def state_frame(params, flat_state, obs=None, size: int = 480, trail=None) -> np.ndarray:
    """A top-down RGB frame of a flat state (``jitted`` layout), with the LiDAR rays of
    ``obs`` when given."""
    s = jitted.unflatten_state(flat_state, params)
    movers = np.asarray(core.mover_positions(params, s.mover_phase, s.time))
    ranges = None if obs is None else obs[:params.n_beams] * params.lidar_max
    return draw_frame(params.arena_half_width, np.asarray(params.boxes), movers, np.asarray(params.mover_radius),
                      s.pos, float(s.heading), s.goal, ranges, goal_threshold=params.goal_threshold,
                      size=size, trail=trail)


def _finite_option(options: dict, name: str, default, shape: tuple, what: str = "a number") -> np.ndarray:
    """A reset option as a float array of ``shape``; ``ValueError`` naming it if it is not
    finite numbers of that shape (float32: values beyond ~3.4e38 overflow)."""
    value = options.get(name, default)
    try:
        arr = np.asarray(value, np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"reset option {name!r} must be {what}; got {value!r}") from None
    if arr.shape != shape:
        raise ValueError(f"reset option {name!r} must be {what}; got shape {arr.shape}: {value!r}")
    if not np.all(np.isfinite(arr)) or np.any(np.abs(arr) > 1e30):
        raise ValueError(f"reset option {name!r} must be finite numbers; got {value!r}")
    return arr


class NavEnv(gym.Env):
    """TurtleBot3 navigation with a 40-beam LiDAR, as a Gymnasium environment.

    Args:
        stage: shipped stage name (``"A"``, ``"B"``, ``"empty"``, ...) or a stage file path.
        discrete: use the 5 discrete actions instead of the continuous box.
        reward: ``"paper"`` (default) or ``"reference"``.
        lidar_noise: Gaussian range noise in metres (0 for deterministic tests).
        dt: control step in simulated seconds.
        timeout: episode limit in simulated seconds (``truncated`` when reached).
        random_mover_phase: random start point on each mover's loop per episode.
        lidar_dropout, scan_period, action_delay: the sim-to-real options of
            :func:`morlnav.make_params` (off by default).
        scan_history, scan_stride, scan_motion: scans in each observation (1: the 44
            values; ``k``: 40 more per past scan), control steps between them, and what the
            past ones show, ``"scans"`` or ``"changes"`` (see :func:`morlnav.make_params`).
        render_mode: ``"rgb_array"`` or ``"human"``.
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 10}

    def __init__(self, stage: str | Path | Stage = "B", *, discrete: bool = False,
                 reward: str = "paper", lidar_noise: float = 0.01, dt: float = 0.1,
                 timeout: float = 50.0, random_mover_phase: bool = True,
                 lidar_dropout: float = 0.0, scan_period: int = 1, action_delay: int = 0,
                 scan_history: int = 1, scan_stride: int = 1, scan_motion: str = "scans",
                 render_mode: str | None = None):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None; "
                             f"got {render_mode!r}")
        prefer_synchronous_dispatch()  # before JAX starts, if it has not (morlnav.envs.dispatch)
        self._kwargs = dict(stage=stage, discrete=discrete, reward=reward, lidar_noise=lidar_noise,
                            dt=dt, timeout=timeout, random_mover_phase=random_mover_phase,
                            lidar_dropout=lidar_dropout, scan_period=scan_period, action_delay=action_delay,
                            scan_history=scan_history, scan_stride=scan_stride, scan_motion=scan_motion,
                            render_mode=render_mode)
        self.params = make_params(stage, reward=reward, dt=dt, timeout=timeout, lidar_noise=lidar_noise,
                                  random_mover_phase=random_mover_phase, lidar_dropout=lidar_dropout,
                                  scan_period=scan_period, action_delay=action_delay, scan_history=scan_history,
                                  scan_stride=scan_stride, scan_motion=scan_motion)
        self.discrete = bool(discrete)
        self.render_mode = render_mode
        self.observation_space = observation_space(self.params.scan_history, self.params.scan_motion)
        self.action_space = action_space(self.discrete)
        self.metadata = dict(self.metadata, render_fps=max(1, int(round(1.0 / dt))))
        self._layout = jitted.Layout(self.params)
        self._key_bits: np.ndarray | None = None
        self._noise_bits: np.ndarray | None = None  # the noise key of an episode_key episode
        self._flat_state: np.ndarray | None = None
        self._last_obs: np.ndarray | None = None
        self._window = None
        self._clock = None
        self._trail: list[tuple[float, float]] = []

    # ------------------------------------------------------------------ Gymnasium API

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode. ``options`` may fix ``start`` (x, y), ``goal`` (x, y),
        ``heading`` (rad) and ``mover_phase`` (seconds, one per mover); or, alone,
        ``episode_key``: a JAX key (threefry2x32, or its raw ``uint32`` words ``(2,)``, e.g. a
        row of :func:`morlnav.evaluate.suite.suite_keys`) whose episode is played as the
        evaluation suite plays it: reset from ``split(key)[0]``, the LiDAR noise of step ``t``
        from ``fold_in(split(key)[1], t)``. That episode neither uses nor advances the key
        chain of ``seed``; the next reset without it continues the chain."""
        episode_bits = self._episode_key_option(options) if options and "episode_key" in options else None
        if seed is not None:
            key_bits = jitted.key_bits_from_seed(seed)  # checks the seed first
        super().reset(seed=seed)
        if seed is not None:
            self._key_bits = key_bits
        elif self._key_bits is None:
            self._key_bits = jitted.key_bits_from_seed(int(self.np_random.integers(2**31 - 1)))
        out = self._reset_output(episode_bits, options)
        self._noise_bits = None
        obs, _, _, _, info = self._unpack(out, episode=episode_bits is not None)
        self._trail = [(float(self._flat_state[0]), float(self._flat_state[1]))]
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(self, action):
        if self._flat_state is None:
            raise RuntimeError("call reset() before step()")
        a = to_normalised_action(action, self.discrete)
        episode = self._noise_bits is not None  # an episode_key episode
        out = self._step_output(a, episode)
        obs, reward, terminated, truncated, info = self._unpack(out, episode=episode)
        if self.render_mode is not None:
            self._trail.append((float(self._flat_state[0]), float(self._flat_state[1])))
            if self.render_mode == "human":
                self.render()
        return obs, reward, terminated, truncated, info

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' "
                            "or 'human' to the constructor")
            return None
        frame = self.frame()
        if self.render_mode == "rgb_array":
            return frame
        self._show(frame)
        return None

    def close(self):
        if self._window is not None:
            import pygame

            pygame.display.quit()
            pygame.quit()
            self._window = None

    # ------------------------------------------------------------------ helpers

    def state_dict(self) -> dict:
        """The current simulator state as NumPy values (pose, goal, time, movers...)."""
        if self._flat_state is None:
            raise RuntimeError("call reset() first")
        return jitted.unflatten_state(self._flat_state, self.params)._asdict()

    def mover_positions(self) -> np.ndarray:
        """Mover centres (M, 2) at the current simulated time."""
        s = self.state_dict()
        return np.asarray(core.mover_positions(self.params, s["mover_phase"], s["time"]))

    def frame(self, size: int = 480) -> np.ndarray:
        """A top-down RGB frame of the current state."""
        if self._flat_state is None:
            raise RuntimeError("call reset() first")
        return state_frame(self.params, self._flat_state, self._last_obs, size=size, trail=self._trail)

    def _episode_key_option(self, options) -> np.ndarray:
        """The ``episode_key`` reset option as the flat key encoding; ``ValueError`` naming
        it if it is not a key, or if other options come with it."""
        others = sorted(set(options) - {"episode_key"})
        if others:
            raise ValueError(f"reset option 'episode_key' fixes the whole episode; it cannot be combined "
                             f"with {', '.join(map(repr, others))}")
        value = options["episode_key"]
        words = jitted.key_size() // 2
        try:
            if jax.dtypes.issubdtype(getattr(value, "dtype", None), jax.dtypes.prng_key):
                value = jax.random.key_data(value)
            data = np.asarray(value)
        except (TypeError, ValueError):
            data = None
        if (data is None or data.shape != (words,) or not np.issubdtype(data.dtype, np.integer)
                or (data < 0).any() or (data >= 2**32).any()):
            brief = " ".join(repr(value).split())
            brief = brief if len(brief) <= 80 else brief[:77] + "..."
            raise ValueError(f"reset option 'episode_key' must be a JAX key or its {words} uint32 words "
                             f"(a row of morlnav.evaluate.suite.suite_keys); got {brief}")
        return jitted.key_bits_from_data(data)

    def _reset_output(self, episode_bits, options) -> np.ndarray:
        """The flat output of a reset (``morlnav.envs.jitted``'s layout): the episode of
        ``episode_bits``, or the chain's next one, placed by ``options``."""
        if episode_bits is not None:
            return np.asarray(jitted.episode_reset_flat(self.params, episode_bits))
        out = np.asarray(jitted.reset_flat(self.params, self._key_bits))
        if options:
            flat = self._options_state(out, options)
            out = np.asarray(jitted.observe_flat(self.params, out[self._layout.key], flat))
        return out

    def _step_output(self, a: np.ndarray, episode: bool) -> np.ndarray:
        """The flat output of a step by the normalised action ``a``."""
        if episode:
            packed = np.concatenate([self._noise_bits, self._flat_state, a])
            return np.asarray(jitted.episode_step_packed(self.params, packed))
        packed = np.concatenate([self._key_bits, self._flat_state, a])
        return np.asarray(jitted.step_packed(self.params, packed))

    def _options_state(self, out, options) -> np.ndarray:
        """The flat state of a reset's ``out`` with the reset ``options`` applied (validated)."""
        allowed = {"start", "goal", "heading", "mover_phase", "episode_key"}
        unknown = sorted(set(options) - allowed)
        if unknown:
            raise ValueError(f"unknown reset option {unknown[0]!r}; allowed: {', '.join(sorted(allowed))}")
        s = jitted.unflatten_state(out[self._layout.state], self.params)
        pos = self._place_option(options, "start", s.pos)
        goal = self._place_option(options, "goal", s.goal)
        heading = _finite_option(options, "heading", s.heading, ())
        phase = _finite_option(options, "mover_phase", s.mover_phase, (self.params.n_movers,),
                               f"one value per mover ({self.params.n_movers})")
        state = core.state_at(self.params, pos, float(heading), goal, mover_phase=phase)
        return np.asarray(jitted.flatten_state(state))

    def _place_option(self, options, name, default):
        """A ``start`` or ``goal`` option: two finite numbers inside the arena, not inside a box."""
        p = _finite_option(options, name, default, (2,), "(x, y) in metres")
        if name not in options:
            return p
        half = self.params.arena_half_width
        if np.max(np.abs(p)) >= half:
            raise ValueError(f"reset option {name!r} = {p.tolist()} is outside the arena (|x|, |y| < {half} m)")
        for cx, cy, hx, hy in np.asarray(self.params.boxes):
            if abs(p[0] - cx) <= hx and abs(p[1] - cy) <= hy:
                raise ValueError(f"reset option {name!r} = {p.tolist()} is inside a static box "
                                 f"(centre ({cx:g}, {cy:g}), half size ({hx:g}, {hy:g}))")
        return p

    def _unpack(self, out: np.ndarray, episode: bool = False):
        """Read a flat output; its key is the next key of the chain, or the noise key of an
        ``episode_key`` episode (``episode``)."""
        lay = self._layout
        if episode:
            self._noise_bits = out[lay.key]
        else:
            self._key_bits = out[lay.key]
        self._flat_state = out[lay.state]
        obs = out[lay.obs].copy()
        self._last_obs = obs
        outcome = OUTCOME_NAMES[int(out[lay.info["outcome"]])]
        info = {
            "outcome": outcome,
            "is_success": outcome == "SUCCESS",
            **{k: float(out[i]) for k, i in lay.info.items() if k != "outcome"},
            "reward_components": out[lay.components].copy(),
        }
        return obs, self._reward(out), bool(out[lay.terminated]), bool(out[lay.truncated]), info

    def _reward(self, out):
        return float(out[self._layout.reward])

    def _show(self, frame):
        import pygame

        if self._window is None:
            pygame.init()
            pygame.display.init()
            self._window = pygame.display.set_mode(frame.shape[1::-1])
            pygame.display.set_caption(f"morlnav stage {self.params.stage_name}")
            self._clock = pygame.time.Clock()
        surf = pygame.surfarray.make_surface(np.transpose(frame, (1, 0, 2)))
        self._window.blit(surf, (0, 0))
        pygame.event.pump()
        pygame.display.flip()
        self._clock.tick(self.metadata["render_fps"])

    # Pickling: jitted functions and windows stay behind; the episode state travels.
    def __getstate__(self):
        return {"kwargs": self._kwargs, "key_bits": self._key_bits, "noise_bits": self._noise_bits,
                "flat_state": self._flat_state,
                "last_obs": self._last_obs, "np_random": self._np_random, "trail": self._trail,
                "spec": self.spec}

    def __setstate__(self, d):
        self.__init__(**d["kwargs"])
        self._key_bits, self._flat_state = d["key_bits"], d["flat_state"]
        self._noise_bits = d.get("noise_bits")
        self._last_obs, self._np_random, self._trail = d["last_obs"], d["np_random"], d["trail"]
        self.spec = d["spec"]


class MONavEnv(NavEnv):
    """The multi-objective face: ``step`` returns the vector reward
    (goal, safety, speed, smoothness) as a float32 NumPy array, in raw units; its plain
    sum is the scalar reward of :class:`NavEnv`. ``reward_space`` bounds it."""

    def __init__(self, stage: str | Path | Stage = "B", **kwargs):
        super().__init__(stage, **kwargs)
        low, high = reward_bounds(self.params.reward_variant, self.params.v_max, self.params.w_max)
        self.reward_space = gym.spaces.Box(np.array(low, np.float32), np.array(high, np.float32),
                                           dtype=np.float32)
        self.reward_dim = len(OBJECTIVES)
        self.reward_names = OBJECTIVES

    def _reward(self, out):
        return out[self._layout.components].copy()

