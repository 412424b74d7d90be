# Ablations of what the paper leaves open (issue 4, run 2; DESIGN.md section 4), one factor at a
# time from a pinned base, so the results stay readable after OffPolicyPPO's defaults change.
#   python -m benchmarks.runner benchmarks/grids/ablations.yml --jobs 2
#
# The rule that decides OffPolicyPPO's defaults from this grid, written on 2026-12-15 before any of
# its runs existed (the class defaults then, 0.1's, came from ablations_short: replay of 2 rollouts,
# sampling "uniform", advantage "paper", no weight cap; 0.2 made sampling "stratified" the default and
# 0.4 the reuse configuration, so the rule sets no default now). Every OffPolicyPPO variant pins its
# choices on hyperparams/offppo_paper.yml: offppo_base's, below, with one factor changed. The measure is
# the IQM of the mean evaluation return over training, with its 95% bootstrap CI, over seeds 0-4
# (`python -m benchmarks.report`).
# - Replay size: 2 rollouts stays unless another size's CI lies wholly above offppo_replay2's on
#   both Hopper-v4 and Walker2d-v4.
# - Sampling, advantage and weight cap: each alternative is measured against offppo_base (the one
#   factor differs). It replaces the default only if its CI lies wholly above offppo_base's on both
#   tasks, and no run of it diverges.
# - A change that passes is adopted only after a 1M-step check on Hopper-v4 of main.yml's settings
#   with it, because sampling "all" led at 100k steps and then diverged at 1M.
# - Short of that, the defaults stay, and the report says which differences the intervals leave open.
name: ablations
description: >-
  One factor at a time from the base offppo_base (replay of 4 rollouts, uniformly drawn segments of
  n_steps, the paper's advantage, no weight cap), paper settings otherwise: replay size 1/2/4/8 rollouts,
  how updates draw from the replay (uniform / newest_plus_uniform / all), advantage (paper / gae),
  weight cap (none / 2 / 10). PPO with the same settings for reference. 300k steps, seeds 0-4.
hyperparams_dir: hyperparams
envs: [Hopper-v4, Walker2d-v4]
seeds: [0, 1, 2, 3, 4]
n_timesteps: 300000
eval_freq: 10000
n_eval_episodes: 5
checkpoint_freq: 50000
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
  offppo_wcap10:
    algo: offppo
    hyperparams: offppo_paper
    overrides: {<<: *base, weight_cap: 10.0}
  ppo:
    algo: ppo
