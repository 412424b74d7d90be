"""Tests of the report's "Return against wall-clock time" section (benchmarks/time_views.py, issue 40): the two
views, the "what to pick" table and the published rows, from a small synthetic results folder."""

from __future__ import annotations

import re
from pathlib import Path

import pandas as pd
import yaml

from benchmarks import report, run_data, storage, time_views
from tests.test_benchmarks import fake_run

STEP = 100_000


def timed_run(
    root: Path, grid: str, variant: str, seed: int, curve: list[float], minutes_per_eval: float, cpu: str | None
) -> None:
    """A finished Hopper-v4 run (evaluations every 100k steps) whose training clock advances ``minutes_per_eval``
    between evaluations, on ``cpu`` (None: an attempt from before the runner recorded the CPU)."""
    fake_run(root, grid, "Hopper-v4", variant, seed, curve, STEP, done=True, attempts=[(0, cpu)])
    run_dir = root / grid / "Hopper-v4" / variant / f"seed_{seed}"
    rows = storage.read_csv_rows(run_dir / "evals.csv")
    for i, row in enumerate(rows):
        row["wall_s"] = i * minutes_per_eval * 60
    storage.write_csv_atomic(run_dir / "evals.csv", rows)
    done = storage.read_json(run_dir / "done.json")
    done["train_wall_s"] = (len(curve) - 1) * minutes_per_eval * 60
    storage.atomic_write_json(run_dir / "done.json", done)


def write_results(root: Path) -> None:
    """main (ppo 1M, sac and td3 300k) and reuse_confirm (offppo_reuse 1M) on Hopper-v4; no zoo_confirm.

    - offppo_reuse seeds k = 0-2: return 300 i + k at 100k i steps; 10 minutes per 100k; CPU X.
    - ppo seeds k = 0-4: 150 i + k; 1 minute per 100k; seeds 0-2 on CPU X, 3 on CPU Y, 4 on an unrecorded CPU.
    - sac seeds k = 0-2: 0, 2500, 3200, 3500 (+ k) at 0-300k; 30 minutes per 100k; CPU Y.
    - td3 seed 0: 0, 2000, 3000, 3300; 20 minutes per 100k; CPU X.
    """
    grids = {
        "main": {
            "name": "main",
            "envs": ["Hopper-v4"],
            "seeds": "0-4",
            "variants": {"ppo": {"algo": "ppo"}, "sac": {"algo": "sac", "seeds": [0, 1, 2]}, "td3": {"algo": "td3"}},
        },
        "reuse_confirm": {
            "name": "reuse_confirm",
            "envs": ["Hopper-v4"],
            "seeds": [0, 1, 2],
            "variants": {"offppo_reuse": {"algo": "offppo"}},
        },
    }
    for name, grid in grids.items():
        (root / name).mkdir(parents=True)
        (root / name / "grid.yml").write_text(yaml.safe_dump(grid))
    for k in range(3):
        timed_run(root, "reuse_confirm", "offppo_reuse", k, [300.0 * i + k for i in range(11)], 10, "CPU X")
        timed_run(root, "main", "sac", k, [0.0 + k, 2500.0 + k, 3200.0 + k, 3500.0 + k], 30, "CPU Y")
    for k, cpu in enumerate(["CPU X", "CPU X", "CPU X", "CPU Y", None]):
        timed_run(root, "main", "ppo", k, [150.0 * i + k for i in range(11)], 1, cpu)
    timed_run(root, "main", "td3", 0, [0.0, 2000.0, 3000.0, 3300.0], 20, "CPU X")


def collected(root: Path) -> time_views.Collected:
    builder = report.ReportBuilder(root, root / "REPORT.md", "eval", 50, "test")
    return time_views.collect(builder.finished, set(builder.grids))


def without_ci(cell: str) -> str:
    """A cell less its bootstrap interval (resampled, so not computed by hand here): "301 n=3" of "301 [300, 302] n=3"."""
    return re.sub(r" \[-?\d+, -?\d+\]", "", cell)


def table_rows(text: str, env_id: str) -> dict[str, list[str]]:
    """Algorithm name -> the cells of its row in the task's "what to pick" table, without the intervals."""
    table = text.split(f"#### {env_id}")[1].split("\n\n")[1]
    rows = {}
    for line in table.splitlines()[2:]:
        cells = [c.strip() for c in line.strip("|").split("|")]
        rows[cells[0].split(" (`")[0]] = [without_ci(c) for c in cells[1:]]
    return rows


