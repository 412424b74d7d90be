# Fifth screen for issue 39, written on 2026-12-21 at 10:10 UTC before any of its runs.
#
# Why: zoo_screen4's candidate (offppo_zoo_passes: PPO's passes per sample over its stay in a 3-rollout replay, with
# PPO's minibatch count, so each minibatch is 3 times PPO's) brought the policy std back to PPO's on Hopper and
# HalfCheetah and kept Ant up (seed 0, benchmarks/results/zoo_screen4/notes.md). It trails ppo_zoo's mean evaluation
# on Walker2d (-15%) and far on Swimmer (-82%), where the std still falls faster than PPO's. With PPO's minibatch
# count and a third of the epochs it takes a third of PPO's Adam steps per rollout; Adam's step is about the
# learning rate whatever the batch, so the policy moves about a third as far per environment step. That is a
# second change beside the passes, and the slow early learning on Walker2d and Swimmer fits it.
#
# Candidate, the same zoo entries through sb3_offppo.from_ppo_hyperparams with offppo_zoo_passes' arguments, but:
# - offppo_zoo_ppo_steps: minibatches="fixed_size" (PPO's minibatch size, so 3 times PPO's minibatches per epoch)
#   with epochs="per_sample" (n_epochs = max(1, round(n_epochs / 3)): Walker2d and HalfCheetah 7, Hopper 2, Ant and
#   Swimmer 3). Per rollout it takes about PPO's Adam steps (Walker2d 21 epochs-worth against 20, Hopper 6 against
#   5, Ant and Swimmer 9 against 10) on PPO's minibatch size, and gives each sample about PPO's passes: PPO's
#   gradient work, with each minibatch drawn from the last 3 rollouts.
#
# References (not run again here; the same specs at 1M, seeds 0-2): zoo_confirm's ppo_zoo and offppo_zoo, and
# zoo_screen4's offppo_zoo_passes.
#
# Prediction, reported and not a clause: its seed-mean mean evaluation is above offppo_zoo_passes' on Walker2d-v4
# and Swimmer-v4.
#
# Decision rule, written before any run: zoo_screen4's (benchmarks/screen_rule.py) on the same five tasks, decided
# jointly with zoo_screen4 by python benchmarks/results/zoo_screen5/decide.py, whose candidates are both
# offppo_zoo_ppo_steps and offppo_zoo_passes:
# - Per run (1M steps): "mean eval" is the mean of all 101 evaluation returns, "final" the mean of the last five;
#   a run "collapses" if it diverges or its final is below half of its best evaluation.
# - A candidate passes on a task if no seed collapses, its seed-mean "mean eval" over seeds 0-2 is above ppo_zoo's
#   (zoo_confirm, seeds 0-2) and its seed-mean final is at most 5% below ppo_zoo's.
# - A candidate qualifies if it passes on at least 3 of the 5 tasks, on at least as many as offppo_zoo does on the
#   same seeds, and its geometric mean over the 5 tasks of (seed-mean "mean eval" / ppo_zoo's) is above
#   offppo_zoo's. Of the qualifying candidates the one with the largest geometric mean replaces offppo_zoo (in
#   zoo_confirm, whose ppo_zoo runs and rule then serve it unchanged); none qualifying, offppo_zoo stays.
#   zoo_screen4's own verdict (its decide.py) is reported beside it and cannot override this joint one.
# - Reported beside the rule: the last 20%'s policy std, exact KL, TV, ESS and learning rate, and steps/s.
# - Three seeds only rank; zoo_confirm decides.
#   python -m benchmarks.runner benchmarks/grids/zoo_screen5.yml --jobs 2
#   python benchmarks/results/zoo_screen5/decide.py
name: zoo_screen5
paper_table: false
description: >-
  Walker2d-v4, Hopper-v4, HalfCheetah-v4, Ant-v4 and Swimmer-v4 at 1M steps, seeds 0-2: offppo_zoo (zoo_confirm's)
  with PPO's passes per sample and PPO's minibatch size, so PPO's gradient steps per rollout
  (offppo_zoo_ppo_steps); the references are zoo_confirm's ppo_zoo and offppo_zoo and zoo_screen4's
  offppo_zoo_passes.
hyperparams_dir: rl_zoo3
envs: [Walker2d-v4, Hopper-v4, HalfCheetah-v4, Ant-v4, Swimmer-v4]
seeds: [0, 1, 2]
n_timesteps: 1000000
eval_freq: 10000
n_eval_episodes: 5
checkpoint_freq: 50000
variants:
  offppo_zoo_ppo_steps:
    algo: offppo
    hyperparams: ppo
    from_ppo_hyperparams: {replay_rollouts: 3, minibatches: fixed_size, clip_scale: 1.0, lr_adaptation: null, advantage: gae, epochs: per_sample}
efficiency_target: zoo_confirm/ppo_zoo
