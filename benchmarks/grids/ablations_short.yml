# The ablations of ablations.yml at the budget one 2-core working session affords: Hopper-v4 only,
# 100k steps, seeds 0-2 (about an hour with --jobs 2). Labelled "short" wherever reported; the full
# grid (ablations.yml: 300k steps, Hopper and Walker2d, seeds 0-4) grows across sessions.
#   python -m benchmarks.runner benchmarks/grids/ablations_short.yml --jobs 2
name: ablations_short
description: >-
  Short ablation (Hopper-v4, 100k steps, seeds 0-2), one factor at a time from offppo_base (replay of
  4 rollouts, uniformly drawn segments of n_steps, the paper's advantage, no weight cap), paper
  settings otherwise: replay size 1/2/4/8 rollouts, sampling uniform / newest_plus_uniform / all,
  advantage paper / gae, weight cap none / 2. PPO with the same settings for reference.
hyperparams_dir: hyperparams
envs: [Hopper-v4]
seeds: [0, 1, 2]
n_timesteps: 100000
eval_freq: 10000
n_eval_episodes: 5
checkpoint_freq: 25000
variants:
  offppo_base:
    algo: offppo
    hyperparams: offppo_paper
    overrides: &base {replay_rollouts: 4, sampling: uniform, segment_length: null, advantage: paper, weight_cap: null, advantage_normalization: unweighted, lr_adaptation: null, log_std_change_limit: null, min_rollout_ess: null, log_std_samples: all}
  offppo_replay1:
    algo: offppo
    hyperparams: offppo_paper
    overrides: {<<: *base, replay_rollouts: 1}
  offppo_replay2:
    algo: offppo
    hyperparams: offppo_paper
    overrides: {<<: *base, replay_rollouts: 2}
  offppo_replay8:
    algo: offppo
    hyperparams: offppo_paper
    overrides: {<<: *base, replay_rollouts: 8}
  offppo_newest_plus_uniform:
    algo: offppo
    hyperparams: offppo_paper
    overrides: {<<: *base, sampling: newest_plus_uniform}
  offppo_all:
    algo: offppo
    hyperparams: offppo_paper
    overrides: {<<: *base, sampling: all}
  offppo_gae:
    algo: offppo
    hyperparams: offppo_paper
    overrides: {<<: *base, advantage: gae}
  offppo_wcap2:
    algo: offppo
    hyperparams: offppo_paper
    overrides: {<<: *base, weight_cap: 2.0}
  ppo:
    algo: ppo
