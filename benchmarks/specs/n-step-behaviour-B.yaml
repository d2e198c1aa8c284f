# The stage-B cells of n-step-td3.yaml, n-step-ddpg.yaml and n-step-behaviour-mo-td3-B.yaml in
# one folder, so that `morlnav report` measures the front of MO-TD3 (5-step returns under the
# behaviour preference) against TD3 and DDPG with 5-step returns: train those, copy their B
# cell folders into this spec's --out, then `morlnav experiment` here with --force finds them
# finished and trains nothing.
name: n-step-behaviour-B
description: "DDPG, TD3 and MO-TD3 on B with 5-step returns (MO-TD3's under the behaviour preference), 5 seeds x 4000 episodes, tuned"
algorithms: [ddpg, td3, mo-td3]
stages: [B]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
settings:
  agent.n_step: 5
overrides:
  - algorithm: mo-td3
    settings: {agent.n_step_preferences: behaviour}
