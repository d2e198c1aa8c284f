# paper-morl's TD3 A cell alone, at today's tuned (lr 3e-4): the baseline on one machine of
# td3-study-best.yaml's A cell.
name: td3-A
description: "TD3 on A, 5 seeds x 4000 episodes, tuned (paper-morl's cell)"
algorithms: [td3]
stages: [A]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
