# Is it the replay or the paper's advantage that narrows OffPolicyPPO's policy? (issue 4; main grid notes)
#
# Why this grid: OffPolicyPPO with main.yml's pins (replay of 2 rollouts drawn uniformly, the paper's
# advantage r + gamma v_{t+1} - V(s)) ends with a narrower policy than PPO on HalfCheetah, Walker2d and Ant at 1M
# steps; on HalfCheetah-v4 the final std is 0.06-0.12 against PPO's 0.15-0.25 (seeds 0-4, no overlap).
# Two suspects are ruled out: a weight cap of 2 keeps the ESS at 0.5 or more in 98-100% of late updates
# and the policy still narrows (weight_cap_long.yml, Walker2d-v4), and the w-weighted advantage centre narrows it
# less but not to PPO's width (weighted_norm_long.yml). main.yml's pins differ from PPO in two ways at once:
# half of each update's data is one rollout older, and the advantage is the paper's, not GAE's. This grid
# separates them. With a one-rollout replay and advantage gae OffPolicyPPO is PPO (sanity.yml), so:
#   offppo_replay1_paper: fresh data only, the paper's advantage. Narrows like main/offppo -> the advantage.
#   offppo_replay2_gae: main.yml's 2-rollout replay, advantage gae. Narrows like main/offppo -> the replay.
# Decision rule, written before any run: a variant "narrows" if the median final std of its seeds is
# nearer (on a log scale) to main/offppo's median (0.109) than to main/ppo's (0.164).
#   python -m benchmarks.runner benchmarks/grids/narrowing_cause.yml --jobs 2
name: narrowing_cause
description: >-
  HalfCheetah-v4 at 1M steps, the paper's settings. OffPolicyPPO with fresh data only and the paper's
  advantage (replay_rollouts 1, advantage paper), and with main.yml's 2-rollout replay and the GAE-like
  advantage (replay_rollouts 2, advantage gae); both sampling uniform (K = n_steps samples per update), no
  weight cap, lr_adaptation null. Reference rows main/offppo (2 rollouts, paper advantage)
  and main/ppo. Read the final std of "Every seed".
hyperparams_dir: hyperparams
reference: {main: [offppo, ppo]}
envs: [HalfCheetah-v4]
seeds: [0, 1, 2, 3, 4]
n_timesteps: 1000000
eval_freq: 10000
n_eval_episodes: 5
checkpoint_freq: 50000
variants:
  offppo_replay1_paper:
    algo: offppo
    hyperparams: offppo_paper
    # Pinned as in main.yml, so a later change of a default cannot mix into these runs.
    overrides: &pinned {replay_rollouts: 1, sampling: uniform, segment_length: null, advantage: paper, weight_cap: null, advantage_normalization: unweighted, lr_adaptation: null, log_std_change_limit: null, min_rollout_ess: null, log_std_samples: all}
  offppo_replay2_gae:
    algo: offppo
    hyperparams: offppo_paper
    overrides: {<<: *pinned, replay_rollouts: 2, advantage: gae}
