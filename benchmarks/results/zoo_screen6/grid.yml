# Sixth screen for issue 39, written on 2026-12-21 at 13:45 UTC before any of its runs.
#
# Why: every reuse candidate so far misses Swimmer-v4 by far (final 54-243 against ppo_zoo's 318-354), and the
# issue's goal allows no task more than 5% below ppo_zoo's final. benchmarks/grids/zoo_swimmer.yml measured why
# (benchmarks/results/zoo_swimmer/notes.md): a one-rollout replay is PPO on Swimmer (final 326 against 332, seeds
# 0-2), and a replay of old data keeps Swimmer from the gait that PPO finds at 120-160k, graded in its size (two
# rollouts at PPO's steps: 1 of 3 seeds find it; three rollouts at PPO's steps or passes: 0 of 4). GePPO's clip
# scaling (the clip times 2 / (M + 1), 0.5 at M = 3) on offppo_zoo_ppo_steps' rules, which bounds each update's
# move against the oldest behaviour policy in the replay to about PPO's, found it on the one seed run so far when
# this was written (zoo_swimmer's offppo_zoo_geppo_clip seed 0, partial at 550k: above 250 from 163k, std 0.75 at
# 200k against PPO's 0.60-0.69). Its seeds 1-2 were not known when this was written. This grid's runs are queued only
# if zoo_swimmer's reading for that variant gives its first branch (seed-mean final at least 0.8 of ppo_zoo's, no
# collapse), and the Swimmer clause below is then partly known in advance; the other four tasks are not.
# zoo_screen (300k, three tasks) rejected GePPO's clip on other rules (PPO's minibatch count and PPO's epochs in
# every update, so a third of PPO's Adam steps at three times PPO's passes, and the paper's advantage): -23% on
# Walker2d. This candidate takes PPO's Adam steps and passes, so the halved clip is the one change from
# offppo_zoo_ppo_steps (zoo_screen5).
#
# Candidate, the zoo entries through sb3_offppo.from_ppo_hyperparams:
# - offppo_zoo_geppo_steps: replay_rollouts 3, minibatches="fixed_size", epochs="per_sample", clip_scale="geppo",
#   lr_adaptation None, advantage "gae" (zoo_swimmer's offppo_zoo_geppo_clip on all five tasks).
#
# References (not run again here; the same specs at 1M, seeds 0-2): zoo_confirm's ppo_zoo and offppo_zoo;
# zoo_screen5's offppo_zoo_ppo_steps (the same rules with PPO's clip) and zoo_swimmer's offppo_zoo_geppo_clip
# (this candidate's Swimmer runs: the same spec, so they are this grid's Swimmer seeds and are not run twice; the
# decision script reads them from zoo_swimmer).
#
# Prediction, reported and not a clause: it passes on Swimmer (no collapse, seed-mean final within 5% of
# ppo_zoo's), and its mean evaluation is below offppo_zoo_ppo_steps' on HalfCheetah and Ant (a smaller step where
# reuse leads most).
#
# Decision rule, written before any run: zoo_screen4's (benchmarks/screen_rule.py) on the five tasks, decided by
# python benchmarks/results/zoo_screen6/decide.py:
# - Per run (1M steps): "mean eval" is the mean of all 101 evaluation returns, "final" the mean of the last five;
#   a run "collapses" if it diverges or its final is below half of its best evaluation.
# - The candidate passes on a task if no seed collapses, its seed-mean "mean eval" over seeds 0-2 is above
#   ppo_zoo's (zoo_confirm, seeds 0-2) and its seed-mean final is at most 5% below ppo_zoo's.
# - It qualifies if it passes on at least 4 of the 5 tasks (the issue's count), on at least as many as offppo_zoo
#   on the same seeds, and its geometric mean over the 5 tasks of (seed-mean "mean eval" / ppo_zoo's) is above
#   offppo_zoo's. Qualifying, it replaces offppo_zoo in zoo_confirm (whose ppo_zoo runs and rule then serve it
#   unchanged), and this verdict comes before zoo_screen5's joint one, whose remaining seeds are then not run.
#   Not qualifying, zoo_screen5's joint rule goes on as written.
# - Reported beside the rule: the last 20%'s policy std, exact KL, TV, ESS and learning rate, and steps/s.
# - Three seeds only rank; zoo_confirm decides.
#   python -m benchmarks.runner benchmarks/grids/zoo_screen6.yml --jobs 2
#   python benchmarks/results/zoo_screen6/decide.py
name: zoo_screen6
paper_table: false
description: >-
  Walker2d-v4, Hopper-v4, HalfCheetah-v4 and Ant-v4 at 1M steps, seeds 0-2 (Swimmer-v4's seeds are zoo_swimmer's
  offppo_zoo_geppo_clip, the same spec): offppo_zoo_ppo_steps with GePPO's clip scaling (offppo_zoo_geppo_steps);
  the references are zoo_confirm's ppo_zoo and offppo_zoo.
hyperparams_dir: rl_zoo3
envs: [Walker2d-v4, Hopper-v4, HalfCheetah-v4, Ant-v4]
seeds: [0, 1, 2]
n_timesteps: 1000000
eval_freq: 10000
n_eval_episodes: 5
checkpoint_freq: 50000
variants:
  offppo_zoo_geppo_steps:
    algo: offppo
    hyperparams: ppo
    from_ppo_hyperparams: {replay_rollouts: 3, minibatches: fixed_size, clip_scale: geppo, lr_adaptation: null, advantage: gae, epochs: per_sample}
efficiency_target: zoo_confirm/ppo_zoo
