# Seeds 5-9 of mo-td3-A-matched.yaml (`tuned` MO-TD3 on A), the same cell otherwise: with
# seeds 0-4 they make ten, evaluated as one by `morlnav pareto RUN_0-4 RUN_5-9`.
name: mo-td3-A-matched-seeds5-9
description: "MO-TD3 on A, agent.n_step 3, agent.n_step_preferences matched, seeds 5-9 x 4000 episodes, tuned"
algorithms: [mo-td3]
stages: [A]
presets: [tuned]
seeds: [5, 6, 7, 8, 9]
episodes: 4000
settings:
  agent.n_step: 3
  agent.n_step_preferences: matched
