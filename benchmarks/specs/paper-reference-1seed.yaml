# paper-reference at one seed: the reference code's settings (one environment, one update
# per step), DQN, DDPG, TD3 x stages A, B. Run with six workers (one per cell, sharing the
# CPUs) and stopped with Ctrl-C after an hour: the report shows how far each cell got.
name: paper-reference-1seed
description: "DQN, DDPG and TD3 on stages A and B, seed 0, reference preset, as many of 4000 episodes as fit in an hour"
algorithms: [dqn, ddpg, td3]
stages: [A, B]
presets: [reference]
seeds: [0]
episodes: 4000
