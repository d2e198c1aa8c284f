# MO-TD3 on B with its preferences drawn from Dirichlet(0.5) instead of the uniform
# Dirichlet(1): item 3's preference sampling. Uniform draws give a safety weight of 0.7 or
# more to 2.7% of the episodes and relabelled transitions; Dirichlet(0.5) gives 7.7%. Is the
# sweep's flat right arm (collisions 2.8 -> 3.8 -> 3.4% above weight 0.6) that end of the
# simplex undertrained? Beside benchmarks/specs/mo-td3-B.yaml on the same machine.
name: mo-td3-B-alpha0.5
description: "MO-TD3 on B, agent.preference_alpha 0.5, 5 seeds x 4000 episodes, tuned"
algorithms: [mo-td3]
stages: [B]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
settings:
  agent.preference_alpha: 0.5
