# A diagnostic grid for issue 39, written on 2026-12-21 at 12:47 UTC before any of its runs. Not a screen: it
# decides which mechanism the next Swimmer candidate must address, and replaces nothing.
#
# Why: on Swimmer-v4 every reuse variant so far ends with a policy std far below ppo_zoo's (at 1M, seed 0:
# offppo_zoo 0.022, offppo_zoo_newstd 0.057, offppo_zoo_passes 0.108 and 0.16, offppo_zoo_ppo_steps 0.051, against
# ppo_zoo's 0.29) and a return near the 50-120 that PPO reaches on Swimmer with a short horizon, where ppo_zoo, at
# the zoo's gamma 0.9999, reaches 354. Leaving the old samples out of log_std's gradient did not stop it
# (zoo_screen3), nor did PPO's passes (zoo_screen4) or PPO's Adam steps (zoo_screen5). Two explanations remain: the
# replay itself (older data in the critic's and the policy's updates), or a difference between OffPolicyPPO and PPO
# that a one-rollout replay keeps too. Under VecNormalize, OffPolicyPPO normalises the stored original
# observations and rewards with the statistics of the update, where PPO uses those of collection; on a truncated
# step it bootstraps from the terminal observation in V-trace, where PPO adds gamma * V(terminal_obs) to the reward;
# and it trains from the replay's arrays, not SB3's RolloutBuffer. tests/test_ppo_equivalence.py shows one
# rollout equal to PPO without VecNormalize and without a truncation inside a rollout; Swimmer has both (4 envs of
# 1000-step episodes, rollouts of 1024 steps).
#
# Variant: offppo_zoo_m1, the zoo's Swimmer entry through sb3_offppo.from_ppo_hyperparams with a one-rollout
# replay (replay_rollouts: 1; with M = 1 the minibatch and epoch rules leave PPO's batch_size 256 and n_epochs 10
# as they are), so the update is PPO's on the same data, up to the differences above.
#
# Reading, written before the runs (seeds 0-2 at 1M, against zoo_confirm's ppo_zoo seeds 0-2):
# - If offppo_zoo_m1's seed-mean final is at least 0.8 of ppo_zoo's and its seed-median std at 1M at least 0.6 of
#   ppo_zoo's, the one-rollout algorithm is PPO on Swimmer and the narrowing is the replay's: the next Swimmer
#   candidate changes what the replay feeds (the critic's data or the policy's).
# - Otherwise the narrowing is there without reuse, and the next step is to find which of the differences above
#   causes it, by a test against PPO under VecNormalize with truncations, before any new candidate.
#
# Second variant, added at 13:11 UTC the same day, before any of its runs, after offppo_zoo_m1's seed 0 found the
# gait that no 3-rollout run found (final 328, against ppo_zoo's 354 and 324 on seeds 0 and 1):
# offppo_zoo_m2, a two-rollout replay with offppo_zoo_ppo_steps' rules (PPO's minibatch size, n_epochs 5 = PPO's
# passes per sample over its two updates, so PPO's Adam steps per rollout). Does less old data let the gait be
# found? Reading, on seeds 0-2 against ppo_zoo's seeds 0-2:
# - seed-mean final at least 0.8 of ppo_zoo's and no seed collapsed: a two-rollout replay at PPO's steps becomes
#   the candidate of a five-task screen (its rule written before its runs);
# - seed-mean final below half of ppo_zoo's: under these settings any replay of old data (M = 2 or 3) keeps
#   Swimmer from the gait, and the notes say so;
# - in between: reported as measured, no screen follows from it alone.
#
# Third variant, added at 13:31 UTC the same day, before any of its runs, after offppo_zoo_m2's seed 0 found the gait
# late (above 300 from 280k) and lost part of it as its std fell (0.048 at 1M; final 261): offppo_zoo_geppo_clip, a
# 3-rollout replay with offppo_zoo_ppo_steps' rules and GePPO's clip scaling (clip_scale: geppo, 2 / (M + 1) = 0.5,
# so the clip is 0.1), which bounds each update's move, measured against the oldest behaviour policy in the
# replay, to about PPO's. zoo_screen chose PPO's clip at 300k on three other tasks; Swimmer was not among them.
# Reading, on seeds 0-2 against ppo_zoo's seeds 0-2: as offppo_zoo_m2's, and beside it its seed-median std at 1M
# against ppo_zoo's (at least 0.6 of it: the clip is what lets the std fall).
#
# Fourth and fifth variants, added at 17:28 UTC the same day, before any of their runs, when every 2-3-rollout rule
# run on Swimmer had trailed ppo_zoo: the nearest, offppo_zoo_geppo_clip (clip 0.1 at PPO's Adam steps), by -12.9%
# in mean evaluation and -8.6% in final return, with a late KL a third of PPO's (0.003 against 0.010), and
# zoo_screen8's clip 0.1 at a third of PPO's Adam steps by -52% / -41%. Both ask whether more movement per rollout,
# under a clip that keeps the replay's oldest data near, reaches PPO:
# - offppo_zoo_m2_clip: a two-rollout replay at PPO's Adam steps (as offppo_zoo_m2) with GePPO's clip scaling
#   (2 / (M + 1): the clip 0.133);
# - offppo_zoo_geppo_clip_epochs: offppo_zoo_geppo_clip with PPO's n_epochs (10) in every update (epochs
#   "per_update"), so three times PPO's Adam steps per rollout at the clip 0.1.
# Reading, on seeds 0-2 against ppo_zoo's seeds 0-2: a variant that passes by the screens' per-task test (no
# collapse, seed-mean mean evaluation above ppo_zoo's, seed-mean final at most 5% below) becomes the candidate of a
# five-task screen (its rule written before its runs). If neither does, the notes record that no replay of 2-3
# rollouts run here (clips 0.1-0.2, a third of to three times PPO's Adam steps) matches PPO on Swimmer.
#   python -m benchmarks.runner benchmarks/grids/zoo_swimmer.yml --jobs 2
#   python -m benchmarks.seed_table zoo_swimmer/offppo_zoo_m1 zoo_confirm/ppo_zoo --envs Swimmer-v4 --seeds 0 1 2
name: zoo_swimmer
paper_table: false
description: >-
  Swimmer-v4 at 1M steps, seeds 0-2: the zoo's tuned PPO entry converted with a one-rollout replay
  (offppo_zoo_m1), a two-rollout replay at PPO's steps (offppo_zoo_m2) and a 3-rollout one with GePPO's clip
  scaling (offppo_zoo_geppo_clip), then that clip on two rollouts (offppo_zoo_m2_clip) and with three times
  PPO's Adam steps (offppo_zoo_geppo_clip_epochs), against zoo_confirm's ppo_zoo; is the std's fall under reuse on
  Swimmer the replay's, and what limits it?
