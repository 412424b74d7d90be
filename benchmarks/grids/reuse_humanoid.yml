# Issue 27's row for the paper's sixth task: reuse_confirm's offppo_reuse and main's PPO settings on
# Humanoid-v4 at 3M steps, seeds 0-2 (measured on 2026-12-18 beside one other run: about 95 minutes per PPO run
# and 50-60 per offppo_reuse run, which takes the fast policy route; resumable over sessions with
# --stop-after-minutes). Run it after reuse_confirm.yml has decided; offppo_reuse here must equal
# reuse_confirm's.
#   python -m benchmarks.runner benchmarks/grids/reuse_humanoid.yml --jobs 2 --stop-after-minutes 150
# lr_adaptation_scope was added to the pins on 2026-12-18, after this grid's runs had started: their spec.json
# lacks it; they ran with "all", the only behaviour before the argument existed.
name: reuse_humanoid
description: >-
  Humanoid-v4 at 3M steps, seeds 0-2: offppo_reuse (reuse_confirm.yml's) and SB3 PPO at the paper's settings.
hyperparams_dir: hyperparams
envs: [Humanoid-v4]
seeds: [0, 1, 2]
n_timesteps: 3000000
eval_freq: 50000
n_eval_episodes: 5
checkpoint_freq: 100000
variants:
  offppo_reuse:
    algo: offppo
    hyperparams: offppo_paper
    overrides: {n_steps: 512, batch_size: 48, replay_rollouts: 3, sampling: all, segment_length: null, clip_range: 0.1, advantage: paper, weight_cap: null, advantage_normalization: unweighted, lr_adaptation: tv, lr_target: null, lr_adaptation_factor: null, lr_bounds: [1.0e-6, 1.0e-2], lr_adaptation_scope: all, log_std_change_limit: null, min_rollout_ess: null, log_std_samples: all}
  ppo:
    algo: ppo
