# Third screen for issue 39, written on 2026-12-21 at 06:40 UTC before any of its runs.
#
# Why: in zoo_confirm (seed 0) offppo_zoo leads the zoo's PPO early on every task, but its policy std falls two to
# five times as fast (at 1M: HalfCheetah 0.039 against 0.076, Walker2d 0.076 against 0.37, Hopper 0.024 against
# 0.089), and then the same rate moves the narrow policy 1.3-10 times as far per update as PPO's; Walker2d swings
# and ends below PPO. zoo_screen2's KL brake acted only at 839k on Walker2d, after the std had fallen (0.096
# against PPO's 0.40), and its 2-rollout replay narrowed less (0.24) but learned less (mean evaluation 2487 against
# 3100); that screen is halted (its notes). At the paper's settings the narrowing came with old data at PPO's data
# size per update (grid narrowing_cause: a one-rollout replay ends at PPO's std, a 2-rollout one below it; grid
# narrowing_age: older data narrows more). The std is one state-independent parameter (log_std) whose gradient is
# a sum over the update's samples, so the old samples' part of it can be left out alone.
#
# Candidate, the same zoo entries through sb3_offppo.from_ppo_hyperparams with offppo_zoo's arguments, plus:
# - offppo_zoo_newstd: log_std_samples="newest": log_std's gradient is the mean over the update's newest rollout
#   (w = 1 there, PPO's estimate on the same fresh data); the mean and the value function learn from the whole
#   3-rollout replay, as in offppo_zoo.
#
# References (not run again here; the same specs at 1M, seeds 0-2): zoo_confirm's ppo_zoo and offppo_zoo.
#
# Prediction, reported and not a clause: the candidate's median policy std over the last 20% of updates is within
# a factor 1.5 of ppo_zoo's on each task (offppo_zoo's is 2-5 times below). If it is not, the std's fall does not
# come from the old samples' log_std gradient, and the notes say so.
#
# Decision rule, written before any run (zoo_screen2's, with this candidate):
# - Per run (1M steps): "mean eval" is the mean of all 101 evaluation returns, "final" the mean of the last five;
#   a run "collapses" if it diverges or its final is below half of its best evaluation.
# - The candidate passes on a task if no seed collapses, its seed-mean "mean eval" over seeds 0-2 is above
#   ppo_zoo's (zoo_confirm, seeds 0-2) and its seed-mean final is at most 5% below ppo_zoo's.
# - It replaces offppo_zoo (in zoo_confirm, whose ppo_zoo runs and rule then serve it unchanged) if it passes on at
#   least 2 of the 3 tasks, on at least as many as offppo_zoo does on the same seeds, and its geometric mean over the
#   3 tasks of (seed-mean "mean eval" / ppo_zoo's) is above offppo_zoo's. If not, offppo_zoo stays and the notes read
#   the diagnostics again.
# - Reported beside the rule: the last 20%'s policy std, exact KL, TV, ESS and learning rate of each variant.
# - Three seeds only rank; zoo_confirm decides.
#
# Amended at 07:45 UTC on 2026-12-21, before any Ant-v4 or Swimmer-v4 run, with Walker2d seed 0 and Hopper seed 0 in
# (the 3-task clauses above are unchanged): Ant-v4 and Swimmer-v4 join, seeds 0-2, because zoo_confirm's seed 0 fails
# worst there and through the same std collapse (offppo_zoo's last-20% std 0.024 on both, against ppo_zoo's 0.083 and
# 0.30; on Ant the KL per update 2.8 and the ESS 0.003), and a candidate that wins only on the other three still fails
# zoo_confirm's rule. The amendment can only make the rule stricter: the candidate replaces offppo_zoo only if, in
# addition to the above, on Ant-v4 and on Swimmer-v4 no seed collapses and its seed-mean "mean eval" is above
# offppo_zoo's (zoo_confirm, seeds 0-2). The prediction on the std extends to both.
#   python -m benchmarks.runner benchmarks/grids/zoo_screen3.yml --jobs 2
#   python benchmarks/results/zoo_screen3/decide.py
name: zoo_screen3
paper_table: false
description: >-
  Walker2d-v4, Hopper-v4 and HalfCheetah-v4 at 1M steps, seeds 0-2 (and, from the amendment, Ant-v4 and Swimmer-v4):
  offppo_zoo (zoo_confirm's) with the policy's log_std learning from the newest rollout only (offppo_zoo_newstd);
  the references are zoo_confirm's ppo_zoo and offppo_zoo runs.
hyperparams_dir: rl_zoo3
envs: [Walker2d-v4, Hopper-v4, HalfCheetah-v4, Ant-v4, Swimmer-v4]
seeds: [0, 1, 2]
n_timesteps: 1000000
eval_freq: 10000
n_eval_episodes: 5
checkpoint_freq: 50000
# epochs: per_update, pinned below when from_ppo_hyperparams' default became per_sample (zoo_confirm.yml's second
# amendment): the value these variants always had, so their resolved hyperparameters and runs are unchanged.
variants:
  offppo_zoo_newstd:
    algo: offppo
    hyperparams: ppo
    from_ppo_hyperparams: {replay_rollouts: 3, minibatches: fixed_count, clip_scale: 1.0, lr_adaptation: null, advantage: gae, epochs: per_update}
    overrides: {log_std_samples: newest}
efficiency_target: zoo_confirm/ppo_zoo
