# MO-TD3 on B at the td3-B study's best trial (1): mo-td3 inherits TD3's settings, so
# `tuned` can take trial 1's values only if MO-TD3 keeps its front with them. Trial 1's
# values of the study's space, with MO-TD3's own lr section replaced by trial 1's lr.
# Against benchmarks/specs/mo-td3-B.yaml (tuned) on the same CPU model.
name: mo-td3-B-study-best
description: "MO-TD3 on B at the td3-B study's best trial, 5 seeds x 4000 episodes"
algorithms: [mo-td3]
stages: [B]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
settings:
  agent.lr: 0.00092
  agent.tau: 0.00484
  agent.noise_sigma: 0.258
  agent.gamma: 0.995
  agent.target_noise: 0.114
  agent.policy_delay: 1
