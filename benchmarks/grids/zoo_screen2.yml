# Second screen for issue 39, written on 2026-12-21 at 05:13 UTC before any of its runs, from what seed 0 of
# zoo_confirm showed (benchmarks/results/zoo_confirm/notes.md, "Seed 0: what the diagnostics say"):
# offppo_zoo (3 rollouts, PPO's minibatch count and clip range, GAE's advantage, the zoo's rate) leads the zoo's PPO
# early on every task, but its policy std falls two to five times as fast (at 1M: HalfCheetah 0.039 against 0.076,
# Walker2d 0.078 against 0.37, Hopper 0.024 against 0.105), and with it the exact KL per update grows to 2-10 times
# PPO's in the last 20% of training (Walker2d 0.030 against 0.007, clip fraction 0.55); Walker2d's evaluations
# then swing between 2000 and 4300 and it ends below PPO (final 3886 against 4552). A 300k-step screen could not see
# this (it starts after 400k), so this one runs to 1M.
#
# Candidates, the same zoo entries through sb3_offppo.from_ppo_hyperparams:
# - offppo_zoo_klbrake: offppo_zoo with the KL step-size rule (rl_games' / rsl_rl's, once per update on the exact
#   KL, target 0.01) bounded to [0.1, 1] times the zoo's rate: it can only brake. The rate is divided by 1.5 while
#   an update's KL is above 0.02 and recovers (times 1.5, up to the zoo's rate) below 0.005. The zoo's PPO itself
#   stays below 0.02 on HalfCheetah and Walker2d (0.004-0.018 by phase), so the brake bites only where reuse moves
#   the policy further than PPO does.
# - offppo_zoo_m2: offppo_zoo with a 2-rollout replay: less reuse, so less extra movement per environment step.
#
# References (not run again here; the same specs at 1M, seeds 0-2): zoo_confirm's ppo_zoo and offppo_zoo.
#
# Decision rule, written before any run:
# - Per run (1M steps): "mean eval" is the mean of all 101 evaluation returns, "final" the mean of the last five;
#   a run "collapses" if it diverges or its final is below half of its best evaluation.
# - A candidate passes on a task if no seed collapses, its seed-mean "mean eval" over seeds 0-2 is above
#   ppo_zoo's (zoo_confirm, seeds 0-2) and its seed-mean final is at most 5% below ppo_zoo's.
# - A candidate replaces offppo_zoo (in zoo_confirm, whose ppo_zoo runs and rule then serve it unchanged) if it
#   passes on at least 2 of the 3 tasks, on at least as many as offppo_zoo does on the same seeds, and its geometric
#   mean over the 3 tasks of (seed-mean "mean eval" / ppo_zoo's) is above offppo_zoo's. If both qualify, the larger
#   geometric mean. If neither, offppo_zoo stays and the notes read the diagnostics again.
# - Reported beside the rule: the last 20%'s policy std, exact KL, TV, ESS and learning rate of each variant.
# - Three seeds only rank; zoo_confirm decides.
#   python -m benchmarks.runner benchmarks/grids/zoo_screen2.yml --jobs 2
name: zoo_screen2
paper_table: false
description: >-
  Hopper-v4, Walker2d-v4 and HalfCheetah-v4 at 1M steps, seeds 0-2: offppo_zoo (zoo_confirm's) with a KL brake on
  the zoo's rate (offppo_zoo_klbrake), or with a 2-rollout replay (offppo_zoo_m2); the references are zoo_confirm's
  ppo_zoo and offppo_zoo runs.
hyperparams_dir: rl_zoo3
envs: [Walker2d-v4, Hopper-v4, HalfCheetah-v4]
seeds: [0, 1, 2]
n_timesteps: 1000000
eval_freq: 10000
n_eval_episodes: 5
checkpoint_freq: 50000
# epochs: per_update, pinned below when from_ppo_hyperparams' default became per_sample (zoo_confirm.yml's second
# amendment): the value these variants always had, so their resolved hyperparameters and runs are unchanged.
variants:
  offppo_zoo_klbrake:
    algo: offppo
    hyperparams: ppo
    from_ppo_hyperparams: {replay_rollouts: 3, minibatches: fixed_count, clip_scale: 1.0, lr_adaptation: kl, lr_floor: 0.1, lr_ceiling: 1.0, advantage: gae, epochs: per_update}
  offppo_zoo_m2:
    algo: offppo
    hyperparams: ppo
    from_ppo_hyperparams: {replay_rollouts: 2, minibatches: fixed_count, clip_scale: 1.0, lr_adaptation: null, advantage: gae, epochs: per_update}
efficiency_target: zoo_confirm/ppo_zoo
