# OffPolicyPPO hyperparameters in the RL Zoo's format (rl-zoo3 2.9), used by default for
# `python train.py --algo offppo` (and `offppo-train`) unless `-conf` names another file.
#
# Keys are OffPolicyPPO's constructor arguments plus the zoo's own (n_timesteps, n_envs,
# policy, policy_kwargs, normalize, env_wrapper, ...). The zoo turns learning_rate, clip_range
# and clip_range_vf into schedules (a number: constant, "lin_<x>": linear decay from x); every
# other key stays a plain number. Integer arguments (n_steps, batch_size, n_epochs, buffer_size,
# segment_length) must be written as integers, not !!float.
# One extra key of the zoo integration: `replay_rollouts: k` sets
# buffer_size = k * n_steps * n_envs (the replay capacity in rollouts).

# Envs without an entry below (the zoo's convention): OffPolicyPPO's own defaults, which since 0.4 are the
# recommended reuse configuration below (for as many envs as the zoo runs).
default:
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'

# === MuJoCo: the recommended reuse configuration ===
# benchmarks/grids/reuse_confirm.yml's `offppo_reuse`, chosen by reuse_screen.yml and confirmed at 1M steps on
# the five tasks below (v4), 5 seeds, against SB3 PPO with and without the same step-size rule
# (benchmarks/results/reuse_confirm/notes.md, REPORT.md). It is the paper's settings (offppo_paper.yml) with
# GePPO's reuse geometry (Queeney et al., NeurIPS 2021): rollouts of 512 steps, a replay of the last 3
# rollouts, every stored sample in every update (sampling 'all'), the clip range 0.1 (PPO's 0.2 scaled by
# 2 / (R + 1) with R = 3 rollouts) and 48-sample minibatches; and GePPO's step-size rule on the measured total
# variation (lr_adaptation 'tv': the learning rate shrinks when an update moves the policy more than
# clip_range / 2). Every OffPolicyPPO choice is pinned so that a later class default cannot change it.
# The v5 tasks get the same settings (not benchmarked). Humanoid: the same settings; its 3M-step check
# against PPO is benchmarks/grids/reuse_humanoid.yml.
Hopper-v4: &mujoco-reuse
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  n_envs: 1
  n_steps: 512
  batch_size: 48
  n_epochs: 10
  learning_rate: !!float 3e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.1
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.Tanh)"
  replay_rollouts: 3
  sampling: 'all'
  segment_length: null
  advantage: 'paper'
  weight_cap: null
  advantage_normalization: 'unweighted'
  lr_adaptation: 'tv'
  lr_target: null
  lr_adaptation_factor: null
  lr_bounds: [!!float 1e-6, !!float 1e-2]
  lr_adaptation_scope: 'all'
  log_std_change_limit: null
  log_std_samples: 'all'
  min_rollout_ess: null

Swimmer-v4:
  <<: *mujoco-reuse

HalfCheetah-v4:
  <<: *mujoco-reuse

Walker2d-v4:
  <<: *mujoco-reuse

Ant-v4:
  <<: *mujoco-reuse

Humanoid-v4:
  <<: *mujoco-reuse
  n_timesteps: !!float 1e7

Swimmer-v5:
  <<: *mujoco-reuse

Hopper-v5:
  <<: *mujoco-reuse

HalfCheetah-v5:
  <<: *mujoco-reuse

Walker2d-v5:
  <<: *mujoco-reuse

Ant-v5:
  <<: *mujoco-reuse

Humanoid-v5:
  <<: *mujoco-reuse
  n_timesteps: !!float 1e7

# === Classic control: smoke tests and quick comparisons ===
# Not in the paper. These are rl-zoo3 2.9.2's tuned PPO entries (hyperparams/ppo.yml), ported
# unchanged so that `--algo ppo` and `--algo offppo` start from the same settings; they are not
# tuned for OffPolicyPPO (run `-optimize` for that). The choices PPO's entries leave to the class default and
# whose default 0.4 changed are pinned to 0.3's (a 2-rollout replay, sampling 'stratified', no step-size rule,
# PPO's batch size 64 where the entry has none), so these entries train what they did.
CartPole-v1:
  n_envs: 8
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  n_steps: 32
  batch_size: 256
  gae_lambda: 0.8
  gamma: 0.98
  n_epochs: 20
  ent_coef: 0.0
  learning_rate: lin_0.001
  clip_range: lin_0.2
  replay_rollouts: 2
  sampling: 'stratified'
  lr_adaptation: null

Pendulum-v1:
  n_envs: 4
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  n_steps: 1024
  gae_lambda: 0.95
  gamma: 0.9
  n_epochs: 10
  ent_coef: 0.0
  learning_rate: !!float 1e-3
  clip_range: 0.2
  use_sde: True
  sde_sample_freq: 4
  batch_size: 64
  replay_rollouts: 2
  sampling: 'stratified'
  lr_adaptation: null
