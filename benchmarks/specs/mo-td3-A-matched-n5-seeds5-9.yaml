# Seeds 5-9 of mo-td3-A-matched-n5.yaml, the same cell otherwise: at 5 seeds it was level with
# or better than tuned's 3 steps on every claim figure (safety-heavy 4.2%, Spearman -0.943); on B
# the five-seed order broke at ten seeds, so ten seeds (`morlnav pareto RUN_0-4 RUN_5-9`) tell
# whether A's holds.
name: mo-td3-A-matched-n5-seeds5-9
description: "MO-TD3 on A, agent.n_step 5 (matched), seeds 5-9 x 4000 episodes, tuned"
algorithms: [mo-td3]
stages: [A]
presets: [tuned]
seeds: [5, 6, 7, 8, 9]
episodes: 4000
settings:
  agent.n_step: 5
