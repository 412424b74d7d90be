# Does centring the advantages on their w-weighted mean keep OffPolicyPPO's policy from narrowing at
# the paper's 1M steps, and what does it do to the return? (issue 4; decides advantage_normalization's
# default)
#
# Why this grid: on Walker2d-v4 and HalfCheetah-v4 (main.yml, seeds 0-4) OffPolicyPPO's std ends at
# 0.06-0.16 against PPO's 0.15-0.28, and its late per-update KL is 2-6x PPO's. narrowing.yml
# (HalfCheetah-v4, 300k, seeds 0-2) found that advantage_normalization="weighted" (sum w A = 0 per
# minibatch, as eq. (12) weights each sample by w) kept the std at 0.21-0.31 against 0.18-0.21 with
# SB3's plain mean, and the KL near PPO's. Returns at 300k did not separate. This grid measures it at
# the full budget, on the same seeds as main.yml, so main/offppo (plain mean) and main/ppo are the
# reference rows. Ant-v4 (added in session 12) is where main.yml's narrowing is strongest: std 0.04-0.05
# against PPO's 0.09-0.11, late KL 0.61-1.41 against 0.18-0.28, and the final return IQM 197 against 730.
#   python -m benchmarks.runner benchmarks/grids/weighted_norm_long.yml --jobs 2
name: weighted_norm_long
description: >-
  HalfCheetah-v4, Walker2d-v4 and Ant-v4 at 1M steps, the paper's settings and main.yml's pins for
  OffPolicyPPO (replay of 2 rollouts, sampling uniform, K uniformly drawn samples per update, the paper's
  advantage, no weight cap, lr_adaptation null) with the
  advantages centred on their w-weighted mean (advantage_normalization weighted). Reference rows
  main/offppo (SB3's plain mean) and main/ppo: main.yml's runs on the same seeds.
hyperparams_dir: hyperparams
reference: {main: [offppo, ppo]}
envs: [HalfCheetah-v4, Walker2d-v4, Ant-v4]
seeds: [0, 1, 2, 3, 4]
n_timesteps: 1000000
eval_freq: 10000
n_eval_episodes: 5
checkpoint_freq: 50000
variants:
  offppo_weighted_norm:
    algo: offppo
    hyperparams: offppo_paper
    # Pinned as in main.yml, so a later change of a default cannot mix into these runs.
    overrides: {replay_rollouts: 2, sampling: uniform, segment_length: null, advantage: paper, weight_cap: null, advantage_normalization: weighted, lr_adaptation: null, log_std_change_limit: null, min_rollout_ess: null, log_std_samples: all}
