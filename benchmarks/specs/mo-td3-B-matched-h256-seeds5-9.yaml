# Seeds 5-9 of mo-td3-B-matched-h256.yaml, the same cell otherwise: with seeds 0-4 they make ten,
# evaluated as one by `morlnav pareto RUN_0-4 RUN_5-9`, so that the choice between 2x128 and
# 2x256 networks in `tuned` rests on ten seeds, not five.
name: mo-td3-B-matched-h256-seeds5-9
description: "MO-TD3 on B, agent.hidden [256, 256], agent.n_step 3, agent.n_step_preferences matched, seeds 5-9 x 4000 episodes, tuned"
algorithms: [mo-td3]
stages: [B]
presets: [tuned]
seeds: [5, 6, 7, 8, 9]
episodes: 4000
settings:
  agent.hidden: [256, 256]
  agent.n_step: 3
  agent.n_step_preferences: matched
