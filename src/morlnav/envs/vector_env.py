"""A native Gymnasium vector env: ``num_envs`` copies of the world stepped by one
``vmap``-ed, jitted call.

Autoreset follows Gymnasium 1.x's default ``NEXT_STEP`` mode: after a sub-env terminates
or truncates, the *next* ``step`` resets it (its action is ignored, reward 0, not done)
and returns the new episode's first observation. ``reset(seed=s)`` seeds sub-env ``i``
with ``s + i``, exactly as ``NavEnv.reset(seed=s + i)`` would, so sub-env ``i`` replays the
single env seeded ``s + i``.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from morlnav.envs import jitted
from morlnav.envs.nav_env import (
    action_space,
    observation_space,
    state_frame,
    to_normalised_action,
)
from morlnav.sim.outcomes import OUTCOME_NAMES
from morlnav.sim.params import make_params
from morlnav.sim.rewards import OBJECTIVES, reward_bounds
from morlnav.sim.stage import Stage


class NavVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` TurtleBot3 navigation envs in one ``vmap``; arguments as :class:`NavEnv`."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, stage: str | Path | Stage = "B", *, discrete: bool = False,
                 reward: str = "paper", lidar_noise: float = 0.01, dt: float = 0.1,
                 timeout: float = 50.0, random_mover_phase: bool = True,
                 lidar_dropout: float = 0.0, scan_period: int = 1, action_delay: int = 0,
                 scan_history: int = 1, scan_stride: int = 1, scan_motion: str = "scans",
                 render_mode: str | None = None, max_episode_steps: int | None = None):
        if not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1; got {num_envs!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be 'rgb_array' or None for the vector env; got {render_mode!r}")
        if max_episode_steps is not None:
            timeout = float(max_episode_steps) * float(dt)
        self.params = make_params(stage, reward=reward, dt=dt, timeout=timeout, lidar_noise=lidar_noise,
                                  random_mover_phase=random_mover_phase, lidar_dropout=lidar_dropout,
                                  scan_period=scan_period, action_delay=action_delay, scan_history=scan_history,
                                  scan_stride=scan_stride, scan_motion=scan_motion)
        self.num_envs = num_envs
        self.discrete = bool(discrete)
        self.render_mode = render_mode
        self.single_observation_space = observation_space(self.params.scan_history, self.params.scan_motion)
        self.single_action_space = action_space(self.discrete)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._layout = jitted.Layout(self.params)
        self._out: np.ndarray | None = None
        self._needs_reset = np.zeros(num_envs, dtype=bool)

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        if options:
            raise ValueError("NavVectorEnv.reset takes no options; reset single envs to script episodes")
        if seed is not None:  # every sub-env's seed checked before anything changes
            for s in ([seed + i for i in range(self.num_envs)] if isinstance(seed, int) else list(seed)):
                jitted.key_bits_from_seed(s)
        super().reset(seed=seed if isinstance(seed, int) else None)
        if seed is None:
            if self._out is None:
                base = int(self.np_random.integers(2**31 - 1 - self.num_envs))
                keys = np.stack([jitted.key_bits_from_seed(base + i) for i in range(self.num_envs)])
            else:
                keys = self._out[:, self._layout.key]
        else:
            seeds = [seed + i for i in range(self.num_envs)] if isinstance(seed, int) else list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"reset got {len(seeds)} seeds for {self.num_envs} envs")
            keys = np.stack([jitted.key_bits_from_seed(s) for s in seeds])
        self._out = np.asarray(jitted.vector_reset_flat(self.params, keys))
        self._needs_reset[:] = False
        obs, _, _, _, info = self._unpack()
        return obs, info

    def step(self, actions):
        if self._out is None:
            raise RuntimeError("call reset() before step()")
        a = to_normalised_action(actions, self.discrete, self.num_envs)
        lay = self._layout
        self._out = np.asarray(jitted.vector_step_flat(
            self.params, self._out[:, lay.key], self._out[:, lay.state], a, self._needs_reset))
        obs, reward, terminated, truncated, info = self._unpack()
        self._needs_reset = terminated | truncated
        return obs, reward, terminated, truncated, info

    def render(self):
        if self.render_mode is None or self._out is None:
            return None
        lay = self._layout
        frames = [state_frame(self.params, row[lay.state], row[lay.obs]) for row in self._out]
        return tuple(frames)

    # ------------------------------------------------------------------ helpers

    def _unpack(self):
        out, lay = self._out, self._layout
        obs = out[:, lay.obs].copy()
        terminated = out[:, lay.terminated] > 0.5
        truncated = out[:, lay.truncated] > 0.5
        codes = out[:, lay.info["outcome"]].astype(int)
        info = {
            "outcome": np.array([OUTCOME_NAMES[c] for c in codes], dtype=object),
            "is_success": codes == 1,
            **{k: out[:, i].astype(np.float64) for k, i in lay.info.items() if k != "outcome"},
            "reward_components": out[:, lay.components].copy(),
        }
        info.update({f"_{k}": np.ones(self.num_envs, dtype=bool) for k in list(info)})
        return obs, self._reward(out), terminated, truncated, info

    def _reward(self, out):
        return out[:, self._layout.reward].astype(np.float64)


class MONavVectorEnv(NavVectorEnv):
    """Vector env with the (num_envs, 4) vector reward and a ``reward_space``."""

    def __init__(self, num_envs: int = 1, stage: str | Path | Stage = "B", **kwargs):
        super().__init__(num_envs, stage, **kwargs)
        low, high = reward_bounds(self.params.reward_variant, self.params.v_max, self.params.w_max)
        self.reward_space = gym.spaces.Box(np.array(low, np.float32), np.array(high, np.float32),
                                           dtype=np.float32)
        self.reward_dim = len(OBJECTIVES)

    def _reward(self, out):
        return out[:, self._layout.components].copy()
