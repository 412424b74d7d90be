# Screen for issue 39: does reuse compose with the settings that make PPO strong (rl-zoo3's tuned PPO)?
#
# Baseline ppo_zoo: rl-zoo3's own PPO entries, read from the installed rl_zoo3/hyperparams/ppo.yml (2.9.2;
# meta.json records the zoo's version), unchanged: VecNormalize on observations and rewards (the evaluation env
# shares the training statistics and reports raw returns), and on HalfCheetah and Hopper 256-256 ReLU networks,
# log_std_init -2, ortho_init False and the tuned rates, gamma, lambda and epochs.
#
# Candidates: the same entries converted by one written rule, sb3_offppo.from_ppo_hyperparams, which keeps every
# key PPO's entry sets and adds GePPO's reuse geometry: a replay of the last M = 3 rollouts, every stored sample in
# every update (sampling "all"), and PPO's number of minibatches per epoch (so minibatches 3 times as large and the
# same gradient steps per update as the zoo's PPO). The step size is the zoo's tuned rate, unadapted: the check
# outside the repository (DESIGN.md section 9) found the TV rule cutting the zoo's rates by another 3x with an
# exact KL per update of about 0.001 and an ESS of 0.99-1.0, so the step size, not staleness, was the limit.
# - offppo_zoo_geppo: PPO's clip range times GePPO's 2 / (M + 1) = 0.5.
# - offppo_zoo_fullclip: PPO's clip range as tuned. With the data nearly on-policy, this asks whether the scaled
#   clip is what keeps the steps small.
#
# Decision rule, written before any run (2026-12-21):
# - Per run: "mean eval" is the mean of all evaluation returns over the 300k steps (31 evaluations), "final" the
#   mean of the last five. A run "collapses" if it diverges (TrainingDivergedError) or its final is below half
#   of its best evaluation.
# - A candidate passes on an env if no seed collapses and its mean over seeds 0-2 of "mean eval" is above
#   ppo_zoo's on that env, and its seed-mean final is no more than 5% below ppo_zoo's.
# - A candidate is promising if it passes on at least 2 of the 3 envs. Among promising candidates, the one with
#   the larger geometric mean over the 3 envs of (its seed-mean "mean eval" / ppo_zoo's) is confirmed as
#   offppo_zoo in zoo_confirm.yml (5 tasks, seeds 0-4, 1M steps). If none is promising, nothing is confirmed: the
#   notes read the diagnostics (KL, TV, std, rate, ESS) and name the next rule to screen.
# - Three seeds cannot separate small effects: the screen only ranks; the confirmation decides.
#
# Round 2, added at 01:50 UTC on 2026-12-21, after seed 0 of round 1 had finished on all three tasks and before any
# round-2 run (so this is no longer blind to round 1's first seeds; the confirmation decides):
# - offppo_zoo_gae: offppo_zoo_fullclip with GAE's advantage (advantage "gae": A = v_j - V(s_j) on the V-trace
#   targets) instead of the paper's (A = r_j + gamma v_{j+1} - V(s_j)). On-policy, the paper's advantage is
#   delta_t + gamma (v_{t+1} - V(s_{t+1})) where GAE's is delta_t + gamma lambda (v_{t+1} - V(s_{t+1})): the zoo's
#   tuned gae_lambda (0.92, 0.95, 0.99) only keeps the meaning it had for PPO with "gae". Why now: fullclip leads
#   PPO early on seed 0 (mean evaluation +9% on HalfCheetah, +27% on Walker2d) but ends below it on Walker2d
#   (final -9%); a rule that keeps what the entry tunes should keep lambda's meaning too.
# - It is judged by the same pass test against ppo_zoo; the configuration confirmed is the promising candidate of
#   either round with the largest geometric mean of the mean-evaluation ratios.
#   python -m benchmarks.runner benchmarks/grids/zoo_screen.yml --jobs 2
#   python benchmarks/results/zoo_screen/decide.py
name: zoo_screen
description: >-
  Hopper-v4, Walker2d-v4 and HalfCheetah-v4 at 300k steps, seeds 0-2. ppo_zoo: rl-zoo3's own tuned PPO entries
  (installed rl_zoo3/hyperparams/ppo.yml, VecNormalize). offppo_zoo_geppo and offppo_zoo_fullclip: the same
  entries through sb3_offppo.from_ppo_hyperparams (a 3-rollout replay, every stored sample in every update,
  PPO's minibatch count; clip times 0.5 or unchanged; the zoo's rate, no step-size rule); round 2,
  offppo_zoo_gae: offppo_zoo_fullclip with GAE's advantage.
hyperparams_dir: rl_zoo3
envs: [HalfCheetah-v4, Walker2d-v4, Hopper-v4]
seeds: [0, 1, 2]
n_timesteps: 300000
eval_freq: 10000
n_eval_episodes: 5
checkpoint_freq: 50000
# epochs: per_update, pinned below when from_ppo_hyperparams' default became per_sample (zoo_confirm.yml's second
# amendment): the value these variants always had, so their resolved hyperparameters and runs are unchanged.
variants:
  ppo_zoo:
    algo: ppo
    hyperparams: ppo
  offppo_zoo_geppo:
    algo: offppo
    hyperparams: ppo
    from_ppo_hyperparams: {replay_rollouts: 3, minibatches: fixed_count, clip_scale: geppo, lr_adaptation: null, advantage: paper, epochs: per_update}
  offppo_zoo_fullclip:
    algo: offppo
    hyperparams: ppo
    from_ppo_hyperparams: {replay_rollouts: 3, minibatches: fixed_count, clip_scale: 1.0, lr_adaptation: null, advantage: paper, epochs: per_update}
  offppo_zoo_gae:
    algo: offppo
    hyperparams: ppo
    from_ppo_hyperparams: {replay_rollouts: 3, minibatches: fixed_count, clip_scale: 1.0, lr_adaptation: null, advantage: gae, epochs: per_update}
