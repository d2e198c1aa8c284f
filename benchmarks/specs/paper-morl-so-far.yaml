# paper-morl as trained so far: every cell of the shipped grid but MO-DDPG and Envelope
# MO-DQN on stage A (still to train). Its cells are paper-morl's configs, so a folder of
# paper-morl's finished cells reports as this grid.
name: paper-morl
description: "paper plus MO-TD3 (A, B), MO-DDPG and Envelope MO-DQN (B), 4000 episodes x seeds 0-4, tuned preset"
algorithms: [dqn, ddpg, td3, mo-td3, mo-ddpg, envelope-dqn]
stages: [A, B]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
exclude:
  - {algorithm: mo-ddpg, stage: A}
  - {algorithm: envelope-dqn, stage: A}
