# Smoke test of the whole pipeline on MuJoCo (minutes, not a result): one seed, 20k steps.
#   python -m benchmarks.runner benchmarks/grids/smoke.yml --results /tmp/smoke && python -m benchmarks.report --results /tmp/smoke
name: smoke
description: >-
  Pipeline check only (20k steps, one seed): PPO and OffPolicyPPO as PPO (one-rollout replay, gae) at the
  paper's settings, and OffPolicyPPO with hyperparams/offppo.yml's entry (the recommended reuse configuration,
  the class defaults since 0.4: n_steps 512, batch 48, replay of 3 rollouts, sampling all, clip 0.1,
  lr_adaptation tv).
  Not evidence for or against the paper.
hyperparams_dir: hyperparams
envs: [Hopper-v4]
seeds: [0]
n_timesteps: 20000
eval_freq: 5000
n_eval_episodes: 3
checkpoint_freq: 5000
variants:
  ppo:
    algo: ppo
  offppo_as_ppo:
    algo: offppo
    hyperparams: offppo_paper
    overrides: {replay_rollouts: 1, sampling: uniform, segment_length: null, advantage: gae, weight_cap: null, advantage_normalization: unweighted, lr_adaptation: null, log_std_change_limit: null, min_rollout_ess: null, log_std_samples: all}
  offppo:
    algo: offppo
    hyperparams: offppo
