# The paper's comparison: DQN, DDPG and TD3 on stages A and B, 4000 episodes, 3 seeds,
# with our settings (the tuned preset).
name: paper
description: "DQN, DDPG and TD3 on stages A and B, 4000 episodes x seeds 0,1,2, tuned preset"
algorithms: [dqn, ddpg, td3]
stages: [A, B]
presets: [tuned]
seeds: [0, 1, 2]
episodes: 4000
