# Seeds 10-14 of `tuned` MO-TD3 (mo-td3-{B,A}-matched.yaml), the same cells otherwise: with
# seeds 0-4 and 5-9 they make fifteen per stage, evaluated as one by
# `morlnav pareto RUN_0-4 RUN_5-9 RUN_10-14`, to tell whether B's DDPG margin (-0.0015 at ten
# seeds) and A's safety-heavy point (5.1%) move with more seeds.
name: mo-td3-matched-seeds10-14
description: "MO-TD3 on B and A, agent.n_step 3, agent.n_step_preferences matched, seeds 10-14 x 4000 episodes, tuned"
algorithms: [mo-td3]
stages: [B, A]
presets: [tuned]
seeds: [10, 11, 12, 13, 14]
episodes: 4000
settings:
  agent.n_step: 3
  agent.n_step_preferences: matched
