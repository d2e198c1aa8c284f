# scan-changes.yaml's TD3 cell alone, at today's tuned (TD3 lr 3e-4): does the movers'
# motion in the observation lift TD3 on B toward the claims issue's 95% (92.8% with one scan)?
name: scan-changes-td3-B
description: "TD3 on B with env.scan_history 2, env.scan_stride 5, env.scan_motion changes, 4000 episodes x seeds 0-4, tuned"
algorithms: [td3]
stages: [B]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
settings:
  env.scan_history: 2
  env.scan_stride: 5
  env.scan_motion: changes
