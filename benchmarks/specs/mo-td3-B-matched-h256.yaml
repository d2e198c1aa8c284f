# MO-TD3 on B with 2x256 networks and tuned's matched 3-step returns. On B, 2x256 alone
# (one-step returns) drew the largest front yet and halved the safety-heavy point's
# collisions; matched returns met the safety point and the margins. Do they add up?
name: mo-td3-B-matched-h256
description: "MO-TD3 on B, agent.hidden [256, 256], agent.n_step 3, agent.n_step_preferences matched, 5 seeds x 4000 episodes, tuned"
algorithms: [mo-td3]
stages: [B]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
settings:
  agent.hidden: [256, 256]
  agent.n_step: 3
  agent.n_step_preferences: matched
