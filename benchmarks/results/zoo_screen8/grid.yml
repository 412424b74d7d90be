# Eighth screen for issue 39, written on 2026-12-21 at 17:05 UTC before any of its runs.
#
# Why: zoo_confirm's rule allows no task a final return more than 5% below ppo_zoo's, and Swimmer-v4 is the task
# no candidate holds. Known at writing, seeds 0-2 against zoo_confirm's ppo_zoo (the per-seed rows are in the
# grids' notes): zoo_screen4's offppo_zoo_passes (PPO's passes per sample, PPO's minibatch count, PPO's clip)
# passes on Walker2d (mean evaluation +2.0%, final -0.1%), Hopper (+9.4%, +37.2%) and Ant (+51.6%, +78.1%), is
# ahead on HalfCheetah's seeds 0-1 (its seed 2 not known), and is far behind on Swimmer's seeds 0-1 (mean
# evaluation 58 and 116 against 295; seed 2 not known). zoo_screen5's offppo_zoo_ppo_steps (PPO's Adam steps)
# misses Walker2d's final (-8.6%) and Swimmer (seed 0: 77). On Swimmer, zoo_swimmer found that a 3-rollout replay
# learns the gait with the clip capped at 0.1 (final 0.91 of ppo_zoo's at PPO's Adam steps) and never with 0.2;
# the passes rule was never run there with that clip. zoo_screen7 (the cap on PPO's Adam steps) already fails on
# Walker2d and Swimmer.
#
# Candidate, the zoo entries through sb3_offppo.from_ppo_hyperparams:
# - offppo_zoo_passes_cap: offppo_zoo_passes' arguments (replay_rollouts 3, minibatches "fixed_count", epochs
#   "per_sample", advantage "gae", lr_adaptation None) with clip_scale "geppo_cap": the clip is min(the entry's,
#   0.2 * 2 / (M + 1)) = min(the entry's, 0.1). On Walker2d and HalfCheetah (the zoo's clip 0.1) that is, key for
#   key, offppo_zoo_passes' spec, so those tasks read zoo_screen4's runs (tests/test_ppo_conversion.py checks the
#   specs); Hopper, Ant and Swimmer (0.2, capped to 0.1) run here.
#
# Order, written before any run: Swimmer's seeds 0-2 first. If the candidate does not pass on Swimmer, the grid
# stops there and the candidate does not qualify: without Swimmer it would be offppo_zoo_passes with a smaller clip
# on Hopper and Ant, no nearer to zoo_confirm's final-return clause.
#
# Prediction, reported and not a clause: it passes on Swimmer, and its mean evaluation on Ant is below
# offppo_zoo_passes'.
#
# Decision rule, written before any run: zoo_screen4's per-task test (benchmarks/screen_rule.py) on the five tasks,
# over seeds 0-2 against zoo_confirm's ppo_zoo:
# - Per run (1M steps): "mean eval" is the mean of all 101 evaluation returns, "final" the mean of the last five;
#   a run "collapses" if it diverges or its final is below half of its best evaluation.
# - The candidate passes on a task if no seed collapses, its seed-mean "mean eval" is above ppo_zoo's and its
#   seed-mean final is at most 5% below ppo_zoo's.
# - It challenges C, the variant zoo_screen5's joint rule chooses (offppo_zoo if none qualifies there): it
#   replaces C in zoo_confirm (by zoo_confirm's amendment of 16:34) if it passes on at least 4 of the 5 tasks and
#   either on more tasks than C, or on as many with a larger geometric mean over the 5 tasks of (seed-mean "mean
#   eval" / ppo_zoo's). Passes come first because zoo_confirm's rule is per task. Otherwise C stays.
# - Three seeds only rank; zoo_confirm decides.
#   python -m benchmarks.runner benchmarks/grids/zoo_screen8.yml --jobs 2 --envs Swimmer-v4   (then the others)
#   python benchmarks/results/zoo_screen8/decide.py
name: zoo_screen8
paper_table: false
description: >-
  Hopper-v4, Ant-v4 and Swimmer-v4 at 1M steps, seeds 0-2 (Walker2d-v4's and HalfCheetah-v4's are zoo_screen4's
  offppo_zoo_passes, the same spec): offppo_zoo_passes with the clip capped at 0.1 (offppo_zoo_passes_cap),
  challenging zoo_screen5's joint choice; the references are zoo_confirm's ppo_zoo and offppo_zoo.
hyperparams_dir: rl_zoo3
envs: [Swimmer-v4, Hopper-v4, Ant-v4]
seeds: [0, 1, 2]
n_timesteps: 1000000
eval_freq: 10000
n_eval_episodes: 5
checkpoint_freq: 50000
variants:
  offppo_zoo_passes_cap:
    algo: offppo
    hyperparams: ppo
    from_ppo_hyperparams: {replay_rollouts: 3, minibatches: fixed_count, clip_scale: geppo_cap, lr_adaptation: null, advantage: gae, epochs: per_sample}
efficiency_target: zoo_confirm/ppo_zoo
