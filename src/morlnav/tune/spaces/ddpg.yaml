# DDPG's search space for `morlnav tune --algo ddpg` (around the tuned preset; docs/TUNING.md).
agent.lr: {low: 3.0e-4, high: 3.0e-3, log: true}
agent.actor_lr: {low: 3.0e-5, high: 1.0e-3, log: true}
agent.tau: {low: 0.002, high: 0.02, log: true}
agent.noise_sigma: {low: 0.05, high: 0.4}
agent.gamma: {choices: [0.98, 0.99, 0.995]}
agent.train_every: {choices: [2, 4, 8]}
agent.batch_size: {choices: [128, 256]}
agent.n_step: {choices: [1, 3, 5, 10]}  # n-step returns (5 in tuned for DDPG)
