# The stage-B cells of n-step-td3.yaml, n-step-ddpg.yaml and n-step-mo-td3-B.yaml in one folder,
# so that `morlnav report` measures the MO-TD3 front's dominance margins against TD3 and DDPG
# with 5-step returns: train those, copy their B cell folders into this spec's --out, then
# `morlnav experiment` here with --force finds them finished and trains nothing.
name: n-step-B
description: "DDPG, TD3 and MO-TD3 on B with 5-step returns, 5 seeds x 4000 episodes, tuned"
algorithms: [ddpg, td3, mo-td3]
stages: [B]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
settings:
  agent.n_step: 5
