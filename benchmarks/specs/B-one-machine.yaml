# Stage B's DDPG, TD3 and MO-TD3 cells of paper-morl at today's tuned, in one folder so that
# `morlnav report` measures the MO-TD3 front's dominance margins against both. The cells are
# those of ddpg-B.yaml, td3-B.yaml and mo-td3-B.yaml: train those (one core each), copy their
# cell folders into this spec's --out, then `morlnav experiment` here with --force (the
# folder has no experiment.yaml yet) finds them finished and trains nothing.
name: B-one-machine
description: "DDPG, TD3 and MO-TD3 on B, 5 seeds x 4000 episodes, tuned, trained on one machine"
algorithms: [ddpg, td3, mo-td3]
stages: [B]
presets: [tuned]
seeds: [0, 1, 2, 3, 4]
episodes: 4000
