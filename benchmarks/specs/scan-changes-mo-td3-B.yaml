# scan-changes.yaml's MO-TD3 cell alone, at today's tuned (lr 3e-4): does the movers' motion
# in the observation bring the safety-heavy preference under 2% collisions on B (3.2% with
# one scan, benchmarks/specs/mo-td3-B.yaml, on the same machine)?
name: scan-changes-mo-td3-B
description: "MO-TD3 on B with env.scan_history 2, env.scan_stride 5, env.scan_motion changes, 4000 episodes x seeds 0-4, tuned"
algorithms: [mo-td3]
stages: [B]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
settings:
  env.scan_history: 2
  env.scan_stride: 5
  env.scan_motion: changes
