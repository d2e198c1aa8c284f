# paper-morl's MO-TD3 B cell alone, at today's tuned (lr 3e-4): on one machine beside
# mo-ddpg-B.yaml, mo-ddpg-twin-B.yaml and td3-B.yaml.
name: mo-td3-B
description: "MO-TD3 on B, 5 seeds x 4000 episodes, tuned (paper-morl's cell)"
algorithms: [mo-td3]
stages: [B]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
