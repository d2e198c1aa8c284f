# TD3 on B with a privileged critic (agent.critic_movers: the critics also see every mover's
# position and velocity; the actor sees the observation alone) and the scan changes in the
# observation. Does a critic that knows where the movers go teach an actor that sees their
# motion (the scan changes) to dodge them? Against td3-B.yaml and scan-changes-td3-B.yaml
# (92.2% and 93.0% on B on this CPU model, 2026-12-22).
name: critic-movers-td3-B
description: "TD3 on B with agent.critic_movers and the scan changes, 5 seeds x 4000 episodes, tuned"
algorithms: [td3]
stages: [B]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
settings:
  agent.critic_movers: true
  env.scan_history: 2
  env.scan_stride: 5
  env.scan_motion: changes
