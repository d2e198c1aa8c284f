# The paper's comparison: DQN, DDPG and TD3 on stages A and B, 4000 episodes, 5 seeds (the statistics need at least 5),
# with our settings (the tuned preset).
name: paper
description: "DQN, DDPG and TD3 on stages A and B, 4000 episodes x seeds 0-4, tuned preset"
algorithms: [dqn, ddpg, td3]
stages: [A, B]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
