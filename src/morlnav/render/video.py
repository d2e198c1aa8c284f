"""Episode recording and video files (GIF or MP4, chosen by the file suffix).

``record_episodes`` runs a policy (a callable ``obs -> action``) on a :class:`NavEnv`
made with ``render_mode="rgb_array"`` and collects one frame per reset and per step;
``write_video`` writes the frames atomically (a temporary file in the same folder,
renamed at the end), so a failed run never leaves a half-written video behind.
"""

from __future__ import annotations

import copy
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from morlnav.files import atomic_path
from morlnav.sim.core import DISCRETE_ACTIONS

VIDEO_SUFFIXES = (".gif", ".mp4")

Policy = Callable[[np.ndarray], object]


def check_video_suffix(path: str | Path) -> str:
    """The lower-case suffix of ``path`` if it is a supported video format, else ``ValueError``."""
    suffix = Path(path).suffix.lower()
    if suffix not in VIDEO_SUFFIXES:
        shown = repr(suffix) if suffix else "no suffix"
        allowed = ", ".join(VIDEO_SUFFIXES)
        raise ValueError(f"unsupported video suffix {shown} in {str(path)!r}; allowed: {allowed}")
    return suffix


def _even(frame: np.ndarray) -> np.ndarray:
    """Pad a frame by one edge row/column where needed so both sides are even (x264)."""
    h, w = frame.shape[:2]
    if h % 2 == 0 and w % 2 == 0:
        return frame
    return np.pad(frame, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")


def _as_frames(frames: Sequence[np.ndarray]) -> list[np.ndarray]:
    out = []
    for i, f in enumerate(frames):
        arr = np.asarray(f)
        if arr.ndim != 3 or arr.shape[2] not in (3, 4):
            raise ValueError(f"frame {i} must be an (H, W, 3) RGB array, got shape {arr.shape}")
        if arr.dtype != np.uint8:
            arr = np.clip(arr, 0, 255).astype(np.uint8)
        out.append(arr[..., :3])
    if not out:
        raise ValueError("no frames to write")
    shape = out[0].shape
    bad = next((i for i, f in enumerate(out) if f.shape != shape), None)
    if bad is not None:
        raise ValueError(f"all frames must have the same size; frame 0 is {shape}, frame {bad} is "
                         f"{out[bad].shape}")
    return out


def _write_mp4(iio2, tmp: Path, data: list[np.ndarray], fps: float) -> None:
    with iio2.get_writer(tmp, format="FFMPEG", mode="I", fps=fps, codec="libx264",
                         pixelformat="yuv420p", macro_block_size=1) as writer:
        for f in data:
            writer.append_data(_even(f))


def write_video(frames: Sequence[np.ndarray], path: str | Path, fps: float = 10) -> Path:
    """Write RGB frames as a GIF (``.gif``) or an H.264 MP4 (``.mp4``) and return the path.

    The parent folder is created. The file is written to a temporary name in the same
    folder and renamed at the end, so ``path`` is either complete or untouched.
    """
    path = Path(path)
    suffix = check_video_suffix(path)
    if not isinstance(fps, (int, float)) or not np.isfinite(fps) or fps <= 0:
        raise ValueError(f"fps must be a number > 0, got {fps!r}")
    data = _as_frames(frames)
    with atomic_path(path) as tmp:
        if suffix == ".gif":
            import imageio.v3 as iio

            iio.imwrite(tmp, np.stack(data), extension=".gif", duration=1000.0 / fps, loop=0)
        else:
            import imageio.v2 as iio2

            with warnings.catch_warnings():
                # JAX warns on any fork; ffmpeg is started by fork+exec, which is safe.
                warnings.filterwarnings("ignore", message=r"os\.fork\(\) was called",
                                        category=RuntimeWarning)
                _write_mp4(iio2, tmp, data, fps)
    return path


# ---------------------------------------------------------------------------- policies


def random_policy(env, seed: int | None = None) -> Policy:
    """Uniform samples from (a copy of) ``env.action_space``, seeded with ``seed``."""
    space = copy.deepcopy(env.action_space)
    space.seed(seed)

    def policy(obs):
        return space.sample()

    return policy


def goal_seeking_policy(env, *, turn_gain: float = 2.0, facing: float = 0.35) -> Policy:
    """A scripted controller: turn toward the goal, drive forward when roughly facing it.

    Uses ``obs[41]`` (goal angle in the robot frame / pi; positive means the goal is to
    the left, i.e. counter-clockwise). The turn rate is proportional to the angle; the
    forward speed is full when the goal is straight ahead and falls to zero at
    ``facing`` rad off. Obstacles are ignored. For a discrete env the nearest of the five
    actions in :data:`morlnav.sim.core.DISCRETE_ACTIONS` is chosen.
    """
    discrete = bool(getattr(env, "discrete", False))
    table = np.asarray(DISCRETE_ACTIONS, np.float32)

    def continuous(obs) -> np.ndarray:
        angle = float(obs[41]) * np.pi
        a1 = float(np.clip(turn_gain * angle, -1.0, 1.0))
        speed = max(0.0, 1.0 - abs(angle) / facing)  # 0..1 of v_max
        a0 = 2.0 * speed - 1.0  # v = (a0 + 1) / 2 * v_max
        return np.array([a0, a1], np.float32)

    def policy(obs):
        a = continuous(obs)
        if not discrete:
            return a
        # The discrete actions always move forward; pick by turn rate first, speed second.
        d = 4.0 * (table[:, 1] - a[1]) ** 2 + (table[:, 0] - a[0]) ** 2
        return int(np.argmin(d))

    return policy


POLICIES = {"random": random_policy, "goal": lambda env, seed=None: goal_seeking_policy(env)}


def make_policy(name: str, env, seed: int | None = None) -> Policy:
    """A named policy (``random`` or ``goal``) for ``env``."""
    if name not in POLICIES:
        raise ValueError(f"unknown policy {name!r}; known policies: {', '.join(POLICIES)}")
    return POLICIES[name](env, seed)


# ---------------------------------------------------------------------------- recording


def record_episodes(env, policy: Policy, episodes: int = 1, seed: int | None = 0,
                    *, size: int = 480) -> tuple[list[np.ndarray], list[dict]]:
    """Run ``episodes`` episodes and return ``(frames, summaries)``.

    The first reset uses ``seed``; later resets continue the env's key chain, so one seed
    fixes all episodes. ``frames`` holds one ``(size, size, 3)`` frame after each reset
    and each step, episodes one after another; each summary is
    ``{"episode", "outcome", "steps", "return"}``.
    """
    if getattr(env, "render_mode", None) != "rgb_array":
        raise ValueError("record_episodes needs an env made with render_mode='rgb_array', got "
                         f"{getattr(env, 'render_mode', None)!r}")
    if not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
    frames: list[np.ndarray] = []
    summaries: list[dict] = []
    for ep in range(episodes):
        obs, info = env.reset(seed=seed if ep == 0 else None)
        frames.append(env.frame(size=size))
        total, steps, outcome = 0.0, 0, "NONE"
        while True:
            obs, reward, terminated, truncated, info = env.step(policy(obs))
            total += float(np.sum(reward))
            steps += 1
            outcome = info["outcome"]
            frames.append(env.frame(size=size))
            if terminated or truncated:
                break
        summaries.append({"episode": ep, "outcome": outcome, "steps": steps, "return": total})
    return frames, summaries
