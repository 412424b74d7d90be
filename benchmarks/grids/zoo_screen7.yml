# Seventh screen for issue 39, written on 2026-12-21 at 14:36 UTC. It runs nothing of its own: each task's spec of
# its candidate is, key for key, the spec of a variant another grid runs (tests/test_ppo_conversion.py checks it), so
# python benchmarks/results/zoo_screen7/decide.py reads those runs.
#
# Why: on a 3-rollout replay at PPO's Adam steps and passes (offppo_zoo_ppo_steps' rules), the clip that let reuse
# learn differed by task on the seeds known at writing. With the zoo's tuned clip 0.1 Walker2d learned (zoo_screen5
# seed 0: mean evaluation -9% against ppo_zoo, final 4835 against 4552) and GePPO's halving to 0.05 stalls it
# (zoo_screen6 seed 0, partial: mean evaluation to 600k 1002 against ppo_zoo's 2802). With PPO's default clip 0.2
# Swimmer never found its gait, and halved to 0.1 it did on 3 of 3 seeds (zoo_swimmer). Both point at one clip for
# this replay, about 0.1: GePPO's 2 / (M + 1) applied to PPO's default 0.2, not to a clip the entry has already
# tuned down.
#
# Candidate, the zoo entries through sb3_offppo.from_ppo_hyperparams with offppo_zoo_ppo_steps' arguments and
# clip_scale="geppo_cap" (the clip is min(the entry's, 0.2 * 2 / (M + 1)) = min(the entry's, 0.1)):
# - Walker2d-v4 and HalfCheetah-v4 (the zoo's clip 0.1, kept): zoo_screen5's offppo_zoo_ppo_steps runs;
# - Hopper-v4 and Ant-v4 (0.2, capped to 0.1): zoo_screen6's offppo_zoo_geppo_steps runs;
# - Swimmer-v4 (0.2, capped to 0.1): zoo_swimmer's offppo_zoo_geppo_clip runs.
#
# Known when this was written: those Walker2d and HalfCheetah seed-0 runs (above, and HalfCheetah's +23%) and
# Swimmer's seeds 0-2 (seed-mean mean evaluation 257 against ppo_zoo's 295, final 304 against 332: by the rule below
# Swimmer does not pass); not known: Walker2d and HalfCheetah seeds 1-2 and every Hopper and Ant run.
#
# Prediction, reported and not a clause: it passes on Walker2d, Hopper, HalfCheetah and Ant.
#
# Decision rule: zoo_screen6's (benchmarks/screen_rule.py, 4 passes of the 5 tasks, on at least as many as
# offppo_zoo, with a larger geometric mean of the mean-evaluation ratios than offppo_zoo's), decided by python
# benchmarks/results/zoo_screen7/decide.py over seeds 0-2 against zoo_confirm's ppo_zoo. It is decided beside
# zoo_screen6's: if both candidates qualify, the larger geometric mean replaces offppo_zoo in zoo_confirm; if either
# qualifies, zoo_screen5's joint decision is not waited for.
#   python benchmarks/results/zoo_screen7/decide.py
name: zoo_screen7
paper_table: false
description: >-
  The five tasks at 1M steps, seeds 0-2: offppo_zoo_ppo_steps' rules with the clip capped at GePPO's for PPO's
  default (offppo_zoo_clip_cap), decided on the same-spec runs of zoo_screen5, zoo_screen6 and zoo_swimmer.
hyperparams_dir: rl_zoo3
envs: [Walker2d-v4, Hopper-v4, HalfCheetah-v4, Ant-v4, Swimmer-v4]
seeds: [0, 1, 2]
n_timesteps: 1000000
eval_freq: 10000
n_eval_episodes: 5
checkpoint_freq: 50000
variants:
  offppo_zoo_clip_cap:
    algo: offppo
    hyperparams: ppo
    from_ppo_hyperparams: {replay_rollouts: 3, minibatches: fixed_size, clip_scale: geppo_cap, lr_adaptation: null, advantage: gae, epochs: per_sample}
