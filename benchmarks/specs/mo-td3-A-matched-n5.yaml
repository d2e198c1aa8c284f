# tuned MO-TD3 (3-step matched returns) on A with 5 steps instead of 3: on B 5 steps put the
# sweep in order (Spearman -0.943) and raised the safety-heavy point to 3.2%; A's own misses
# are its safety-heavy point (5.4%) and its sweep.
name: mo-td3-A-matched-n5
description: "MO-TD3 on A, agent.n_step 5 (matched), 5 seeds x 4000 episodes, tuned"
algorithms: [mo-td3]
stages: [A]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
settings:
  agent.n_step: 5
