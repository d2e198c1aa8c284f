# MO-TD3 on B with exploration noise sigma 0.1 instead of tuned's 0.2: item 3's "exploration
# noise (smoothness is the lost objective)". Less noise in the behaviour steers less, so the
# replay holds smoother paths. Beside benchmarks/specs/mo-td3-B-relabel4.yaml, one core each.
name: mo-td3-B-sigma0.1
description: "MO-TD3 on B, agent.noise_sigma 0.1, 5 seeds x 4000 episodes, tuned"
algorithms: [mo-td3]
stages: [B]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
settings:
  agent.noise_sigma: 0.1
