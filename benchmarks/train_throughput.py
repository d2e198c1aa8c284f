"""Training throughput: gradient updates per second beside the FLOP-bound rate.

For each algorithm and network size (batch 128):
- ``updates/s``: a jitted ``lax.scan`` of agent updates on batches sampled from a filled
  replay buffer (the update alone);
- ``flop-bound``: the peak float32 matmul rate measured in this same run divided by the
  update's FLOPs (XLA's own cost analysis of the compiled update), and the ratio;
- ``loop steps/s``: the whole training loop (act, simulate, store, update every step);
- ``env share``: the share of the loop's time spent outside the update (the same loop
  with updates switched off, over the loop with them);
- ``vmap 4 seeds``: loop steps/s per seed with four seeds in one program.

Usage: ``python benchmarks/train_throughput.py [--repeats 5] [--algos td3,ddpg,dqn]``.
Medians of ``--repeats`` timings are printed.
"""

from __future__ import annotations

import argparse
import dataclasses
import platform
import statistics
import time

import jax
import jax.numpy as jnp

import morlnav
from morlnav.agents import AgentSettings, make_agent
from morlnav.agents import replay as rb
from morlnav.runs.config import build_config
from morlnav.sim.core import OBS_SIZE
from morlnav.train import loop


def _median_time(fn, repeats: int) -> float:
    fn()  # compile / warm
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def peak_matmul_gflops(repeats: int, n: int = 1024, reps: int = 20) -> float:
    a = jax.random.normal(jax.random.PRNGKey(0), (n, n), jnp.float32)

    @jax.jit
    def many(x):
        return jax.lax.fori_loop(0, reps, lambda i, y: (y @ a) * (1.0 / n), x)

    t = _median_time(lambda: many(a).block_until_ready(), repeats)
    return 2.0 * n ** 3 * reps / t / 1e9


def filled_buffer(agent, cfg: AgentSettings, rows: int = 4096):
    k = jax.random.split(jax.random.PRNGKey(1), 4)
    buf = rb.init(rows, OBS_SIZE, agent.stored_action_dim)
    action = (jax.random.randint(k[1], (rows, 1), 0, 5).astype(jnp.float32) if agent.discrete
              else jax.random.uniform(k[1], (rows, 2), minval=-1, maxval=1))
    return buf._replace(obs=jax.random.uniform(k[0], (rows, OBS_SIZE)), action=action,
                        reward=jax.random.normal(k[2], (rows, 4)),
                        next_obs=jax.random.uniform(k[3], (rows, OBS_SIZE)), size=jnp.int32(rows))


def update_rate(algo: str, cfg: AgentSettings, repeats: int, n_updates: int = 200):
    agent = make_agent(algo, cfg)
    state = jax.jit(agent.init)(jax.random.PRNGKey(0))
    buf = filled_buffer(agent, cfg)
    batch = rb.sample(jax.random.PRNGKey(2), buf, cfg.batch_size)
    flops = jax.jit(agent.update).lower(state, batch, jax.random.PRNGKey(3)).compile().cost_analysis()
    flops = (flops[0] if isinstance(flops, list) else flops)["flops"]

    @jax.jit
    def many(s, key):
        def one(s, k):
            k1, k2 = jax.random.split(k)
            s, m = agent.update(s, rb.sample(k1, buf, cfg.batch_size), k2)
            return s, m["critic_loss"]
        return jax.lax.scan(one, s, jax.random.split(key, n_updates))

    box = [state]

    def run():
        box[0], _ = many(box[0], jax.random.PRNGKey(4))
        jax.block_until_ready(box[0])

    return n_updates / _median_time(run, repeats), flops


def loop_rate(algo: str, cfg: AgentSettings, seeds: int, repeats: int, steps: int = 500, updates: bool = True,
              num_envs: int = 1):
    """Environment steps per second (all seeds and environments together) of the training
    loop after warm-up."""
    cfg = dataclasses.replace(cfg, warmup_steps=0 if updates else 10**9, buffer_size=max(20_000, 4 * num_envs))
    agent = make_agent(algo, cfg)
    params = morlnav.make_params("B")
    init = jax.jit(jax.vmap(lambda s: loop.init_carry(agent, cfg, params, s, num_envs)))
    chunk = loop.make_chunk(agent, cfg, params, steps, num_envs=num_envs)
    box = [init(jnp.arange(seeds))]

    def run():
        box[0], rec = chunk(box[0], jnp.int32(10**9))
        jax.block_until_ready(box[0])

    return steps * seeds * num_envs / _median_time(run, repeats)


