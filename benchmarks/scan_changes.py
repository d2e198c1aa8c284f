"""What `env.scan_motion="changes"` shows where nothing moves, and where the movers move.

    python benchmarks/scan_changes.py

Random actions (seeded), 5 episodes of up to 100 steps per row, the history 5 steps apart
(0.5 s); prints the share of change values above 0.1 (2 cm), 0.3 and 0.9 in magnitude, on
`static` (nothing moves: what is left is the polygon's error at corners, and the noise) and
on B (the movers), without and with the LiDAR's noise.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from morlnav.sim import core
from morlnav.sim.params import make_params


def change_values(stage: str, noise: float, episodes: int = 5, steps: int = 100) -> np.ndarray:
    params = make_params(stage, scan_history=2, scan_stride=5, scan_motion="changes", lidar_noise=noise)
    step = jax.jit(lambda k, s, a: core.step(k, s, a, params))
    values = []
    for ep in range(episodes):
        _, state = core.reset(jax.random.PRNGKey(ep), params)
        rng = np.random.default_rng(ep)
        for t in range(steps):
            a = jnp.asarray((rng.uniform(-0.2, 1.0), rng.uniform(-1.0, 1.0)), jnp.float32)
            obs, state, _, terminated, *_ = step(jax.random.PRNGKey(1000 * ep + t), state, a)
            if t >= 5:  # once the history holds a scan half a second old
                values.append(np.abs(np.asarray(obs[44:])))
            if terminated:
                break
    return np.asarray(values)


def main() -> None:
    print("stage   noise  |change| > 0.1   > 0.3   > 0.9")
    for stage in ("static", "B"):
        for noise in (0.0, 0.01):
            c = change_values(stage, noise)
            print(f"{stage:7s} {noise:5.2f}  {(c > 0.1).mean():13.3f} {(c > 0.3).mean():7.3f} {(c > 0.9).mean():7.3f}")


if __name__ == "__main__":
    main()
