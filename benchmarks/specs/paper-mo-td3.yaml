# The paper's grid plus MO-TD3: the part of `paper-morl` that was trained first (MO-DDPG and
# Envelope MO-DQN follow). Its cells are the same configs as paper-morl's, so a folder of
# paper-morl's cells (copies or links) reports as this grid.
name: paper-mo-td3
description: "paper plus MO-TD3, 4000 episodes x seeds 0-4, tuned preset"
algorithms: [dqn, ddpg, td3, mo-td3]
stages: [A, B]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
