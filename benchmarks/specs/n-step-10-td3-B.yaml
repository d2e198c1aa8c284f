# TD3 on B with 10-step returns, beside n-step-td3.yaml's 5 (96.2%) and tuned's one-step
# cell (92.2%, the day before on this CPU model): how many steps pay?
name: n-step-10-td3-B
description: "TD3 on B with 10-step returns, 5 seeds x 4000 episodes, tuned"
algorithms: [td3]
stages: [B]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
settings:
  agent.n_step: 10
