"""late_lr's decision rule (benchmarks/grids/late_lr.yml) over seeds 0-2, against reuse_confirm's offppo_reuse.

Run from the repository root: ``python benchmarks/results/late_lr/decide.py``. Per task and variant: each seed's
mean evaluation return (over all its evaluations) and final return (mean of its last five), their means over
the seeds, and the rule's three tests. A variant with a seed not finished yet is listed as such.
"""

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))  # the repository root, for benchmarks.stats
from benchmarks.stats import seed_scores

RESULTS = Path(sys.argv[1] if len(sys.argv) > 1 else "benchmarks/results")
TASKS = ("Hopper-v4", "HalfCheetah-v4")
SEEDS = (0, 1, 2)
REFERENCE = ("reuse_confirm", "offppo_reuse")
ROWS = (REFERENCE, ("reuse_confirm", "ppo_matched"), ("late_lr", "offppo_value_lr"), ("late_lr", "offppo_lr_floor"))
CANDIDATES = ("offppo_value_lr", "offppo_lr_floor")


def seed_stats(grid: str, env_id: str, variant: str) -> np.ndarray | None:
    """``[seed, (mean evaluation, final return, diverged)]``, or ``None`` while a seed is unfinished."""
    scores = seed_scores(RESULTS, grid, env_id, variant, SEEDS)
    return None if scores is None else scores[:, :3]


def main() -> None:
    header = [
        "task",
        "variant",
        "mean evaluation (seeds 0, 1, 2)",
        "final return (seeds 0, 1, 2)",
        "final vs reference",
        "mean evaluation vs reference",
        "diverged",
    ]
    print("| " + " | ".join(header) + " |")
    print("|---|---|---|---|---|---|---|")
    passes: dict[str, list[bool]] = {v: [] for v in CANDIDATES}
    for env_id in TASKS:
        reference = seed_stats(env_id=env_id, grid=REFERENCE[0], variant=REFERENCE[1])
        assert reference is not None, "reuse_confirm's offppo_reuse seeds 0-2 are committed"
        ref_mean, ref_final = reference[:, 0].mean(), reference[:, 1].mean()
        for grid, variant in ROWS:
            stats = seed_stats(grid, env_id, variant)
            if stats is None:
                print(f"| {env_id} | {variant} | not finished | | | | |")
                continue
            mean, final = stats[:, 0].mean(), stats[:, 1].mean()
            per_seed = [", ".join(f"{x:.0f}" for x in stats[:, i]) for i in (0, 1)]
            print(
                f"| {env_id} | {variant} | {mean:.0f} ({per_seed[0]}) | {final:.0f} ({per_seed[1]}) "
                f"| {final / ref_final - 1:+.1%} | {mean / ref_mean - 1:+.1%} | {int(stats[:, 2].sum())} |"
            )
            if variant in passes:
                # Stability, late learning, early learning kept (at most 5% below).
                passes[variant] += [stats[:, 2].sum() == 0, final > ref_final, mean >= 0.95 * ref_mean]
    print()
    for variant, tests in passes.items():
        if len(tests) < 3 * len(TASKS):
            print(f"{variant}: not decided (runs missing)")
        else:
            print(f"{variant}: {'promising' if all(tests) else 'not promising'} (tests per task: stable, final up, mean kept)")


if __name__ == "__main__":
    main()
