"""Environment steps per second: the Gymnasium env, a jitted single env, and vmap batches
inside ``lax.scan``; beside IR-SIM on a comparable world, in the same run.

    python benchmarks/env_throughput.py [--stage B] [--repeats 5] [--no-irsim]

Every figure is the median over ``--repeats`` timed runs after a warm-up (compilation
excluded). Uniformly random actions, drawn before timing starts. IR-SIM is an optional peer: ``pip install
'ir-sim==2.12.0'`` (it is not a dependency of morlnav).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np

import morlnav
from morlnav.envs.dispatch import prefer_synchronous_dispatch
from morlnav.sim import core
from morlnav.sim.params import make_params


def _median_rate(fn, steps: int, repeats: int) -> float:
    fn()  # warm-up: compile
    rates = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        rates.append(steps / (time.perf_counter() - t))
    return statistics.median(rates)


def gymnasium_env_rate(stage: str, steps: int, repeats: int) -> float:
    """The registered Gymnasium env through ``gymnasium.make`` (with its wrappers)."""
    import gymnasium as gym

    env = gym.make(morlnav.env_ids(stage)["continuous"])
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (steps, 2)).astype(np.float32)

    def run():
        for a in actions:
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()

    return _median_rate(run, steps, repeats)


def jitted_single_rate(stage: str, steps: int, repeats: int) -> float:
    """``jax.jit(core.step)`` called once per step from Python, state kept on device."""
    params = make_params(stage)
    step = jax.jit(core.step)
    reset = jax.jit(core.reset)
    _, state0 = reset(jax.random.key(0), params)
    keys = jax.random.split(jax.random.key(1), steps)
    actions = jnp.asarray(np.random.default_rng(0).uniform(-1, 1, (steps, 2)), jnp.float32)

    def run():
        state = state0
        for i in range(steps):
            _, state, _, _, _, _ = step(keys[i], state, actions[i], params)
        jax.block_until_ready(state)

    return _median_rate(run, steps, repeats)


def batched_rate(stage: str, n_envs: int, horizon: int, repeats: int, autoreset: bool) -> float:
    """``vmap`` over ``n_envs`` inside a jitted ``lax.scan`` of ``horizon`` steps."""
    params = make_params(stage)
    v_reset = jax.vmap(core.reset, in_axes=(0, None))
    v_step = jax.vmap(core.step, in_axes=(0, 0, 0, None))
    _, state0 = v_reset(jax.random.split(jax.random.key(0), n_envs), params)

    # Actions are drawn before the clock starts: this measures the environment, not a policy.
    all_actions = jax.random.uniform(jax.random.key(3), (horizon, n_envs, 2), minval=-1.0, maxval=1.0)

    @jax.jit
    def run(key, state, all_actions):
        def body(carry, actions):
            key, state = carry
            key, k_step, k_reset = jax.random.split(key, 3)
            obs, state, reward, term, trunc, _ = v_step(jax.random.split(k_step, n_envs), state, actions, params)
            if autoreset:  # same-step autoreset of finished episodes, as a training loop does
                _, fresh = v_reset(jax.random.split(k_reset, n_envs), params)
                done = term | trunc
                state = jax.tree.map(
                    lambda f, s: jnp.where(done.reshape((-1,) + (1,) * (s.ndim - 1)), f, s), fresh, state)
            return (key, state), reward.sum() + obs[:, 0].sum()

        return jax.lax.scan(body, (key, state), all_actions)

    key = jax.random.key(2)
    return _median_rate(lambda: jax.block_until_ready(run(key, state0, all_actions)), n_envs * horizon, repeats)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stage", default="B")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--steps", type=int, default=3000, help="steps for the single-env figures")
    ap.add_argument("--no-irsim", action="store_true")
    args = ap.parse_args()
    # The single env runs faster with synchronous CPU dispatch, which JAX reads when it starts:
    # ask for it before anything below starts JAX (a NavEnv does the same when it is made first).
    sync = prefer_synchronous_dispatch()

    print(f"morlnav env throughput, stage {args.stage}; jax {jax.__version__} on {jax.devices()[0].platform}; "
          f"{os.cpu_count()} CPUs ({platform.processor() or platform.machine()}); median of {args.repeats}; "
          f"synchronous dispatch {'on' if sync else 'off'}")
    rows = []
    gym_rate = gymnasium_env_rate(args.stage, args.steps, args.repeats)
    rows.append(("Gymnasium env (gym.make, 1 env)", gym_rate))
    rows.append(("jitted core.step from Python (1 env)", jitted_single_rate(args.stage, args.steps, args.repeats)))
    for n in (1, 64, 1024, 4096):
        horizon = max(100, 200_000 // n) if n < 1024 else 200
        rows.append((f"vmap {n} in lax.scan", batched_rate(args.stage, n, horizon, args.repeats, False)))
        rows.append((f"vmap {n} in lax.scan + autoreset", batched_rate(args.stage, n, horizon, args.repeats, True)))

    irsim = None
    if not args.no_irsim:
        try:
            from irsim_peer import irsim_steps_per_second

            irsim = irsim_steps_per_second(n_steps=2000, repeats=args.repeats)
        except ImportError as exc:
            print(f"(IR-SIM skipped: {exc})")

    print("| what | steps/s |")
    print("|---|---|")
    for name, rate in rows:
        print(f"| {name} | {rate:,.0f} |")
    if irsim is not None:
        print(f"| IR-SIM {irsim['version']} single env ({irsim['world']}) | {irsim['steps_per_second']:,.0f} |")
        print(f"\nGymnasium env / IR-SIM = {gym_rate / irsim['steps_per_second']:.1f}x")


if __name__ == "__main__":
    main()
