# Our settings, chosen by measured runs (docs/TUNING.md records them).
# `common` holds the settings every algorithm has; each algorithm's section its own.
common:
  agent:
    hidden: [128, 128]
    batch_size: 128
    buffer_size: 200000
    gamma: 0.99
    lr: 0.001
    weight_decay: 0.0
    max_grad_norm: 10.0
    warmup_steps: 5000
    train_every: 4  # with gradient_steps: 1/4 update per collected transition
    gradient_steps: 1
    reward_scale: 0.01
  train:
    num_envs: 16  # environments per seed, stepped together
dqn:
  agent:
    lr: 0.0003
    dqn_loss: huber
    double_dqn: true
    target_update_every: 1000
    eps_start: 1.0
    eps_decay: 0.9998
    eps_end: 0.05
ddpg:
  agent:
    tau: 0.005
    actor_lr: 0.0001
    critic_loss: mse
    exploration: gaussian
    noise_sigma: 0.2
    # 5-step returns, not 1 (2026-12-23, 5 seeds x 4000 episodes per stage, against `tuned` on the
    # same CPU model the day before): suite success 97.2% against 91.4% on B, 92.4% against
    # 92.6% on A, at 21% and 4% fewer steps (BENCHMARKS.md).
    n_step: 5
td3:
  agent:
    # 3e-4, not 1e-3 (2026-12-22, 5 seeds x 4000 episodes on each stage, one machine):
    # suite success 92.8% against 89.6% on B and 91.0% against 88.0% on A, fewer collisions
    # and less steering on both (BENCHMARKS.md). MO-TD3 has had it since 2026-12-21.
    lr: 0.0003
    tau: 0.005
    critic_loss: mse
    exploration: gaussian
    noise_sigma: 0.2
    target_noise: 0.2
    target_noise_clip: 0.5
    policy_delay: 2
    # 3-step returns, not 1 (2026-12-23, 5 seeds x 4000 episodes per stage, against `tuned` on the
    # same CPU model the day before): suite success 97.4% against 92.2% on B and 95.4% against
    # 87.8% on A, mover collisions 2.4% against 7.8% on B; 5 steps gave 96.2% and 93.2%
    # (BENCHMARKS.md).
    n_step: 3
# Multi-objective: the settings of the algorithm each extends (above), then these.
mo-td3:
  agent:
    relabel_weights: 2
    # 3e-4 (now TD3's too; before, TD3's 1e-3): 2026-12-21, B, 5 seeds x 4000 episodes:
    # hypervolume 0.77 against 0.72, the safety sweep's collisions falling 11.2% -> 4.4-4.8%
    # (Spearman -0.90 against -0.03), smoothness |dw| 0.43 against 0.66-0.73 rad/s; A likewise.
    lr: 0.0003
    # TD3's 3-step returns, each relabelled copy's cut where the target actor under its own
    # preference parts from the stored actions (n_step_preferences: matched, from 2026-12-24;
    # 5 seeds x 4000 episodes per stage on one machine, against the one-step cells there):
    # B: the safety-heavy point 98.6% success, 1.4% collisions (one-step 95.2%, 4.8%), the
    # dominance margins against TD3 / DDPG +0.002 / +0.000 (-0.010 / -0.017), hypervolume
    # 0.784 (0.767), the sweep 7.2 -> 2.4% (11.2 -> 4.8%) but flat from weight 0.4 (Spearman
    # -0.55 against -0.90); A: margins +0.002 / +0.001 (-0.016 / -0.012), safety-heavy 5.4%
    # (8.6%), Spearman -0.68 (-0.09); 21% (B) and 19% (A) fewer steps (BENCHMARKS.md).
    # Uncut n-step returns (all) and n-step returns under the behaviour preference alone
    # (behaviour) broke the safety sweep (2026-12-23/24). At ten seeds (2026-12-24): safety-heavy 1.8% on B, the A
    # sweep in order (Spearman -0.93); 2x256 networks not kept (B sweep -0.46, safety-heavy 3.5%).
    # At fifteen seeds (2026-12-25): safety-heavy 2.2% on B, 5.7% on A; Spearman -0.71 (B), -0.66 (A).
    n_step: 3
    n_step_preferences: matched
  train:
    pareto_every: 100
mo-ddpg:
  agent:
    relabel_weights: 2
    # DDPG's 5-step returns, under the behaviour preference alone (2026-12-23, B, 5 seeds x
    # 4000 episodes, against one-step the day before on the same CPU model): hypervolume
    # 0.777 against 0.695, the safety-heavy point 95.4% success and 4.6% collisions against
    # 68.8% and 19.4%, the safety sweep no longer inverted (Spearman -0.23 against +0.83),
    # at 24% fewer steps (BENCHMARKS.md).
    n_step: 5
    n_step_preferences: behaviour
  train:
    pareto_every: 100
envelope-dqn:
  agent:
    # 2, not 4: the envelope's max over fewer preferences; 5 seeds x 4000 episodes on B gave
    # hypervolume 0.64 against 0.29 and 84% balanced success against 21% (BENCHMARKS.md).
    relabel_weights: 2
    # 1e-4, not DQN's 3e-4: with the larger step the critic loss climbed once the homotopy
    # reached the scalarised target and training success fell (A: 37-64% at 4000 episodes);
    # 5 seeds x 4000 episodes, hypervolume 0.64 against 0.60 (A), 0.70 against 0.64 (B).
    lr: 0.0001
    homotopy_steps: 100000
  train:
    pareto_every: 100
