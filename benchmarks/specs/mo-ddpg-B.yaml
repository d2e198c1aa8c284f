# paper-morl's MO-DDPG B cell alone: the baseline of mo-ddpg-twin-B.yaml on the same machine.
name: mo-ddpg-B
description: "MO-DDPG on B, 5 seeds x 4000 episodes, tuned (paper-morl's cell)"
algorithms: [mo-ddpg]
stages: [B]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
