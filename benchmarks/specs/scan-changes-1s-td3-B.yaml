# scan-changes-td3-B.yaml with the past scan 1 s back instead of 0.5 s (env.scan_stride 10):
# one second before a mover collision an escape existed in 95-100% of them
# (benchmarks/mover_collisions.py), and a mover moves 8-15 cm in 1 s, twice the change of
# 0.5 s. Does TD3 dodge with that much of the motion in view? Against td3-B.yaml and
# scan-changes-td3-B.yaml on this CPU model (2026-12-22).
name: scan-changes-1s-td3-B
description: "TD3 on B with env.scan_history 2, env.scan_stride 10, env.scan_motion changes, 5 seeds x 4000 episodes, tuned"
algorithms: [td3]
stages: [B]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
settings:
  env.scan_history: 2
  env.scan_stride: 10
  env.scan_motion: changes
