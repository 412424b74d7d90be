"""zoo_screen's decision rule (benchmarks/grids/zoo_screen.yml) over seeds 0-2, against ppo_zoo.

Run from the repository root: ``python benchmarks/results/zoo_screen/decide.py``. Per task and variant: each seed's
mean evaluation return (over all its evaluations), final return (mean of its last five) and whether it collapsed
(diverged, or a final below half its best evaluation); their means over the seeds; then the rule: a candidate passes
on a task if no seed collapses, its mean evaluation is above ppo_zoo's and its final is at most 5% below ppo_zoo's;
it is promising if it passes on 2 of the 3 tasks; the promising one with the larger geometric mean of the
mean-evaluation ratios is confirmed. A variant with a seed not finished yet is listed as such.
"""

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))  # the repository root, for benchmarks.stats
from benchmarks.stats import screen_scores, seed_scores

RESULTS = Path(sys.argv[1] if len(sys.argv) > 1 else "benchmarks/results")
GRID = "zoo_screen"
TASKS = ("HalfCheetah-v4", "Walker2d-v4", "Hopper-v4")
SEEDS = (0, 1, 2)
REFERENCE = "ppo_zoo"
CANDIDATES = ("offppo_zoo_geppo", "offppo_zoo_fullclip", "offppo_zoo_gae")  # the last: round 2


def seed_stats(env_id: str, variant: str) -> np.ndarray | None:
    """``[seed, (mean evaluation, final return, collapsed)]``, or ``None`` while a seed is unfinished."""
    scores = seed_scores(RESULTS, GRID, env_id, variant, SEEDS)
    return None if scores is None else screen_scores(scores)


def main() -> None:
    header = [
        "task",
        "variant",
        "mean evaluation (seeds 0, 1, 2)",
        "final return (seeds 0, 1, 2)",
        "mean evaluation vs ppo_zoo",
        "final vs ppo_zoo",
        "collapsed",
        "passes",
    ]
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    passes: dict[str, list[bool]] = {v: [] for v in CANDIDATES}
    ratios: dict[str, list[float]] = {v: [] for v in CANDIDATES}
    for env_id in TASKS:
        reference = seed_stats(env_id, REFERENCE)
        for variant in (REFERENCE, *CANDIDATES):
            stats = seed_stats(env_id, variant)
            if stats is None:
                print(f"| {env_id} | {variant} | not finished |" + " |" * (len(header) - 3))
                continue
            mean, final = stats[:, 0].mean(), stats[:, 1].mean()
            per_seed = [", ".join(f"{x:.0f}" for x in stats[:, i]) for i in (0, 1)]
            versus, verdict = ["", ""], ""
            if variant != REFERENCE and reference is not None:
                ref_mean, ref_final = reference[:, 0].mean(), reference[:, 1].mean()
                versus = [f"{mean / ref_mean - 1:+.1%}", f"{final / ref_final - 1:+.1%}"]
                ok = stats[:, 2].sum() == 0 and mean > ref_mean and final >= 0.95 * ref_final
                passes[variant].append(bool(ok))
                ratios[variant].append(mean / ref_mean)
                verdict = "yes" if ok else "no"
            print(
                f"| {env_id} | {variant} | {mean:.0f} ({per_seed[0]}) | {final:.0f} ({per_seed[1]}) "
                f"| {versus[0]} | {versus[1]} | {int(stats[:, 2].sum())} | {verdict} |"
            )
    print()
    promising = {}
    for variant in CANDIDATES:
        if len(passes[variant]) < len(TASKS):
            print(f"{variant}: not decided (runs missing)")
            continue
        geo = float(np.exp(np.mean(np.log(ratios[variant]))))
        ok = sum(passes[variant]) >= 2
        verdict = "promising" if ok else "not promising"
        print(f"{variant}: passes on {sum(passes[variant])} of {len(TASKS)} tasks, geometric mean ratio {geo:.3f}: {verdict}")
        if ok:
            promising[variant] = geo
    if promising:
        print(f"confirmed as offppo_zoo: {max(promising, key=promising.__getitem__)}")
    elif all(len(passes[v]) == len(TASKS) for v in CANDIDATES):
        print("no candidate is promising: nothing is confirmed")


if __name__ == "__main__":
    main()
