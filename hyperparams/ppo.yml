# PPO (Stable-Baselines3) hyperparameters for the comparison with OffPolicyPPO, in the RL Zoo's
# format; opt-in: `python train.py --algo ppo --env ENV -conf hyperparams/ppo.yml` (or
# `offppo-train`). Without `-conf`, `--algo ppo` reads rl-zoo3's own ppo.yml, as in the zoo.

# === MuJoCo: the apples-to-apples baseline ===
# Exactly the settings of hyperparams/offppo_paper.yml, i.e. the Off-Policy PPO paper's (Meng et al.,
# AAAI 2023, section Experiments): K = n_steps = 1024, N = n_epochs = 10, M = batch_size = 32,
# Adam 3e-4, gamma 0.99, lambda 0.95, 64-64 tanh networks, one env, 1M steps (10M Humanoid).
# The two files differ only in what OffPolicyPPO adds to PPO (replay, V-trace targets, weighted
# clipping, and the replay choices offppo_paper.yml pins). The paper's Figure 2
# compares against PPO without listing PPO's settings. These are not the zoo's tuned PPO
# settings (which use normalize, 256-256 ReLU nets and per-env values).
Hopper-v4: &mujoco-paper
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  n_envs: 1
  n_steps: 1024
  batch_size: 32
  n_epochs: 10
  learning_rate: !!float 3e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.Tanh)"

Swimmer-v4:
  <<: *mujoco-paper

HalfCheetah-v4:
  <<: *mujoco-paper

Walker2d-v4:
  <<: *mujoco-paper

Ant-v4:
  <<: *mujoco-paper

Humanoid-v4:
  <<: *mujoco-paper
  n_timesteps: !!float 1e7

Swimmer-v5:
  <<: *mujoco-paper

Hopper-v5:
  <<: *mujoco-paper

HalfCheetah-v5:
  <<: *mujoco-paper

Walker2d-v5:
  <<: *mujoco-paper

Ant-v5:
  <<: *mujoco-paper

Humanoid-v5:
  <<: *mujoco-paper
  n_timesteps: !!float 1e7

# === Classic control ===
# rl-zoo3 2.9.2's tuned PPO entries (hyperparams/ppo.yml), unchanged; hyperparams/offppo.yml
# uses the same settings for these envs.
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
