# MO-DDPG with one change, measured alone: the pessimistic twin critic of MO-TD3. This is
# MO-TD3 with TD3's other two changes taken out (no target-policy smoothing, the actor
# updated every critic update) and MO-DDPG's step sizes (critic 1e-3, actor 1e-4).
name: mo-ddpg-twin-B
description: "MO-DDPG + the pessimistic twin critic (mo-td3, target_noise 0, policy_delay 1, lr 1e-3, actor_lr 1e-4), B, 5 seeds x 4000 episodes, tuned"
algorithms: [mo-td3]
stages: [B]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
settings:
  agent.target_noise: 0.0
  agent.policy_delay: 1
  agent.lr: 0.001
  agent.actor_lr: 0.0001
