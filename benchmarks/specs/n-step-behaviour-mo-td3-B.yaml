# MO-TD3 on B with 5-step returns under the behaviour preference alone
# (agent.n_step_preferences: behaviour). With n-step returns for every relabelled copy
# (n-step-mo-td3-B.yaml) the safety sweep went flat (Spearman +0.32): the actions after
# the first were chosen for the episode's preference, so the return is that preference's
# evidence only. Here the replay stores each row's preference; the first copy of a sampled
# row keeps the 5-step return under it, the relabelled copy takes the one-step target.
name: n-step-behaviour-mo-td3-B
description: "MO-TD3 on B, 5-step returns under the behaviour preference, 5 seeds x 4000 episodes, tuned"
algorithms: [mo-td3]
stages: [B]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
settings:
  agent.n_step: 5
  agent.n_step_preferences: behaviour
