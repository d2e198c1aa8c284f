# Item 3 of the claims issue, the movers' motion in the observation, second form: the scan of
# half a second before as each beam's change since, the robot's own motion taken out
# (env.scan_motion "changes", docs/WORLD.md). With raw past scans (scan-history.yaml) MO-TD3
# did not learn on 4 seeds of 5: two scans 0.5 s apart differ mostly by the robot's own turn.
name: scan-changes
description: "MO-TD3 and TD3 on B with env.scan_history 2, env.scan_stride 5, env.scan_motion changes, 4000 episodes x seeds 0-4, tuned"
algorithms: [mo-td3, td3]
stages: [B]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
settings:
  env.scan_history: 2
  env.scan_stride: 5
  env.scan_motion: changes
