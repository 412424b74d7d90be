# TD3 (Stable-Baselines3) hyperparameters for the comparison with OffPolicyPPO, in the RL Zoo's
# format; opt-in: `python train.py --algo td3 --env ENV -conf hyperparams/td3.yml` (or
# `offppo-train`). Without `-conf`, `--algo td3` reads rl-zoo3's own td3.yml, as in the zoo.

# === MuJoCo ===
# rl-zoo3 2.9.2 hyperparams/td3.yml, section "Mujoco Envs", unchanged (the Swimmer entry is
# marked "Tuned" there): 400-300 nets, Gaussian action noise 0.1, lr 1e-3, batch 256, one
# gradient step per env step after 10k random steps. The zoo lists only the v4 tasks, the v5
# entries repeat them. The budget is the zoo's (1M steps, 2M for Humanoid), not the paper's
# 10M for Humanoid: pass -n to change it.
HalfCheetah-v4: &mujoco-defaults
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  learning_starts: 10000
  noise_type: 'normal'
  noise_std: 0.1
  train_freq: 1
  gradient_steps: 1
  learning_rate: !!float 1e-3
  batch_size: 256
  policy_kwargs: "dict(net_arch=[400, 300])"

Ant-v4:
  <<: *mujoco-defaults

Hopper-v4:
  <<: *mujoco-defaults

Walker2d-v4:
  <<: *mujoco-defaults

Humanoid-v4:
  <<: *mujoco-defaults
  n_timesteps: !!float 2e6

Swimmer-v4:
  <<: *mujoco-defaults
  gamma: 0.9999

HalfCheetah-v5:
  <<: *mujoco-defaults

Ant-v5:
  <<: *mujoco-defaults

Hopper-v5:
  <<: *mujoco-defaults

Walker2d-v5:
  <<: *mujoco-defaults

Humanoid-v5:
  <<: *mujoco-defaults
  n_timesteps: !!float 2e6

Swimmer-v5:
  <<: *mujoco-defaults
  gamma: 0.9999
