# paper-morl's DDPG B cell alone, at today's tuned: on one machine beside td3-B.yaml,
# mo-td3-B.yaml and ddpg-B-lr3e-4.yaml.
name: ddpg-B
description: "DDPG on B, 5 seeds x 4000 episodes, tuned (paper-morl's cell)"
algorithms: [ddpg]
stages: [B]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
