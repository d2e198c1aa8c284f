# MO-DDPG on B with 5-step returns under the behaviour preference (agent.n_step_preferences:
# behaviour), beside n-step-behaviour-mo-td3-B.yaml; against mo-ddpg-B.yaml (tuned,
# one-step: its one critic's optimism turns the safety weight around, Spearman +0.83).
name: n-step-behaviour-mo-ddpg-B
description: "MO-DDPG on B, 5-step returns under the behaviour preference, 5 seeds x 4000 episodes, tuned"
algorithms: [mo-ddpg]
stages: [B]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
settings:
  agent.n_step: 5
  agent.n_step_preferences: behaviour
