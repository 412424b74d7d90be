"""zoo_confirm's decision rule (written in benchmarks/grids/zoo_confirm.yml before any run), offppo_zoo against ppo_zoo.

Run from the repository root: ``python benchmarks/results/zoo_confirm/decide.py [results] [--reps N] [--candidate
VARIANT]``; ``--candidate`` applies the same rule to a screen's candidate that replaced offppo_zoo (the grid file's
amendment of 2026-12-21), and then prints the second amendment's held-out test on its seeds 3-4, which decides
``from_ppo_hyperparams``' defaults. It prints, per
task, the finished seeds of each variant and every quantity the rule names, then each clause with its verdict; a
clause whose tasks are not all finished (seeds 0-4 of both variants) reads "pending", with what the finished seeds
say so far. The quantities are computed as the report computes them:

- mean evaluation return: the mean of a run's evaluations (all 101), as ``benchmarks.stats.mean_eval_return``;
- final return: the mean of a run's last five evaluations (the rule's definition);
- IQM and 95% stratified-bootstrap interval over seeds: ``benchmarks.stats.iqm_with_ci`` (rliable);
- sample-efficiency ratio: ``benchmarks.efficiency`` with ppo_zoo's 1M-step final return as the target
  (``efficiency_target: zoo_confirm/ppo_zoo``);
- the paper's threshold reached: the evaluation curve at or above it at some evaluation
  (``stats.time_to_threshold``, as Table 1 reads it from the evaluations);
- training steps/s: ``done.json``'s ``steps_per_s`` (``num_timesteps / train_wall_s``: evaluation and checkpoints
  excluded), the mean over seeds; both variants ran two at a time on the same machine (``meta.json`` names its CPU).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))  # the repository root, for the report's own statistics
from benchmarks import efficiency
from benchmarks.screen_rule import seed_stats, task_pass
from benchmarks.stats import THRESHOLDS, iqm_with_ci, task_of, time_to_threshold
from benchmarks.storage import read_json

GRID = "zoo_confirm"
TASKS = ("Swimmer-v4", "Hopper-v4", "HalfCheetah-v4", "Walker2d-v4", "Ant-v4")
THRESHOLD_TASKS = ("Hopper-v4", "HalfCheetah-v4", "Walker2d-v4")
SEEDS = tuple(range(5))
REFERENCE, CANDIDATE = "ppo_zoo", "offppo_zoo"
BUDGET = 1_000_000
HELD_OUT = (3, 4)  # the seeds a screen's candidate was not chosen on (the grid file's amendments)
HELD_OUT_PASSES = 3  # the second amendment: passes needed on HELD_OUT for from_ppo_hyperparams' defaults


def finished(results: Path, env_id: str, variant: str) -> list[dict]:
    """The finished seeds of one variant on one task: evaluation curve, done.json and steps/s."""
    runs = []
    for seed in SEEDS:
        run_dir = results / GRID / env_id / variant / f"seed_{seed}"
        if not (run_dir / "done.json").exists():
            continue
        done = read_json(run_dir / "done.json")
        evals = pd.read_csv(run_dir / "evals.csv")
        runs.append(
            {
                "seed": seed,
                "steps": evals["timesteps"].to_numpy(dtype=float),
                "returns": evals["mean_return"].to_numpy(dtype=float),
                "diverged": "diverged" in done,
                "steps_per_s": float(done["steps_per_s"]),
            }
        )
    return runs


def iqm_ci(values: list[float], reps: int) -> tuple[float, float, float]:
    return iqm_with_ci({"runs": np.asarray(values, dtype=float)[:, None]}, reps)["runs"]


def task_row(results: Path, env_id: str, reps: int, candidate: str = CANDIDATE) -> dict:
    """Every quantity of the rule on one task (those that need both variants only when both have runs)."""
    row: dict = {"env_id": env_id, "candidate": candidate}
    for variant in (REFERENCE, candidate):
        runs = finished(results, env_id, variant)
        row[variant] = runs
        if not runs:
            continue
        row[f"{variant}.mean"] = iqm_ci([r["returns"].mean() for r in runs], reps)
        row[f"{variant}.final"] = iqm_ci([r["returns"][-efficiency.WINDOW :].mean() for r in runs], reps)
        row[f"{variant}.steps_per_s"] = float(np.mean([r["steps_per_s"] for r in runs]))
        threshold = THRESHOLDS[task_of(env_id)]
        row[f"{variant}.reached"] = sum(time_to_threshold(r["steps"], r["returns"], threshold) is not None for r in runs)
    if row[REFERENCE] and row[candidate]:
        target = efficiency.target_return([r["returns"] for r in row[REFERENCE]])
        length = min(len(r["returns"]) for r in row[candidate])
        curves = np.array([r["returns"][:length] for r in row[candidate]])
        row["target"] = target
        row["ratio"] = efficiency.efficiency_ratio(row[candidate][0]["steps"][:length], curves, target, BUDGET, reps)
    return row


def fmt(ci: tuple[float, float, float] | None) -> str:
    return "" if ci is None else f"{ci[0]:.0f} [{ci[1]:.0f}, {ci[2]:.0f}]"


def clause(name: str, complete: bool, holds: bool, detail: str) -> bool | None:
    verdict = ("holds" if holds else "fails") if complete else f"pending (so far it {'holds' if holds else 'fails'})"
    print(f"- {name}: {verdict}. {detail}")
    return holds if complete else None


def held_out(results: Path, candidate: str) -> bool | None:
    """The second amendment's test: the screens' per-task test (:func:`benchmarks.screen_rule.task_pass`) on seeds
    3-4 alone, the candidate's against ppo_zoo's; prints a row per task and the verdict on from_ppo_hyperparams'
    defaults. Returns whether it holds, ``None`` while a seed 3-4 run of either variant is unfinished."""
    print(f"\nHeld-out seeds {', '.join(map(str, HELD_OUT))} alone (the grid file's amendments; seed means):\n")
    print(f"| task | ppo_zoo mean evaluation / final | {candidate} | collapsed | passes |")
    print("|---|---|---|---|---|")
    passes, complete = 0, True
    for env_id in TASKS:
        reference, stats = (seed_stats(results, GRID, env_id, v, HELD_OUT) for v in (REFERENCE, candidate))
        if reference is None or stats is None:
            complete = False
            print(f"| {env_id} | not finished | | | |")
            continue
        passed = task_pass(reference, stats)[0]
        passes += passed
        cells = [f"{s[:, 0].mean():.0f} / {s[:, 1].mean():.0f}" for s in (reference, stats)]
        print(f"| {env_id} | {cells[0]} | {cells[1]} | {int(stats[:, 2].sum())} | {'yes' if passed else 'no'} |")
    holds = passes >= HELD_OUT_PASSES
    verdict = ("holds" if holds else "fails") if complete else "pending"
    count = f"{passes} of {len(TASKS)}" if complete else f"{passes} so far"
    print(f"\n- passes on >= {HELD_OUT_PASSES} of {len(TASKS)} tasks on the held-out seeds: {verdict} ({count}).")
    if complete:
        change = f"become {candidate}'s arguments" if holds else "stay offppo_zoo's"
        print(f"\nfrom_ppo_hyperparams' defaults (the second amendment): {change}.")
    return holds if complete else None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", nargs="?", default="benchmarks/results", type=Path)
    parser.add_argument("--reps", type=int, default=2000, help="bootstrap resamples (the report's default)")
    parser.add_argument("--candidate", default=CANDIDATE, help="the variant judged against ppo_zoo")
    args = parser.parse_args(argv)
    candidate = args.candidate
    rows = [task_row(args.results, env_id, args.reps, candidate) for env_id in TASKS]
    header = [
        "task",
        f"seeds ppo_zoo / {candidate}",
        "mean evaluation IQM ppo_zoo",
        candidate,
        "final IQM ppo_zoo",
        candidate,
        "efficiency ratio",
        "seeds at the threshold",
        f"steps/s ppo_zoo / {candidate}",
    ]
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for row in rows:
        seeds = " / ".join(",".join(str(r["seed"]) for r in row[v]) or "none" for v in (REFERENCE, candidate))
        ratio = row.get("ratio")
        ratio_text = (
            "" if ratio is None else f"{ratio.ratio:.1f} [{ratio.low:.1f}, {ratio.high:.1f}] (target {row['target']:.0f})"
        )
        reached = " / ".join(str(row.get(f"{v}.reached", "")) for v in (REFERENCE, candidate))
        speed = " / ".join(f"{row[f'{v}.steps_per_s']:.0f}" if row[v] else "" for v in (REFERENCE, candidate))
        cells = [
            row["env_id"],
            seeds,
            fmt(row.get(f"{REFERENCE}.mean")),
            fmt(row.get(f"{candidate}.mean")),
            fmt(row.get(f"{REFERENCE}.final")),
            fmt(row.get(f"{candidate}.final")),
            ratio_text,
            reached,
            speed,
        ]
        print("| " + " | ".join(cells) + " |")
    print()
    both = [r for r in rows if r[REFERENCE] and r[candidate]]
    complete = all(len(r[v]) == len(SEEDS) for r in rows for v in (REFERENCE, candidate))
    print(f"Tasks with runs of both variants: {len(both)} of {len(TASKS)}; all seeds finished: {complete}.")
    verdicts = []
    diverged = [
        f"{r['env_id']} {v} seed {run['seed']}"
        for r in rows
        for v in (REFERENCE, candidate)
        for run in r[v]
        if run["diverged"]
    ]
    verdicts.append(clause("no run diverges", complete, not diverged, f"Diverged: {', '.join(diverged) or 'none'}."))
    above = [r["env_id"] for r in both if r[f"{candidate}.mean"][0] > r[f"{REFERENCE}.mean"][0]]
    apart = [r["env_id"] for r in both if r[f"{candidate}.mean"][1] > r[f"{REFERENCE}.mean"][2]]
    verdicts.append(
        clause(
            "mean-evaluation IQM above ppo_zoo's on >= 4 of 5 tasks, intervals apart on >= 2",
            complete,
            len(above) >= 4 and len(apart) >= 2,
            f"Above on {len(above)} ({', '.join(above) or 'none'}); apart on {len(apart)} ({', '.join(apart) or 'none'}).",
        )
    )
    behind = [
        r["env_id"]
        for r in both
        if r[f"{candidate}.final"][0] < r[f"{REFERENCE}.final"][0] - 0.05 * abs(r[f"{REFERENCE}.final"][0])
    ]
    verdicts.append(
        clause(
            "final-return IQM at most 5% below ppo_zoo's on every task",
            complete,
            not behind,
            f"More than 5% below on: {', '.join(behind) or 'none'}.",
        )
    )
    efficient = [r["env_id"] for r in both if r["ratio"].ratio >= 1.5]
    verdicts.append(
        clause(
            "sample-efficiency ratio >= 1.5 on >= 3 tasks",
            complete,
            len(efficient) >= 3,
            f"At least 1.5 on {len(efficient)} ({', '.join(efficient) or 'none'}).",
        )
    )
    short = [
        f"{r['env_id']} ({r.get(f'{candidate}.reached', 0)} of {len(r[candidate])})"
        for r in rows
        if r["env_id"] in THRESHOLD_TASKS and r.get(f"{candidate}.reached", 0) < 3
    ]
    verdicts.append(
        clause(
            "threshold 3000 reached in >= 3 of 5 seeds on Hopper, HalfCheetah and Walker2d",
            complete,
            not short,
            f"Short of 3 seeds: {', '.join(short) or 'none'}.",
        )
    )
    slower = [r["env_id"] for r in both if r[f"{candidate}.steps_per_s"] < r[f"{REFERENCE}.steps_per_s"]]
    verdicts.append(
        clause(
            "training steps/s at least ppo_zoo's on every task",
            complete,
            not slower,
            f"Slower on: {', '.join(slower) or 'none'}.",
        )
    )
    if None in verdicts:
        print("\nDecision: pending (not all runs finished).")
    else:
        print(f"\nDecision: {candidate} {'wins' if all(verdicts) else 'does not win'} by the rule.")
    if candidate != CANDIDATE:
        held_out(args.results, candidate)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
