# Item 3 of the claims issue: the movers' motion in the observation. With the movers frozen
# where they stand, MO-TD3's safety-heavy collisions on B fall from 6.2% to 1.4%
# (docs/BENCHMARKS.md): one scan cannot show which way a mover goes. The same cells as
# paper-morl's MO-TD3 and TD3 on B, with the scan of half a second before in each
# observation (a mover moves 4-7 cm in 5 steps; between consecutive scans about the
# LiDAR's 1 cm noise: scan-history-consecutive.yaml stalled).
name: scan-history
description: "MO-TD3 and TD3 on B with env.scan_history 2, env.scan_stride 5 (84-value observations), 4000 episodes x seeds 0-4, tuned"
algorithms: [mo-td3, td3]
stages: [B]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
settings:
  env.scan_history: 2
  env.scan_stride: 5