def test_within_budget_takes_the_last_evaluation_at_or_before_it() -> None:
    # A PPO rollout of 2048 steps puts the evaluation "at 100k" at 100,352: half an evaluation interval admits it.
    evals = pd.DataFrame({"timesteps": [0, 51200, 100352], "wall_s": [0.0, 120.0, 300.0], "mean_return": [1.0, 2.0, 3.0]})
    spec = {"n_timesteps": 100_000, "eval_freq": 50_000}
    run = run_data.Run(Path("x"), spec, "done", 100352, {"num_timesteps": 100352, "train_wall_s": 300.0}, evals, evals, evals)
    assert time_views.within_budget(run, "steps", 100_000) == 3.0
    assert time_views.within_budget(run, "steps", 75_000) == 2.0  # 100,352 is past 75k + 25k
    assert time_views.within_budget(run, "steps", 300_000) is None  # the run ends at 100k
    assert time_views.within_budget(run, "minutes", 4) == 2.0  # at 2 min; the next is at 5
    assert time_views.within_budget(run, "minutes", 5) == 3.0
    assert time_views.within_budget(run, "minutes", 6) is None
    # A diverged run keeps its last evaluation: up to its planned steps, at any number of minutes.
    diverged = run_data.Run(
        Path("x"),
        {**spec, "n_timesteps": 300_000},
        "done",
        100352,
        {"diverged": {"at_timesteps": 100352}},
        evals,
        evals,
        evals,
    )
    assert time_views.within_budget(diverged, "steps", 300_000) == 3.0
    assert time_views.within_budget(diverged, "steps", 1_000_000) is None
    assert time_views.within_budget(diverged, "minutes", 60) == 3.0


def test_what_to_pick_table_marks_the_best_of_each_column_and_bounds_runs_that_end_before_the_budget(tmp_path: Path) -> None:
    root = tmp_path / "results"
    write_results(root)
    out = tmp_path / "site" / "REPORT.md"
    assert report.main(["--results", str(root), "--out", str(out), "--reps", "50"]) == 0
    text = out.read_text().split("## Return against wall-clock time")[1].split("## Grid")[0]
    rows = table_rows(text, "Hopper-v4")
    assert "| algorithm (runs) | 100k steps | 300k steps | 1M steps | 5 min | 15 min | 60 min |" in text
    # Columns: 100k, 300k, 1M steps, 5, 15, 60 min. Rows from fake curves: offppo 300 i + k over k = 0-2 -> IQM
    # (the mean of 3) 300 i + 1; ppo 150 i + k over k = 0-4 -> IQM (the middle three) 150 i + 2.
    assert rows["OffPolicyPPO (recommended)"] == [
        "301 n=3",
        "901 n=3",
        "3001 n=3",  # SAC's 300k-step runs already have more
        "1 n=3, CPU A",  # 10 minutes per 100k: at 5 min only the step-0 evaluation
        "301 n=3, CPU A",  # PPO's runs, over by 10 min, have more
        "1801 n=3, CPU A",
    ]
    # Minutes: only CPU X's three runs (the most on one CPU); the CPU Y run and the unrecorded one are left out.
    assert rows["PPO (paper's settings)"] == [
        "152 n=5",
        "452 n=5",
        "1502 n=5",
        "**751 n=3, CPU A**",
        # Its runs end at 10 min with 1500 + k: at 15 and 60 min a user has those, at least.
        "**≥ 1501 n=3, CPU A, runs end at 10 min**",
        "≥ 1501 n=3, CPU A, runs end at 10 min",
    ]
    # Each cell with more than one run carries its 95% interval, which holds the IQM.
    interval = re.search(r"\| 3001 \[(\d+), (\d+)\] n=3 \|", text)
    assert interval and int(interval[1]) <= 3001 <= int(interval[2])
    assert rows["SAC"] == [
        "**2501 n=3**",
        "**3501 n=3**",
        "**≥ 3501 n=3, runs end at 300k**",  # the 1M-step budget: what its 300k-step runs end with
        "1 n=3, CPU B",
        "1 n=3, CPU B",
        "3201 n=3, CPU B",  # at 60 min exactly: the 200k evaluation
    ]
    assert rows["TD3"] == [
        "2000 (no CI) n=1",
        "3300 (no CI) n=1",
        "≥ 3300 (no CI) n=1, runs end at 300k",
        "0 (no CI) n=1, CPU A",
        "0 (no CI) n=1, CPU A",
        "**3300 (no CI) n=1, CPU A**",  # its run ends at 60 min: it reaches the budget
    ]
    assert rows["OffPolicyPPO on rl-zoo3's PPO"] == ["not run"] * 6 and rows["PPO (rl-zoo3 tuned)"] == ["not run"] * 6
    assert "No finished runs yet (not run, no curve): `zoo_confirm/offppo_zoo_passes`, `zoo_confirm/ppo_zoo`." in text
    assert "Minutes on the CPU named by its letter: CPU A = CPU X (AVX2); CPU B = CPU Y (AVX2)." in text
    assert "does not record): PPO (paper's settings) 1 run." in text  # the unrecorded CPU's run is left off the time axis
    assert (
        "| Hopper-v4 | SAC (2501) | SAC (3501) | SAC (≥ 3501) | PPO (paper's settings) (751) "
        "| PPO (paper's settings) (≥ 1501) | TD3 (3300) |" in text
    )
    # Published rows beside ours, under the algorithm they belong to.
    final = text.split("### Final returns beside published ones")[1]
    lines = [line for line in final.splitlines() if line.startswith("| ours") or line.startswith("| external")]
    assert [without_ci(line.strip("| ").split(" | ")[1]) for line in lines] == [
        "3001 n=3 at 1M",
        "not run",
        "1502 n=5 at 1M",
        "not run",
        "2410",  # rl-zoo3 PPO
        "2383",  # CleanRL PPO
        "3501 n=3 at 300k",
        "2326",
        "3300 (no CI) n=1 at 300k",
        "3606",
    ]
    assert "external: PPO, CleanRL `ppo_continuous_action` (MuJoCo v4, 3 seeds" in final
    for name in ("steps", "minutes", "overview"):
        assert (out.parent / "figures" / f"time_views_{name}.png").stat().st_size > 1000
        assert f"figures/time_views_{name}.png" in text


