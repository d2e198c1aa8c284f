# MO-TD3 on B with 4 relabelled preferences per sampled transition instead of tuned's 2:
# item 3's "relabelled weights per transition". More preferences per transition teach the
# critic how Q depends on w (the safety sweep, the safety-heavy point) at twice the critic
# batch. Beside benchmarks/specs/mo-td3-B-sigma0.1.yaml on the same machine, one core each.
name: mo-td3-B-relabel4
description: "MO-TD3 on B, agent.relabel_weights 4, 5 seeds x 4000 episodes, tuned"
algorithms: [mo-td3]
stages: [B]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
settings:
  agent.relabel_weights: 4
