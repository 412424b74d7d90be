"""The throughput benchmark runs and writes what it reports (no timing is asserted)."""

import json
from pathlib import Path

import pytest

from benchmarks import throughput


@pytest.mark.slow
def test_breakdown_and_replay_scaling_write_their_tables(tmp_path: Path) -> None:
    assert (
        throughput.main(
            [
                "--sections",
                "breakdown,replay_scaling",
                "--envs",
                "Pendulum-v1",
                "--iterations",
                "1",
                "--reps",
                "1",
                "--rollouts",
                "1,2",
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    breakdown = json.loads((tmp_path / "breakdown.json").read_text())["results"]
    pieces = breakdown["offppo"]["per_iteration_seconds"]
    # The pieces are parts of the iteration: none is negative, none exceeds its whole.
    assert all(value >= 0 for value in pieces.values())
    assert pieces["gradient steps"] <= pieces["update total"]
    assert pieces["env stepping"] <= pieces["collection total"]
    scaling = json.loads((tmp_path / "replay_scaling.json").read_text())["results"]
    assert scaling["1"]["replay_steps"] == 1024 and scaling["2"]["replay_steps"] == 2048
    # Pendulum: 3 float32 observations, 1 float32 action, reward, log mu, two flags, a rollout id
    # = 34 bytes, plus the terminal observations of the few truncated steps (200-step episodes).
    assert 34 < scaling["1"]["bytes_per_stored_step"] < 34 + 12 * 1024 / 200 / 1024 + 1
    report = (tmp_path / "THROUGHPUT.md").read_text()
    assert "| gradient steps |" in report and "## ratio" in report and "not run" in report
