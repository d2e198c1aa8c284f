# A TD3 study on stage B at a fixed compute (the network, batch and update ratio of `tuned`):
# `morlnav tune --algo td3 --stage B --space benchmarks/specs/td3-B-space.yaml --trials 10
#  --seeds 3 --startup 4 --parallel 2 --out studies/td3-B` (docs/TUNING.md).
agent.lr: {low: 1.0e-4, high: 1.0e-3, log: true}
agent.tau: {low: 0.002, high: 0.02, log: true}
agent.noise_sigma: {low: 0.1, high: 0.3}
agent.gamma: {choices: [0.98, 0.99, 0.995]}
agent.target_noise: {low: 0.1, high: 0.3}
agent.policy_delay: {low: 1, high: 3}
