# Item 3 of the claims issue: the movers' motion in the observation. With the movers frozen
# where they stand, MO-TD3's safety-heavy collisions on B fall from 6.2% to 1.4%
# (docs/BENCHMARKS.md): one scan cannot show which way a mover goes. The same cells as
# paper-morl's MO-TD3 and TD3 on B, with the previous two scans in each observation.
# Stopped early (their learning stalled at ~15% success by 600-1000 episodes, the plain
# cells' at 60-90%: consecutive scans differ by about the LiDAR's noise); see scan-history.yaml.
name: scan-history-consecutive
description: "MO-TD3 and TD3 on B with env.scan_history 3 (124-value observations), 4000 episodes x seeds 0-4, tuned"
algorithms: [mo-td3, td3]
stages: [B]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
settings:
  env.scan_history: 3
