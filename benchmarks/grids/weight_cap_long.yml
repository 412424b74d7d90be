# Does truncating w = pi_old/mu keep late updates near PPO's KL at the paper's 1M steps? (issue 4, ablations)
#
# Why this grid: on Walker2d-v4 (main.yml, seeds 0-4) OffPolicyPPO's per-update KL(pi_old || pi_new)
# grows to about twice PPO's late in training (median per update over 800k-1M steps: 0.09-0.34 against
# PPO's 0.06-0.15), as the policy's std shrinks to 0.12-0.22 and the behaviour weights spread: in four
# seeds 17-27% of those updates have an ESS under 0.5 and single weights reach 400-890. Eq. (12) multiplies
# each sample's clipped term by w, so one old sample with a large w can drive a whole minibatch's step.
# The paper's Theorem 1 bounds the KL at the objective's optimum, not per gradient step. IMPALA's
# truncation min(w, w_bar) bounds that step. ablations.yml varies weight_cap at 300k steps, mostly
# before the spread grows (from about 400k steps); this grid measures it where it grows. Compare with
# main.yml's offppo and ppo on Walker2d-v4 (same settings otherwise, same seeds).
#   python -m benchmarks.runner benchmarks/grids/weight_cap_long.yml --jobs 2 --seeds 0-4
name: weight_cap_long
description: >-
  Walker2d-v4 at 1M steps, the paper's settings and main.yml's pins for OffPolicyPPO (replay of 2
  rollouts, sampling uniform, K uniformly drawn samples per update, the paper's advantage, lr_adaptation
  null) with the behaviour weight truncated at
  2 and at 10. Reference rows main/offppo (no cap) and main/ppo: main.yml's runs on the same seeds.
hyperparams_dir: hyperparams
# The report shows these runs of main.yml beside this grid's (same task, settings and seeds).
reference: {main: [offppo, ppo]}
envs: [Walker2d-v4]
seeds: [0, 1, 2, 3, 4]
n_timesteps: 1000000
eval_freq: 10000
n_eval_episodes: 5
checkpoint_freq: 50000
variants:
  offppo_wcap2:
    algo: offppo
    hyperparams: offppo_paper
    overrides: &default {replay_rollouts: 2, sampling: uniform, segment_length: null, advantage: paper, weight_cap: 2.0, advantage_normalization: unweighted, lr_adaptation: null, log_std_change_limit: null, min_rollout_ess: null, log_std_samples: all}
  offppo_wcap10:
    algo: offppo
    hyperparams: offppo_paper
    overrides: {<<: *default, weight_cap: 10.0}
