"""zoo_screen2's decision script (benchmarks/results/zoo_screen2/decide.py) on synthetic results: the references come
from zoo_confirm, the candidates from zoo_screen2, and the replacement clause picks as the grid's rule says. Also
zoo_screen3's to zoo_screen6's (benchmarks/results/zoo_screen{3,4,5,6}/decide.py), the same rule with their
candidates (zoo_screen5's decides its candidate jointly with zoo_screen4's; zoo_screen6's reads its Swimmer runs from
zoo_swimmer and needs 4 passes of 5); and zoo_screen8's, whose candidate challenges zoo_screen5's choice."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

from tests.test_benchmarks import fake_run

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "benchmarks/results/zoo_screen2/decide.py"
SCRIPT3 = REPO / "benchmarks/results/zoo_screen3/decide.py"
SCRIPT4 = REPO / "benchmarks/results/zoo_screen4/decide.py"
SCRIPT5 = REPO / "benchmarks/results/zoo_screen5/decide.py"
SCRIPT6 = REPO / "benchmarks/results/zoo_screen6/decide.py"
SCRIPT8 = REPO / "benchmarks/results/zoo_screen8/decide.py"


def run_script(
    results: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], script: Path = SCRIPT
) -> str:
    monkeypatch.setattr(sys, "argv", [str(script), str(results)])
    spec = importlib.util.spec_from_file_location(f"{script.parent.name}_decide", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    module.main()
    return capsys.readouterr().out


TASKS3 = ("Walker2d-v4", "Hopper-v4", "HalfCheetah-v4")
TASKS5 = (*TASKS3, "Ant-v4", "Swimmer-v4")


def write(
    root: Path,
    scale: dict[str, float],
    skip: tuple[str, int] | None = None,
    envs: tuple[str, ...] = TASKS3,
    task_scale: dict[tuple[str, str], float] | None = None,
) -> None:
    """Seeds 0-2 on ``envs``, 11 evaluations 100k apart: variant v's seed k is scale[v] * (300 i + 100), times
    ``task_scale[(env, v)]`` where given."""
    for env_id in envs:
        for variant, factor in scale.items():
            factor *= (task_scale or {}).get((env_id, variant), 1.0)
            grid = {
                "ppo_zoo": "zoo_confirm",
                "offppo_zoo": "zoo_confirm",
                "offppo_zoo_newstd": "zoo_screen3",
                "offppo_zoo_passes": "zoo_screen4",
                "offppo_zoo_ppo_steps": "zoo_screen5",
                "offppo_zoo_geppo_steps": "zoo_screen6",
                "offppo_zoo_geppo_clip": "zoo_swimmer",
                "offppo_zoo_passes_cap": "zoo_screen8",
            }.get(variant, "zoo_screen2")
            for k in range(3):
                if skip == (variant, k):
                    continue
                curve = [factor * (300.0 * i + 100.0) for i in range(11)]
                fake_run(root, grid, env_id, variant, k, curve, 100_000, done=True)


def test_the_candidate_with_the_larger_gain_replaces_offppo_zoo(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    scale = {"ppo_zoo": 1.0, "offppo_zoo": 1.1, "offppo_zoo_klbrake": 1.3, "offppo_zoo_m2": 1.2}
    write(tmp_path, scale)
    out = run_script(tmp_path, monkeypatch, capsys)
    # ppo_zoo: mean evaluation 300 * 5 + 100 = 1600, final 300 * 8 + 100 = 2500.
    assert "| Walker2d-v4 | ppo_zoo | 1600 (1600, 1600, 1600) | 2500 (2500, 2500, 2500) |" in out
    assert (
        "| Walker2d-v4 | offppo_zoo_klbrake | 2080 (2080, 2080, 2080) | 3250 (3250, 3250, 3250) | +30.0% | +30.0% | yes |"
        in out
    )
    assert "offppo_zoo: passes on 3 of 3 tasks, geometric mean ratio 1.100" in out
    assert "offppo_zoo_m2: passes on 3 of 3 tasks, geometric mean ratio 1.200" in out
    assert "replaces offppo_zoo: offppo_zoo_klbrake" in out


def test_no_candidate_above_the_incumbent_leaves_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    write(tmp_path, {"ppo_zoo": 1.0, "offppo_zoo": 1.2, "offppo_zoo_klbrake": 1.1, "offppo_zoo_m2": 0.9})
    out = run_script(tmp_path, monkeypatch, capsys)
    assert "| Hopper-v4 | offppo_zoo_m2 | 1440 (1440, 1440, 1440) | 2250 (2250, 2250, 2250) | -10.0% | -10.0% | no |" in out
    assert "offppo_zoo stays: no candidate qualifies" in out


def test_a_missing_seed_decides_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    write(
        tmp_path,
        {"ppo_zoo": 1.0, "offppo_zoo": 1.1, "offppo_zoo_klbrake": 1.3, "offppo_zoo_m2": 1.2},
        skip=("offppo_zoo_m2", 2),
    )
    out = run_script(tmp_path, monkeypatch, capsys)
    assert "| Walker2d-v4 | offppo_zoo_m2 | not finished |" in out and "Not decided: runs missing." in out


def test_zoo_screen3_decides_its_one_candidate_by_the_same_rule_and_the_amendment(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    write(tmp_path, {"ppo_zoo": 1.0, "offppo_zoo": 1.1, "offppo_zoo_newstd": 1.25}, envs=TASKS5)
    out = run_script(tmp_path, monkeypatch, capsys, SCRIPT3)
    assert "offppo_zoo_klbrake" not in out and "offppo_zoo_m2" not in out
    assert (
        "| HalfCheetah-v4 | offppo_zoo_newstd | 2000 (2000, 2000, 2000) | 3125 (3125, 3125, 3125) | +25.0% | +25.0% | yes |"
        in out
    )
    assert "offppo_zoo_newstd: passes on 3 of 3 tasks, geometric mean ratio 1.250" in out
    # 1.25 / 1.1 - 1 = +13.6% against offppo_zoo on the amendment's tasks.
    assert "| Ant-v4 | offppo_zoo_newstd | 2000 (2000, 2000, 2000) | 3125 (3125, 3125, 3125) | +13.6% | 0 |" in out
    assert "Ant-v4 and Swimmer-v4 clause (no collapse, mean evaluation above offppo_zoo's on both): holds" in out
    assert "zoo_screen3: offppo_zoo_newstd replaces offppo_zoo" in out


def test_zoo_screen3_amendment_can_only_make_the_rule_stricter(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The candidate qualifies on the three tasks, but on Swimmer its mean evaluation is below offppo_zoo's."""
    write(
        tmp_path,
        {"ppo_zoo": 1.0, "offppo_zoo": 1.1, "offppo_zoo_newstd": 1.25},
        envs=TASKS5,
        task_scale={("Swimmer-v4", "offppo_zoo_newstd"): 0.8},
    )
    out = run_script(tmp_path, monkeypatch, capsys, SCRIPT3)
    assert "replaces offppo_zoo: offppo_zoo_newstd" in out  # zoo_screen2's 3-task verdict
    assert "clause (no collapse, mean evaluation above offppo_zoo's on both): fails" in out
    assert "zoo_screen3: offppo_zoo stays" in out


