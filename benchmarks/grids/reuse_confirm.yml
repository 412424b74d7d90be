# Confirmation for issue 27: does the configuration chosen by reuse_screen.yml get more out of each
# environment step than PPO, stably, on the paper's five MuJoCo tasks?
#
# offppo_reuse is reuse_screen's offppo_geppo_tv unchanged (GePPO's geometry on K = 1024: rollouts of 512,
# the whole 3-rollout replay each update, clip 0.1, 48-sample minibatches, GePPO's TV-adaptive learning
# rate). ppo_matched is SB3 PPO at the paper's settings with the same learning-rate rule (the non-reuse
# change, given to PPO too). Reference: main/ppo, the same seeds. Start it only once reuse_screen's rule has
# chosen offppo_geppo_tv (its notes say whether it did); if the screen chooses another configuration, this
# file's offppo_reuse changes to it before the first run here.
#
# Decision rule, the issue's, written before any run (2026-12-17):
# - Stability: no offppo_reuse run diverges (TrainingDivergedError).
# - Return: its mean-evaluation-return IQM is above both main/ppo's and ppo_matched's on at least 4 of the 5
#   tasks, with 95% intervals that do not overlap either on at least 2 of them.
# - Sample efficiency: the report's ratio against main/ppo at 1M (efficiency_target) is at least 1.7 on at
#   least 3 tasks.
# - It "wins" if all three hold. Then hyperparams/offppo.yml carries it for the MuJoCo tasks and the README
#   shows it as the recommended configuration; the class defaults change to it only if it is above both
#   baselines on all five tasks. Whatever the outcome, every seed is reported as measured.
#   python -m benchmarks.runner benchmarks/grids/reuse_confirm.yml --jobs 2
# lr_adaptation_scope was added to the pins on 2026-12-18, after this grid's runs had started: their spec.json
# lacks it; they ran with "all", the only behaviour before the argument existed.
name: reuse_confirm
description: >-
  The five MuJoCo v4 tasks at 1M steps, seeds 0-4. offppo_reuse: GePPO's geometry (rollouts of 512, the
  whole 3-rollout replay each update, clip 0.1, 48-sample minibatches) with GePPO's TV-adaptive learning
  rate. ppo_matched: SB3 PPO at the paper's settings with the same learning-rate rule. Reference: main/ppo.
hyperparams_dir: hyperparams
reference: {main: [ppo]}
efficiency_target: main/ppo
envs: [Swimmer-v4, Hopper-v4, HalfCheetah-v4, Walker2d-v4, Ant-v4]
seeds: [0, 1, 2, 3, 4]
n_timesteps: 1000000
eval_freq: 10000
n_eval_episodes: 5
checkpoint_freq: 50000
variants:
  offppo_reuse:
    algo: offppo
    hyperparams: offppo_paper
    overrides: {n_steps: 512, batch_size: 48, replay_rollouts: 3, sampling: all, segment_length: null, clip_range: 0.1, advantage: paper, weight_cap: null, advantage_normalization: unweighted, lr_adaptation: tv, lr_target: null, lr_adaptation_factor: null, lr_bounds: [1.0e-6, 1.0e-2], lr_adaptation_scope: all, log_std_change_limit: null, min_rollout_ess: null, log_std_samples: all}
  ppo_matched:
    algo: ppo_adaptive
    hyperparams: ppo
    overrides: {lr_adaptation: tv, lr_target: null, lr_adaptation_factor: null, lr_bounds: [1.0e-6, 1.0e-2], log_std_change_limit: null}
