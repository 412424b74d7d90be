# Screen for issue 27: which reuse configuration gets more out of each environment step than PPO?
#
# Why this grid: Algorithm 1 read literally reuses data exactly as much as PPO (K samples per update),
# and training on the whole replay (sampling="all") learns fastest early, then narrows and diverges
# (reuse_long, ablations_short, DESIGN.md section 8). GePPO (Queeney et al., NeurIPS 2021, code
# jqueeney/geppo) pairs that geometry with two things our probe lacked: a clip range scaled by 2/(M+1)
# and a learning rate adapted from the measured total variation of each update. This grid adds the
# rate rule (lr_adaptation="tv", GePPO's: divide by 1.03 when TV > eps/2, multiply when TV < eps/4),
# and gives the same rule to SB3's PPO (ppo_matched), since the rule is not reuse.
#
# offppo_geppo_tv, GePPO's geometry on the paper's K = 1024: rollouts of n = 512 (B = 2 updates per
# PPO update), the last M = 3 rollouts each update (M = 2B - 1, uniform weights), sampling "all" (every
# stored transition in every update: nothing discarded, each sample in 3 updates), clip 0.2 * 2/(M+1)
# = 0.1, and GePPO's fixed number of minibatches: 1536 / 32 = 48 samples per minibatch (PPO's 32 of
# 32), so 320 gradient steps per update, twice PPO's per environment step.
#
# Decision rule, written before any run (2026-12-17):
# - Per run: "mean eval" is the mean of all evaluation returns over the 300k steps (31 evaluations),
#   "final" the mean of the last five. A run "collapses" if it diverges (TrainingDivergedError) or its
#   final is below half of its best evaluation.
# - A variant passes on an env if no seed collapses and its mean over seeds 0-2 of "mean eval" is
#   above both main/ppo's (the first 300k steps of main.yml's seeds 0-2, same settings) and
#   ppo_matched's on that env.
# - offppo_geppo_tv goes to the confirmation grid (reuse_confirm.yml) if it passes on at least 2 of the
#   3 envs. Otherwise the next factors (KL rule, ESS-aware staleness, a std trust region) are screened on
#   top of it, in that order, before anything is confirmed.
# - Three seeds cannot separate small effects: the screen only ranks; the confirmation decides.
#   python -m benchmarks.runner benchmarks/grids/reuse_screen.yml --jobs 2
# lr_adaptation_scope was added to the pins on 2026-12-18, after this grid's runs had started: their spec.json
# lacks it; they ran with "all", the only behaviour before the argument existed.
name: reuse_screen
description: >-
  Hopper-v4, Walker2d-v4 and HalfCheetah-v4 at 300k steps, seeds 0-2, the paper's settings otherwise.
  offppo_geppo_tv: GePPO's geometry (rollouts of 512, the whole 3-rollout replay each update, clip 0.1,
  48-sample minibatches) with GePPO's TV-adaptive learning rate. ppo_matched: SB3 PPO at the paper's
  settings with the same TV-adaptive learning rate (target eps/2 = 0.1). Reference: main/ppo (the first
  300k steps of main.yml's runs, same seeds).
hyperparams_dir: hyperparams
reference: {main: [ppo]}
envs: [Hopper-v4, Walker2d-v4, HalfCheetah-v4]
seeds: [0, 1, 2]
n_timesteps: 300000
eval_freq: 10000
n_eval_episodes: 5
checkpoint_freq: 50000
variants:
  # lr_target, lr_adaptation_factor, lr_bounds, log_std_change_limit and min_rollout_ess were added to the pins
  # after the first runs had started (2026-12-17): the spec.json of those runs lacks them; they ran with these same
  # values (the defaults; the last two did not exist yet, and null is "off").
  offppo_geppo_tv:
    algo: offppo
    hyperparams: offppo_paper
    overrides: {n_steps: 512, batch_size: 48, replay_rollouts: 3, sampling: all, segment_length: null, clip_range: 0.1, advantage: paper, weight_cap: null, advantage_normalization: unweighted, lr_adaptation: tv, lr_target: null, lr_adaptation_factor: null, lr_bounds: [1.0e-6, 1.0e-2], lr_adaptation_scope: all, log_std_change_limit: null, min_rollout_ess: null, log_std_samples: all}
  ppo_matched:
    algo: ppo_adaptive
    hyperparams: ppo
    overrides: {lr_adaptation: tv}
# The report's sample-efficiency ratio against main.yml's PPO at 1M steps (issue 27): a variant that reaches
# main/ppo's 1M return within this grid's 300k steps has a ratio of at least 3.3.
efficiency_target: main/ppo
