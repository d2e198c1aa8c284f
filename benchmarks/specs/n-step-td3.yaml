# TD3 with 5-step returns (agent.n_step: each sampled transition followed through its
# episode's next 4 steps, the target bootstrapped 5 steps, 0.5 s, on). The collisions
# with movers were escapable 0.5-1 s before they happened (BENCHMARKS.md); does a target
# that carries a collision's cost 5 steps back at once teach the policy to act sooner?
# Against td3-B.yaml and td3-A.yaml (92.2% and 87.8% on this CPU model, 2026-12-22).
name: n-step-td3
description: "TD3 on B and A with 5-step returns, 5 seeds x 4000 episodes, tuned"
algorithms: [td3]
stages: [B, A]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
settings:
  agent.n_step: 5
