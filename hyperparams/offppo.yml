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

# Envs without an entry below (the zoo's convention): OffPolicyPPO's own defaults.
default:
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'

# === MuJoCo: the paper's settings ===
# Meng et al., "Off-Policy Proximal Policy Optimization", AAAI 2023, section Experiments:
# K = n_steps = 1024, N = n_epochs = 10, M = batch_size = 32, Adam with learning rate 3e-4,
# gamma = 0.99, trace decay lambda = gae_lambda = 0.95, policy and value networks with two
# hidden layers of 64 tanh units, Gaussian policy (MlpPolicy's DiagGaussian on Box actions),
# one env. Budget: 1M steps, 10M for Humanoid (Table 1).
# Not stated in the paper, hence not set here (OffPolicyPPO's defaults apply, see its docstring
# and the docs' algorithm page): the clip range (default 0.2, PPO's), replay size (buffer_size), how updates
# draw from the replay (sampling), V-trace segment length, rho_bar/c_bar (the paper's 1 is the
# default), weight_cap, advantage form, advantage normalisation. Nor does the paper mention
# observation or reward normalisation, so `normalize` stays off (the zoo's PPO entries turn it on).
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

# === Classic control: smoke tests and quick comparisons ===
# Not in the paper. These are rl-zoo3 2.9.2's tuned PPO entries (hyperparams/ppo.yml), ported
# unchanged so that `--algo ppo` and `--algo offppo` start from the same settings; they are not
# tuned for OffPolicyPPO (run `-optimize` for that).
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
