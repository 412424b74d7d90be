# Issue 27, after reuse_confirm: why does offppo_reuse level off late? Its TV rule shrinks SB3's one learning
# rate, for the policy and the value function together, to 1.4e-5-3.5e-5 by 1M on every task (reuse_confirm's
# notes), and on Hopper-v4 (final return behind both PPO baselines) and HalfCheetah-v4 (three seeds level off at
# 1550-1750) the return stops rising while the rate decays. Two candidates, one factor each on top of
# reuse_confirm's offppo_reuse, unchanged otherwise:
# - offppo_value_lr: the rule scales only the policy's rate; the value function keeps the schedule's 3e-4
#   (lr_adaptation_scope: policy), as GePPO's critic does (jqueeney/geppo GePPO._ac_setup: critic_lr 3e-4, only
#   actor_optimizer's rate adapts).
# - offppo_lr_floor: the rule's lower bound at 1e-4, a third of the base rate (lr_bounds [1e-4, 1e-2]; PPO with
#   the same rule, ppo_matched, ends at 4.4e-5-1.2e-4).
# Reference: reuse_confirm's offppo_reuse and ppo_matched (seeds 0-2 are this grid's seeds), at 1M steps.
#
# Decision rule, written before any run (2026-12-18). Over seeds 0-2, against reuse_confirm's offppo_reuse
# seeds 0-2, per task; "final return" is the mean of a seed's last five evaluations:
# - Stability: no run of the variant diverges.
# - Late learning: its mean final return over the three seeds is above offppo_reuse's on both tasks.
# - Early learning kept: its mean evaluation return (mean of each seed's 101 evaluations, averaged over the
#   seeds) is at most 5% below offppo_reuse's on either task.
# A variant that meets all three is promising and goes to a confirmation on the five tasks, seeds 0-4 (a new
# grid, with its own rule); if both do, the larger sum over the two tasks of the relative final-return gain goes
# first. A variant that fails is reported as measured, and the notes say which candidate cause it rules out.
# Three seeds screen; no default changes from this grid alone.
#   python -m benchmarks.runner benchmarks/grids/late_lr.yml --jobs 2 --stop-after-minutes M
name: late_lr
description: >-
  Hopper-v4 and HalfCheetah-v4 at 1M steps, seeds 0-2: reuse_confirm's offppo_reuse with the step-size rule on
  the policy's rate only (offppo_value_lr) or with a 1e-4 floor on the rate (offppo_lr_floor). Reference:
  reuse_confirm's offppo_reuse and ppo_matched.
hyperparams_dir: hyperparams
reference: {reuse_confirm: [offppo_reuse, ppo_matched]}
efficiency_target: main/ppo
envs: [Hopper-v4, HalfCheetah-v4]
seeds: [0, 1, 2]
n_timesteps: 1000000
eval_freq: 10000
n_eval_episodes: 5
checkpoint_freq: 50000
variants:
  offppo_value_lr:
    algo: offppo
    hyperparams: offppo_paper
    overrides: {n_steps: 512, batch_size: 48, replay_rollouts: 3, sampling: all, segment_length: null, clip_range: 0.1, advantage: paper, weight_cap: null, advantage_normalization: unweighted, lr_adaptation: tv, lr_target: null, lr_adaptation_factor: null, lr_bounds: [1.0e-6, 1.0e-2], lr_adaptation_scope: policy, log_std_change_limit: null, min_rollout_ess: null, log_std_samples: all}
  offppo_lr_floor:
    algo: offppo
    hyperparams: offppo_paper
    overrides: {n_steps: 512, batch_size: 48, replay_rollouts: 3, sampling: all, segment_length: null, clip_range: 0.1, advantage: paper, weight_cap: null, advantage_normalization: unweighted, lr_adaptation: tv, lr_target: null, lr_adaptation_factor: null, lr_bounds: [1.0e-4, 1.0e-2], lr_adaptation_scope: all, log_std_change_limit: null, min_rollout_ess: null, log_std_samples: all}
