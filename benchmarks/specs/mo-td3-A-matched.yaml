# MO-TD3 on A with 3-step returns truncated per preference (agent.n_step_preferences matched):
# every relabelled copy keeps its n-step return up to the first later step whose stored
# action is not (within 0.5 per component) what the target actor does under that copy's
# preference. n-step returns under the behaviour preference bought the margins and broke
# the safety end; this is the correction that measures whether the bias was the cause.
name: mo-td3-A-matched
description: "MO-TD3 on A, agent.n_step 3, agent.n_step_preferences matched, 5 seeds x 4000 episodes, tuned"
algorithms: [mo-td3]
stages: [A]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
settings:
  agent.n_step: 3
  agent.n_step_preferences: matched
