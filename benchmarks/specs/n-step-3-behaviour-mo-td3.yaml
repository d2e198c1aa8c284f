# MO-TD3 with TD3's tuned 3-step returns, under the behaviour preference alone, on both stages.
# At 5 steps under the behaviour preference (n-step-behaviour-mo-td3-B.yaml) the safety sweep
# fell from weight 0 to 0.8 and broke only at safety alone (Spearman -0.43); MO-DDPG took the
# same setting into tuned. 3 steps carry less of the behaviour preference's actions into each
# return; this measures whether MO-TD3 can take TD3's n-step setting on B and on A.
name: n-step-3-behaviour-mo-td3
description: "MO-TD3 on B and A, 3-step returns under the behaviour preference, 5 seeds x 4000 episodes, tuned"
algorithms: [mo-td3]
stages: [B, A]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
settings:
  agent.n_step: 3
  agent.n_step_preferences: behaviour
