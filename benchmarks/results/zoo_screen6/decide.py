"""zoo_screen6's decision rule (benchmarks/grids/zoo_screen6.yml), over seeds 0-2 at 1M steps on five tasks.

Run from the repository root: ``python benchmarks/results/zoo_screen6/decide.py [results]``. The rule is
zoo_screen4's (:mod:`benchmarks.screen_rule`) with this grid's one candidate, ``offppo_zoo_geppo_steps``, and the
issue's count: it replaces offppo_zoo if it passes on at least 4 of the 5 tasks, on at least as many as offppo_zoo,
with a larger geometric mean of the mean-evaluation ratios. Its Swimmer-v4 runs are zoo_swimmer's
``offppo_zoo_geppo_clip`` (the same spec). Nothing is decided while a seed is unfinished.
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))  # the repository root, for benchmarks.screen_rule
from benchmarks.screen_rule import decide

RESULTS = Path(sys.argv[1] if len(sys.argv) > 1 else "benchmarks/results")
CANDIDATES = (("zoo_screen6", "offppo_zoo_geppo_steps"),)
TASKS = ("Walker2d-v4", "Hopper-v4", "HalfCheetah-v4", "Ant-v4", "Swimmer-v4")
SOURCES = {("offppo_zoo_geppo_steps", "Swimmer-v4"): ("zoo_swimmer", "offppo_zoo_geppo_clip")}


def main() -> None:
    decide(RESULTS, CANDIDATES, TASKS, min_passes=4, sources=SOURCES)


if __name__ == "__main__":
    main()
