"""zoo_screen7's decision rule (benchmarks/grids/zoo_screen7.yml), over seeds 0-2 at 1M steps on five tasks.

Run from the repository root: ``python benchmarks/results/zoo_screen7/decide.py [results]``. The rule is
zoo_screen6's (:mod:`benchmarks.screen_rule`, 4 passes of 5) with this grid's one candidate,
``offppo_zoo_clip_cap``, whose runs are other grids' runs of the same spec (:data:`SOURCES`; the grid runs none of
its own). Nothing is decided while a seed is unfinished.
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))  # the repository root, for benchmarks.screen_rule
from benchmarks.screen_rule import decide

RESULTS = Path(sys.argv[1] if len(sys.argv) > 1 else "benchmarks/results")
CANDIDATES = (("zoo_screen7", "offppo_zoo_clip_cap"),)
TASKS = ("Walker2d-v4", "Hopper-v4", "HalfCheetah-v4", "Ant-v4", "Swimmer-v4")
SOURCES = {
    ("offppo_zoo_clip_cap", "Walker2d-v4"): ("zoo_screen5", "offppo_zoo_ppo_steps"),
    ("offppo_zoo_clip_cap", "HalfCheetah-v4"): ("zoo_screen5", "offppo_zoo_ppo_steps"),
    ("offppo_zoo_clip_cap", "Hopper-v4"): ("zoo_screen6", "offppo_zoo_geppo_steps"),
    ("offppo_zoo_clip_cap", "Ant-v4"): ("zoo_screen6", "offppo_zoo_geppo_steps"),
    ("offppo_zoo_clip_cap", "Swimmer-v4"): ("zoo_swimmer", "offppo_zoo_geppo_clip"),
}


def main() -> None:
    decide(RESULTS, CANDIDATES, TASKS, min_passes=4, sources=SOURCES)


if __name__ == "__main__":
    main()
