# MO-DDPG on A with 5-step returns under the behaviour preference (agent.n_step_preferences:
# behaviour): on B they raised its hypervolume from 0.695 to 0.777 and turned its safety
# sweep the right way round (n-step-behaviour-mo-ddpg-B.yaml); does A agree?
name: n-step-behaviour-mo-ddpg-A
description: "MO-DDPG on A, 5-step returns under the behaviour preference, 5 seeds x 4000 episodes, tuned"
algorithms: [mo-ddpg]
stages: [A]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
settings:
  agent.n_step: 5
  agent.n_step_preferences: behaviour
