"""Per-update diagnostics of a zoo grid (zoo_screen by default; zoo_confirm, zoo_screen2), per task and variant:
medians over the seeds on disk of each run's median over the first and the last 20% of its updates.

Run from the repository root: ``python benchmarks/results/zoo_screen/diagnostics.py [results] [grid]``. Columns
(updates.csv): the exact KL(pi_old || pi_new) of an update, the TV estimate (OffPolicyPPO only), the clip fraction,
the policy's std, the ESS of w = pi_old/mu (OffPolicyPPO only), the value function's explained variance and the
learning rate. Unfinished runs are used as far as they go (their 20% windows are of the updates so far).
"""

import sys
from pathlib import Path

import numpy as np
import pandas as pd

RESULTS = Path(sys.argv[1] if len(sys.argv) > 1 else "benchmarks/results") / (
    sys.argv[2] if len(sys.argv) > 2 else "zoo_screen"
)
COLUMNS = ("kl_pi_old_pi_new", "tv", "clip_fraction", "std", "ess", "explained_variance", "learning_rate")


def read_updates(run_dir: Path) -> pd.DataFrame | None:
    for name in ("updates.csv", "updates.csv.gz"):
        if (run_dir / name).exists():
            return pd.read_csv(run_dir / name)
    return None


def main() -> None:
    print("| task | variant | window | runs | " + " | ".join(COLUMNS) + " |")
    print("|" + "---|" * (4 + len(COLUMNS)))
    for task_dir in sorted(p for p in RESULTS.iterdir() if p.is_dir()):
        for variant_dir in sorted(p for p in task_dir.iterdir() if p.is_dir()):
            frames = [f for f in (read_updates(d) for d in sorted(variant_dir.glob("seed_*"))) if f is not None]
            for window, part in (("first 20%", slice(0, 0.2)), ("last 20%", slice(0.8, 1.0))):
                cells = []
                for column in COLUMNS:
                    per_run = []
                    for frame in frames:
                        if column in frame:
                            n = len(frame)
                            rows = frame[column].iloc[int(part.start * n) : max(int(part.stop * n), int(part.start * n) + 1)]
                            per_run.append(rows.median())
                    cells.append(f"{np.median(per_run):.4g}" if per_run else "")
                print(f"| {task_dir.name} | {variant_dir.name} | {window} | {len(frames)} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
