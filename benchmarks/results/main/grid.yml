# The main comparison (issue 4, run 3): the paper's Table 1 and Figures 1-3 on MuJoCo v4.
# OffPolicyPPO and PPO at the paper's 1M steps with 10 seeds (the paper's "best 3 of 10" needs 10;
# run seeds 0-4 first: --seeds 0-4). SAC and TD3 run at 60 steps/s here, so a reduced budget and
# 3 seeds, labelled as such in the report.
#   python -m benchmarks.runner benchmarks/grids/main.yml --jobs 2 --variants offppo,ppo --seeds 0-4
#   python -m benchmarks.runner benchmarks/grids/main.yml --jobs 2 --variants sac,td3 --stop-after-minutes 90
name: main
paper_table: true
description: >-
  OffPolicyPPO (hyperparams/offppo_paper.yml; replay of 2 rollouts, K uniformly drawn samples per update, the paper's advantage, no weight cap) and SB3 PPO with the same settings
  (hyperparams/ppo.yml) at 1M steps; SAC and TD3 (hyperparams/{sac,td3}.yml, rl-zoo3's MuJoCo settings)
  at a reduced 300k-step budget with 3 seeds.
hyperparams_dir: hyperparams
envs: [Swimmer-v4, Hopper-v4, HalfCheetah-v4, Walker2d-v4, Ant-v4]
seeds: "0-9"
n_timesteps: 1000000
eval_freq: 10000
n_eval_episodes: 5
checkpoint_freq: 50000
variants:
  offppo:
    algo: offppo
    hyperparams: offppo_paper
    # Pinned, not left to the class defaults, so a later change of a default cannot mix into
    # runs already made; these were 0.1's class defaults, chosen by ablations_short.yml (0.2 made sampling
    # 'stratified' the default, and offppo_paper.yml pins that; these overrides keep 'uniform').
    # advantage_normalization was added to the pins on 2026-12-16: the spec.json of runs before lacks
    # the key, and they ran with the same 'unweighted' (the class default since the parameter exists).
    overrides: {replay_rollouts: 2, sampling: uniform, segment_length: null, advantage: paper, weight_cap: null, advantage_normalization: unweighted, lr_adaptation: null, log_std_change_limit: null, min_rollout_ess: null, log_std_samples: all}
  ppo:
    algo: ppo
  sac:
    algo: sac
    seeds: [0, 1, 2]
    n_timesteps: 300000
    checkpoint_freq: 20000
  td3:
    algo: td3
    seeds: [0, 1, 2]
    n_timesteps: 300000
    checkpoint_freq: 20000
