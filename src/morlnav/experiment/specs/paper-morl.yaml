# The paper's comparison plus the multi-objective agents at the same budget.
name: paper-morl
description: "paper plus MO-TD3, MO-DDPG and Envelope MO-DQN, 4000 episodes x seeds 0-4, tuned preset"
algorithms: [dqn, ddpg, td3, mo-td3, mo-ddpg, envelope-dqn]
stages: [A, B]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
