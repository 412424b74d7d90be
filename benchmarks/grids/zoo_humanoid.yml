# Issue 39, after zoo_confirm: Humanoid-v4 at the zoo's settings, 3M steps, seeds 0-2.
#
# ppo_zoo: rl-zoo3's own Humanoid-v4 PPO entry (installed rl_zoo3/hyperparams/ppo.yml, 2.9.2: VecNormalize, 256-256
# ReLU networks, log_std_init -2, ortho_init False, n_steps 512, batch 256, 5 epochs, gamma 0.95, lambda 0.9, tuned
# for 10M steps; here 3M). offppo_zoo: the same entry through sb3_offppo.from_ppo_hyperparams with the arguments
# zoo_screen chose (the same as zoo_confirm's offppo_zoo), added with them before its first run.
#
# Not part of zoo_confirm's rule (Humanoid was never in it): reported as measured, mean evaluation and final return
# IQM with CIs over the 3 seeds, and whether either walks (episode lengths of the last training episodes).
#   python -m benchmarks.runner benchmarks/grids/zoo_humanoid.yml --jobs 2
name: zoo_humanoid
description: >-
  Humanoid-v4, 3M steps, seeds 0-2: rl-zoo3's tuned PPO (ppo_zoo) against the same entry with reuse (offppo_zoo,
  sb3_offppo.from_ppo_hyperparams with zoo_screen's choice).
hyperparams_dir: rl_zoo3
envs: [Humanoid-v4]
seeds: [0, 1, 2]
n_timesteps: 3000000
eval_freq: 10000
n_eval_episodes: 5
checkpoint_freq: 100000
# epochs: per_update, pinned below when from_ppo_hyperparams' default became per_sample (zoo_confirm.yml's second
# amendment): the value these variants always had, so their resolved hyperparameters and runs are unchanged.
variants:
  ppo_zoo:
    algo: ppo
    hyperparams: ppo
  # zoo_screen's choice (decided 2026-12-21 by its rule: offppo_zoo_gae, passes on 3 of 3 tasks, geometric mean of
  # the mean-evaluation ratios 1.298 against fullclip's 1.135 and geppo's 0.943), added before its first run here.
  offppo_zoo:
    algo: offppo
    hyperparams: ppo
    from_ppo_hyperparams: {replay_rollouts: 3, minibatches: fixed_count, clip_scale: 1.0, lr_adaptation: null, advantage: gae, epochs: per_update}
