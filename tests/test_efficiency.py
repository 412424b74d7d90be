"""The sample-efficiency ratio (benchmarks/efficiency.py) against written-out references, and its report section."""

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from benchmarks import efficiency, report


def test_target_is_the_iqm_of_each_seeds_last_five_evaluations() -> None:
    curves = [np.arange(10.0) * k for k in (1, 2, 3, 4)]  # last five: 5..9 times k, mean 7k
    finals = np.array([7.0, 14.0, 21.0, 28.0])
    # IQM of four values: the mean of the middle two.
    assert efficiency.target_return(curves) == pytest.approx(np.mean(np.sort(finals)[1:3]))
    with pytest.raises(ValueError, match="final_curves"):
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
    point, low, high, reached = efficiency.efficiency_ratio(steps, returns, 500.0, reference_budget=1e6, reps=50)
    assert point == low == high == pytest.approx(1e6 / 700_000)
    assert reached == 700_000
    # A target no curve reaches: ratio 0, and "not reached".
    assert efficiency.steps_to_target(steps, returns, 5000.0) is None
    assert efficiency.efficiency_ratio(steps, returns, 5000.0, 1e6, reps=20) == (0.0, 0.0, 0.0, None)
    # One fast seed among slow ones moves the bootstrap interval, not the IQM point much.
    mixed = np.stack([ramp, ramp, ramp * 3])
    point, low, high, _ = efficiency.efficiency_ratio(steps, mixed, 500.0, 1e6, reps=200)
    assert low <= point <= high and high > point
    wall = np.arange(11) * 120.0
    assert efficiency.minutes_to_target(steps, ramp, wall, 500.0) == pytest.approx(7 * 120 / 60)
    assert efficiency.minutes_to_target(steps, ramp, wall, 5000.0) is None


def test_a_target_met_at_step_0_is_an_infinite_ratio_not_a_zero() -> None:
    # Ant-v4: standing still scores about 1000 at step 0, above PPO's 1M-step return. Reaching the target "in 0
    # steps" once read as "never" (ratio 0.00, "not within 1000k").
    steps = np.arange(0, 11) * 100_000.0
    dip = np.array([1000.0, 600.0, 500.0, 700.0, 900.0, 1200.0, 1500.0, 1800.0, 2000.0, 2100.0, 2200.0])
    returns = np.stack([dip, dip + 10.0, dip - 10.0])
    assert efficiency.steps_to_target(steps, returns, 746.0) == 0.0
    assert efficiency.efficiency_ratio(steps, returns, 746.0, 1e6, reps=50) == (np.inf, np.inf, np.inf, 0.0)
    # Seeds of which only some start above the target: finite and infinite resamples side by side.
    late = np.array([100.0 * i for i in range(11)])
    point, low, high, _ = efficiency.efficiency_ratio(steps, np.stack([dip, late, late]), 746.0, 1e6, reps=400)
    assert np.isfinite(point) and np.isfinite(low) and high == np.inf


def test_percentiles_are_numpys_where_finite() -> None:
    values = np.random.default_rng(0).normal(size=37)
    q = [0.0, 2.5, 50.0, 97.5, 100.0]
    np.testing.assert_allclose(efficiency.percentiles(values, q), np.percentile(values, q), rtol=0, atol=1e-12)
    with_inf = np.concatenate([values, [np.inf] * 3])
    got = efficiency.percentiles(with_inf, q)
    np.testing.assert_allclose(got[:3], np.percentile(with_inf[np.argsort(with_inf)], q[:3]), rtol=0, atol=1e-12)
    assert got[3] == got[4] == np.inf  # numpy gives nan at 97.5 (inf - inf) and inf at 100


def write_screen_against_main(root: Path, env_id: str, n_timesteps: int, reference: bool) -> None:
    """Grid files of a grid "main" (variant ppo) and a grid "screen" (variant fast, n_timesteps, seeds 0-1) whose
    efficiency target is main/ppo, shown in its tables too if ``reference``."""
    screen: dict[str, Any] = {
        "name": "screen",
        "envs": [env_id],
        "seeds": [0, 1],
        "n_timesteps": n_timesteps,
        "variants": {"fast": {"algo": "offppo"}},
        "efficiency_target": "main/ppo",
    }
    if reference:
        screen["reference"] = {"main": ["ppo"]}
    main = {"name": "main", "envs": [env_id], "seeds": [0, 1], "variants": {"ppo": {"algo": "ppo"}}}
    for grid in (main, screen):
        (root / grid["name"]).mkdir(parents=True)
        (root / grid["name"] / "grid.yml").write_text(yaml.safe_dump(grid))


def test_report_gives_the_ratio_and_cuts_references_to_the_grids_budget(tmp_path: Path) -> None:
    from tests.test_benchmarks import fake_run

    root = tmp_path / "results"
    step = 100_000
    write_screen_against_main(root, "Hopper-v4", 5 * step, reference=True)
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


def test_report_says_when_the_target_is_met_at_step_0(tmp_path: Path) -> None:
    from tests.test_benchmarks import fake_run

    root = tmp_path / "results"
    step = 100_000
    write_screen_against_main(root, "Ant-v4", 10 * step, reference=False)
    standing_then_falling = [1000.0, *([700.0] * 10)]  # main/ppo: target 700, below its step-0 evaluation
    for seed in (0, 1):
        fake_run(root, "main", "Ant-v4", "ppo", seed, standing_then_falling, step, done=True)
        fake_run(root, "screen", "Ant-v4", "fast", seed, [1000.0, *([2000.0] * 10)], step, done=True)
    out = tmp_path / "REPORT.md"
    assert report.main(["--results", str(root), "--out", str(out), "--reps", "50"]) == 0
    section = out.read_text().split("## Grid `screen`")[1]
    assert "Targets: Ant-v4 700 (2 seeds, 1000k steps; below its own step-0 evaluation, IQM 1000)." in section
    assert "| fast | inf [inf, inf] (at step 0: the untrained policy's evaluation is at or above the target;" in section
