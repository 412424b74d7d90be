"""zoo_confirm's decision script (benchmarks/results/zoo_confirm/decide.py) on synthetic results: each clause of the
grid's rule from curves whose outcome is known by hand."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from tests.test_benchmarks import fake_run

REPO = Path(__file__).resolve().parents[1]
STEP = 100_000


def load_decide():
    spec = importlib.util.spec_from_file_location("zoo_confirm_decide", REPO / "benchmarks/results/zoo_confirm/decide.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


decide = load_decide()


def write(
    root: Path,
    ant_candidate_scale: float = 1.0,
    skip: tuple[str, str, int] | None = None,
    candidate: str = "offppo_zoo",
    scaled: tuple[str, ...] = ("Ant-v4",),
) -> None:
    """Seeds 0-4 of both variants on the five tasks, 11 evaluations 100k apart (0 to 1M).

    - ppo_zoo seed k: 300 i + k at 100k i (final, the mean of the last five: 2400 + k; IQM over seeds 2402);
    - offppo_zoo seed k: min(1000 i, 5000) + k, times ``ant_candidate_scale`` on the tasks in ``scaled``. Its
      seed-IQM curve's five-evaluation average first reaches 2402 at 500k (mean of 1002 ... 5002 = 3002; at 400k it
      is 2002): ratio 2.0. It is at 3000 from 300k on, in every seed; ppo_zoo reaches it at 1M (3000 + k).
    """
    for env_id in decide.TASKS:
        for k in decide.SEEDS:
            if skip != (env_id, "ppo_zoo", k):
                fake_run(root, "zoo_confirm", env_id, "ppo_zoo", k, [300.0 * i + k for i in range(11)], STEP, done=True)
            scale = ant_candidate_scale if env_id in scaled else 1.0
            curve = [scale * min(1000.0 * i, 5000.0) + k for i in range(11)]
            fake_run(root, "zoo_confirm", env_id, candidate, k, curve, STEP, done=True)


def test_a_candidate_ahead_on_every_clause_wins(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    write(tmp_path)
    assert decide.main([str(tmp_path), "--reps", "50"]) == 0
    out = capsys.readouterr().out
    # Mean evaluation: ppo_zoo 1500 + k (IQM 1502); offppo_zoo (0 + 1000 + ... + 4000 + 5000 * 6) / 11 + k = 3636 + k
    # (IQM 3638).
    assert "| Hopper-v4 | 0,1,2,3,4 / 0,1,2,3,4 | 1502 [" in out and "| 3638 [" in out
    assert "| 2.0 [" in out and "(target 2402) | 5 / 5 | 500 / 500 |" in out
    assert "Above on 5" in out and "apart on 5" in out
    assert "More than 5% below on: none." in out and "At least 1.5 on 5" in out and "Short of 3 seeds: none." in out
    assert "Decision: offppo_zoo wins by the rule." in out


def test_a_final_return_far_below_on_one_task_loses(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # Ant at 0.4 times: final 2000 + k against ppo_zoo's 2402 (17% below), mean evaluation 1455 + k (below 1502).
    write(tmp_path, ant_candidate_scale=0.4)
    decide.main([str(tmp_path), "--reps", "50"])
    out = capsys.readouterr().out
    assert "Above on 4" in out and "More than 5% below on: Ant-v4." in out
    assert "- final-return IQM at most 5% below ppo_zoo's on every task: fails." in out
    assert "Decision: offppo_zoo does not win by the rule." in out


def test_a_missing_seed_leaves_the_decision_pending(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    write(tmp_path, skip=("Walker2d-v4", "ppo_zoo", 3))
    decide.main([str(tmp_path), "--reps", "50"])
    out = capsys.readouterr().out
    assert "| Walker2d-v4 | 0,1,2,4 / 0,1,2,3,4 |" in out
    assert "- no run diverges: pending (so far it holds)." in out
    assert "Decision: pending (not all runs finished)." in out


def test_the_rule_judges_a_named_candidate_in_offppo_zoos_place(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The grid's amendment: a screen's candidate that replaced offppo_zoo is judged by the same rule."""
    write(tmp_path, ant_candidate_scale=0.4, candidate="offppo_zoo_next")
    decide.main([str(tmp_path), "--reps", "50", "--candidate", "offppo_zoo_next"])
    out = capsys.readouterr().out
    assert "| task | seeds ppo_zoo / offppo_zoo_next |" in out and "| Hopper-v4 | 0,1,2,3,4 / 0,1,2,3,4 |" in out
    assert "More than 5% below on: Ant-v4." in out
    assert "Decision: offppo_zoo_next does not win by the rule." in out
    decide.main([str(tmp_path), "--reps", "50"])  # offppo_zoo has no runs here: nothing to judge yet
    assert "Decision: pending (not all runs finished)." in capsys.readouterr().out


def test_the_held_out_seeds_decide_from_ppo_hyperparams_defaults(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The second amendment: the screens' per-task test on seeds 3-4 alone, at least 3 passes of 5. Seeds 3-4 of
    ppo_zoo: mean evaluation 1500 + k (seed mean 1503.5), final 2403.5; of the candidate 3639.9 and 5003.5, and at
    0.4 times 1458.0 and 2003.5: below ppo_zoo's mean evaluation, so no pass."""
    four = tmp_path / "four"
    write(four, ant_candidate_scale=0.4, candidate="offppo_zoo_next")
    decide.main([str(four), "--reps", "50", "--candidate", "offppo_zoo_next"])
    out = capsys.readouterr().out
    assert "| Hopper-v4 | 1504 / 2404 | 3640 / 5004 | 0 | yes |" in out
    assert "| Ant-v4 | 1504 / 2404 | 1458 / 2004 | 0 | no |" in out
    assert "held-out seeds: holds (4 of 5)." in out
    assert "from_ppo_hyperparams' defaults (the second amendment): become offppo_zoo_next's arguments." in out

    two = tmp_path / "two"
    write(two, ant_candidate_scale=0.4, candidate="offppo_zoo_next", scaled=("Ant-v4", "Hopper-v4", "Swimmer-v4"))
    decide.main([str(two), "--reps", "50", "--candidate", "offppo_zoo_next"])
    out = capsys.readouterr().out
    assert "held-out seeds: fails (2 of 5)." in out
    assert "from_ppo_hyperparams' defaults (the second amendment): stay offppo_zoo's." in out

    pending = tmp_path / "pending"
    write(pending, candidate="offppo_zoo_next", skip=("Walker2d-v4", "ppo_zoo", 4))
    decide.main([str(pending), "--reps", "50", "--candidate", "offppo_zoo_next"])
    out = capsys.readouterr().out
    assert "| Walker2d-v4 | not finished | | | |" in out and "held-out seeds: pending (4 so far)." in out
    assert "from_ppo_hyperparams' defaults" not in out
    decide.main([str(pending), "--reps", "50"])  # offppo_zoo itself: no held-out test
    assert "Held-out" not in capsys.readouterr().out
