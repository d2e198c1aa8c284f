"""The robot's control tick: what the exported NumPy runtime costs per command, beside the
same policy through JAX (jitted, one call per tick), in the same run.

    python benchmarks/deploy_latency.py [--algo td3] [--hidden 512,512] [--repeats 5] [--ticks 2000]

A tick is what the node does at 10 Hz: convert a raw scan (360 beams, and the LDS-02's 247
with 10% invalid readings), build the observation, act, supervise, clamp. The policy is
an untrained network of the given size (the cost does not depend on the weights); the
figures are medians over ``--repeats`` runs of ``--ticks`` ticks, after a warm-up.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import tempfile
import time

import jax
import numpy as np

from morlnav.agents import make_agent
from morlnav.deploy import runtime
from morlnav.deploy.export import policy_description
from morlnav.runs.config import build_config


def _median_us(fn, ticks: int, repeats: int) -> float:
    fn()
    runs = []
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(ticks):
            fn()
        runs.append((time.perf_counter() - t) / ticks * 1e6)
    return statistics.median(runs)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--algo", default="td3")
    ap.add_argument("--hidden", default="512,512")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--ticks", type=int, default=2000)
    a = ap.parse_args()
    hidden = [int(x) for x in a.hidden.split(",")]
    cfg = build_config(a.algo, "B", settings={"agent.hidden": hidden})
    agent = make_agent(cfg.algo, cfg.agent)
    params = agent.policy_params(agent.init(jax.random.PRNGKey(0)))
    net = params["net"] if agent.objectives > 1 else params
    layers = [{"w": np.asarray(x["w"]), "b": np.asarray(x["b"])} for x in net]
    folder = tempfile.mkdtemp()
    meta = policy_description(cfg, agent, layers, 0, (0.25,) * 4 if agent.objectives > 1 else None)
    import json

    np.savez(os.path.join(folder, "policy.npz"), **{f"layer{i}_{k}": x[k] for i, x in enumerate(layers) for k in "wb"})
    with open(os.path.join(folder, "policy.json"), "w") as f:
        json.dump(meta, f)
    ctl = runtime.Controller.from_folder(folder)
    rng = np.random.default_rng(0)
    scans = {"360 beams": (rng.uniform(0.2, 3.5, 360), 2 * math.pi / 360)}
    lds02 = rng.uniform(0.2, 3.5, 247)
    lds02[rng.random(247) < 0.1] = 0.0
    scans["247 beams, 10% invalid"] = (lds02, 2 * math.pi / 247)
    ctl.set_goal(2.0, 1.0, "odom", 0.0)
    ctl.set_odom(0.0, 0.0, 0.3, 0.0)
    print(f"machine: {platform.machine()}, {os.cpu_count()} CPUs, NumPy {np.__version__}, JAX {jax.__version__}; "
          f"{a.algo} {hidden}, median of {a.repeats} x {a.ticks} ticks")
    obs = runtime.observation(ctl.policy.observation, np.full(40, 1.0), 1.0, 0.1, (-1.0, 0.0))
    for name, (ranges, inc) in scans.items():
        convert = _median_us(lambda r=ranges, i=inc: runtime.convert_scan(r, 0.0, i, 0.12, 3.5), a.ticks, a.repeats)

        def tick(r=ranges, i=inc):
            ctl.ended = None
            ctl.set_scan(r, 0.0, i, 0.12, 3.5, 0.0)
            ctl.set_odom(0.0, 0.0, 0.3, 0.0)
            return ctl.tick(0.01)

        whole = _median_us(tick, a.ticks, a.repeats)
        print(f"{name}: scan conversion {convert:.0f} us, whole tick {whole:.0f} us")
    numpy_act = _median_us(lambda: ctl.policy.act(obs), a.ticks, a.repeats)
    greedy = jax.jit(agent.greedy)
    w_params = params if agent.objectives == 1 else {**params, "w": np.full(4, 0.25, np.float32)}
    jax_act = _median_us(lambda: np.asarray(greedy(w_params, obs)), a.ticks, a.repeats)
    print(f"act only: NumPy runtime {numpy_act:.0f} us, JAX jitted {jax_act:.0f} us "
          f"(JAX / NumPy = {jax_act / numpy_act:.2f})")
    print("budget at 10 Hz: 100000 us per tick")


if __name__ == "__main__":
    main()
