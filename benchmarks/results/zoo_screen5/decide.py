"""zoo_screen5's decision rule (benchmarks/grids/zoo_screen5.yml), over seeds 0-2 at 1M steps on five tasks, decided
jointly with zoo_screen4.

Run from the repository root: ``python benchmarks/results/zoo_screen5/decide.py [results]``. The rule is
zoo_screen4's (:mod:`benchmarks.screen_rule`) with two candidates, this grid's ``offppo_zoo_ppo_steps`` and
zoo_screen4's ``offppo_zoo_passes``: a candidate qualifies if it passes on at least 3 of the 5 tasks, on at least as
many as offppo_zoo, with a larger geometric mean of the mean-evaluation ratios; the qualifying one with the largest
geometric mean replaces offppo_zoo. Nothing is decided while a seed is unfinished.
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))  # the repository root, for benchmarks.screen_rule
from benchmarks.screen_rule import decide

RESULTS = Path(sys.argv[1] if len(sys.argv) > 1 else "benchmarks/results")
CANDIDATES = (("zoo_screen5", "offppo_zoo_ppo_steps"), ("zoo_screen4", "offppo_zoo_passes"))
TASKS = ("Walker2d-v4", "Hopper-v4", "HalfCheetah-v4", "Ant-v4", "Swimmer-v4")


def main() -> None:
    decide(RESULTS, CANDIDATES, TASKS, min_passes=3)


if __name__ == "__main__":
    main()
