"""zoo_screen3's decision rule (benchmarks/grids/zoo_screen3.yml), over seeds 0-2 at 1M steps.

Run from the repository root: ``python benchmarks/results/zoo_screen3/decide.py [results]``.

- On Walker2d, Hopper and HalfCheetah the rule is zoo_screen2's (:mod:`benchmarks.screen_rule`) with this grid's
  one candidate (``offppo_zoo_newstd``): the references are zoo_confirm's
  ``ppo_zoo`` and ``offppo_zoo`` (seeds 0-2), a candidate passes on a task if no seed collapses, its seed-mean mean
  evaluation is above ppo_zoo's and its seed-mean final at most 5% below, and it qualifies if it passes on at least
  2 of the 3 tasks, on at least as many as offppo_zoo, with a larger geometric mean of the mean-evaluation ratios.
- The amendment (07:45, before any Ant or Swimmer run) adds: on Ant-v4 and on Swimmer-v4 no seed of the candidate
  collapses and its seed-mean mean evaluation is above offppo_zoo's.

It replaces offppo_zoo only if both hold. Nothing is decided while a seed is unfinished.
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))  # the repository root, for benchmarks.screen_rule
from benchmarks.screen_rule import INCUMBENT, REFERENCE, decide, seed_stats

RESULTS = Path(sys.argv[1] if len(sys.argv) > 1 else "benchmarks/results")
TASKS = ("Walker2d-v4", "Hopper-v4", "HalfCheetah-v4")
CANDIDATE = ("zoo_screen3", "offppo_zoo_newstd")
AMENDED_TASKS = ("Ant-v4", "Swimmer-v4")


def amended_clause() -> bool | None:
    """Print the Ant/Swimmer table; ``True``/``False`` for the clause, ``None`` while a run is missing."""
    print()
    print("| task | variant | mean evaluation (seeds 0, 1, 2) | final (seeds 0, 1, 2) | vs offppo_zoo | collapsed seeds |")
    print("|---|---|---|---|---|---|")
    verdicts: list[bool] = []
    missing = False
    for env_id in AMENDED_TASKS:
        incumbent = seed_stats(RESULTS, INCUMBENT[0], env_id, INCUMBENT[1])
        for grid, variant in (REFERENCE, INCUMBENT, CANDIDATE):
            stats = seed_stats(RESULTS, grid, env_id, variant)
            if stats is None:
                print(f"| {env_id} | {variant} | not finished | | | |")
                missing = True
                continue
            per_seed = [", ".join(f"{x:.0f}" for x in stats[:, i]) for i in (0, 1)]
            mean, final = stats[:, 0].mean(), stats[:, 1].mean()
            versus = ""
            if variant == CANDIDATE[1] and incumbent is not None:
                versus = f"{mean / incumbent[:, 0].mean() - 1:+.1%}"
                verdicts.append(bool(stats[:, 2].sum() == 0 and mean > incumbent[:, 0].mean()))
            print(
                f"| {env_id} | {variant} | {mean:.0f} ({per_seed[0]}) | {final:.0f} ({per_seed[1]}) | {versus} | "
                f"{int(stats[:, 2].sum())} |"
            )
    print()
    if missing:
        print("Ant-v4 and Swimmer-v4 clause: not decided, runs missing.")
        return None
    holds = all(verdicts)
    verdict = "holds" if holds else "fails"
    print(f"Ant-v4 and Swimmer-v4 clause (no collapse, mean evaluation above offppo_zoo's on both): {verdict}")
    return holds


def main() -> None:
    qualify = decide(RESULTS, (CANDIDATE,), TASKS, min_passes=2)
    extra = amended_clause()
    if qualify is None or extra is None:
        print("zoo_screen3: not decided, runs missing.")
    elif qualify and extra:
        print(f"zoo_screen3: {CANDIDATE[1]} replaces offppo_zoo")
    else:
        print("zoo_screen3: offppo_zoo stays")


if __name__ == "__main__":
    main()
