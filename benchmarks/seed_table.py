"""Per-seed table of the zoo grids' runs, for their notes (issue 39): one row per task, variant and seed.

The scores are the decision rules' own (:func:`benchmarks.stats.seed_scores` and :func:`~benchmarks.stats.screen_scores`):
the mean of all evaluation returns, the final return (mean of the last five), the best evaluation and whether the run
collapsed (diverged, or a final below half its best evaluation). Beside them, from the run's ``updates.csv``: the
policy's std at the updates that end 20%, 50% and 100% of the run's updates, the median exact KL(pi_old || pi_new)
over the last 20% of the updates, and the training steps/s of ``done.json``. (The report's late KL,
:func:`benchmarks.stats.update_diagnostics`, takes the updates from 80% of the budget's steps on: the same updates
but for one at the edge, a last-digit difference on about a third of the zoo runs. The notes' tables were made with
this one, so it stays.) Seeds not finished are listed with the
steps they reached. The numbers inform the notes; the decision is each grid's ``decide.py``.

    python -m benchmarks.seed_table GRID/VARIANT ... [--results benchmarks/results] [--seeds 0 1 2] [--envs ...]

(the variants first: ``--seeds`` and ``--envs`` take every value after them)
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from benchmarks.grid_spec import parse_grid_variant
from benchmarks.stats import LATE_PHASE, screen_scores, seed_scores
from benchmarks.storage import csv_path, read_json, run_status

TASKS = ("Walker2d-v4", "Hopper-v4", "HalfCheetah-v4", "Ant-v4", "Swimmer-v4")
STD_AT = (0.2, 0.5, 1.0)  # fractions of a run's updates at which its std is read


def seed_row(results: Path, grid: str, env_id: str, variant: str, seed: int) -> dict[str, float | str] | None:
    """One finished run's row (keys: mean, final, best, collapsed, std_20, std_50, std_100, kl_late, steps_per_s), the
    steps it reached as ``{"status": ...}`` while unfinished, or ``None`` when the folder does not exist."""
    run_dir = results / grid / env_id / variant / f"seed_{seed}"
    if not run_dir.exists():
        return None
    status, steps = run_status(run_dir)
    if status != "done":
        return {"status": f"{status} at {steps}"}
    scores = seed_scores(results, grid, env_id, variant, [seed])
    assert scores is not None  # done.json exists
    mean, final, collapsed = screen_scores(scores)[0]
    row: dict[str, float | str] = {"mean": mean, "final": final, "best": scores[0, 3], "collapsed": bool(collapsed)}
    updates_file = csv_path(run_dir, "updates")
    updates = pd.read_csv(updates_file) if updates_file.exists() else pd.DataFrame()
    n = len(updates)
    for frac in STD_AT:
        key = f"std_{round(frac * 100)}"
        row[key] = float(updates["std"].iloc[max(int(frac * n) - 1, 0)]) if "std" in updates and n else float("nan")
    kl = updates["kl_pi_old_pi_new"].iloc[int(LATE_PHASE * n) :].dropna() if "kl_pi_old_pi_new" in updates else pd.Series()
    row["kl_late"] = float(kl.median()) if len(kl) else float("nan")
    row["steps_per_s"] = float(read_json(run_dir / "done.json").get("steps_per_s", float("nan")))
    return row


def table(results: Path, rows: Sequence[tuple[str, str]], envs: Sequence[str], seeds: Sequence[int]) -> list[str]:
    """The markdown lines of the table for ``rows`` (``(grid, variant)`` pairs)."""
    lines = [
        "| task | variant | seed | mean eval | final | best eval | collapsed | std 20% / 50% / 100% | late KL | steps/s |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for env_id in envs:
        for grid, variant in rows:
            for seed in seeds:
                row = seed_row(results, grid, env_id, variant, seed)
                if row is None:
                    continue
                head = f"| {env_id} | {variant} | {seed} |"
                if "status" in row:
                    lines.append(f"{head} {row['status']} | | | | | | |")
                    continue
                std = " / ".join(f"{row[f'std_{round(f * 100)}']:.3f}" for f in STD_AT)
                lines.append(
                    f"{head} {row['mean']:.0f} | {row['final']:.0f} | {row['best']:.0f} |"
                    f" {'yes' if row['collapsed'] else 'no'} | {std} |"
                    f" {row['kl_late']:.4f} | {row['steps_per_s']:.0f} |"
                )
    return lines


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("rows", nargs="+", help="GRID/VARIANT, e.g. zoo_confirm/ppo_zoo")
    parser.add_argument("--results", type=Path, default=Path("benchmarks/results"))
    parser.add_argument("--envs", nargs="+", default=list(TASKS))
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    args = parser.parse_args(argv)
    rows = [parse_grid_variant(r, "rows") for r in args.rows]
    # A misspelt GRID/VARIANT would otherwise give a table without its rows and no word why.
    missing = [f"{g}/{v}" for g, v in rows if not any((args.results / g / e / v).is_dir() for e in args.envs)]
    if missing:
        parser.error(f"no runs of {', '.join(missing)} on {', '.join(args.envs)} under {args.results}")
    print("\n".join(table(args.results, rows, args.envs, args.seeds)))


if __name__ == "__main__":
    main()
