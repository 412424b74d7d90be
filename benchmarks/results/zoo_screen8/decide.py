"""zoo_screen8's decision rule (benchmarks/grids/zoo_screen8.yml), over seeds 0-2 at 1M steps on five tasks.

Run from the repository root: ``python benchmarks/results/zoo_screen8/decide.py [results]``. The candidate,
``offppo_zoo_passes_cap``, challenges the variant zoo_screen5's joint rule chooses (offppo_zoo if none), which is
decided first and printed above. Its Walker2d-v4 and HalfCheetah-v4 runs are zoo_screen4's ``offppo_zoo_passes``
(the same spec). The grid's order: Swimmer-v4 first; with its three seeds finished and no pass there, the candidate
does not qualify and nothing else is waited for. Otherwise it replaces the choice with at least 4 passes of 5 and
more passes than the choice, or as many and a larger geometric mean of the mean-evaluation ratios.
"""

import importlib.util
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))  # the repository root, for benchmarks.screen_rule
from benchmarks.screen_rule import INCUMBENT, REFERENCE, decide, seed_stats, task_pass

RESULTS = Path(sys.argv[1] if len(sys.argv) > 1 else "benchmarks/results")
CANDIDATE = ("zoo_screen8", "offppo_zoo_passes_cap")
TASKS = ("Walker2d-v4", "Hopper-v4", "HalfCheetah-v4", "Ant-v4", "Swimmer-v4")
SOURCES = {
    ("offppo_zoo_passes_cap", "Walker2d-v4"): ("zoo_screen4", "offppo_zoo_passes"),
    ("offppo_zoo_passes_cap", "HalfCheetah-v4"): ("zoo_screen4", "offppo_zoo_passes"),
}


def _joint_candidates() -> tuple[tuple[str, str], ...]:
    """zoo_screen5's joint rule's candidates, read from its own script so that the two cannot drift apart."""
    script = Path(__file__).resolve().parents[1] / "zoo_screen5" / "decide.py"
    spec = importlib.util.spec_from_file_location("zoo_screen5_decide", script)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return tuple(module.CANDIDATES)


#: zoo_screen5's joint rule: its candidates (its count, 3 passes, is in main()).
JOINT = _joint_candidates()


def main() -> None:
    swimmer = seed_stats(RESULTS, CANDIDATE[0], "Swimmer-v4", CANDIDATE[1])
    reference = seed_stats(RESULTS, REFERENCE[0], "Swimmer-v4", REFERENCE[1])
    if swimmer is not None and reference is not None and not (verdict := task_pass(reference, swimmer))[0]:
        mean, final = verdict[1] - 1, swimmer[:, 1].mean() / reference[:, 1].mean() - 1
        print(
            f"{CANDIDATE[1]} does not pass on Swimmer-v4 (seeds 0-2: mean evaluation {mean:+.1%},"
            f" final {final:+.1%} against ppo_zoo's, {int(swimmer[:, 2].sum())} collapsed): by the grid's order it does"
            " not qualify, and the grid stops."
        )
        return
    print("zoo_screen5's joint rule:\n")
    chosen = decide(RESULTS, JOINT, TASKS, min_passes=3)
    if chosen is None:
        print("\nNot decided: zoo_screen5's joint rule is waiting for runs.")
        return
    incumbent = next((c for c in JOINT if c[1] == chosen[0]), None) if chosen else INCUMBENT
    assert incumbent is not None
    print(f"\nzoo_screen8: {CANDIDATE[1]} against {incumbent[1]}:\n")
    decide(RESULTS, (CANDIDATE,), TASKS, min_passes=4, sources=SOURCES, incumbent=incumbent, passes_first=True)


if __name__ == "__main__":
    main()