def many_envs(args) -> None:
    """The loop with E environments per seed at the tuned preset's update ratio."""
    print("\nE environments per seed, tuned settings (one seed, stage B): env steps/s per seed and env share")
    print(f"{'algo':5} {'E':>4} {'train_every':>11} {'grad_steps':>10} {'upd/transition':>14} {'env st/s':>9} "
          f"{'env share':>9} {'vs E=1, 1 upd/step':>18}")
    for algo in args.algos.split(","):
        tuned = build_config(algo, "B", preset="tuned").agent
        base = dataclasses.replace(tuned, train_every=1, gradient_steps=1)
        steps_e1 = max(100, args.loop_steps // 4)
        ref = loop_rate(algo, base, 1, args.repeats, steps=steps_e1)
        print(f"{algo:5} {1:4d} {1:11d} {1:10d} {1.0:14.3f} {ref:9.0f} {'':>9} {1.0:17.2f}x", flush=True)
        for e in (int(x) for x in args.envs.split(",")):
            cfg = dataclasses.replace(tuned, train_every=tuned.train_every * e // args.tuned_envs or 1) \
                if args.scale_ratio else tuned
            n_steps = max(20, args.loop_steps // e)
            with_updates = loop_rate(algo, cfg, 1, args.repeats, steps=n_steps, num_envs=e)
            without = loop_rate(algo, cfg, 1, args.repeats, steps=n_steps, updates=False, num_envs=e)
            print(f"{algo:5} {e:4d} {cfg.train_every:11d} {cfg.gradient_steps:10d} "
                  f"{cfg.gradient_steps / cfg.train_every:14.3f} {with_updates:9.0f} {with_updates / without:9.1%} "
                  f"{with_updates / ref:17.2f}x", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--algos", default="td3,ddpg,dqn")
    ap.add_argument("--sizes", default="512,256")
    ap.add_argument("--envs", default="1,4,16,64", help="environments per seed for the many-env table")
    ap.add_argument("--loop-steps", type=int, default=2000, help="transitions per timed many-env chunk")
    ap.add_argument("--tuned-envs", type=int, default=16, help="the E the tuned ratio was set for")
    ap.add_argument("--scale-ratio", action="store_true", help="keep updates per *step* (not per transition)")
    ap.add_argument("--only-envs", action="store_true", help="only the many-env table")
    args = ap.parse_args()
    if args.only_envs:
        many_envs(args)
        return
    print(f"machine: {platform.machine()} {platform.processor() or ''}, jax {jax.__version__}, "
          f"devices {jax.devices()}, {time.strftime('%Y-%m-%d')}")
    peak = peak_matmul_gflops(args.repeats)
    print(f"peak float32 matmul (1024^3, jit): {peak:.0f} GFLOP/s")
    print(f"{'algo':5} {'hidden':8} {'GFLOP/upd':>9} {'updates/s':>9} {'bound/s':>8} {'ratio':>6} "
          f"{'loop st/s':>9} {'env share':>9} {'vmap4 st/s/seed':>15}")
    for algo in args.algos.split(","):
        for width in (int(w) for w in args.sizes.split(",")):
            cfg = AgentSettings(hidden=(width, width), batch_size=128)
            rate, flops = update_rate(algo, cfg, args.repeats)
            bound = peak * 1e9 / flops
            with_updates = loop_rate(algo, cfg, 1, args.repeats)
            without = loop_rate(algo, cfg, 1, args.repeats, updates=False)
            share = with_updates / without  # time(no updates) / time(with updates)
            vmap4 = loop_rate(algo, cfg, 4, args.repeats) / 4
            print(f"{algo:5} 2x{width:<6d} {flops / 1e9:9.3f} {rate:9.0f} {bound:8.0f} {rate / bound:6.0%} "
                  f"{with_updates:9.0f} {share:9.1%} {vmap4:15.0f}", flush=True)
    print("ratio = updates/s over the FLOP-bound rate; env share = time of the loop without updates "
          "over the loop with them (acting, simulating, storing, resetting).")
    many_envs(args)


if __name__ == "__main__":
    main()
