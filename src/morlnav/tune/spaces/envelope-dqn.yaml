# Envelope MO-DQN's search space for `morlnav tune --algo envelope-dqn`.
agent.lr: {low: 3.0e-5, high: 1.0e-3, log: true}  # tuned: 1e-4
agent.eps_decay: {choices: [0.9995, 0.9998, 0.9999]}
agent.target_update_every: {choices: [250, 500, 1000, 2000]}
agent.relabel_weights: {choices: [1, 2, 4]}
agent.homotopy_steps: {choices: [20000, 100000, 300000]}
agent.homotopy_final: {choices: [0.0, 0.5, 1.0]}  # 0: the vector loss alone
agent.train_every: {choices: [2, 4, 8]}
agent.preference_alpha: {low: 0.2, high: 1.0, log: true}  # below 1: more extreme preferences
agent.n_step: {choices: [1, 3, 5]}  # n-step returns
agent.n_step_preferences: {choices: [all, matched]}  # matched: each copy's return cut where its greedy action parts
