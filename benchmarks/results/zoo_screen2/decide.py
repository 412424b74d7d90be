"""zoo_screen2's decision rule (benchmarks/grids/zoo_screen2.yml), over seeds 0-2 at 1M steps.

Run from the repository root: ``python benchmarks/results/zoo_screen2/decide.py [results]``. The rule is
:mod:`benchmarks.screen_rule` (written for this grid): against zoo_confirm's ppo_zoo and offppo_zoo, a candidate
replaces offppo_zoo if it passes on at least 2 of the 3 tasks, on at least as many as offppo_zoo, with a larger
geometric mean of the mean-evaluation ratios. Nothing is decided while a seed is unfinished.
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))  # the repository root, for benchmarks.screen_rule
from benchmarks.screen_rule import decide

RESULTS = Path(sys.argv[1] if len(sys.argv) > 1 else "benchmarks/results")
TASKS = ("Walker2d-v4", "Hopper-v4", "HalfCheetah-v4")
CANDIDATES = (("zoo_screen2", "offppo_zoo_klbrake"), ("zoo_screen2", "offppo_zoo_m2"))


def main() -> None:
    decide(RESULTS, CANDIDATES, TASKS, min_passes=2)


if __name__ == "__main__":
    main()
