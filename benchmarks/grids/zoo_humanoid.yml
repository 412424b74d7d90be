# Issue 39, after zoo_confirm: Humanoid-v4 at the zoo's settings, 3M steps, seeds 0-2.
#
# ppo_zoo: rl-zoo3's own Humanoid-v4 PPO entry (installed rl_zoo3/hyperparams/ppo.yml, 2.9.2: VecNormalize, 256-256
# ReLU networks, log_std_init -2, ortho_init False, n_steps 512, batch 256, 5 epochs, gamma 0.95, lambda 0.9, tuned
# for 10M steps; here 3M). offppo_zoo_passes: the same entry through sb3_offppo.from_ppo_hyperparams' defaults
# since 0.5 (zoo_confirm's offppo_zoo_passes). Until 2026-12-21 23:07 UTC, before any run of this grid, the variant
# was offppo_zoo (zoo_screen's arguments, epochs per_update); zoo_confirm's held-out seeds replaced it as the default.
#
# Not part of zoo_confirm's rule (Humanoid was never in it): reported as measured, mean evaluation and final return
# IQM with CIs over the 3 seeds, and whether either walks (episode lengths of the last training episodes).
#   python -m benchmarks.runner benchmarks/grids/zoo_humanoid.yml --jobs 2
name: zoo_humanoid
description: >-
  Humanoid-v4, 3M steps, seeds 0-2: rl-zoo3's tuned PPO (ppo_zoo) against the same entry with reuse
  (offppo_zoo_passes, sb3_offppo.from_ppo_hyperparams' defaults: PPO's passes per sample).
hyperparams_dir: rl_zoo3
envs: [Humanoid-v4]
seeds: [0, 1, 2]
n_timesteps: 3000000
eval_freq: 10000
n_eval_episodes: 5
checkpoint_freq: 100000
variants:
  ppo_zoo:
    algo: ppo
    hyperparams: ppo
  offppo_zoo_passes:
    algo: offppo
    hyperparams: ppo
    from_ppo_hyperparams: {replay_rollouts: 3, minibatches: fixed_count, clip_scale: 1.0, lr_adaptation: null, advantage: gae, epochs: per_sample}