def test_zoo_screen3_below_the_incumbent_leaves_it_and_waits_for_missing_seeds(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    write(tmp_path, {"ppo_zoo": 1.0, "offppo_zoo": 1.2, "offppo_zoo_newstd": 1.1}, envs=TASKS5)
    assert "zoo_screen3: offppo_zoo stays" in run_script(tmp_path, monkeypatch, capsys, SCRIPT3)
    other = tmp_path / "missing"
    write(other, {"ppo_zoo": 1.0, "offppo_zoo": 1.2, "offppo_zoo_newstd": 1.3}, envs=TASKS5, skip=("offppo_zoo_newstd", 1))
    out = run_script(other, monkeypatch, capsys, SCRIPT3)
    assert "| Walker2d-v4 | offppo_zoo_newstd | not finished |" in out and "Not decided: runs missing." in out
    assert "| Ant-v4 | offppo_zoo_newstd | not finished |" in out and "zoo_screen3: not decided, runs missing." in out


def test_zoo_screen4_needs_three_of_five_tasks(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """Above ppo_zoo on Walker2d and Hopper only (below on the other three): 2 of 5 is not enough; with HalfCheetah
    too, 3 of 5 and a larger geometric mean than offppo_zoo's (which passes nowhere) replace it."""
    below = {(env, "offppo_zoo_passes"): 0.5 for env in ("HalfCheetah-v4", "Ant-v4", "Swimmer-v4")}
    write(tmp_path, {"ppo_zoo": 1.0, "offppo_zoo": 0.9, "offppo_zoo_passes": 1.2}, envs=TASKS5, task_scale=below)
    out = run_script(tmp_path, monkeypatch, capsys, SCRIPT4)
    assert "offppo_zoo_passes: passes on 2 of 5 tasks" in out and "offppo_zoo stays: no candidate qualifies" in out
    del below[("HalfCheetah-v4", "offppo_zoo_passes")]
    other = tmp_path / "three"
    write(other, {"ppo_zoo": 1.0, "offppo_zoo": 0.9, "offppo_zoo_passes": 1.2}, envs=TASKS5, task_scale=below)
    out = run_script(other, monkeypatch, capsys, SCRIPT4)
    assert "| Swimmer-v4 | offppo_zoo_passes | 960 (960, 960, 960) | 1500 (1500, 1500, 1500) | -40.0% | -40.0% | no |" in out
    assert "offppo_zoo_passes: passes on 3 of 5 tasks" in out and "replaces offppo_zoo: offppo_zoo_passes" in out


def test_zoo_screen5_decides_jointly_with_zoo_screen4(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """Both candidates qualify on all five tasks: the larger geometric mean (zoo_screen4's here) replaces offppo_zoo;
    with zoo_screen4's below ppo_zoo on three tasks, zoo_screen5's does; a seed of either missing decides nothing."""
    scale = {"ppo_zoo": 1.0, "offppo_zoo": 0.9, "offppo_zoo_passes": 1.3, "offppo_zoo_ppo_steps": 1.2}
    write(tmp_path, scale, envs=TASKS5)
    out = run_script(tmp_path, monkeypatch, capsys, SCRIPT5)
    assert "offppo_zoo_ppo_steps: passes on 5 of 5 tasks, geometric mean ratio 1.200" in out
    assert "offppo_zoo_passes: passes on 5 of 5 tasks, geometric mean ratio 1.300" in out
    assert "replaces offppo_zoo: offppo_zoo_passes" in out
    below = {(env, "offppo_zoo_passes"): 0.5 for env in ("HalfCheetah-v4", "Ant-v4", "Swimmer-v4")}
    other = tmp_path / "below"
    write(other, scale, envs=TASKS5, task_scale=below)
    out = run_script(other, monkeypatch, capsys, SCRIPT5)
    assert "offppo_zoo_passes: passes on 2 of 5 tasks" in out and "replaces offppo_zoo: offppo_zoo_ppo_steps" in out
    missing = tmp_path / "missing"
    write(missing, scale, envs=TASKS5, skip=("offppo_zoo_ppo_steps", 2))
    out = run_script(missing, monkeypatch, capsys, SCRIPT5)
    assert "| Swimmer-v4 | offppo_zoo_ppo_steps | not finished |" in out and "Not decided: runs missing." in out


def test_zoo_screen6_reads_swimmer_from_zoo_swimmer_and_needs_four_passes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The candidate's Swimmer seeds are zoo_swimmer's offppo_zoo_geppo_clip (the same spec): they decide that task,
    and a zoo_screen6 Swimmer folder, were there one, is not read. Four passes of five qualify, three do not."""
    scale = {"ppo_zoo": 1.0, "offppo_zoo": 0.9, "offppo_zoo_geppo_steps": 1.2}
    below = {("Ant-v4", "offppo_zoo_geppo_steps"): 0.5}
    five = tmp_path / "five"
    write(five, scale, envs=(*TASKS3, "Ant-v4"))
    write(five, {"offppo_zoo_geppo_clip": 1.1}, envs=("Swimmer-v4",))
    write(five, {"ppo_zoo": 1.0, "offppo_zoo": 0.9}, envs=("Swimmer-v4",))
    write(five, {"offppo_zoo_geppo_steps": 0.1}, envs=("Swimmer-v4",))  # a zoo_screen6 Swimmer folder: not read
    out = run_script(five, monkeypatch, capsys, SCRIPT6)
    assert "| Swimmer-v4 | offppo_zoo_geppo_steps (zoo_swimmer/offppo_zoo_geppo_clip) | 1760 (1760, 1760, 1760) |" in out
    assert "offppo_zoo_geppo_steps: passes on 5 of 5 tasks" in out and "replaces offppo_zoo: offppo_zoo_geppo_steps" in out
    four = tmp_path / "four"  # Ant below: four passes, the fewest that qualify
    write(four, scale, envs=(*TASKS3, "Ant-v4"), task_scale=below)
    write(four, {"offppo_zoo_geppo_clip": 1.1}, envs=("Swimmer-v4",))
    write(four, {"ppo_zoo": 1.0, "offppo_zoo": 0.9}, envs=("Swimmer-v4",))
    out = run_script(four, monkeypatch, capsys, SCRIPT6)
    assert "offppo_zoo_geppo_steps: passes on 4 of 5 tasks" in out and "replaces offppo_zoo: offppo_zoo_geppo_steps" in out
    three = tmp_path / "three"
    write(three, scale, envs=(*TASKS3, "Ant-v4"), task_scale=below)
    write(three, {"offppo_zoo_geppo_clip": 0.5}, envs=("Swimmer-v4",))
    write(three, {"ppo_zoo": 1.0, "offppo_zoo": 0.9}, envs=("Swimmer-v4",))
    out = run_script(three, monkeypatch, capsys, SCRIPT6)
    assert "offppo_zoo_geppo_steps: passes on 3 of 5 tasks" in out and "offppo_zoo stays: no candidate qualifies" in out
    missing = tmp_path / "missing"
    write(missing, scale, envs=(*TASKS3, "Ant-v4"))
    write(missing, {"ppo_zoo": 1.0, "offppo_zoo": 0.9}, envs=("Swimmer-v4",))
    out = run_script(missing, monkeypatch, capsys, SCRIPT6)
    assert "| Swimmer-v4 | offppo_zoo_geppo_steps (zoo_swimmer/offppo_zoo_geppo_clip) | not finished |" in out
    assert "Not decided: runs missing." in out


def test_zoo_screen8_stops_on_swimmer_then_challenges_zoo_screen5s_choice_passes_first(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """Swimmer first: failing there, nothing else is waited for. Otherwise zoo_screen5's joint rule chooses
    (offppo_zoo_ppo_steps: 4 passes, geometric mean 1.204, against offppo_zoo_passes' 4 and 0.940), and the
    candidate (Walker2d and HalfCheetah read from offppo_zoo_passes) replaces it with 5 passes despite a smaller
    geometric mean (1.100), and not with 4 and a smaller one."""
    stop = tmp_path / "stop"
    write(stop, {"ppo_zoo": 1.0, "offppo_zoo_passes_cap": 0.5}, envs=("Swimmer-v4",))
    out = run_script(stop, monkeypatch, capsys, SCRIPT8)
    assert "does not pass on Swimmer-v4 (seeds 0-2: mean evaluation -50.0%, final -50.0%" in out
    assert "the grid stops" in out and "joint" not in out

    scale = {"ppo_zoo": 1.0, "offppo_zoo": 0.9, "offppo_zoo_ppo_steps": 1.5, "offppo_zoo_passes": 1.1}
    swimmer_low = {("Swimmer-v4", "offppo_zoo_ppo_steps"): 1 / 3, ("Swimmer-v4", "offppo_zoo_passes"): 0.5 / 1.1}
    five = tmp_path / "five"
    write(five, scale, envs=TASKS5, task_scale=swimmer_low)
    write(five, {"offppo_zoo_passes_cap": 1.1}, envs=("Hopper-v4", "Ant-v4", "Swimmer-v4"))
    out = run_script(five, monkeypatch, capsys, SCRIPT8)
    assert "replaces offppo_zoo: offppo_zoo_ppo_steps" in out  # zoo_screen5's joint rule, printed first
    assert "| Walker2d-v4 | offppo_zoo_passes_cap (zoo_screen4/offppo_zoo_passes) | 1760 (1760, 1760, 1760) |" in out
    assert "offppo_zoo_ppo_steps: passes on 4 of 5 tasks, geometric mean ratio 1.204" in out
    assert "offppo_zoo_passes_cap: passes on 5 of 5 tasks, geometric mean ratio 1.100" in out
    assert "replaces offppo_zoo_ppo_steps: offppo_zoo_passes_cap" in out

    four = tmp_path / "four"
    write(four, scale, envs=TASKS5, task_scale=swimmer_low)
    write(
        four,
        {"offppo_zoo_passes_cap": 1.1},
        envs=("Hopper-v4", "Ant-v4", "Swimmer-v4"),
        task_scale={("Ant-v4", "offppo_zoo_passes_cap"): 0.5 / 1.1},
    )
    out = run_script(four, monkeypatch, capsys, SCRIPT8)
    assert "offppo_zoo_passes_cap: passes on 4 of 5 tasks" in out and "offppo_zoo_ppo_steps stays" in out

    waiting = tmp_path / "waiting"
    write(waiting, {"ppo_zoo": 1.0, "offppo_zoo_passes_cap": 1.1}, envs=("Swimmer-v4",))
    out = run_script(waiting, monkeypatch, capsys, SCRIPT8)
    assert "Not decided: zoo_screen5's joint rule is waiting for runs." in out
