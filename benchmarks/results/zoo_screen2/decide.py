"""zoo_screen2's decision rule (benchmarks/grids/zoo_screen2.yml), over seeds 0-2 at 1M steps.

Run from the repository root: ``python benchmarks/results/zoo_screen2/decide.py [results]``. The references are
zoo_confirm's runs of the same specs (ppo_zoo and offppo_zoo, seeds 0-2); the candidates are this grid's. Per task
and variant: each seed's mean evaluation return (all its evaluations), final return (mean of its last five) and
whether it collapsed (diverged, or a final below half its best evaluation), and their means over the seeds. A
variant passes on a task if no seed collapses, its seed-mean mean evaluation is above ppo_zoo's and its seed-mean
final at most 5% below ppo_zoo's. A candidate replaces offppo_zoo if it passes on at least 2 of the 3 tasks and on
at least as many as offppo_zoo, and its geometric mean of the mean-evaluation ratios is above offppo_zoo's (both
qualifying: the larger). A variant with a seed not finished yet is listed as such and nothing is decided.
"""

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))  # the repository root, for benchmarks.stats
from benchmarks.stats import screen_scores, seed_scores

RESULTS = Path(sys.argv[1] if len(sys.argv) > 1 else "benchmarks/results")
TASKS = ("Walker2d-v4", "Hopper-v4", "HalfCheetah-v4")
SEEDS = (0, 1, 2)
REFERENCE = ("zoo_confirm", "ppo_zoo")
INCUMBENT = ("zoo_confirm", "offppo_zoo")
CANDIDATES = (("zoo_screen2", "offppo_zoo_klbrake"), ("zoo_screen2", "offppo_zoo_m2"))


def seed_stats(grid: str, env_id: str, variant: str) -> np.ndarray | None:
    """``[seed, (mean evaluation, final return, collapsed)]``, or ``None`` while a seed is unfinished."""
    scores = seed_scores(RESULTS, grid, env_id, variant, SEEDS)
    return None if scores is None else screen_scores(scores)


def main(
    candidates: tuple[tuple[str, str], ...] = CANDIDATES, tasks: tuple[str, ...] = TASKS, min_passes: int = 2
) -> list[str] | None:
    """Print the rule's table and verdict for ``candidates`` (``(grid, variant)`` pairs) on ``tasks``; return the
    candidates that qualify, passing on at least ``min_passes`` tasks (``None`` while runs are missing).
    zoo_screen3's and zoo_screen4's decide.py call it with their own candidate (zoo_screen4 on five tasks)."""
    print(
        "| task | variant | mean evaluation (seeds 0, 1, 2) | final (seeds 0, 1, 2) | vs ppo_zoo | final vs ppo_zoo | passes |"
    )
    print("|---|---|---|---|---|---|---|")
    verdicts: dict[str, list[tuple[bool, float]]] = {}
    for env_id in tasks:
        reference = seed_stats(REFERENCE[0], env_id, REFERENCE[1])
        for grid, variant in (REFERENCE, INCUMBENT, *candidates):
            stats = seed_stats(grid, env_id, variant)
            if stats is None:
                print(f"| {env_id} | {variant} | not finished | | | | |")
                continue
            per_seed = [", ".join(f"{x:.0f}" for x in stats[:, i]) for i in (0, 1)]
            mean, final = stats[:, 0].mean(), stats[:, 1].mean()
            cells = ["", "", ""]
            if variant != REFERENCE[1] and reference is not None:
                ref_mean, ref_final = reference[:, 0].mean(), reference[:, 1].mean()
                ok = stats[:, 2].sum() == 0 and mean > ref_mean and final >= 0.95 * ref_final
                verdicts.setdefault(variant, []).append((bool(ok), mean / ref_mean))
                cells = [f"{mean / ref_mean - 1:+.1%}", f"{final / ref_final - 1:+.1%}", "yes" if ok else "no"]
            print(
                f"| {env_id} | {variant} | {mean:.0f} ({per_seed[0]}) | {final:.0f} ({per_seed[1]}) | "
                + " | ".join(cells)
                + " |"
            )
    print()
    names = [INCUMBENT[1]] + [v for _, v in candidates]
    if any(len(verdicts.get(v, [])) < len(tasks) for v in names):
        print("Not decided: runs missing.")
        return None
    passes = {v: sum(ok for ok, _ in verdicts[v]) for v in names}
    geo = {v: float(np.exp(np.mean(np.log([r for _, r in verdicts[v]])))) for v in names}
    for v in names:
        print(f"{v}: passes on {passes[v]} of {len(tasks)} tasks, geometric mean ratio {geo[v]:.3f}")
    qualify = [
        v
        for _, v in candidates
        if passes[v] >= min_passes and passes[v] >= passes[INCUMBENT[1]] and geo[v] > geo[INCUMBENT[1]]
    ]
    if qualify:
        print(f"replaces offppo_zoo: {max(qualify, key=geo.__getitem__)}")
    else:
        print("offppo_zoo stays: no candidate qualifies")
    return qualify


if __name__ == "__main__":
    main()
