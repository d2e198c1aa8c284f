# DDPG's A target (>= 90%): the critic at TD3's new lr, against paper-morl's ddpg_A_tuned on one machine.
name: ddpg-A-lr3e-4
description: "paper-morl's DDPG A cell with the critic at lr 3e-4 (the actor at tuned's 1e-4)"
algorithms: [ddpg]
stages: [A]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
settings:
  agent.lr: 0.0003