def test_both_views_have_labelled_axes_and_a_legend_that_names_each_curves_cpu(tmp_path: Path) -> None:
    root = tmp_path / "results"
    write_results(root)
    runs = collected(root)
    letters = time_views.cpu_letters(runs)
    views = time_views.views(runs, reps=50)
    steps = time_views.figure(views, ("steps",), letters)
    minutes = time_views.figure(views, ("minutes",), letters)
    assert steps is not None and minutes is not None
    for fig, xlabel in ((steps, "environment steps"), (minutes, "training wall-clock minutes (one CPU core)")):
        (ax,) = [a for a in fig.axes if a.has_data()]
        assert ax.get_title() == "Hopper-v4" and ax.get_xlabel() == xlabel and ax.get_ylabel() == "evaluation return"
        assert ax.get_legend() is not None
    legend = lambda fig: sorted(t.get_text() for a in fig.axes if a.get_legend() for t in a.get_legend().get_texts())  # noqa: E731
    assert legend(steps) == [
        "OffPolicyPPO (recommended) (n=3)",
        "PPO (paper's settings) (n=5)",
        "SAC (n=3)",
        "TD3 (n=1)",
    ]
    # Against minutes each CPU is its own curve, and the run whose CPU is not recorded is on none.
    assert legend(minutes) == [
        "OffPolicyPPO (recommended), CPU A (n=3)",
        "PPO (paper's settings), CPU A (n=3)",
        "PPO (paper's settings), CPU B (n=1)",
        "SAC, CPU B (n=3)",
        "TD3, CPU A (n=1)",
    ]
    assert any("CPU A = CPU X (AVX2); CPU B = CPU Y (AVX2)" in t.get_text() for t in minutes.texts)
    assert not any("CPU" in t.get_text() for t in steps.texts)
    # The steps view's curve of ppo is the mean over its five seeds: 150 i + 2 at 100k i.
    ax = next(a for a in steps.axes if a.has_data())
    ppo = next(line for line in ax.get_lines() if line.get_label().startswith("PPO"))
    assert ppo.get_ydata()[-1] == 1502.0 and ppo.get_xdata()[-1] == 1_000_000


def test_external_rows_are_the_published_numbers() -> None:
    by_source = {(e.family, e.source.split(" ")[0]): e.returns for e in time_views.EXTERNAL_FINAL_RETURNS}
    tasks = ("HalfCheetah", "Hopper", "Walker2d", "Ant", "Swimmer")
    assert [by_source[("PPO", "rl-baselines3-zoo")][t] for t in tasks] == [5819, 2410, 3479, 1327, 282]
    assert [by_source[("SAC", "rl-baselines3-zoo")][t] for t in tasks] == [9535, 2326, 3863, 4616, 346]
    assert [by_source[("TD3", "rl-baselines3-zoo")][t] for t in tasks] == [9656, 3606, 4718, 5813, 359]
    assert by_source[("PPO", "CleanRL")] == {"HalfCheetah": 1443, "Walker2d": 2288, "Hopper": 2383}
