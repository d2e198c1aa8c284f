# Measured on B first (docs/BENCHMARKS.md, 2026-12-24): the same setting on stage A.
# MO-TD3 on A with agent.component_scale (1, 1, 4, 4) instead of tuned's 1s: item 3's
# "learning-rate per objective scale". The speed and smoothness returns spread about a quarter
# as far as the goal and safety returns, so the critic's loss (a sum over components) weighs
# their errors a sixteenth as much; scaled by 4 they count as much. Every scalarisation divides
# the scale back out, so a preference keeps its raw-unit meaning.
name: mo-td3-A-component-scale
description: "MO-TD3 on A, agent.component_scale [1, 1, 4, 4], 5 seeds x 4000 episodes, tuned"
algorithms: [mo-td3]
stages: [A]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
settings:
  agent.component_scale: [1.0, 1.0, 4.0, 4.0]
