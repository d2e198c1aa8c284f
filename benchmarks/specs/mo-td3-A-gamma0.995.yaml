# MO-TD3 on A with gamma 0.995 instead of tuned's 0.99: why collisions rise again at the safety
# end of the sweep. At tuned on A, as the safety weight goes from 0.6 to 1 the robot slows
# (mean speed 0.199 -> 0.165 m/s), takes longer (time to goal 17.0 -> 19.4 s) and times out
# more (2.4% -> 16.2%), and it collides more (5.8% -> 9.8%): longer among the movers. At
# gamma 0.99 the safety critic looks about 100 steps (10 s) ahead, less than those episodes
# last, so reaching the goal, which ends the exposure, hardly counts for it; 0.995 looks 200
# steps ahead. Against paper-morl's mo-td3_A_tuned on the same CPU model.
name: mo-td3-A-gamma0.995
description: "MO-TD3 on A, agent.gamma 0.995, 5 seeds x 4000 episodes, tuned"
algorithms: [mo-td3]
stages: [A]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
settings:
  agent.gamma: 0.995
