# The reference code's settings, exactly (docs/TRAINING.md lists them). They learn slowly:
# users of the reference report 8,000+ episodes without convergence.
# `common` holds the settings every algorithm has; each algorithm's section its own.
common:
  agent:
    hidden: [512, 512]
    batch_size: 128
    buffer_size: 1000000
    gamma: 0.99
    lr: 0.003
    weight_decay: 0.01
    max_grad_norm: 0.0
    warmup_steps: 25000
    train_every: 1
    gradient_steps: 1
    reward_scale: 1.0
  train:
    num_envs: 1  # one environment, one update per step
    timeout_terminal: false
dqn:
  agent:
    dqn_loss: mse
    double_dqn: false
    target_update_every: 1000
    eps_start: 1.0
    eps_decay: 0.9995
    eps_end: 0.05
ddpg:
  agent:
    actor_lr: 0.0  # the same as lr
    tau: 0.003
    critic_loss: huber
    exploration: ou
    ou_theta: 0.15
    ou_sigma: 0.1
td3:
  agent:
    actor_lr: 0.0  # the same as lr
    tau: 0.003
    critic_loss: huber
    exploration: ou
    ou_theta: 0.15
    ou_sigma: 0.1
    target_noise: 0.2
    target_noise_clip: 0.5
    policy_delay: 2
# Multi-objective: the reference has none; the settings of the algorithm each extends
# (above) apply, with the schema's multi-objective defaults.
mo-td3: {}
mo-ddpg: {}
envelope-dqn: {}
