# OffPolicyPPO with the paper's settings on the MuJoCo tasks, in the RL Zoo's format (rl-zoo3 2.9):
#   python train.py --algo offppo --env Hopper-v4 -conf hyperparams/offppo_paper.yml
# The benchmark grids that reproduce the paper (benchmarks/grids/main.yml and the grids built on it) read
# this file; hyperparams/offppo.yml, the zoo's default for `--algo offppo`, carries the recommended reuse
# configuration instead (benchmarks/grids/reuse_confirm.yml decided it). The format is offppo.yml's (its header).

# Envs without an entry below (the zoo's convention): OffPolicyPPO's own defaults (since 0.4 the reuse
# configuration, not the paper's: give such an env its own entry to run the paper's settings on it).
default:
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'

# === MuJoCo: the paper's settings ===
# Meng et al., "Off-Policy Proximal Policy Optimization", AAAI 2023, section Experiments:
# K = n_steps = 1024, N = n_epochs = 10, M = batch_size = 32, Adam with learning rate 3e-4,
# gamma = 0.99, trace decay lambda = gae_lambda = 0.95, policy and value networks with two
# hidden layers of 64 tanh units, Gaussian policy (MlpPolicy's DiagGaussian on Box actions),
# one env. Budget: 1M steps, 10M for Humanoid (Table 1).
# Not stated in the paper: the clip range (0.2, PPO's), the replay size, how updates draw from the replay,
# and no step-size rule. They are pinned to OffPolicyPPO 0.3's defaults (a 2-rollout replay, sampling
# 'stratified', lr_adaptation null), so that this file trains what it did before 0.4 made the reuse
# configuration the class default. The benchmark grids pin their own replay choices on top of it. The rest
# (V-trace segment length, rho_bar/c_bar (the paper's 1 is the default), weight_cap, advantage form,
# advantage normalisation) are OffPolicyPPO's defaults, see its docstring and the docs' algorithm page.
# Nor does the paper mention observation or reward normalisation, so `normalize` stays off (the zoo's PPO
# entries turn it on).
# The paper ran the v2 tasks; v4 and v5 get the same settings.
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
  replay_rollouts: 2
  sampling: 'stratified'
  lr_adaptation: null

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
