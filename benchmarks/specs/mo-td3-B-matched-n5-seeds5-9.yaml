# Seeds 5-9 of mo-td3-B-matched-n5.yaml, the same cell otherwise: at 5 seeds its sweep was in
# order (Spearman -0.943); with seeds 0-4, evaluated as one by `morlnav pareto RUN_0-4 RUN_5-9`,
# ten seeds tell whether that order holds.
name: mo-td3-B-matched-n5-seeds5-9
description: "MO-TD3 on B, agent.n_step 5 (matched), seeds 5-9 x 4000 episodes, tuned"
algorithms: [mo-td3]
stages: [B]
presets: [tuned]
seeds: [5, 6, 7, 8, 9]
episodes: 4000
settings:
  agent.n_step: 5
