# The paper's comparison with the reference code's settings (the reference preset).
name: paper-reference
description: "DQN, DDPG and TD3 on stages A and B, 4000 episodes x seeds 0,1,2, reference preset"
algorithms: [dqn, ddpg, td3]
stages: [A, B]
presets: [reference]
seeds: [0, 1, 2]
episodes: 4000