hyperparams_dir: rl_zoo3
envs: [Swimmer-v4]
seeds: [0, 1, 2]
n_timesteps: 1000000
eval_freq: 10000
n_eval_episodes: 5
checkpoint_freq: 50000
variants:
  offppo_zoo_m1:
    algo: offppo
    hyperparams: ppo
    from_ppo_hyperparams: {replay_rollouts: 1, minibatches: fixed_size, clip_scale: 1.0, lr_adaptation: null, advantage: gae, epochs: per_sample}
  offppo_zoo_m2:
    algo: offppo
    hyperparams: ppo
    from_ppo_hyperparams: {replay_rollouts: 2, minibatches: fixed_size, clip_scale: 1.0, lr_adaptation: null, advantage: gae, epochs: per_sample}
  offppo_zoo_geppo_clip:
    algo: offppo
    hyperparams: ppo
    from_ppo_hyperparams: {replay_rollouts: 3, minibatches: fixed_size, clip_scale: geppo, lr_adaptation: null, advantage: gae, epochs: per_sample}
  offppo_zoo_m2_clip:
    algo: offppo
    hyperparams: ppo
    from_ppo_hyperparams: {replay_rollouts: 2, minibatches: fixed_size, clip_scale: geppo, lr_adaptation: null, advantage: gae, epochs: per_sample}
  offppo_zoo_geppo_clip_epochs:
    algo: offppo
    hyperparams: ppo
    from_ppo_hyperparams: {replay_rollouts: 3, minibatches: fixed_size, clip_scale: geppo, lr_adaptation: null, advantage: gae, epochs: per_update}
reference:
  zoo_confirm: [ppo_zoo]
