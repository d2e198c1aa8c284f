# The two MO-TD3 settings that each helped on one side, together, on B: 3-step returns under
# the behaviour preference (n-step-3-behaviour-mo-td3.yaml: on A the margins to TD3 and DDPG
# closed to -0.008 and -0.002, but the safety sweep became a U) and the per-objective scale
# (1, 1, 4, 4) (mo-td3-B-component-scale.yaml: on B hypervolume 0.785 and the sweep falling,
# Spearman -0.93 by the point, margins a little lower). Measures whether the scale keeps the
# sweep falling while the n-step returns close the margins.
name: mo-td3-B-n-step-3-component-scale
description: "MO-TD3 on B, 3-step returns under the behaviour preference and agent.component_scale [1, 1, 4, 4], 5 seeds x 4000 episodes, tuned"
algorithms: [mo-td3]
stages: [B]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
settings:
  agent.n_step: 3
  agent.n_step_preferences: behaviour
  agent.component_scale: [1.0, 1.0, 4.0, 4.0]
