# The td3-B study's best trial (docs/TUNING.md: 10 trials x 3 seeds x 4000 episodes on B,
# trial 1, 0.940 against the baseline trial's 0.913) at 5 seeds on both stages, against
# td3-B.yaml and td3-A.yaml (tuned) on one machine.
name: td3-study-best
description: "TD3 at the td3-B study's best trial (1), 5 seeds x 4000 episodes on B and A"
algorithms: [td3]
stages: [B, A]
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
