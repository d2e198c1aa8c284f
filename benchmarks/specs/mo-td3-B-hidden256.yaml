# MO-TD3 on B with 2x256 networks instead of tuned's 2x128: item 3's critic capacity. One
# preference-conditioned critic learns all four objectives under every preference; is 2x128
# too small for that? Beside benchmarks/specs/mo-td3-B.yaml on the same machine.
name: mo-td3-B-hidden256
description: "MO-TD3 on B, agent.hidden [256, 256], 5 seeds x 4000 episodes, tuned"
algorithms: [mo-td3]
stages: [B]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
settings:
  agent.hidden: [256, 256]
