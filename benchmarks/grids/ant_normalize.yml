# Does normalising the observations and rewards (VecNormalize) get the PPO family above standing still on
# Ant-v4, and does OffPolicyPPO's gap to PPO there close? (issue 4; main/notes.md, Ant paragraph)
#
# Why this grid: Ant-v4 pays a healthy reward of 1 per step, so the untrained policy stands for 1000 steps
# and scores 991-1004 at step 0. At the paper's settings (no normalisation, main.yml, seeds 0-5)
# OffPolicyPPO's later evaluations pass that score 2 times in 600 and PPO's 76 times in 600, and 11 of the
# 12 runs end below it. Ant-v4's observations include unscaled velocities, and rl-zoo3's PPO entry for
# Ant-v4 sets `normalize: true` (its only change from SB3's defaults). This grid changes that one thing:
# the paper's settings (hyperparams/offppo_paper.yml) and main.yml's pins for OffPolicyPPO (a 2-rollout
# replay drawn uniformly: sampling "uniform", K = n_steps samples per update; the paper's advantage, no
# weight cap, no step-size rule), plus VecNormalize (observations and rewards,
# gamma 0.99; the evaluation env shares the training statistics and reports raw returns).
# Decision rule, written before any run:
#   - a variant "gets above standing still" if, in at least 4 of its 5 seeds, the final evaluation is
#     above that run's own step-0 score;
#   - OffPolicyPPO's gap to PPO "closes" if the mean-evaluation-return IQM of offppo_normalize lies
#     inside ppo_normalize's 95% CI (Final and Mean evaluation tables), where at main's settings it lies
#     below (seeds 0-5: 432 against 609 [557, 720]);
#   - main/offppo and main/ppo (same seeds, no normalisation) are the reference rows; Mann-Whitney U
#     (two-sided) of the five final returns against them says how clear a change is.
# The result does not change main.yml, which keeps the paper's settings.
#   python -m benchmarks.runner benchmarks/grids/ant_normalize.yml --jobs 2
name: ant_normalize
description: >-
  Ant-v4 at 1M steps, the paper's settings plus VecNormalize (observations and rewards), for OffPolicyPPO
  (main.yml's pins: replay of 2 rollouts, sampling uniform, K uniformly drawn samples per update, the
  paper's advantage, no weight cap, lr_adaptation null) and SB3 PPO. Reference rows main/offppo and
  main/ppo: the same settings without normalisation, on the same seeds.
hyperparams_dir: hyperparams
reference: {main: [offppo, ppo]}
envs: [Ant-v4]
seeds: [0, 1, 2, 3, 4]
n_timesteps: 1000000
eval_freq: 10000
n_eval_episodes: 5
checkpoint_freq: 50000
variants:
  offppo_normalize:
    algo: offppo
    hyperparams: offppo_paper
    # Pinned as in main.yml, so a later change of a default cannot mix into these runs.
    overrides: {normalize: true, replay_rollouts: 2, sampling: uniform, segment_length: null, advantage: paper, weight_cap: null, advantage_normalization: unweighted, lr_adaptation: null, log_std_change_limit: null, min_rollout_ess: null, log_std_samples: all}
  ppo_normalize:
    algo: ppo
    overrides: {normalize: true}
