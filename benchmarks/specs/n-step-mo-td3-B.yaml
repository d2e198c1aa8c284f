# MO-TD3 on B with 5-step returns (agent.n_step 5), against mo-td3-B.yaml (tuned, one-step:
# hypervolume 0.769, safety-heavy collisions 3.2%, Spearman -0.83 on this CPU model,
# 2026-12-22), and with n-step-td3.yaml's TD3 B cell in n-step-B.yaml for the dominance margin.
name: n-step-mo-td3-B
description: "MO-TD3 on B with 5-step returns, 5 seeds x 4000 episodes, tuned"
algorithms: [mo-td3]
stages: [B]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
settings:
  agent.n_step: 5
