# MO-TD3 and MO-DDPG on B with FiLM conditioning (agent.conditioning film): the networks read the
# observation alone and the preference scales and shifts each hidden layer, where `tuned`
# appends it to the inputs. Item 3's "conditioning (concatenation vs. FiLM)": does a
# preference that acts on every layer make the safety sweep fall further (the safety-only
# end collides more than weight 0.8 in every n-step cell) and the front reach TD3's?
# Against the `tuned` cells of the same stage (MO-TD3 one-step; MO-DDPG 5-step returns under
# the behaviour preference). Two cells: `--workers 2` runs them side by side.
name: film-B
description: "MO-TD3 and MO-DDPG on B with FiLM conditioning, 5 seeds x 4000 episodes, tuned"
algorithms: [mo-td3, mo-ddpg]
stages: [B]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
settings:
  agent.conditioning: film
