# paper-morl's TD3 B cell alone, at today's tuned (lr 3e-4): the baseline on one machine of
# scan-changes-td3-B.yaml.
name: td3-B
description: "TD3 on B, 5 seeds x 4000 episodes, tuned (paper-morl's cell)"
algorithms: [td3]
stages: [B]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
