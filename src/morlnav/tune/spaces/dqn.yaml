# DQN's search space for `morlnav tune --algo dqn` (around the tuned preset; docs/TUNING.md).
agent.lr: {low: 1.0e-4, high: 1.0e-3, log: true}
agent.gamma: {choices: [0.98, 0.99, 0.995]}
agent.eps_decay: {choices: [0.9995, 0.9998, 0.9999]}
agent.eps_end: {low: 0.01, high: 0.1, log: true}
agent.target_update_every: {choices: [250, 500, 1000, 2000]}
agent.train_every: {choices: [2, 4, 8]}
agent.dqn_loss: {choices: [huber, mse]}
agent.n_step: {choices: [1, 3, 5]}  # n-step returns (Rainbow: 3)
