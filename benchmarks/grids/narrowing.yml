# Why does OffPolicyPPO's policy narrow faster than PPO's? (issue 4; main grid notes)
#
# Why this grid: on Walker2d-v4 and HalfCheetah-v4 (main.yml, seeds 0-4) OffPolicyPPO's late per-update
# KL(pi_old || pi_new) is 2-6x PPO's, and across runs it follows the policy's std (rank correlation
# -0.97 over 14 Walker2d runs, -0.94 over 10 HalfCheetah runs): OffPolicyPPO's std ends at 0.06-0.16,
# PPO's at 0.15-0.28. A weight cap of 2 or 10 does not stop it (weight_cap_long.yml). The narrowing
# comes with old data: at 100k steps on Hopper-v4 (ablations_short.yml) replays of 1-4 rollouts end
# near PPO's std (0.70-0.88 against 0.68-0.85), 8 rollouts at 0.51-0.58 and training on the whole
# replay at 0.38-0.43.
# HalfCheetah-v4 shows the gap earliest (std at 300k: 0.17-0.21 against PPO's 0.25-0.33), so this grid
# runs there at 300k steps. First suspect, the cheapest to rule in or out: SB3's per-minibatch advantage
# normalisation, which uses the unweighted mean and std of a minibatch that mixes fresh and old
# samples. Eq. (12) weights each sample by w, so that normalisation leaves sum w A over a minibatch
# non-zero: a constant part of the step that raises the likelihood of the minibatch's own actions (PPO's
# normalisation makes sum A zero). offppo_weighted_norm centres on the w-weighted mean instead
# (advantage_normalization="weighted"). offppo and ppo repeat main.yml's first 300k steps (same seeds
# and settings), a determinism check as well as the reference.
#   python -m benchmarks.runner benchmarks/grids/narrowing.yml --jobs 2
name: narrowing
description: >-
  HalfCheetah-v4 at 300k steps, the paper's settings and, for OffPolicyPPO, main.yml's pins (replay of
  2 rollouts, sampling uniform, K uniformly drawn samples per update, the paper's advantage, no weight
  cap, lr_adaptation null), with and without the
  per-minibatch advantage normalisation (normalize_advantage), for OffPolicyPPO and for PPO, and
  OffPolicyPPO with the advantages centred on their w-weighted mean (advantage_normalization weighted).
  Read the final std and the KL columns of "Every seed".
hyperparams_dir: hyperparams
envs: [HalfCheetah-v4]
seeds: [0, 1, 2]
n_timesteps: 300000
eval_freq: 10000
n_eval_episodes: 5
checkpoint_freq: 50000
variants:
  offppo:
    algo: offppo
    hyperparams: offppo_paper
    # Pinned as in main.yml, so a later change of a default cannot mix into these runs.
    overrides: &default {replay_rollouts: 2, sampling: uniform, segment_length: null, advantage: paper, weight_cap: null, advantage_normalization: unweighted, lr_adaptation: null, log_std_change_limit: null, min_rollout_ess: null, log_std_samples: all}
  offppo_no_adv_norm:
    algo: offppo
    hyperparams: offppo_paper
    overrides: {<<: *default, normalize_advantage: false}
  offppo_weighted_norm:
    algo: offppo
    hyperparams: offppo_paper
    overrides: {<<: *default, advantage_normalization: weighted, lr_adaptation: null, log_std_change_limit: null, min_rollout_ess: null, log_std_samples: all}
  ppo:
    algo: ppo
  ppo_no_adv_norm:
    algo: ppo
    overrides: {normalize_advantage: false}
