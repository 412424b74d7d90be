# SAC (Stable-Baselines3) hyperparameters for the comparison with OffPolicyPPO, in the RL Zoo's
# format; opt-in: `python train.py --algo sac --env ENV -conf hyperparams/sac.yml` (or
# `offppo-train`). Without `-conf`, `--algo sac` reads rl-zoo3's own sac.yml, as in the zoo.

# === MuJoCo ===
# rl-zoo3 2.9.2 hyperparams/sac.yml, section "Mujoco Envs", unchanged: SB3's SAC defaults (256-256
# ReLU nets, buffer 1e6, batch 256, lr 3e-4, auto entropy) with 10k random steps first; the zoo
# lists only the v4 tasks, the v5 entries repeat them. The budget is the zoo's (1M steps, 2M
# for Humanoid), not the paper's 10M for Humanoid: pass -n to change it.
HalfCheetah-v4: &mujoco-defaults
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  learning_starts: 10000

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
  gamma: 0.999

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
  gamma: 0.999
