# Humanoid-v4 at the paper's 10M steps: beyond a 2-core machine (about 4 hours per PPO-family run
# and seed at best). The command for a machine that has the cores:
#   python -m benchmarks.runner benchmarks/grids/humanoid.yml --jobs 10
name: humanoid
paper_table: true
description: >-
  OffPolicyPPO and PPO on Humanoid-v4 at the paper's 10M steps (hyperparams/{offppo_paper,ppo}.yml;
  OffPolicyPPO with main.yml's pins: replay of 2 rollouts, sampling uniform, the paper's advantage, no
  weight cap, lr_adaptation null), seeds 0-9.
hyperparams_dir: hyperparams
envs: [Humanoid-v4]
seeds: "0-9"
n_timesteps: 10000000
eval_freq: 50000
n_eval_episodes: 5
checkpoint_freq: 200000
variants:
  offppo:
    algo: offppo
    hyperparams: offppo_paper
    overrides: {replay_rollouts: 2, sampling: uniform, segment_length: null, advantage: paper, weight_cap: null, advantage_normalization: unweighted, lr_adaptation: null, log_std_change_limit: null, min_rollout_ess: null, log_std_samples: all}
  ppo:
    algo: ppo
