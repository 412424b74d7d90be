# Sanity check (issue 4, run 1): OffPolicyPPO whose replay holds exactly one rollout, drawn whole,
# with the GAE advantage, is PPO (DESIGN.md section 2: w == 1). Its curves must match SB3 PPO with
# the same settings within seed noise before any compute goes to the other grids.
#   python -m benchmarks.runner benchmarks/grids/sanity.yml --jobs 2
name: sanity
description: >-
  OffPolicyPPO with a one-rollout replay (replay_rollouts 1, sampling uniform, segment_length = n_steps,
  advantage gae) against SB3 PPO, both with the paper's settings from hyperparams/{offppo,ppo}.yml.
  The two should give the same curves within seed noise.
hyperparams_dir: hyperparams
envs: [Hopper-v4, HalfCheetah-v4]
seeds: [0, 1, 2, 3, 4]
n_timesteps: 300000
eval_freq: 10000
n_eval_episodes: 5
checkpoint_freq: 50000
variants:
  ppo:
    algo: ppo
  offppo_as_ppo:
    algo: offppo
    hyperparams: offppo_paper
    overrides: {replay_rollouts: 1, sampling: uniform, segment_length: null, advantage: gae, weight_cap: null, advantage_normalization: unweighted, lr_adaptation: null, log_std_change_limit: null, min_rollout_ess: null, log_std_samples: all}
