# DDPG's B target (>= 95%): the critic at TD3's lr, against ddpg-B.yaml on one machine
# (on A it did not help: docs/BENCHMARKS.md).
name: ddpg-B-lr3e-4
description: "paper-morl's DDPG B cell with the critic at lr 3e-4 (the actor at tuned's 1e-4)"
algorithms: [ddpg]
stages: [B]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
settings:
  agent.lr: 0.0003
