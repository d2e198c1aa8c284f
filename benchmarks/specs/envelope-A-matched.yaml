# Envelope MO-DQN on A with 3-step returns cut per preference (agent.n_step_preferences
# matched): each relabelled copy's return stops before the first later step whose stored
# action is not the target network's greedy action under that copy's preference (Watkins's
# Q(lambda) cut), and its envelope target is taken at the state where its return ended.
# Beside Envelope's one-step `tuned` on A (docs/paper: hypervolume 0.635, safety-heavy 15.6%); on B
# this cut beat one-step on every figure (hypervolume 0.695 against 0.647). Trained 2026-12-25:
# hypervolume 0.641, safety-heavy 13.2% (docs/BENCHMARKS.md, the Envelope section).
name: envelope-A-matched
description: "Envelope MO-DQN on A, agent.n_step 3, agent.n_step_preferences matched, 5 seeds x 4000 episodes, tuned"
algorithms: [envelope-dqn]
stages: [A]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
settings:
  agent.n_step: 3
  agent.n_step_preferences: matched
