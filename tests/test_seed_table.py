"""benchmarks/seed_table.py: the per-seed rows of the zoo grids' notes, on synthetic run folders, against values
computed here from the curves and update rows written."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from benchmarks import seed_table, storage
from tests.test_benchmarks import fake_run

STEP = 100_000


def write_updates(run_dir: Path, stds: list[float], kls: list[float]) -> None:
    (run_dir / "updates.csv").unlink()
    rows = [
        {"timesteps": (i + 1) * 1000, "std": s, "kl_pi_old_pi_new": k} for i, (s, k) in enumerate(zip(stds, kls, strict=True))
    ]
    storage.write_csv_atomic(run_dir / "updates.csv.gz", rows)


def test_seed_row_scores_std_and_late_kl(tmp_path: Path) -> None:
    curve = [100.0 * i for i in range(11)]  # rising: no collapse
    fake_run(tmp_path, "zoo_confirm", "Hopper-v4", "ppo_zoo", 0, curve, STEP, done=True)
    run_dir = tmp_path / "zoo_confirm/Hopper-v4/ppo_zoo/seed_0"
    stds = [1.0 - 0.01 * i for i in range(50)]
    kls = [0.001 * (i + 1) for i in range(50)]
    write_updates(run_dir, stds, kls)
    row = seed_table.seed_row(tmp_path, "zoo_confirm", "Hopper-v4", "ppo_zoo", 0)
    assert row["mean"] == pytest.approx(np.mean(curve))
    assert row["final"] == pytest.approx(np.mean(curve[-5:]))
    assert row["best"] == max(curve)
    assert row["collapsed"] is False
    # 50 updates: 20% ends at the 10th (index 9), 50% at the 25th, 100% at the last.
    assert (row["std_20"], row["std_50"], row["std_100"]) == pytest.approx((stds[9], stds[24], stds[49]))
    assert row["kl_late"] == pytest.approx(np.median(kls[40:]))
    assert row["steps_per_s"] == 500.0


def test_seed_row_marks_a_collapse_and_an_unfinished_or_missing_seed(tmp_path: Path) -> None:
    fake_run(tmp_path, "g", "Ant-v4", "v", 0, [0, 2000, 300, 300, 300, 300, 300], STEP, done=True)
    fake_run(tmp_path, "g", "Ant-v4", "v", 1, [0, 100], STEP, done=False)
    assert seed_table.seed_row(tmp_path, "g", "Ant-v4", "v", 0)["collapsed"] is True
    assert seed_table.seed_row(tmp_path, "g", "Ant-v4", "v", 1) == {"status": f"partial at {STEP}"}
    assert seed_table.seed_row(tmp_path, "g", "Ant-v4", "v", 2) is None
    lines = seed_table.table(tmp_path, [("g", "v")], ["Ant-v4"], [0, 1, 2])
    assert len(lines) == 4  # header, rule, seeds 0 and 1
    assert "| Ant-v4 | v | 0 | 500 | 300 | 2000 | yes |" in lines[2]
    assert lines[3].startswith(f"| Ant-v4 | v | 1 | partial at {STEP} |")


def test_command_prints_the_table_and_rejects_a_bad_row(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    fake_run(tmp_path, "zoo_screen5", "Swimmer-v4", "cand", 0, [10.0, 20.0, 30.0], STEP, done=True)
    seed_table.main(["zoo_screen5/cand", "--results", str(tmp_path), "--envs", "Swimmer-v4", "--seeds", "0"])
    out = capsys.readouterr().out
    assert "| Swimmer-v4 | cand | 0 | 20 | 20 | 30 | no |" in out
    with pytest.raises(ValueError, match="rows"):
        seed_table.main(["--results", str(tmp_path), "cand"])
    # A misspelt GRID/VARIANT is an error naming it, not a table without its rows.
    with pytest.raises(SystemExit):
        seed_table.main(["zoo_screen5/cnad", "--results", str(tmp_path), "--envs", "Swimmer-v4"])
    assert "no runs of zoo_screen5/cnad on Swimmer-v4 under" in capsys.readouterr().err
