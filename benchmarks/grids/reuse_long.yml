# Does an update that reuses data stay stable at the paper's 1M-step budget? (issue 4, ablations)
#
# Why this grid: with sampling="uniform" an update draws K = n_steps samples from the replay and
# each rollout adds K, so every transition is used in exactly one update in expectation, whatever
# the replay size -- PPO's data reuse, with part of each batch older (README, "Defaults").
# sampling="all" trains on the whole replay, so a transition is used in `replay_rollouts` updates:
# that is where reuse of old data can buy sample efficiency. With a 4-rollout replay it learnt
# fastest at 100k steps (ablations_short) and diverged at 320k steps of a 1M run
# (ablations_short/evidence_all_diverges). This grid asks whether less reuse (2 rollouts) or
# PPO's early stop on the KL (target_kl) keeps it stable. Compare with main.yml's offppo and ppo
# on Hopper-v4 (same settings otherwise, same seeds).
#   python -m benchmarks.runner benchmarks/grids/reuse_long.yml --jobs 2 --seeds 0-1
name: reuse_long
description: >-
  Hopper-v4 at 1M steps, the paper's settings, OffPolicyPPO training on its whole replay each update
  (sampling all): replay of 2 rollouts (each transition in 2 updates, 2x PPO's gradient steps), and a
  replay of 4 rollouts with target_kl 0.02 (PPO's early stop). Reference rows main/offppo (uniform,
  2 rollouts) and main/ppo: main.yml's runs on the same seeds.
hyperparams_dir: hyperparams
# The report shows these runs of main.yml beside this grid's (same task, settings and seeds).
reference: {main: [offppo, ppo]}
envs: [Hopper-v4]
seeds: [0, 1, 2, 3, 4]
n_timesteps: 1000000
eval_freq: 10000
n_eval_episodes: 5
checkpoint_freq: 50000
variants:
  offppo_all_replay2:
    algo: offppo
    hyperparams: offppo_paper
    overrides: &all {replay_rollouts: 2, sampling: all, segment_length: null, advantage: paper, weight_cap: null, advantage_normalization: unweighted, lr_adaptation: null, log_std_change_limit: null, min_rollout_ess: null, log_std_samples: all}
  offppo_all_replay4_kl002:
    algo: offppo
    hyperparams: offppo_paper
    overrides: {<<: *all, replay_rollouts: 4, target_kl: 0.02}
