"""zoo_screen4's decision rule (benchmarks/grids/zoo_screen4.yml), over seeds 0-2 at 1M steps on five tasks.

Run from the repository root: ``python benchmarks/results/zoo_screen4/decide.py [results]``. The rule is
zoo_screen2's, on all five of zoo_confirm's tasks and with this grid's one candidate (``offppo_zoo_passes``): the
references are zoo_confirm's ``ppo_zoo`` and ``offppo_zoo`` (seeds 0-2); a candidate passes on a task if no seed
collapses, its seed-mean mean evaluation is above ppo_zoo's and its seed-mean final at most 5% below; it replaces
offppo_zoo if it passes on at least 3 of the 5 tasks, on at least as many as offppo_zoo, with a larger geometric
mean of the mean-evaluation ratios. Nothing is decided while a seed is unfinished.
"""

import importlib.util
from pathlib import Path

CANDIDATES = (("zoo_screen4", "offppo_zoo_passes"),)
TASKS = ("Walker2d-v4", "Hopper-v4", "HalfCheetah-v4", "Ant-v4", "Swimmer-v4")


def main() -> None:
    script = Path(__file__).resolve().parents[1] / "zoo_screen2" / "decide.py"
    spec = importlib.util.spec_from_file_location("zoo_screen2_decide", script)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # reads the results folder from sys.argv, as run directly
    module.main(CANDIDATES, tasks=TASKS, min_passes=3)


if __name__ == "__main__":
    main()
