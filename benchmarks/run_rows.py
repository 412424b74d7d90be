"""One row per finished run for a grid's ``notes.md`` run table.

Usage::

    python -m benchmarks.run_rows benchmarks/results/reuse_humanoid/Humanoid-v4/ppo/seed_0 [more run folders]

Prints ``| task | seed | variant | mean evaluation return | last five | best | steps/s | code |``: the mean of
``evals.csv``'s ``mean_return`` over all evaluations (the area under the learning curve), the mean of its last
five, its maximum, ``done.json``'s ``steps_per_s``, and the commit of each attempt of the run in ``meta.json``
(attempts of an earlier, abandoned start of the same folder left out, as the runner does).
"""

import argparse
import csv
import json
import sys
from pathlib import Path
from typing import Any

from benchmarks.efficiency import WINDOW
from benchmarks.run_data import held_attempts


def run_row(run_dir: Path) -> str:
    """The notes row of the finished run in ``run_dir`` (``<env>/<variant>/seed_<k>``)."""
    if not (run_dir / "done.json").exists():
        raise ValueError(f"{run_dir} is not a finished run (no done.json)")
    with open(run_dir / "evals.csv") as f:
        returns = [float(row["mean_return"]) for row in csv.DictReader(f)]
    done = json.loads((run_dir / "done.json").read_text())
    meta = json.loads((run_dir / "meta.json").read_text())
    attempts = meta["attempts"]
    # An older folder's attempts keep no versions of their own; meta.json's top-level ones are the last attempt's.
    attempts[-1] = {"versions": meta.get("versions", {}), **attempts[-1]}
    first, *resumes = held_attempts(attempts)
    code = _commit(first)
    for attempt in resumes:
        code += f", resumed at {_commit(attempt)} from {attempt['from_timesteps'] / 1000:g}k"
    env_id, variant, seed = run_dir.parts[-3], run_dir.parts[-2], run_dir.parts[-1].removeprefix("seed_")
    mean, last, best = sum(returns) / len(returns), sum(returns[-WINDOW:]) / len(returns[-WINDOW:]), max(returns)
    return f"| {env_id} | {seed} | {variant} | {mean:.0f} | {last:.0f} | {best:.0f} | {done['steps_per_s']:.0f} | {code} |"


def _commit(attempt: dict[str, Any]) -> str:
    commit = (attempt.get("versions") or {}).get("git_commit")
    return commit[:7] if commit else "unrecorded"


def main(argv: list[str] | None = None) -> int:
    """Rows of the finished folders; an unfinished one (a glob over a grid catches them) is named on stderr and
    skipped, and the exit status is then 1."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dirs", nargs="+", type=Path)
    skipped = 0
    for run_dir in parser.parse_args(argv).run_dirs:
        try:
            print(run_row(run_dir))
        except ValueError as exc:
            print(f"skipped: {exc}", file=sys.stderr)
            skipped += 1
    return 1 if skipped else 0


if __name__ == "__main__":
    sys.exit(main())
