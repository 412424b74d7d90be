# Does the policy narrow more as the replayed data gets older? (issue 4; narrowing_cause notes)
#
# Why this grid: narrowing_cause.yml showed that the 2-rollout replay, not the paper's advantage, narrows
# OffPolicyPPO's policy on HalfCheetah-v4 at 1M steps: with fresh data only (replay_rollouts 1) the median
# final std is 0.153 (PPO 0.164), with main.yml's 2 rollouts 0.109 (main/offppo). This grid asks
# whether the effect grows with the data's age at a fixed advantage and a fixed amount of data per
# update: a replay of 4 rollouts, drawn uniformly, K = n_steps samples per update (each transition is
# still drawn in one update on average over its stay, but up to 3 rollouts old, so the weights spread further).
# Decision rule, written before any run: the narrowing "grows with age" if the median final std of
# offppo_replay4 is below main/offppo's median (0.109); if it lies between 0.109 and
# narrowing_cause/offppo_replay1_paper's median (0.153), age beyond one rollout does not deepen it.
# Above 0.153 the 4-rollout replay would not narrow at all, against narrowing_cause's finding.
# Mann-Whitney U (two-sided) against main/offppo's five final stds says how clear either is.
#   python -m benchmarks.runner benchmarks/grids/narrowing_age.yml --jobs 2
name: narrowing_age
description: >-
  HalfCheetah-v4 at 1M steps, the paper's settings. OffPolicyPPO with a 4-rollout replay drawn uniformly
  (K = n_steps samples per update) and the paper's advantage. Reference rows: main/offppo (2 rollouts),
  narrowing_cause/offppo_replay1_paper (1 rollout, fresh data) and main/ppo. Read the final std of
  "Every seed".
hyperparams_dir: hyperparams
reference: {main: [offppo, ppo], narrowing_cause: [offppo_replay1_paper]}
envs: [HalfCheetah-v4]
seeds: [0, 1, 2, 3, 4]
n_timesteps: 1000000
eval_freq: 10000
n_eval_episodes: 5
checkpoint_freq: 50000
variants:
  offppo_replay4:
    algo: offppo
    hyperparams: offppo_paper
    # Pinned as in main.yml, so a later change of a default cannot mix into these runs.
    overrides: {replay_rollouts: 4, sampling: uniform, segment_length: null, advantage: paper, weight_cap: null, advantage_normalization: unweighted, lr_adaptation: null, log_std_change_limit: null, min_rollout_ess: null, log_std_samples: all}
