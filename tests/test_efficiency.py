"""The sample-efficiency ratio (benchmarks/efficiency.py) against written-out references, and its report section."""

from pathlib import Path

import numpy as np
import pytest
import yaml

from benchmarks import efficiency, report


def test_target_is_the_iqm_of_each_seeds_last_five_evaluations() -> None:
    curves = [np.arange(10.0) * k for k in (1, 2, 3, 4)]  # last five: 5..9 times k, mean 7k
    finals = np.array([7.0, 14.0, 21.0, 28.0])
    # IQM of four values: the mean of the middle two.
    assert efficiency.target_return(curves) == pytest.approx(np.mean(np.sort(finals)[1:3]))
    with pytest.raises(ValueError):
        efficiency.target_return([])


def test_trailing_mean_against_a_loop() -> None:
    curve = np.array([3.0, 1.0, 4.0, 1.0, 5.0, 9.0, 2.0, 6.0])
    expected = [np.mean(curve[max(0, i - 4) : i + 1]) for i in range(len(curve))]
    np.testing.assert_allclose(efficiency.trailing_mean(curve), expected)


def test_steps_and_ratio_on_known_curves() -> None:
    steps = np.arange(0, 11) * 100_000.0  # 0 .. 1M
    ramp = np.arange(11) * 100.0  # 0 .. 1000
    returns = np.stack([ramp, ramp, ramp])  # identical seeds: the bootstrap has nothing to vary
    # The five-evaluation average of the ramp reaches 500 when the last five are 300..700: at 700k.
    assert efficiency.steps_to_target(steps, returns, 500.0) == 700_000
    point, low, high = efficiency.efficiency_ratio(steps, returns, 500.0, reference_budget=1e6, reps=50)
    assert point == low == high == pytest.approx(1e6 / 700_000)
    # A target no curve reaches: ratio 0, and "not reached".
    assert efficiency.steps_to_target(steps, returns, 5000.0) is None
    assert efficiency.efficiency_ratio(steps, returns, 5000.0, 1e6, reps=20) == (0.0, 0.0, 0.0)
    # One fast seed among slow ones moves the bootstrap interval, not the IQM point much.
    mixed = np.stack([ramp, ramp, ramp * 3])
    point, low, high = efficiency.efficiency_ratio(steps, mixed, 500.0, 1e6, reps=200)
    assert low <= point <= high and high > point
    wall = np.arange(11) * 120.0
    assert efficiency.minutes_to_target(steps, ramp, wall, 500.0) == pytest.approx(7 * 120 / 60)
    assert efficiency.minutes_to_target(steps, ramp, wall, 5000.0) is None


def test_report_gives_the_ratio_and_cuts_references_to_the_grids_budget(tmp_path: Path) -> None:
    from tests.test_benchmarks import fake_run

    root = tmp_path / "results"
    step = 100_000
    grids = {
        "main": {"name": "main", "envs": ["Hopper-v4"], "seeds": [0, 1], "variants": {"ppo": {"algo": "ppo"}}},
        "screen": {
            "name": "screen",
            "envs": ["Hopper-v4"],
            "seeds": [0, 1],
            "n_timesteps": 5 * step,
            "variants": {"fast": {"algo": "offppo"}},
            "reference": {"main": ["ppo"]},
            "efficiency_target": "main/ppo",
        },
    }
    for name, grid in grids.items():
        (root / name).mkdir(parents=True)
        (root / name / "grid.yml").write_text(yaml.safe_dump(grid))
    ramp = [100.0 * i for i in range(11)]  # main/ppo: 1M steps, last five 600..1000, target 800
    for seed in (0, 1):
        fake_run(root, "main", "Hopper-v4", "ppo", seed, ramp, step, done=True)
        # Its five-evaluation average reaches 800 at 500k steps (the last five are 600..1000).
        fake_run(root, "screen", "Hopper-v4", "fast", seed, [0.0, 600.0, 700.0, 800.0, 900.0, 1000.0], step, done=True)
    out = tmp_path / "REPORT.md"
    assert report.main(["--results", str(root), "--out", str(out), "--reps", "50"]) == 0
    section = out.read_text().split("## Grid `screen`")[1]
    assert "Targets: Hopper-v4 800 (2 seeds, 1000k steps)." in section
    assert "| fast | 2.00 [2.00, 2.00] (at 500k; 2/2 seeds, median 5 min) |" in section
    # The reference row is main/ppo's first 500k steps: final 500, not its 1M return.
    assert "| main/ppo | 500 [500, 500] n=2 at 500k steps |" in section
    assert "| main/ppo | 0.00 [0.00, 0.00] (not within 500k; 0/2 seeds) |" in section
