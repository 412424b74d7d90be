# Confirmation for issue 39: OffPolicyPPO with reuse on top of rl-zoo3's tuned PPO, against that PPO, at 1M steps.
#
# ppo_zoo: rl-zoo3's own PPO entries (installed rl_zoo3/hyperparams/ppo.yml, 2.9.2; VecNormalize), as zoo_screen's.
# offppo_zoo: the same entries through sb3_offppo.from_ppo_hyperparams with the arguments zoo_screen's rule chose
# (benchmarks/results/zoo_screen/notes.md): a 3-rollout replay, every stored sample in every update, PPO's minibatch
# count and clip range, GAE's advantage, the zoo's rate; added before its first run here.
#
# Decision rule, written before any run (2026-12-21), the issue's "Done when":
# - Statistics over seeds 0-4 per task: IQM with 95% stratified-bootstrap CIs (rliable, as the report) of the
#   mean evaluation return (all 101 evaluations) and of the final return (mean of the last five evaluations).
# - offppo_zoo wins if all of these hold: no run diverges; its mean-evaluation IQM is above ppo_zoo's on at least
#   4 of the 5 tasks, with the two intervals apart on at least 2; on no task is its final-return IQM more than 5%
#   below ppo_zoo's; its sample-efficiency ratio against ppo_zoo (the report's: ppo_zoo's 1M-step final return
#   reached in 1/x of the steps) is at least 1.5 on at least 3 tasks; it reaches the paper's threshold of 3000 on
#   Hopper, HalfCheetah and Walker2d in at least 3 of 5 seeds each; and its training steps/s (evaluation excluded)
#   is at least ppo_zoo's on every task, the runs made on the same machine two at a time.
# - If it wins, hyperparams/offppo.yml's MuJoCo entries become offppo_zoo's (from_ppo entries) and today's
#   recommended configuration stays reachable through -conf. If it misses, the notes explain why from the
#   diagnostics (KL, TV, std, rate, ESS) and the next rule is screened.
#   python -m benchmarks.runner benchmarks/grids/zoo_confirm.yml --jobs 2
#
# Amendment, written 2026-12-21 at 16:34 UTC, before zoo_screen5's joint rule or zoo_screen7's rule had decided
# (some of their seeds 0-2 known; their notes list which): how a screen's candidate that "replaces offppo_zoo"
# enters this grid, since those screens ran at this grid's protocol (1M steps, seeds 0-2).
# - It is added below as a variant of its screen name, its spec key for key the screen's (tested), and judged by
#   the rule above unchanged, in offppo_zoo's place: python benchmarks/results/zoo_confirm/decide.py --candidate
#   NAME. offppo_zoo's runs stay here as the earlier candidate's.
# - Its seeds 0-2 are the screen's runs, adopted (python -m benchmarks.adopt_runs: same spec, same seeds; a rerun
#   here would repeat them, tests/test_adopt_runs.py); seeds 3-4 run here.
# - Because the screen chose it on seeds 0-2, the notes also give seeds 3-4 alone against ppo_zoo's seeds 3-4 (per
#   task, the seed-mean mean evaluation and final return) and say where they disagree with the rule's verdict.
#
# Second amendment, written 2026-12-21 at 18:50 UTC, before any seed 3 or 4 run of this grid: what the screens'
# candidate changes if it does not win. The rule above cannot be won by any conversion that keeps the zoo's Hopper
# entry (its threshold clause; notes.md, "out of reach", 25 runs), so a win is not expected. Its consequence stays as
# written for hyperparams/offppo.yml's MuJoCo entries. For sb3_offppo.from_ppo_hyperparams' own defaults (today
# offppo_zoo's arguments, which fall on Ant on all three seeds), the held-out seeds decide:
# - The defaults become offppo_zoo_passes' arguments (epochs="per_sample") if, on seeds 3-4 against ppo_zoo's seeds
#   3-4, it passes the screens' per-task test (benchmarks.screen_rule.task_pass: no seed collapsed, seed-mean mean
#   evaluation above ppo_zoo's, seed-mean final at most 5% below) on at least 3 of the 5 tasks, the number zoo_screen5's
#   joint rule asked of it on seeds 0-2. Otherwise they stay, and the notes say so.
# - decide.py --candidate offppo_zoo_passes prints this test and its verdict ("pending" while a seed 3-4 run of either
#   variant is unfinished).
name: zoo_confirm
paper_table: false
description: >-
  rl-zoo3's tuned PPO (ppo_zoo: the installed rl_zoo3/hyperparams/ppo.yml, VecNormalize) against the same entries
  with reuse (offppo_zoo: sb3_offppo.from_ppo_hyperparams, the arguments zoo_screen chose), five MuJoCo v4 tasks,
  1M steps, seeds 0-4.
hyperparams_dir: rl_zoo3
envs: [Swimmer-v4, Hopper-v4, HalfCheetah-v4, Walker2d-v4, Ant-v4]
seeds: "0-4"
n_timesteps: 1000000
eval_freq: 10000
n_eval_episodes: 5
checkpoint_freq: 50000
# epochs: per_update, pinned below when from_ppo_hyperparams' default became per_sample (zoo_confirm.yml's second
# amendment): the value these variants always had, so their resolved hyperparameters and runs are unchanged.
variants:
  ppo_zoo:
    algo: ppo
    hyperparams: ppo
  # zoo_screen's choice (decided 2026-12-21 by its rule: offppo_zoo_gae, passes on 3 of 3 tasks, geometric mean of
  # the mean-evaluation ratios 1.298 against fullclip's 1.135 and geppo's 0.943), added before its first run here.
  offppo_zoo:
    algo: offppo
    hyperparams: ppo
    from_ppo_hyperparams: {replay_rollouts: 3, minibatches: fixed_count, clip_scale: 1.0, lr_adaptation: null, advantage: gae, epochs: per_update}
  # zoo_screen5's joint choice, added at 18:05 UTC on 2026-12-21 by the amendment above: zoo_screen4's candidate
  # (PPO's passes per sample) passes on 4 of 5 tasks with a geometric mean of 0.892 against offppo_zoo's 0.706, and
  # zoo_screen5's own can no longer reach the 3 passes it needs (Walker2d's final -8.6%, Swimmer, and a collapse on
  # Ant seed 1), whatever its unfinished seeds give. Its seeds 0-2 are zoo_screen4's runs, adopted.
  offppo_zoo_passes:
    algo: offppo
    hyperparams: ppo
    from_ppo_hyperparams: {replay_rollouts: 3, minibatches: fixed_count, clip_scale: 1.0, lr_adaptation: null, advantage: gae, epochs: per_sample}
efficiency_target: zoo_confirm/ppo_zoo
