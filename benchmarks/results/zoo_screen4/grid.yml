# Fourth screen for issue 39, written on 2026-12-21 at 08:31 UTC before any of its runs.
#
# Why: under reuse the policy's std falls 2-5 times as fast as PPO's (zoo_confirm), and leaving the old samples out
# of log_std's gradient (zoo_screen3) swings it the other way on three tasks, fatally on Ant. A measurement on
# offppo_zoo's HalfCheetah seed 1 checkpoints (python -m benchmarks.age_gradient RUN_DIR, at 200k and 300k) finds
# the push towards a narrower policy growing with the age of the data: at 300k +0.078 per sample for the oldest
# stored rollout, +0.021 for the middle one and -0.006 for the newest. The older a sample, the more updates the
# policy's mean has already been fitted to it, so its good actions sit near the mean and its bad ones far out: the
# same sample, seen again, says "narrow". PPO sees each sample in one update (n_epochs passes); offppo_zoo, with PPO's
# n_epochs in each of M = 3 updates, gives each sample 3 times PPO's passes.
#
# Candidate, the same zoo entries through sb3_offppo.from_ppo_hyperparams with offppo_zoo's arguments, plus:
# - offppo_zoo_passes: epochs="per_sample": n_epochs = max(1, round(n_epochs / M)) per update (Walker2d and
#   HalfCheetah 20 -> 7, Hopper 5 -> 2, Ant and Swimmer 10 -> 3), so a sample gets about PPO's passes over its stay
#   in the replay; with PPO's minibatch count each update then takes about a third of PPO's gradient steps.
#
# References (not run again here; the same specs at 1M, seeds 0-2): zoo_confirm's ppo_zoo and offppo_zoo.
#
# Prediction, reported and not a clause: the median policy std over the last 20% of updates is within a factor 1.5
# of ppo_zoo's on at least 4 of the 5 tasks.
#
# Decision rule, written before any run, on all five of zoo_confirm's tasks:
# - Per run (1M steps): "mean eval" is the mean of all 101 evaluation returns, "final" the mean of the last five;
#   a run "collapses" if it diverges or its final is below half of its best evaluation.
# - The candidate passes on a task if no seed collapses, its seed-mean "mean eval" over seeds 0-2 is above
#   ppo_zoo's (zoo_confirm, seeds 0-2) and its seed-mean final is at most 5% below ppo_zoo's.
# - It replaces offppo_zoo (in zoo_confirm, whose ppo_zoo runs and rule then serve it unchanged) if it passes on at
#   least 3 of the 5 tasks, on at least as many as offppo_zoo does on the same seeds, and its geometric mean over the
#   5 tasks of (seed-mean "mean eval" / ppo_zoo's) is above offppo_zoo's. If not, offppo_zoo stays.
# - Reported beside the rule: the last 20%'s policy std, exact KL, TV, ESS and learning rate.
# - Three seeds only rank; zoo_confirm decides.
#   python -m benchmarks.runner benchmarks/grids/zoo_screen4.yml --jobs 2
#   python benchmarks/results/zoo_screen4/decide.py
name: zoo_screen4
paper_table: false
description: >-
  Walker2d-v4, Hopper-v4, HalfCheetah-v4, Ant-v4 and Swimmer-v4 at 1M steps, seeds 0-2: offppo_zoo (zoo_confirm's)
  with PPO's passes per sample instead of per update (offppo_zoo_passes); the references are zoo_confirm's ppo_zoo
  and offppo_zoo runs.
hyperparams_dir: rl_zoo3
envs: [Walker2d-v4, Hopper-v4, HalfCheetah-v4, Ant-v4, Swimmer-v4]
seeds: [0, 1, 2]
n_timesteps: 1000000
eval_freq: 10000
n_eval_episodes: 5
checkpoint_freq: 50000
variants:
  offppo_zoo_passes:
    algo: offppo
    hyperparams: ppo
    from_ppo_hyperparams: {replay_rollouts: 3, minibatches: fixed_count, clip_scale: 1.0, lr_adaptation: null, advantage: gae, epochs: per_sample}
efficiency_target: zoo_confirm/ppo_zoo
