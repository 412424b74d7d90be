"""benchmarks/coverage.py: how much of the collected data each sampler trains on (issue 30, item 2)."""

import pytest

from benchmarks.coverage import main, simulate, summarize


def test_stratified_uses_every_transition_once_where_uniform_drops_some() -> None:
    uniform = summarize(simulate("uniform", n_steps=32, replay_rollouts=2, n_rollouts=120), 32)
    stratified = summarize(simulate("stratified", n_steps=32, replay_rollouts=2, n_rollouts=120), 32)
    # Both use each transition once on average (Algorithm 1's K per update) ...
    assert uniform["mean_uses"] == pytest.approx(1.0, abs=0.05)
    assert stratified["mean_uses"] == 1.0
    # ... but uniform's single segment misses about a sixth of them (17% at n_steps = 1024), mid-rollout most.
    assert 0.08 < uniform["never"] < 0.3
    assert uniform["never_by_fifth"][2] > uniform["never_by_fifth"][0]
    assert stratified["never"] == 0.0 and stratified["once"] == 1.0
    assert stratified["uses_by_age"] == pytest.approx([0.5, 0.5])


def test_the_command_writes_its_table(tmp_path) -> None:
    out = tmp_path / "COVERAGE.md"
    assert main(["--n-steps", "16", "--rollouts", "30", "--replay-rollouts", "2", "--out", str(out)]) == 0
    text = out.read_text()
    assert "| stratified | 2 | 0.0% | 100.0% |" in text
    with pytest.raises(ValueError, match="sampler"):
        simulate("random", 16, 2, 10)
