# DDPG with 5-step returns (agent.n_step 5) on B and A, against ddpg-B.yaml (tuned, one-step:
# 91.4% on B on this CPU model, 2026-12-22) and paper-morl's DDPG A cell.
name: n-step-ddpg
description: "DDPG on B and A with 5-step returns, 5 seeds x 4000 episodes, tuned"
algorithms: [ddpg]
stages: [B, A]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
settings:
  agent.n_step: 5
