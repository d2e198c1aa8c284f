# TD3 on A with 3-step returns: on B 3 steps did as well as tuned's 5 (97.4% against 96.2%);
# the same on A (5 steps: 93.2%, one step: 87.8%) decides whether tuned could take 3.
name: n-step-3-td3-A
description: "TD3 on A with 3-step returns, 5 seeds x 4000 episodes, tuned"
algorithms: [td3]
stages: [A]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
settings:
  agent.n_step: 3
