# tuned MO-TD3 (3-step matched returns) on B with n_step_tolerance 0.25 instead of 0.5.
name: mo-td3-B-matched-tol025
description: "MO-TD3 on B, agent.n_step_tolerance 0.25 (3-step matched), 5 seeds x 4000 episodes, tuned"
algorithms: [mo-td3]
stages: [B]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
settings:
  agent.n_step_tolerance: 0.25
