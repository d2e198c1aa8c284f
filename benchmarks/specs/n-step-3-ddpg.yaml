# DDPG on B and A with 3-step returns: TD3 did better at 3 than at 5 on both stages; does
# DDPG (tuned: 5 steps, 97.2% on B and 92.4% on A)?
name: n-step-3-ddpg
description: "DDPG on B and A with 3-step returns, 5 seeds x 4000 episodes, tuned"
algorithms: [ddpg]
stages: [B, A]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
settings:
  agent.n_step: 3
