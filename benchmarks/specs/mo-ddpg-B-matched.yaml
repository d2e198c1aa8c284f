# MO-DDPG on B with its 5-step returns truncated per preference (agent.n_step_preferences
# matched) instead of under the behaviour preference alone (tuned): beside
# benchmarks/specs/mo-ddpg-B.yaml on the same machine.
name: mo-ddpg-B-matched
description: "MO-DDPG on B, agent.n_step_preferences matched (tuned's 5 steps), 5 seeds x 4000 episodes, tuned"
algorithms: [mo-ddpg]
stages: [B]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
settings:
  agent.n_step_preferences: matched
