# An MO-TD3 study on stage B, scored by the hypervolume of its front, at `tuned`'s compute
# (2x128 networks, batch 128, 16 environments per seed, 1/4 update per collected transition):
# what the multi-objective knobs do -- the exploration noise (smoothness is the objective the
# front loses), the preferences each transition is trained under and how extreme they are
# drawn, the preference's conditioning, where a 3-step return is cut, and the learning rate.
# `morlnav tune --algo mo-td3 --stage B --objective hypervolume --space benchmarks/specs/mo-td3-B-space.yaml
#  --trials 12 --seeds 3 --startup 4 --baseline --parallel 1 --out studies/mo-td3-B-hv` (docs/TUNING.md).
agent.noise_sigma: {low: 0.1, high: 0.3}
agent.relabel_weights: {choices: [1, 2, 4]}
agent.preference_alpha: {low: 0.3, high: 1.0, log: true}  # below 1: more extreme preferences
agent.conditioning: {choices: [concat, film]}
agent.n_step_tolerance: {low: 0.25, high: 1.0}  # the matched cut's tolerance (tuned: 0.5)
agent.lr: {low: 1.5e-4, high: 1.0e-3, log: true}
