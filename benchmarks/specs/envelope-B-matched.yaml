# Envelope MO-DQN on B with 3-step returns cut per preference (agent.n_step_preferences
# matched): each relabelled copy's return stops before the first later step whose stored
# action is not the target network's greedy action under that copy's preference (Watkins's
# Q(lambda) cut), and its envelope target is taken at the state where its return ended.
# Beside Envelope's one-step `tuned` (docs/paper-2026-12-24: hypervolume 0.676, safety-heavy 16.4%).
name: envelope-B-matched
description: "Envelope MO-DQN on B, agent.n_step 3, agent.n_step_preferences matched, 5 seeds x 4000 episodes, tuned"
algorithms: [envelope-dqn]
stages: [B]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
settings:
  agent.n_step: 3
  agent.n_step_preferences: matched
