# MO-TD3's search space for `morlnav tune --algo mo-td3` (TD3's, and the weights relabelled
# per transition; objective success or hypervolume).
agent.lr: {low: 1.0e-4, high: 3.0e-3, log: true}
agent.tau: {low: 0.002, high: 0.02, log: true}
agent.noise_sigma: {low: 0.05, high: 0.4}
agent.relabel_weights: {choices: [1, 2, 4]}
agent.train_every: {choices: [2, 4, 8]}
agent.hidden: {choices: [[128, 128], [256, 256]]}
agent.preference_alpha: {low: 0.2, high: 1.0, log: true}  # below 1: more extreme preferences
agent.n_step: {choices: [1, 3, 5, 10]}  # n-step returns (3 in tuned for TD3 and MO-TD3)
agent.n_step_preferences: {choices: [all, behaviour, matched]}  # which preferences an n-step return trains
agent.conditioning: {choices: [concat, film]}  # the preference as inputs, or scaling and shifting each hidden layer
