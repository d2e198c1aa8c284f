# TD3 on B with a privileged critic (agent.critic_movers) and the observation of one scan:
# critic-movers-td3-B.yaml without the scan changes. With one scan the actor cannot see
# the movers' motion; can a critic that does still make it keep clear of them?
name: critic-movers-only-td3-B
description: "TD3 on B with agent.critic_movers, one scan, 5 seeds x 4000 episodes, tuned"
algorithms: [td3]
stages: [B]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
settings:
  agent.critic_movers: true
