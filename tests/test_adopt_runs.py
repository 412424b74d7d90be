"""benchmarks/adopt_runs.py: a finished run of one grid adopted by another grid with the same spec, on tiny real runs."""

from __future__ import annotations

import shutil
from pathlib import Path

import pandas as pd
import pytest

from benchmarks import adopt_runs, cli, grid_spec, run_data, storage, training
from tests.test_benchmarks import TINY_PPO, write_grid

PPO = {"algo": "ppo", "hyperparams": None, "overrides": TINY_PPO}


@pytest.fixture(scope="module")
def source(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A results root with screen/ppo seed 0 trained (CartPole, 1536 steps)."""
    root = tmp_path_factory.mktemp("adopt")
    grid = write_grid(root, "screen", {"ppo": PPO}, seeds=[0])
    _, (spec,) = grid_spec.load_grid(grid)
    assert "done" in training.run_one(spec.to_dict(), str(root / "results"))
    return root


def copy_results(source: Path, tmp_path: Path) -> Path:
    shutil.copytree(source / "results", tmp_path / "results")
    return tmp_path / "results"


def test_an_adopted_run_is_the_source_filed_under_the_destination(source: Path, tmp_path: Path) -> None:
    results = copy_results(source, tmp_path)
    dest = write_grid(tmp_path, "confirm", {"cand": PPO}, seeds=[0])
    src_dir = results / "screen/CartPole-v1/ppo/seed_0"
    before = storage.file_digests(src_dir)
    assert adopt_runs.adopt(dest, "cand", ("screen", "ppo"), results, command="test") == ["confirm/CartPole-v1/cand/seed_0"]
    dst_dir = results / "confirm/CartPole-v1/cand/seed_0"
    assert storage.file_digests(dst_dir) == before == storage.file_digests(src_dir)  # byte for byte; source unchanged
    assert storage.run_status(dst_dir)[0] == "done"
    spec = storage.read_json(dst_dir / "spec.json")
    assert (spec["grid"], spec["variant"]) == ("confirm", "cand")
    assert storage.read_json(src_dir / "spec.json")["grid"] == "screen"
    assert storage.read_json(dst_dir / "adopted.json")["from"] == "screen/CartPole-v1/ppo/seed_0"
    # The report counts it in both grids, each once; the destination's runner finds it done.
    keys = {run.key for run in run_data.load_runs(results)}
    assert {("screen", "CartPole-v1", "ppo"), ("confirm", "CartPole-v1", "cand")} <= keys
    assert cli.main([str(dest), "--results", str(results)]) == 0


#: OffPolicyPPO as the zoo runs take it: a continuous task, a 3-rollout replay, VecNormalize.
OFFPPO_ZOO_LIKE = {
    "algo": "offppo",
    "hyperparams": None,
    "overrides": {**TINY_PPO, "replay_rollouts": 3, "normalize": True},
}


@pytest.mark.parametrize(("variant", "env_id"), [(PPO, "CartPole-v1"), (OFFPPO_ZOO_LIKE, "Pendulum-v1")])
def test_a_rerun_of_the_same_spec_repeats_the_run(tmp_path: Path, variant: dict, env_id: str) -> None:
    """Why adopting stands in for running: the same spec and seed, trained twice on this machine (by two grids),
    evaluates the same at every evaluation and logs the same updates."""
    dirs = []
    for name in ("screen", "confirm"):
        grid = write_grid(tmp_path, name, {"v": variant}, seeds=[0], envs=[env_id])
        _, (spec,) = grid_spec.load_grid(grid)
        assert "done" in training.run_one(spec.to_dict(), str(tmp_path / "results"))
        dirs.append(tmp_path / "results" / spec.run_dir)
        assert (dirs[-1] / "final_vecnormalize.pkl").exists() == (variant is OFFPPO_ZOO_LIKE)
    for name in ("evals", "updates"):
        a, b = (pd.read_csv(storage.csv_path(d, name)) for d in dirs)
        assert len(a) > 2
        pd.testing.assert_frame_equal(a.drop(columns="wall_s"), b.drop(columns="wall_s"))  # all but the clock


def test_what_cannot_be_adopted_is_refused_and_nothing_is_copied(source: Path, tmp_path: Path) -> None:
    results = copy_results(source, tmp_path)
    before = sorted(results.rglob("*"))  # after each refusal the results folder holds exactly these paths

    other = write_grid(tmp_path, "other", {"cand": PPO}, seeds=[0], n_timesteps=3000)
    with pytest.raises(ValueError, match=r"another experiment.*n_timesteps"):
        adopt_runs.adopt(other, "cand", ("screen", "ppo"), results)
    assert sorted(results.rglob("*")) == before
    two = write_grid(tmp_path, "two", {"cand": PPO}, seeds=[0, 1])  # seed 1 was never run: neither is copied
    with pytest.raises(ValueError, match=r"source: .*seed_1 is not a finished run"):
        adopt_runs.adopt(two, "cand", ("screen", "ppo"), results)
    assert sorted(results.rglob("*")) == before
    dest = write_grid(tmp_path, "confirm", {"cand": PPO}, seeds=[0])
    with pytest.raises(ValueError, match="variant"):
        adopt_runs.adopt(dest, "missing", ("screen", "ppo"), results)
    assert sorted(results.rglob("*")) == before
    (results / "screen/CartPole-v1/ppo/seed_0/evals.csv").write_text("timesteps,mean_return\n0,1\n")
    with pytest.raises(ValueError, match=r"changed after it finished \(evals.csv\)"):
        adopt_runs.adopt(dest, "cand", ("screen", "ppo"), results)
    assert sorted(results.rglob("*")) == before


def test_an_existing_destination_is_never_overwritten(source: Path, tmp_path: Path) -> None:
    results = copy_results(source, tmp_path)
    dest = write_grid(tmp_path, "confirm", {"cand": PPO}, seeds=[0])
    (results / "confirm/CartPole-v1/cand/seed_0").mkdir(parents=True)
    with pytest.raises(ValueError, match="never overwritten"):
        adopt_runs.adopt(dest, "cand", ("screen", "ppo"), results)
    with pytest.raises(ValueError, match="source: expected GRID/VARIANT"):
        adopt_runs.main([str(dest), "cand", "--source", "screen", "--results", str(results)])


def test_the_committed_adopted_runs_are_their_sources_under_their_grids_spec() -> None:
    """Every run folder in benchmarks/results that a grid adopted (zoo_confirm's offppo_zoo_passes seeds 0-2, from
    zoo_screen4, issue 39) holds its source's experiment and result digests, and its grid file still specifies it."""
    results = Path(__file__).resolve().parents[1] / "benchmarks" / "results"
    adopted = sorted(results.rglob("adopted.json"))
    assert adopted
    for path in adopted:
        run_dir, info = path.parent, storage.read_json(path)
        src = results / info["from"]
        stored, source = storage.read_json(run_dir / "spec.json"), storage.read_json(src / "spec.json")
        unfiled = {k: v for k, v in stored.items() if k not in adopt_runs.FILING_FIELDS}
        assert unfiled == {k: v for k, v in source.items() if k not in adopt_runs.FILING_FIELDS}, run_dir
        assert storage.read_json(run_dir / "done.json")["sha256"] == storage.read_json(src / "done.json")["sha256"]
        grid_file = results.parent / "grids" / f"{stored['grid']}.yml"
        where = {"variants": [stored["variant"]], "envs": [stored["env_id"]], "seeds": [stored["seed"]]}
        _, (spec,) = grid_spec.load_grid(grid_file, **where)
        assert not training.different_experiment_fields(stored, spec.to_dict()), run_dir
        assert storage.run_status(run_dir)[0] == "done"
