"""Tests of the benchmark harness: runner layout, resume after a real kill, threshold statistics, report from files."""

from __future__ import annotations

import importlib.util
import inspect
import itertools
import json
import os
import re
import shutil
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
import torch as th
import yaml
from stable_baselines3 import PPO

from benchmarks import cli, envs, figures, grid_spec, provenance, report, run_data, stats, storage, tables, training
from sb3_offppo import OffPolicyPPO

REPO = Path(__file__).resolve().parent.parent
TINY_PPO = {"n_steps": 256, "batch_size": 64, "n_epochs": 2, "policy_kwargs": "dict(net_arch=[32, 32], activation_fn=nn.Tanh)"}


def write_grid(tmp_path: Path, name: str, variants: dict[str, Any], **settings: Any) -> Path:
    grid = {
        "name": name,
        "envs": ["CartPole-v1"],
        "seeds": [0, 1],
        "n_timesteps": 1500,
        "eval_freq": 500,
        "n_eval_episodes": 2,
        "checkpoint_freq": 500,
        "variants": variants,
        **settings,
    }
    path = tmp_path / f"{name}.yml"
    path.write_text(yaml.safe_dump(grid))
    return path


def attempts(run_dir: Path) -> list[dict[str, Any]]:
    return json.loads((run_dir / "meta.json").read_text())["attempts"]


# --------------------------------------------------------------------------------------------------------------
# Hyperparameters and grids


def test_zoo_hyperparams_are_parsed_like_the_zoo(tmp_path: Path) -> None:
    hp_dir = tmp_path / "hp"
    hp_dir.mkdir()
    (hp_dir / "offppo.yml").write_text(
        "CartPole-v1:\n"
        "  n_timesteps: !!float 2e4\n"
        "  policy: MlpPolicy\n"
        "  n_envs: 2\n"
        "  n_steps: 128\n"
        "  learning_rate: lin_1e-3\n"
        '  normalize: "dict(norm_obs=True, norm_reward=False)"\n'
        "  gamma: 0.98\n"
        '  policy_kwargs: "dict(net_arch=dict(pi=[16], vf=[16]), activation_fn=nn.ReLU)"\n'
    )
    grid = write_grid(
        tmp_path,
        "hp",
        {"a": {"algo": "offppo", "overrides": {"replay_rollouts": 3, "clip_range": 0.1}}},
        n_timesteps=None,
        seeds=[4],
    )
    _, specs = grid_spec.load_grid(grid, hyperparams_dir=hp_dir)
    assert [(s.variant, s.env_id, s.seed, s.n_timesteps) for s in specs] == [("a", "CartPole-v1", 4, 20000)]
    kwargs, settings = envs.preprocess_hyperparams(specs[0])
    import torch.nn as nn

    assert kwargs["buffer_size"] == 3 * 128 * 2
    assert kwargs["policy_kwargs"]["activation_fn"] is nn.ReLU
    assert kwargs["learning_rate"](1.0) == pytest.approx(1e-3) and kwargs["learning_rate"](0.5) == pytest.approx(5e-4)
    assert kwargs["clip_range"](0.3) == pytest.approx(0.1)
    assert settings.n_envs == 2
    assert settings.normalize_kwargs == {"norm_obs": True, "norm_reward": False, "gamma": 0.98}
    assert "n_envs" not in kwargs and "normalize" not in kwargs and "n_timesteps" not in kwargs


@pytest.mark.parametrize("grid", sorted((REPO / "benchmarks" / "grids").glob("*.yml")), ids=lambda p: p.stem)
def test_committed_grids_resolve_against_the_hyperparameter_files(grid: Path) -> None:
    data, specs = grid_spec.load_grid(grid)
    assert specs, grid
    assert len({s.run_dir for s in specs}) == len(specs)
    for spec in specs:
        envs.preprocess_hyperparams(spec)  # every string (schedules, policy_kwargs) evaluates
    # OffPolicyPPO's open choices (its constructor arguments beyond PPO's, less the paper's rho_bar = c_bar = 1)
    # are pinned in every grid, so a later change of a class default cannot change what a rerun trains.
    # Exempt: smoke.yml's "offppo", a pipeline check that runs the zoo's offppo.yml (the class defaults) on purpose.
    extra = set(inspect.signature(OffPolicyPPO.__init__).parameters) - set(inspect.signature(PPO.__init__).parameters)
    # lr_adaptation's own arguments act only when it is on, so they need pinning only there.
    step_size_arguments = {"lr_target", "lr_adaptation_factor", "lr_bounds", "lr_adaptation_scope"}
    open_choices = extra - {"rho_bar", "c_bar", "buffer_size"}
    for spec in specs:
        if spec.algo != "offppo" or (data["name"], spec.variant) == ("smoke", "offppo"):
            continue
        needed = open_choices if spec.hyperparams.get("lr_adaptation") is not None else open_choices - step_size_arguments
        assert needed <= set(spec.hyperparams), (spec.variant, sorted(needed - set(spec.hyperparams)))
        assert {"replay_rollouts", "buffer_size"} & set(spec.hyperparams), spec.variant
    if data["name"] == "main":
        assert {s.env_id for s in specs} == {"Swimmer-v4", "Hopper-v4", "HalfCheetah-v4", "Walker2d-v4", "Ant-v4"}
        assert len({s.seed for s in specs if s.variant == "offppo"}) >= 5


def test_committed_runs_are_what_their_grid_files_resolve_to_now() -> None:
    """A change to a hyperparameter file or a grid may not silently change what a committed run stands for.

    Every run folder under benchmarks/results (finished or in progress) must hold the experiment that its
    grid file, read against today's hyperparameter files, would run: a rerun or a resume trains the same thing,
    and the report's labels describe what was trained.
    """
    resolved: dict[str, dict[str, Any]] = {}
    for grid in sorted((REPO / "benchmarks" / "grids").glob("*.yml")):
        _, specs = grid_spec.load_grid(grid)
        resolved.update({s.run_dir: s.to_dict() for s in specs})
    results = REPO / "benchmarks" / "results"
    checked, differing = 0, []
    for stored_path in sorted(results.rglob("spec.json")):
        run_dir = stored_path.parent.relative_to(results).as_posix()
        if run_dir == "ablations_short/evidence_all_diverges":  # a diverged run's files kept as evidence
            continue
        assert run_dir in resolved, f"{run_dir}: no grid file resolves to this run folder"
        stored, spec = json.loads(stored_path.read_text()), resolved[run_dir]
        # Pins added to a grid after its runs started count as the same experiment where they pin what the run
        # had (training.LATER_PINS), as the runner's resume accepts them.
        if fields := training.different_experiment_fields(stored, spec):
            differing.append((run_dir, fields))
        checked += 1
    assert checked >= 380 and not differing, differing[:5]


# --------------------------------------------------------------------------------------------------------------
# Runner: layout, skip, resume


def test_runner_resumes_a_run_whose_grid_gained_a_pin_of_the_value_it_had(tmp_path: Path) -> None:
    """Issue 41, item 2: a grid that pins a key after some of its runs started still resumes them where the pin
    is the value they trained with (training.LATER_PINS); any other difference is refused, naming the key."""
    grid = write_grid(
        tmp_path,
        "pins",
        {"offppo": {"algo": "offppo", "hyperparams": None, "overrides": {"n_steps": 64, "batch_size": 32}}},
        seeds=[0],
    )
    results = tmp_path / "results"

    def resume_with(pins: dict[str, Any]) -> str:
        _, (spec,) = grid_spec.load_grid(grid)
        now = spec.to_dict()
        now["hyperparams"].update(pins)
        # A deadline in the past: run_one checks spec.json, then stops before training.
        return training.run_one(now, str(results), deadline=0.0)

    _, (spec,) = grid_spec.load_grid(grid)
    run_dir = results / spec.run_dir
    run_dir.mkdir(parents=True)
    storage.atomic_write_json(run_dir / "spec.json", spec.to_dict())  # the run as it started: no such pins

    accepted = {"advantage_normalization": "unweighted", "lr_bounds": (1e-6, 1e-2), "log_std_change_limit": None}
    assert resume_with(accepted).endswith("not started (stop requested)")
    for key, value in [("advantage_normalization", "weighted"), ("lr_bounds", [1e-5, 1e-2]), ("weight_cap", None)]:
        with pytest.raises(ValueError, match=rf"hyperparams\.{key} differ"):
            resume_with({key: value})
    with pytest.raises(ValueError, match=r"hyperparams\.n_steps differ"):
        resume_with({"n_steps": 128})
    # The stored spec is left as the run started.
    assert "advantage_normalization" not in json.loads((run_dir / "spec.json").read_text())["hyperparams"]


def test_runner_writes_the_layout_and_skips_finished_runs(tmp_path: Path) -> None:
    grid = write_grid(
        tmp_path,
        "tiny",
        {
            "ppo": {"algo": "ppo", "hyperparams": None, "overrides": TINY_PPO},
            "sac": {
                "algo": "sac",
                "hyperparams": None,
                "envs": ["Pendulum-v1"],
                "seeds": [0],
                "n_timesteps": 300,
                "diag_freq": 50,
                "overrides": {"learning_starts": 100, "buffer_size": 1000, "policy_kwargs": "dict(net_arch=[16])"},
            },
        },
    )
    results = tmp_path / "results"
    assert cli.main([str(grid), "--results", str(results)]) == 0
    for seed in (0, 1):
        run_dir = results / "tiny" / "CartPole-v1" / "ppo" / f"seed_{seed}"
        names = {p.name for p in run_dir.iterdir()}
        layout = {"spec.json", "meta.json", "episodes.csv", "evals.csv", "updates.csv.gz", "done.json", "final_model.zip"}
        assert layout <= names and "updates.csv" not in names
        assert not any(n.endswith(".tmp") or n.startswith("checkpoint") or n == "lock" for n in names)
        done = json.loads((run_dir / "done.json").read_text())
        assert done["num_timesteps"] == 1536  # 6 rollouts of 256 cover the 1500-step budget
        assert done["steps_per_s"] > 0 and done["train_wall_s"] > 0
        evals = storage.read_csv_rows(run_dir / "evals.csv")
        assert [e["timesteps"] for e in evals] == [0, 512, 1024, 1536]
        assert all(e["n_episodes"] == 2 and len(str(e["returns"]).split(";")) == 2 for e in evals)
        updates = storage.read_csv_rows(run_dir / "updates.csv.gz")
        assert [u["timesteps"] for u in updates] == [256 * k for k in range(1, 7)]
        assert all(u["kl_pi_old_pi_new"] > 0 and "value_loss" in u and "approx_kl" in u for u in updates)
        episodes = storage.read_csv_rows(run_dir / "episodes.csv")
        assert len(episodes) == done["n_episodes"] > 0
        assert all(e["length"] >= 1 and e["return"] == e["length"] for e in episodes)  # CartPole: +1 per step
        meta = json.loads((run_dir / "meta.json").read_text())
        assert meta["versions"]["stable_baselines3"] and meta["versions"]["torch"] and "benchmarks" in meta["command"]
        # The CPU and torch's kernel set: the same seed reproduces a run bit for bit only on the same ones.
        assert meta["versions"]["cpu"] and meta["versions"]["cpu"] != "unknown"
        assert meta["versions"]["torch_cpu_capability"] == th.backends.cpu.get_cpu_capability()
        assert [a["versions"] for a in meta["attempts"]] == [meta["versions"]]
        assert json.loads((run_dir / "spec.json").read_text())["seed"] == seed
    seeds_returns = [
        [e["return"] for e in storage.read_csv_rows(results / "tiny/CartPole-v1/ppo" / f"seed_{s}/episodes.csv")]
        for s in (0, 1)
    ]
    assert seeds_returns[0] != seeds_returns[1]
    sac_dir = results / "tiny" / "Pendulum-v1" / "sac" / "seed_0"
    sac_updates = storage.read_csv_rows(sac_dir / "updates.csv.gz")
    assert sac_updates and all(b["timesteps"] - a["timesteps"] >= 50 for a, b in itertools.pairwise(sac_updates))
    assert "critic_loss" in sac_updates[0]
    assert (results / "tiny" / "grid.yml").exists()

    stamps = {p: p.stat().st_mtime_ns for p in results.rglob("done.json")}
    assert cli.main([str(grid), "--results", str(results)]) == 0
    assert {p: p.stat().st_mtime_ns for p in results.rglob("done.json")} == stamps
    assert all(len(attempts(p.parent)) == 1 for p in stamps)

    # A finished run whose results change afterwards (here: evals.csv cut back, as a checkout of an older
    # commit would) is reported as corrupted, not skipped silently nor counted in the report.
    run_dir = results / "tiny" / "CartPole-v1" / "ppo" / "seed_1"
    assert set(json.loads((run_dir / "done.json").read_text())["sha256"]) == set(storage.RESULT_FILES) - {"updates.csv"}
    evals_file = run_dir / "evals.csv"
    evals_file.write_text("\n".join(evals_file.read_text().splitlines()[:2]) + "\n")
    assert storage.run_status(run_dir) == ("corrupted", 1536)
    assert cli.main([str(grid), "--results", str(results), "--variants", "ppo"]) == 1
    out = tmp_path / "REPORT.md"
    assert report.main(["--results", str(results), "--out", str(out), "--reps", "50"]) == 0
    text = out.read_text()
    assert "| ppo | 1/2 done; CORRUPTED (files changed after finishing, excluded): seed 1 |" in text
    assert "| CartPole-v1 | ppo | 1 |" not in text and "| CartPole-v1 | ppo | 0 |" in text


def test_two_writers_of_one_file_do_not_break_each_other(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # Two runner commands started together both copy grid.yml into the same results folder. With one fixed
    # temporary name, the second writer truncated and moved the first one's temporary file, whose
    # os.replace then raised FileNotFoundError. Here a second write runs inside the first one's fsync,
    # the point where the first has written its temporary file but not yet moved it.
    target = tmp_path / "grid.yml"
    real_fsync = os.fsync
    interleaved: list[str] = []

    def fsync_with_a_second_writer(fd: int) -> None:
        real_fsync(fd)
        if not interleaved:
            interleaved.append("second")
            storage.atomic_write_text(target, "second\n")

    monkeypatch.setattr(storage.os, "fsync", fsync_with_a_second_writer)
    storage.atomic_write_text(target, "first\n")
    assert interleaved == ["second"]
    assert target.read_text(encoding="utf-8") == "first\n"  # the last os.replace wins, whole
    storage.write_csv_atomic(target.with_suffix(".csv"), [{"timesteps": 1, "x": 2.0}])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["grid.csv", "grid.yml"]  # no temporary file left

    # a writer that fails midway leaves the old file and no temporary file
    monkeypatch.setattr(storage.os, "fsync", real_fsync)

    class Unwritable:
        def __str__(self) -> str:
            raise RuntimeError("cannot format this value")

    with pytest.raises(RuntimeError, match="cannot format"):
        storage.write_csv_atomic(target, [{"timesteps": 1}, {"timesteps": Unwritable()}])
    assert target.read_text(encoding="utf-8") == "first\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["grid.csv", "grid.yml"]
    # the file gets the mode open() would give it, not mkstemp's 0600
    umask = os.umask(0)
    os.umask(umask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~umask


def test_git_dirty_ignores_the_result_folders_but_not_the_code(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Runs beside this one write into benchmarks/results; only a change to the code makes a run "dirty"."""
    repo = tmp_path / "repo"
    (repo / "benchmarks" / "results" / "grid").mkdir(parents=True)
    (repo / "code.py").write_text("x = 1\n")
    (repo / "benchmarks" / "results" / "grid" / "done.json").write_text("{}\n")
    git = ["git", "-c", "user.email=t@t", "-c", "user.name=t", "-c", "commit.gpgsign=false"]
    subprocess.run([*git, "init", "-q"], cwd=repo, check=True)
    subprocess.run([*git, "add", "."], cwd=repo, check=True)
    subprocess.run([*git, "commit", "-qm", "init"], cwd=repo, check=True)
    monkeypatch.setattr(provenance, "REPO_ROOT", repo)
    assert provenance.collect_versions()["git_dirty"] is False
    # another run writing: a new result file and a committed one appended to
    (repo / "benchmarks" / "results" / "grid" / "evals.csv").write_text("timesteps\n")
    (repo / "benchmarks" / "results" / "grid" / "done.json").write_text('{"a": 1}\n')
    assert provenance.collect_versions()["git_dirty"] is False
    (repo / "code.py").write_text("x = 2\n")
    assert provenance.collect_versions()["git_dirty"] is True
    subprocess.run([*git, "checkout", "-q", "code.py"], cwd=repo, check=True)
    (repo / "new_module.py").write_text("y = 1\n")
    assert provenance.collect_versions()["git_dirty"] is True
    (repo / "new_module.py").unlink()
    # a --results root elsewhere in the repository is left out too, when the run names it
    (repo / "my_results" / "grid").mkdir(parents=True)
    (repo / "my_results" / "grid" / "evals.csv").write_text("timesteps\n")
    assert provenance.collect_versions()["git_dirty"] is True
    assert provenance.collect_versions(repo / "my_results")["git_dirty"] is False
    assert provenance.collect_versions(tmp_path / "outside")["git_dirty"] is True


def test_run_finished_before_digests_is_checked_by_its_row_counts(tmp_path: Path) -> None:
    """Runs whose done.json predates the digests still show a restored partial snapshot as corrupted:
    each CSV must keep the row count done.json recorded."""
    run_dir = tmp_path / "g" / "Hopper-v4" / "ppo" / "seed_0"
    run_dir.mkdir(parents=True)
    storage.write_csv_atomic(run_dir / "episodes.csv", [{"timesteps": 10 * i, "return": float(i)} for i in range(5)])
    storage.write_csv_atomic(run_dir / "evals.csv", [{"timesteps": 100 * i, "mean_return": float(i)} for i in range(3)])
    storage.write_csv_atomic(run_dir / "updates.csv", [{"timesteps": 50 * i, "kl": 0.01} for i in range(4)])
    storage.atomic_write_json(run_dir / "done.json", {"num_timesteps": 300, "n_episodes": 5, "n_evals": 3, "n_update_rows": 4})
    assert storage.changed_result_files(run_dir) == []
    assert storage.run_status(run_dir) == ("done", 300)
    storage.write_csv_atomic(run_dir / "evals.csv", [{"timesteps": 0, "mean_return": 0.0}])
    (run_dir / "updates.csv").unlink()
    assert storage.changed_result_files(run_dir) == ["evals.csv", "updates.csv"]
    assert storage.run_status(run_dir) == ("corrupted", 300)


# --------------------------------------------------------------------------------------------------------------
# The repository's weight (issue 41, item 5): updates.csv.gz, final models out of git


def test_updates_csv_gz_keeps_every_float32_and_gives_the_same_bytes_for_the_same_rows(tmp_path: Path) -> None:
    """float32 numbers (torch's) in their shortest digits, other floats and ints as they were; gzip without a
    timestamp, so the same rows give the same file (and digest), also rewritten from what it reads (a resume)."""
    rng = np.random.default_rng(0)
    rows = [
        {
            "timesteps": 512 * i,
            "wall_s": round(1.2345 * i, 3),
            "kl": float(np.float32(x)),
            "lr": 3e-4 * 0.99**i,
            "n_updates": 10 * i,
        }
        for i, x in enumerate(rng.lognormal(-5.0, 2.0, size=200), start=1)
    ]
    gz, plain = tmp_path / "updates.csv.gz", tmp_path / "updates.csv"
    storage.write_csv_atomic(gz, rows)
    storage.write_csv_atomic(plain, rows)
    first = gz.read_bytes()
    back = storage.read_csv_rows(gz)
    assert [list(r) for r in back] == [list(r) for r in rows]
    for got, row in zip(back, rows, strict=True):
        assert got["timesteps"] == row["timesteps"] and got["n_updates"] == row["n_updates"]
        assert got["wall_s"] == row["wall_s"] and got["lr"] == row["lr"]  # not float32 numbers: exact
        assert np.float32(got["kl"]) == np.float32(row["kl"])  # a float32: the same float32
    storage.write_csv_atomic(gz, back)
    assert gz.read_bytes() == first
    assert storage.read_csv_rows(plain) == rows  # the plain form as before
    assert len(first) < plain.stat().st_size / 2
    np.testing.assert_allclose(pd.read_csv(gz).to_numpy(), pd.read_csv(plain).to_numpy(), rtol=1e-7)


def test_a_run_begun_with_a_plain_updates_csv_goes_on_writing_it(tmp_path: Path) -> None:
    """A run begun before issue 41 (a plain updates.csv, which the runs of older checkouts write) resumes into the
    same file, in the same form, and no updates.csv.gz appears beside it; a new run writes updates.csv.gz."""
    old, new = tmp_path / "old", tmp_path / "new"
    old.mkdir()
    new.mkdir()
    rows = [{"timesteps": 256 * i, "kl_pi_old_pi_new": float(np.float32(0.01 / i))} for i in range(1, 5)]
    storage.write_csv_atomic(old / "updates.csv", rows)
    text = (old / "updates.csv").read_bytes()
    recorder = training.RunRecorder(old)
    recorder.load(upto_timesteps=512)  # the rows up to the checkpoint
    assert recorder.rows["updates"] == rows[:2]
    recorder.rows["updates"] += rows[2:]
    recorder.write()
    assert (old / "updates.csv").read_bytes() == text and not (old / "updates.csv.gz").exists()
    recorder = training.RunRecorder(new)
    recorder.rows["updates"] = rows
    recorder.write()
    assert sorted(p.name for p in new.iterdir()) == ["episodes.csv", "evals.csv", "updates.csv.gz"]
    assert training.RunRecorder(new).paths["updates"] == new / "updates.csv.gz"


def test_the_report_reads_both_forms_of_the_per_update_csv(tmp_path: Path) -> None:
    for seed in (0, 1):
        fake_run(tmp_path, "g", "Hopper-v4", "offppo", seed, curve=[0.0, 1.0, 2.0, 3.0], step=100, done=True)
    compressed = tmp_path / "g" / "Hopper-v4" / "offppo" / "seed_1"
    storage.write_csv_atomic(compressed / "updates.csv.gz", storage.read_csv_rows(compressed / "updates.csv"))
    (compressed / "updates.csv").unlink()
    plain_run, gz_run = sorted(run_data.load_runs(tmp_path), key=lambda run: run.spec["seed"])
    assert len(gz_run.updates) == 3 and gz_run.status == plain_run.status == "done"
    pd.testing.assert_frame_equal(gz_run.updates, plain_run.updates)


def test_a_finished_run_without_its_final_model_is_done_and_one_with_another_model_is_not(tmp_path: Path) -> None:
    """A clone lacks the final models that git keeps out (benchmarks/results/.gitignore): such a run is done, not
    corrupted. A model that is there must still match its digest, and a missing CSV is still a change."""
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    storage.write_csv_atomic(run_dir / "evals.csv", [{"timesteps": 0, "mean_return": 1.0}])
    storage.write_csv_atomic(run_dir / "updates.csv.gz", [{"timesteps": 0, "kl_pi_old_pi_new": 0.5}])
    (run_dir / "final_model.zip").write_bytes(b"model")
    storage.atomic_write_json(run_dir / "done.json", {"num_timesteps": 10, "sha256": storage.file_digests(run_dir)})
    assert set(storage.read_json(run_dir / "done.json")["sha256"]) == {"evals.csv", "updates.csv.gz", "final_model.zip"}
    (run_dir / "final_model.zip").unlink()
    assert storage.changed_result_files(run_dir) == []
    assert storage.run_status(run_dir) == ("done", 10)
    (run_dir / "final_model.zip").write_bytes(b"another model")
    assert storage.changed_result_files(run_dir) == ["final_model.zip"]
    (run_dir / "final_model.zip").unlink()
    (run_dir / "updates.csv.gz").unlink()
    assert storage.changed_result_files(run_dir) == ["updates.csv.gz"]


def test_diverged_run_is_recorded_as_finished_and_reported(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A run that diverges is a result: finished (not retried forever, not dropped from the statistics),
    marked in done.json and in the report. The divergence is OffPolicyPPO's own check, made to fire
    after the second update."""
    from sb3_offppo import OffPolicyPPO

    monkeypatch.setattr(OffPolicyPPO, "_parameters_finite", lambda self: self.num_timesteps < 512)
    grid = write_grid(tmp_path, "div", {"offppo": {"algo": "offppo", "hyperparams": None, "overrides": TINY_PPO}}, seeds=[0])
    results = tmp_path / "results"
    assert cli.main([str(grid), "--results", str(results)]) == 0
    run_dir = results / "div" / "CartPole-v1" / "offppo" / "seed_0"
    done = json.loads((run_dir / "done.json").read_text())
    assert done["diverged"]["at_timesteps"] == 512 and "timestep 512" in done["diverged"]["message"]
    assert not (run_dir / "final_model.zip").exists() and not (run_dir / "checkpoint").exists()
    # Evaluations up to the divergence are kept; the last one is the run's final return.
    evals = storage.read_csv_rows(run_dir / "evals.csv")
    assert [e["timesteps"] for e in evals] == [0] and done["final_eval_mean_return"] == evals[-1]["mean_return"]
    assert storage.run_status(run_dir) == ("done", 512)
    assert cli.main([str(grid), "--results", str(results)]) == 0  # skipped, not retried
    assert len(attempts(run_dir)) == 1

    out = tmp_path / "REPORT.md"
    assert report.main(["--results", str(results), "--out", str(out), "--reps", "50"]) == 0
    text = out.read_text()
    assert "| offppo | 1/1 done (1 diverged) |" in text
    assert "| CartPole-v1 | offppo | 0 | 512 (diverged) |" in text
    assert "n=1 at 1.5k steps; 1 diverged (at 1k)" in text
    assert "Seeds finished (what every statistic below uses): offppo on CartPole-v1: 0." in text


def _run_killed(grid: Path, results: Path, kill_at: int, extra: list[str]) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, training.KILL_ENV_VAR: str(kill_at)}
    return subprocess.run(
        [sys.executable, "-m", "benchmarks.runner", str(grid), "--results", str(results), *extra],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )


@pytest.mark.parametrize("algo", ["ppo", "sac", "offppo"])
def test_killed_run_resumes_from_its_checkpoint(tmp_path: Path, algo: str) -> None:
    if algo == "offppo" and importlib.util.find_spec("sb3_offppo.offppo") is None:
        pytest.skip("OffPolicyPPO not in the tree yet")
    variants = {
        "ppo": {"algo": "ppo", "hyperparams": None, "overrides": TINY_PPO},
        "sac": {
            "algo": "sac",
            "hyperparams": None,
            "diag_freq": 50,
            "overrides": {"learning_starts": 50, "buffer_size": 2000, "policy_kwargs": "dict(net_arch=[16])"},
        },
        "offppo": {
            "algo": "offppo",
            "hyperparams": None,
            "overrides": {**TINY_PPO, "replay_rollouts": 3, "normalize": True, "policy_kwargs": "dict(net_arch=[16])"},
        },
    }
    budget = 400 if algo == "sac" else 1500
    grid = write_grid(
        tmp_path,
        "resume",
        {algo: variants[algo]},
        envs=["Pendulum-v1"],
        seeds=[3],
        n_timesteps=budget,
        checkpoint_freq=200 if algo == "sac" else 500,
        eval_freq=200 if algo == "sac" else 500,
    )
    results = tmp_path / "results"
    run_dir = results / "resume" / "Pendulum-v1" / algo / "seed_3"
    killed = _run_killed(grid, results, kill_at=200 if algo == "sac" else 500, extra=[])
    assert killed.returncode == -9, killed.stderr[-2000:]
    assert not (run_dir / "done.json").exists()
    state = json.loads((run_dir / "checkpoint" / "state.json").read_text())
    ckpt = state["num_timesteps"]
    assert 0 < ckpt < budget
    assert (run_dir / "checkpoint" / "replay_buffer.pkl").exists() == (algo != "ppo")
    assert (run_dir / "checkpoint" / "vecnormalize.pkl").exists() == (algo == "offppo")
    assert storage.run_status(run_dir) == ("partial", ckpt)
    before = {name: storage.read_csv_rows(storage.csv_path(run_dir, name)) for name in ("episodes", "evals", "updates")}
    listed = subprocess.run(
        [sys.executable, "-m", "benchmarks.runner", str(grid), "--results", str(results), "--list"],
        cwd=REPO,
        capture_output=True,
        text=True,
        check=True,
    )
    assert listed.stdout.split() == ["partial", f"{ckpt}/{budget}", f"resume/Pendulum-v1/{algo}/seed_3"]

    assert cli.main([str(grid), "--results", str(results)]) == 0
    done = json.loads((run_dir / "done.json").read_text())
    assert done["num_timesteps"] >= budget and done["n_attempts"] == 2
    first, second = attempts(run_dir)
    assert first["from_timesteps"] == 0 and "ended_at" not in first  # killed
    assert second["from_timesteps"] == ckpt
    # Each attempt keeps the versions and CPU it ran with (the second did not overwrite the first's).
    assert first["versions"]["git_commit"] == second["versions"]["git_commit"] and first["versions"]["cpu"]
    if algo != "ppo":
        assert second["replay_buffer_size"] > 0  # the replay came back, not an empty buffer
    for name, rows in before.items():
        after = storage.read_csv_rows(storage.csv_path(run_dir, name))
        kept = [r for r in rows if r["timesteps"] <= ckpt]
        assert after[: len(kept)] == kept  # rows up to the checkpoint survive unchanged
        times = [r["timesteps"] for r in after]
        assert times == sorted(times)
        assert any(t > ckpt for t in times)
    if algo == "ppo":
        assert storage.read_csv_rows(run_dir / "updates.csv.gz")[-1]["n_updates"] == 2 * (done["num_timesteps"] // 256)


def _run_stopped_at_512_steps(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> tuple[grid_spec.RunSpec, Path, Path]:
    """A tiny PPO run asked to stop at 512 of its 1536 steps: its spec, results root and run folder."""
    grid = write_grid(tmp_path, "g", {"ppo": {"algo": "ppo", "hyperparams": None, "overrides": TINY_PPO}}, seeds=[0])
    _, (spec,) = grid_spec.load_grid(grid)
    results = tmp_path / "results"
    # Calls: run_one's check before training, then one at the start of each 256-step rollout; the
    # 4th call (the third rollout's start, at 512 steps) asks to stop, as a deadline or STOP file would.
    calls = itertools.count(1)
    monkeypatch.setattr(training, "stop_requested", lambda root, deadline: next(calls) >= 4)
    assert training.run_one(spec.to_dict(), str(results)) == f"{spec.run_dir}: stopped at 512 steps (checkpoint written)"
    return spec, results, results / spec.run_dir


def test_a_stop_request_mid_run_checkpoints_and_the_next_call_continues(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    spec, results, run_dir = _run_stopped_at_512_steps(tmp_path, monkeypatch)
    assert storage.run_status(run_dir) == ("partial", 512)
    (first,) = attempts(run_dir)
    # The attempt ends where its checkpoint is, not at the one step learn() takes before it returns.
    assert first["from_timesteps"] == 0 and first["to_timesteps"] == 512
    assert [e["timesteps"] for e in storage.read_csv_rows(run_dir / "evals.csv")] == [0, 512]

    monkeypatch.setattr(training, "stop_requested", lambda root, deadline: False)
    assert "done, 1536 steps" in training.run_one(spec.to_dict(), str(results))
    first, second = attempts(run_dir)
    assert second["from_timesteps"] == 512 and second["to_timesteps"] == 1536
    assert [e["timesteps"] for e in storage.read_csv_rows(run_dir / "evals.csv")] == [0, 512, 1024, 1536]


def test_a_resume_under_other_package_versions_says_so(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import sb3_offppo

    spec, results, run_dir = _run_stopped_at_512_steps(tmp_path, monkeypatch)
    meta = json.loads((run_dir / "meta.json").read_text())
    meta["attempts"][0]["versions"]["sb3_offppo"] = "0.4.0"  # as if the first half ran under an older package
    del meta["attempts"][0]["versions"]["mujoco"]  # a version an older meta did not record is not a change
    storage.atomic_write_json(run_dir / "meta.json", meta)

    monkeypatch.setattr(training, "stop_requested", lambda root, deadline: False)
    status = training.run_one(spec.to_dict(), str(results))
    assert re.fullmatch(
        rf"g/CartPole-v1/ppo/seed_0: done, 1536 steps, \d+ steps/s; resumed under other versions: "
        rf"sb3_offppo 0\.4\.0 -> {re.escape(sb3_offppo.__version__)}",
        status,
    ), status
    assert "resumes at 512 steps under other versions: sb3_offppo 0.4.0 ->" in capsys.readouterr().err
    first, second = attempts(run_dir)
    assert second["versions_changed"] == {"sb3_offppo": ["0.4.0", sb3_offppo.__version__]}
    assert "versions_changed" not in first


def test_a_run_folder_with_another_spec_is_refused(tmp_path: Path) -> None:
    grid = write_grid(tmp_path, "g", {"ppo": {"algo": "ppo", "hyperparams": None, "overrides": TINY_PPO}}, seeds=[0])
    _, (spec,) = grid_spec.load_grid(grid)
    run_dir = tmp_path / "results" / spec.run_dir
    run_dir.mkdir(parents=True)
    storage.atomic_write_json(run_dir / "spec.json", {**spec.to_dict(), "n_timesteps": 99})
    with pytest.raises(ValueError, match="n_timesteps"):
        training.run_one(spec.to_dict(), str(tmp_path / "results"))
    (tmp_path / "results" / "STOP").touch()
    (run_dir / "spec.json").unlink()
    assert "stop requested" in training.run_one(spec.to_dict(), str(tmp_path / "results"))
    assert storage.run_status(run_dir) == ("new", 0)
    # The same experiment written by another checkout (hyperparams read from another path) is not refused.
    storage.atomic_write_json(run_dir / "spec.json", {**spec.to_dict(), "hyperparams_source": "/elsewhere/ppo.yml:X"})
    assert "stop requested" in training.run_one(spec.to_dict(), str(tmp_path / "results"))


def test_a_finished_run_is_never_retrained_and_its_record_is_guarded(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A finished run: another experiment's spec is refused, not reported done; a runner that passed the done check
    while another finished it does not retrain it once it holds the lock; a decision script refuses its files once
    they changed after it finished."""
    from benchmarks import stats

    grid = write_grid(tmp_path, "g", {"ppo": {"algo": "ppo", "hyperparams": None, "overrides": TINY_PPO}}, seeds=[0])
    _, (spec,) = grid_spec.load_grid(grid)
    results = tmp_path / "results"
    run_dir = results / spec.run_dir
    assert "done, 1536 steps" in training.run_one(spec.to_dict(), str(results))
    evals = (run_dir / "evals.csv").read_bytes()
    with pytest.raises(ValueError, match=r"different experiment.*n_timesteps"):
        training.run_one({**spec.to_dict(), "n_timesteps": 3072}, str(results))

    # The done check passes (no done.json yet), the other runner finishes during the start-up, then the lock is free.
    done = (run_dir / "done.json").read_bytes()
    (run_dir / "done.json").unlink()
    monkeypatch.setattr(training, "limit_threads", lambda: (run_dir / "done.json").write_bytes(done))
    assert training.run_one(spec.to_dict(), str(results)) == f"{spec.run_dir}: already done"
    assert (run_dir / "evals.csv").read_bytes() == evals and len(attempts(run_dir)) == 1  # not retrained

    assert stats.seed_scores(results, "g", spec.env_id, "ppo", [0]) is not None
    (run_dir / "evals.csv").write_bytes(evals.replace(b"\n0,", b"\n0,9", 1))  # a changed file
    with pytest.raises(ValueError, match="corrupted"):
        stats.seed_scores(results, "g", spec.env_id, "ppo", [0])


def test_a_complete_checkpoint_exists_through_every_crash_of_the_swap(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """swap_in_checkpoint moves checkpoint to checkpoint.old, then checkpoint.tmp to checkpoint. A crash between the
    two leaves only .old, which a resume uses; the resume's next swap, crashing at the same point, must not delete
    that last complete checkpoint before the new one is in place."""

    def write_tmp(steps: int) -> None:
        (tmp_path / "checkpoint.tmp").mkdir()
        storage.atomic_write_json(tmp_path / "checkpoint.tmp" / "state.json", {"num_timesteps": steps})

    def newest_steps() -> int | None:
        found = storage.find_checkpoint(tmp_path)
        return None if found is None else storage.read_json(found / "state.json")["num_timesteps"]

    real_replace = os.replace

    def crash_before_tmp_is_in_place(src: Any, dst: Any) -> None:
        if Path(src).name == "checkpoint.tmp":
            raise KeyboardInterrupt("killed")
        real_replace(src, dst)

    write_tmp(100)
    storage.swap_in_checkpoint(tmp_path)  # the first checkpoint, in place
    write_tmp(200)
    monkeypatch.setattr(storage.os, "replace", crash_before_tmp_is_in_place)
    with pytest.raises(KeyboardInterrupt):
        storage.swap_in_checkpoint(tmp_path)
    assert newest_steps() == 100  # in checkpoint.old: the resume starts there
    shutil.rmtree(tmp_path / "checkpoint.tmp")
    write_tmp(300)  # the resumed run's next checkpoint, whose swap crashes the same way
    with pytest.raises(KeyboardInterrupt):
        storage.swap_in_checkpoint(tmp_path)
    assert newest_steps() == 100
    monkeypatch.setattr(storage.os, "replace", real_replace)
    storage.swap_in_checkpoint(tmp_path)
    assert newest_steps() == 300 and sorted(p.name for p in tmp_path.iterdir()) == ["checkpoint"]


def test_a_resume_refuses_files_older_than_its_checkpoint(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # Partial runs are committed while their checkpoints stay local: a checkout of older CSVs under a newer
    # checkpoint would leave a gap in the curve, sealed by done.json.
    spec, results, run_dir = _run_stopped_at_512_steps(tmp_path, monkeypatch)
    lines = (run_dir / "evals.csv").read_text().splitlines(keepends=True)
    assert len(lines) == 3  # the header, 0 and 512
    (run_dir / "evals.csv").write_text("".join(lines[:2]))
    monkeypatch.setattr(training, "stop_requested", lambda root, deadline: False)
    with pytest.raises(ValueError, match=r"evals.csv holds 1 rows.*recorded 2"):
        training.run_one(spec.to_dict(), str(results))


def test_two_runners_taking_over_one_stale_lock_get_it_once(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # Both found the same dead owner; the other took it over while this one waited to take it: this one must see
    # the other's lock when its turn comes, and leave it.
    import fcntl
    import socket

    run_dir = tmp_path / "run"
    run_dir.mkdir()
    storage.atomic_write_json(run_dir / "lock", {"host": socket.gethostname(), "pid": 2**22 + 1, "since": "then"})
    other = {"host": socket.gethostname(), "pid": os.getppid(), "since": "now"}  # a live process that is not us
    real_flock = fcntl.flock

    def the_other_took_it_first(file: Any, operation: int) -> None:
        storage.atomic_write_json(run_dir / "lock", other)
        real_flock(file, operation)

    monkeypatch.setattr(fcntl, "flock", the_other_took_it_first)
    with pytest.raises(storage.RunBusyError, match=f"being run by pid {os.getppid()}"), storage.run_lock(run_dir):
        pytest.fail("a second lock holder was let in")
    assert json.loads((run_dir / "lock").read_text()) == other  # and not unlinked by the loser
    monkeypatch.setattr(fcntl, "flock", real_flock)
    (run_dir / "lock").write_text(json.dumps({"host": socket.gethostname(), "pid": 2**22 + 1, "since": "then"}))
    with storage.run_lock(run_dir):  # alone, a dead owner's lock is taken over
        assert json.loads((run_dir / "lock").read_text())["pid"] == os.getpid()
    assert not any(run_dir.iterdir())


def test_a_run_another_live_process_holds_is_left_alone(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import socket

    grid = write_grid(tmp_path, "busy", {"ppo": {"algo": "ppo", "hyperparams": None, "overrides": TINY_PPO}}, seeds=[0])
    results = tmp_path / "results"
    _, (spec,) = grid_spec.load_grid(grid)
    run_dir = results / spec.run_dir
    run_dir.mkdir(parents=True)
    owner = {"host": socket.gethostname(), "pid": os.getppid(), "since": "then"}  # a live process that is not us
    storage.atomic_write_json(run_dir / "lock", owner)
    # A second runner on the same grid (two workers given overlapping seeds): busy is no failure of the run.
    assert cli.main([str(grid), "--results", str(results)]) == 0
    assert "busy, not started here" in capsys.readouterr().out
    # No error.txt, no attempt in meta.json; at most the run's own spec.json, the same as the lock holder's.
    assert set(p.name for p in run_dir.iterdir()) <= {"lock", "spec.json"}
    assert not (run_dir / "spec.json").exists() or json.loads((run_dir / "spec.json").read_text()) == spec.to_dict()
    assert json.loads((run_dir / "lock").read_text()) == owner
    (run_dir / "lock").unlink()  # the other process finished or died
    assert cli.main([str(grid), "--results", str(results)]) == 0
    assert (run_dir / "done.json").exists() and not (run_dir / "error.txt").exists()


def test_two_runners_starting_one_run_at_once_get_one_lock(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # Checking for a lock and then writing one let two runners that start the same run at the same instant
    # both pass the check and both train into one folder. Here the other runner writes its lock in the
    # instant before ours is put in place: ours must then be refused, and the other's lock kept.
    import socket

    run_dir = tmp_path / "run"
    run_dir.mkdir()
    other = {"host": socket.gethostname(), "pid": os.getppid(), "since": "now"}  # a live process that is not us
    real_link = os.link

    def link_after_another_runner(src: str, dst: str) -> None:
        storage.atomic_write_json(Path(dst), other)
        real_link(src, dst)

    monkeypatch.setattr(storage.os, "link", link_after_another_runner)
    with pytest.raises(storage.RunBusyError, match=f"being run by pid {os.getppid()}"), storage.run_lock(run_dir):
        pytest.fail("a second lock holder was let in")
    assert json.loads((run_dir / "lock").read_text()) == other
    assert [p.name for p in run_dir.iterdir()] == ["lock"]  # no temporary file left

    monkeypatch.setattr(storage.os, "link", real_link)
    (run_dir / "lock").unlink()  # the other runner finished
    with storage.run_lock(run_dir):
        assert json.loads((run_dir / "lock").read_text())["pid"] == os.getpid()
        with storage.run_lock(run_dir):  # a lock this process left is stale for it and is taken over
            assert json.loads((run_dir / "lock").read_text())["pid"] == os.getpid()
    assert not any(run_dir.iterdir())


def test_recheck_re_evaluates_a_finished_run_to_its_recorded_returns(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from benchmarks import recheck

    tiny_offppo = {**TINY_PPO, "replay_rollouts": 2, "normalize": True, "policy_kwargs": "dict(net_arch=[16])"}
    grid = write_grid(
        tmp_path,
        "re",
        {
            "ppo": {"algo": "ppo", "hyperparams": None, "overrides": TINY_PPO},
            # VecNormalize: the recheck must restore the final observation statistics, as the run's evaluation had them.
            "offppo": {"algo": "offppo", "hyperparams": None, "envs": ["Pendulum-v1"], "overrides": tiny_offppo},
        },
        seeds=[1],
        n_eval_episodes=3,
    )
    results = tmp_path / "results"
    assert cli.main([str(grid), "--results", str(results)]) == 0
    ppo_run = results / "re" / "CartPole-v1" / "ppo" / "seed_1"
    offppo_run = results / "re" / "Pendulum-v1" / "offppo" / "seed_1"
    assert (offppo_run / "final_vecnormalize.pkl").exists()

    for run in (ppo_run, offppo_run):
        result = recheck.recheck_run(run)
        last = pd.read_csv(run / "evals.csv", dtype={"returns": str}).iloc[-1]
        assert result["match"] and result["timesteps"] == last["timesteps"] == 1536
        assert result["now"] == result["recorded"] == last["returns"].split(";") and len(result["now"]) == 3
        assert result["trained_on"] == result["this_cpu"] != "unknown"  # the runner recorded this machine
    assert recheck.main([str(results)]) == 0  # a folder: every finished run below it
    assert capsys.readouterr().out.count(": same at 1536 steps") == 2

    # Other recorded returns (as another machine's run would have) are reported, with exit status 1.
    evals = (offppo_run / "evals.csv").read_text().splitlines()
    header, fields = evals[0].split(","), evals[-1].split(",")
    fields[header.index("returns")] = ";".join(["-1.000"] * 3)
    (offppo_run / "evals.csv").write_text("\n".join([*evals[:-1], ",".join(fields)]) + "\n")
    assert not recheck.recheck_run(offppo_run)["match"]
    assert recheck.main([str(offppo_run)]) == 1
    assert ": DIFFERENT at 1536 steps" in capsys.readouterr().out

    # An evaluation without per-episode returns cannot be compared: said, not guessed.
    fields[header.index("returns")] = ""
    (offppo_run / "evals.csv").write_text("\n".join([*evals[:-1], ",".join(fields)]) + "\n")
    with pytest.raises(ValueError, match="no evaluation with per-episode returns"):
        recheck.recheck_run(offppo_run)

    # Not a finished run: a clear error naming the parameter.
    (ppo_run / "done.json").unlink()
    with pytest.raises(ValueError, match="run_dir must be a finished run"):
        recheck.recheck_run(ppo_run)
    with pytest.raises(ValueError, match="paths hold no finished run"):
        recheck.main([str(tmp_path / "nothing_here")])


@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="ray is not installed (pip install sb3-offppo[ray])")
@pytest.mark.slow
def test_ray_backend_gives_the_same_layout(tmp_path: Path) -> None:
    grid = write_grid(tmp_path, "ray", {"ppo": {"algo": "ppo", "hyperparams": None, "overrides": TINY_PPO}}, seeds=[0])
    assert cli.main([str(grid), "--results", str(tmp_path / "r"), "--backend", "ray"]) == 0
    import ray

    # The local instance the runner started runs its tasks at normal priority, not Ray's default nice 15.
    assert ray.get(ray.remote(num_cpus=1)(lambda: os.nice(0)).remote()) == 0
    assert cli.main([str(grid), "--results", str(tmp_path / "local")]) == 0
    run = Path("ray") / "CartPole-v1" / "ppo" / "seed_0"
    files = {name: sorted(p.name for p in (tmp_path / name / run).iterdir()) for name in ("r", "local")}
    assert files["r"] == files["local"] and "done.json" in files["r"]
    # Same seed, same process layout (one torch thread): the same training, whichever backend ran it.
    evals = {name: storage.read_csv_rows(tmp_path / name / run / "evals.csv") for name in ("r", "local")}
    assert [e["mean_return"] for e in evals["r"]] == [e["mean_return"] for e in evals["local"]]
    assert cli.main([str(grid), "--results", str(tmp_path / "r"), "--backend", "ray"]) == 0  # skips the done run
    assert len(attempts(tmp_path / "r" / run)) == 1


# --------------------------------------------------------------------------------------------------------------
# Report from synthetic files


def test_threshold_statistics_on_known_curves() -> None:
    ts = [0, 100, 200, 300]
    assert stats.time_to_threshold(ts, [0, 2999, 3000, 10], 3000) == 200
    assert stats.time_to_threshold(ts, [0, 1, 2, 3], 3000) is None
    s = stats.summarize_times([400.0, 100.0, None, 300.0, 200.0])
    assert s["n"] == 5 and s["n_reached"] == 4
    assert s["median"] == 300 and s["q25"] == 200 and s["q75"] == 400
    assert s["best3"] == pytest.approx(200)
    worst = stats.summarize_times([None, None, 100.0])
    assert worst["median"] is None and worst["q25"] is None and worst["best3"] is None
    half = stats.summarize_times([100.0, None])
    assert half["q25"] is None and half["median"] is None and half["n_reached"] == 1
    # The claim line's paper-style statistic: "not reached" with 3 or more seeds, undefined under 3.
    assert tables._best3(worst) == "not reached"
    assert tables._best3(stats.summarize_times([300e3, None, 100e3, 200e3])) == "200k"
    assert tables._best3(half) == "undefined (fewer than 3 seeds)"


def test_update_diagnostics_by_phase_on_known_updates() -> None:
    # 10 updates over a 1000-step budget: timesteps 0, 100, ..., 900. Early phase (< 200): rows 0-1;
    # late phase (>= 800): rows 8-9.
    t = np.arange(10) * 100
    updates = pd.DataFrame(
        {
            "timesteps": t,
            "kl_pi_old_pi_new": [0.01, 0.03, 9, 9, 9, 9, 9, 9, 0.2, 0.4],
            "ess": [1, 1, 0, 0, 0, 0, 0, 0, 0.4, 0.9],
            "weight_max": [1, 1, 999, 999, 999, 999, 999, 999, 7.0, 3.0],
            "std": np.linspace(1.0, 0.1, 10),
        }
    )
    empty = pd.DataFrame({"timesteps": pd.Series(dtype=float)})
    run_of = lambda u: run_data.Run(Path("x"), {"n_timesteps": 1000}, "done", 1000, {}, empty, empty, u)  # noqa: E731
    d = stats.update_diagnostics(run_of(updates))
    assert d["kl_early"] == pytest.approx(0.02) and d["kl_late"] == pytest.approx(0.3)
    assert d["ess_low_late"] == pytest.approx(0.5) and d["weight_max_late"] == 7.0
    assert d["final_std"] == pytest.approx(0.1)
    # PPO's updates.csv has no behaviour weights: those cells stay empty, the KL is still read.
    d = stats.update_diagnostics(run_of(updates[["timesteps", "kl_pi_old_pi_new"]]))
    assert d["ess_low_late"] is None and d["weight_max_late"] is None and d["final_std"] is None
    assert d["kl_late"] == pytest.approx(0.3)
    # A run that stopped before the late phase (diverged) has no late values.
    assert stats.update_diagnostics(run_of(updates.iloc[:5]))["kl_late"] is None


def test_a_variant_keeps_its_colour_in_every_panel(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # Task 1 lacks variant "a" (not run there yet): its "b" must still be drawn in "b"'s colour of task 2.
    import matplotlib.axes

    assert figures.variant_colours(["a", "b", "a", "c"], ["red", "blue"]) == {"a": "red", "b": "blue", "c": "red"}
    drawn: list[tuple[str, str]] = []
    plot = matplotlib.axes.Axes.plot

    def recording_plot(self, *args, **kwargs):  # type: ignore[no-untyped-def]
        drawn.append((kwargs["label"].split(" ")[0], kwargs["color"]))
        return plot(self, *args, **kwargs)

    monkeypatch.setattr(matplotlib.axes.Axes, "plot", recording_plot)
    empty = pd.DataFrame({"timesteps": pd.Series(dtype=float)})
    evals = pd.DataFrame({"timesteps": [0, 100, 200], "mean_return": [0.0, 1.0, 2.0]})
    run = run_data.Run(Path("x"), {"n_timesteps": 200}, "done", 200, {}, evals, empty, empty)
    runs = {"Task1-v0": {"b": [run, run]}, "Task2-v0": {"a": [run, run], "b": [run, run]}}
    assert figures.plot_panels(runs, "mean_return", lambda r: r.evals, "return", tmp_path / "f.png", reps=20)
    colours = {}
    for variant, colour in drawn:
        assert colours.setdefault(variant, colour) == colour, f"{variant} drawn in two colours"
    assert len(drawn) == 3 and colours["a"] != colours["b"]


def fake_run(
    root: Path,
    grid: str,
    env_id: str,
    variant: str,
    seed: int,
    curve: list[float],
    step: int,
    done: bool,
    attempts: Sequence[tuple[int, str | None]] = (),
) -> None:
    """A run folder as the runner leaves it; ``attempts``: (from_timesteps, CPU or None) for ``meta.json``."""
    spec = {
        "grid": grid,
        "variant": variant,
        "algo": variant,
        "env_id": env_id,
        "seed": seed,
        "n_timesteps": step * (len(curve) - 1),
        "hyperparams": {},
        "hyperparams_source": "test",
        "eval_freq": step,
        "n_eval_episodes": 1,
        "checkpoint_freq": step,
        "diag_freq": 0,
    }
    run_dir = root / grid / env_id / variant / f"seed_{seed}"
    run_dir.mkdir(parents=True)
    storage.atomic_write_json(run_dir / "spec.json", spec)
    evals = [
        {"timesteps": i * step, "wall_s": i * 60.0, "mean_return": r, "n_episodes": 1, "returns": f"{r}"}
        for i, r in enumerate(curve)
    ]
    storage.write_csv_atomic(run_dir / "evals.csv", evals)
    storage.write_csv_atomic(
        run_dir / "updates.csv", [{"timesteps": i * step, "kl_pi_old_pi_new": 0.01 / (i + 1)} for i in range(1, len(curve))]
    )
    storage.write_csv_atomic(
        run_dir / "episodes.csv", [{"timesteps": i * step, "return": r, "length": 1} for i, r in enumerate(curve)]
    )
    if attempts:
        versions = lambda cpu: {} if cpu is None else {"cpu": cpu, "torch_cpu_capability": "AVX2"}  # noqa: E731
        meta = {"attempts": [{"from_timesteps": start, "versions": versions(cpu)} for start, cpu in attempts]}
        storage.atomic_write_json(run_dir / "meta.json", meta)
    if done:
        n = spec["n_timesteps"]
        storage.atomic_write_json(run_dir / "done.json", {"num_timesteps": n, "steps_per_s": 500.0, "train_wall_s": n / 500.0})
    else:
        (run_dir / "checkpoint").mkdir()
        storage.atomic_write_json(run_dir / "checkpoint" / "state.json", {"num_timesteps": step})


def test_report_rebuilds_table1_from_files_alone(tmp_path: Path) -> None:
    root = tmp_path / "results"
    step = 100_000
    grid = {
        "name": "main",
        "paper_table": True,
        "envs": ["Hopper-v4", "Walker2d-v4"],
        "seeds": [0, 1, 2, 3],
        "variants": {"offppo": {"algo": "offppo"}, "ppo": {"algo": "ppo"}},
    }
    (root / "main").mkdir(parents=True)
    (root / "main" / "grid.yml").write_text(yaml.safe_dump(grid))
    # Hopper: offppo seed k reaches 3000 at (k + 1) * 100k; ppo never does. Walker2d: one unfinished ppo run only.
    for seed in range(4):
        curve = [0.0] * (seed + 1) + [3000.0] + [3500.0] * (4 - seed)
        fake_run(root, "main", "Hopper-v4", "offppo", seed, curve, step, done=True)
        fake_run(root, "main", "Hopper-v4", "ppo", seed, [0.0, 1000.0 + seed, 2000.0, 2500.0, 2900.0, 2999.0], step, True)
    fake_run(root, "main", "Walker2d-v4", "ppo", 0, [0.0, 5000.0, 0.0, 0.0, 0.0, 0.0], step, done=False)

    out = tmp_path / "site" / "REPORT.md"
    assert report.main(["--results", str(root), "--out", str(out), "--reps", "200"]) == 0
    text = out.read_text()
    rows = {
        tuple(c.strip() for c in line.strip("|").split("|")[:2]): line for line in text.splitlines() if line.startswith("| ")
    }
    cells = lambda key: [c.strip() for c in rows[key].strip("|").split("|")]  # noqa: E731
    offppo = cells(("Off-Policy PPO", "ours: median [IQR]"))
    assert offppo[2:] == ["not run", "250 [175, 325] (4/4)", "not run", "not run", "not run", "not run"]
    assert cells(("Off-Policy PPO", "ours: best 3 of N"))[3] == "200 (N=4)"
    assert cells(("PPO", "ours: median [IQR]"))[3] == "/ [/, /] (0/4)"
    assert cells(("PPO", "ours: median [IQR]"))[5] == "(0/4 done; running: seed 0 at 100000/500000)"
    assert cells(("SAC", "ours: best 3 of N"))[2:] == ["not run"] * 6
    assert cells(("Off-Policy PPO", "paper (best 3 of 10)"))[2:] == ["340", "210", "70", "220", "310", "2800"]
    assert (
        "Off-Policy PPO on Hopper (500k steps, seeds 0-3 finished (grid: 0-3)): agree: 200k vs the paper's 210k (x0.95)."
        in text
    )
    assert "PPO on Hopper (500k steps, seeds 0-3 finished (grid: 0-3)): agree: neither reaches the threshold." in text
    assert (
        "- Hopper (seeds 4 vs 4): holds: median 250k vs PPO not reached; "
        "seeds reaching it 4/4 vs 0/4; best 3 of N 200k vs not reached." in text
    )
    # Final return IQM over the 4 finished seeds: all end at 3500 (offppo) and 2999 (ppo).
    assert "3500 [3500, 3500] n=4" in text and "2999 [2999, 2999] n=4" in text
    # Mean evaluation return of offppo seed k: (3000 + 3500 (4 - k)) / 6 = 2833, 2250, 1667, 1083;
    # its IQM (25% trimmed each side) is the mean of the middle two, 1958.
    assert "1958 [" in text
    # minutes to threshold: offppo seed k reaches it at eval row k + 1, wall (k + 1) minutes -> median 2.5 min
    assert "to threshold 2.5 (4/4)" in text
    for name in ("main_curves", "main_kl", "main_curves_offppo_vs_ppo"):
        assert (out.parent / "figures" / f"{name}.png").stat().st_size > 1000
        assert f"figures/{name}.png" in text
    assert "main_ess`: no data yet (not run)" in text
    # Every seed listed.
    assert all(f"| Hopper-v4 | offppo | {s} |" in text for s in range(4))
    # fake_run's KL is 0.01 / (i + 1) at update i = 1..5 of a 500k budget: first 20% (< 100k) has none,
    # last 20% (>= 400k) is i = 4, 5 -> median 0.00183; no ESS, weight or std columns.
    assert "| Hopper-v4 | offppo | 0 | 500000 | 3500.0 | 100 |  | 0.002 |  |  |  |" in text


def test_table1_shows_the_runs_on_rl_zoos_ppo_beside_the_papers_column(tmp_path: Path) -> None:
    """Issue 39: zoo_confirm's steps to the threshold sit in Table 1 under the paper's algorithm of their family, and
    stay out of the agreement rule (other settings than the paper's)."""
    root = tmp_path / "results"
    step = 100_000
    main_grid = {
        "name": "main",
        "paper_table": True,
        "envs": ["Hopper-v4"],
        "seeds": [0],
        "variants": {"ppo": {"algo": "ppo"}},
    }
    zoo_grid = {
        "name": "zoo_confirm",
        "envs": ["Hopper-v4", "HalfCheetah-v4"],
        "seeds": [0, 1, 2],
        "variants": {"ppo_zoo": {"algo": "ppo"}, "offppo_zoo_passes": {"algo": "offppo"}},
    }
    for grid in (main_grid, zoo_grid):
        (root / grid["name"]).mkdir(parents=True)
        (root / grid["name"] / "grid.yml").write_text(yaml.safe_dump(grid))
    fake_run(root, "main", "Hopper-v4", "ppo", 0, [0.0, 3000.0, 3000.0], step, done=True)
    # HalfCheetah: offppo_zoo_passes seed k reaches 3000 at (k + 1) * 100k; ppo_zoo at 300k on seed 0 only.
    for seed in range(3):
        fake_run(
            root,
            "zoo_confirm",
            "HalfCheetah-v4",
            "offppo_zoo_passes",
            seed,
            [0.0] * (seed + 1) + [3000.0] * (4 - seed),
            step,
            True,
        )
        fake_run(
            root,
            "zoo_confirm",
            "HalfCheetah-v4",
            "ppo_zoo",
            seed,
            [0.0, 0.0, 0.0, 3000.0 if seed == 0 else 0.0, 0.0],
            step,
            True,
        )
    out = tmp_path / "REPORT.md"
    assert report.main(["--results", str(root), "--out", str(out), "--reps", "50"]) == 0
    text = out.read_text()
    table = text[text.index("## Table 1") : text.index("### Where we agree")]
    rows = {
        tuple(c.strip() for c in line.strip("|").split("|")[:2]): line for line in table.splitlines() if line.startswith("| ")
    }
    cells = lambda key: [c.strip() for c in rows[key].strip("|").split("|")]  # noqa: E731
    names = [c.strip() for line in table.splitlines() if line.startswith("| ") for c in line.strip("|").split("|")[:1]]
    # Under their family: Off-Policy PPO's rows, then the zoo's; PPO's rows, then the zoo-tuned PPO's.
    assert names.index("Off-Policy PPO on rl-zoo3's PPO") < names.index("PPO") < names.index("PPO (rl-zoo3 tuned)")
    reuse = cells(("Off-Policy PPO on rl-zoo3's PPO", "ours: median [IQR]"))
    assert reuse[2:5] == ["not run", "not run", "200 [150, 250] (3/3)"]  # Swimmer, Hopper (no finished run), HalfCheetah
    assert cells(("Off-Policy PPO on rl-zoo3's PPO", "ours: best 3 of N"))[4] == "200 (N=3)"
    # One of three seeds at 300k: the median and both quartiles (linear, between 300k and "never") are not reached.
    assert cells(("PPO (rl-zoo3 tuned)", "ours: median [IQR]"))[4] == "/ [/, /] (1/3)"
    assert "`zoo_confirm/offppo_zoo_passes`, 400k steps, seeds 0-2 finished" in table
    agreement = text[text.index("### Where we agree") : text.index("## Return against wall-clock time")]
    # No comparison with the paper for them (the only HalfCheetah runs are the zoo's), nor a claim from them.
    assert "rl-zoo3" not in agreement and " on HalfCheetah (" not in agreement
    assert "- HalfCheetah: not run (needs finished offppo and ppo runs)." in agreement


def test_wall_clock_cells_name_the_cpus_their_runs_used(tmp_path: Path) -> None:
    # Steps/s of runs on different CPUs must not be compared unawares: each cell names its runs' CPUs.
    root = tmp_path / "results"
    grid = {"name": "g", "envs": ["Pendulum-v1"], "seeds": [0, 1], "variants": {v: {"algo": "ppo"} for v in "abc"}}
    (root / "g").mkdir(parents=True)
    (root / "g" / "grid.yml").write_text(yaml.safe_dump(grid))
    runs = {
        ("a", 0): [(0, "CPU X")],
        ("a", 1): [(0, "CPU X")],
        ("b", 0): [(0, "CPU Z"), (0, "CPU Y")],  # the first attempt's checkpoint was lost: its steps do not count
        ("b", 1): [(0, "CPU X"), (100_000, "CPU Y")],  # resumed on another machine
        ("c", 0): [(0, None)],  # an attempt from before the runner recorded the CPU
        ("c", 1): [],  # no meta.json at all
    }
    for (variant, seed), history in runs.items():
        fake_run(root, "g", "Pendulum-v1", variant, seed, [0.0, 1.0, 2.0], 100_000, done=True, attempts=history)
    out = tmp_path / "REPORT.md"
    assert report.main(["--results", str(root), "--out", str(out), "--reps", "20"]) == 0
    text = out.read_text()
    # fake_run's done.json: 500 steps/s, 200k steps in 400 s -> 7 min.
    assert "| a | 500 steps/s, 7 min, CPU A |" in text
    assert "| b | 500 steps/s, 7 min, CPU A+B |" in text
    assert "| c | 500 steps/s, 7 min, CPU ? |" in text
    assert (
        "CPUs of the runs' attempts (`meta.json`): A = CPU X (AVX2) (3 runs); B = CPU Y (AVX2) (2 runs); "
        f"? = {run_data.CPU_NOT_RECORDED} (2 runs). Steps/s and minutes compare only between cells on the same CPU."
    ) in text
    assert "CPU Z" not in text
    # One CPU: no letters in the cells, one line that names it.
    shutil.rmtree(root / "g" / "Pendulum-v1" / "b")
    shutil.rmtree(root / "g" / "Pendulum-v1" / "c")
    assert report.main(["--results", str(root), "--out", str(out), "--reps", "20"]) == 0
    text = out.read_text()
    assert "| a | 500 steps/s, 7 min |" in text and "All runs on one CPU: CPU X (AVX2) (`meta.json`)." in text
    # A variant removed from the grid file has no row, so its results left on disk name no CPU either,
    # and no statistic counts them.
    fake_run(root, "g", "Pendulum-v1", "removed", 0, [0.0, 1.0, 2.0], 100_000, done=True, attempts=[(0, "CPU W")])
    assert report.main(["--results", str(root), "--out", str(out), "--reps", "20"]) == 0
    text = out.read_text()
    assert "| removed |" not in text and "CPU W" not in text and "removed on Pendulum-v1" not in text
    assert "All runs on one CPU: CPU X (AVX2) (`meta.json`)." in text


def test_report_shows_referenced_baselines_beside_a_grid(tmp_path: Path) -> None:
    root = tmp_path / "results"
    step = 100_000
    grids = {
        "main": {"name": "main", "envs": ["Hopper-v4"], "seeds": [0, 1, 7], "variants": {"ppo": {"algo": "ppo"}}},
        "reuse": {
            "name": "reuse",
            "envs": ["Hopper-v4"],
            "seeds": [0, 1],
            "variants": {"offppo_all": {"algo": "offppo"}},
            "reference": {"main": ["ppo"], "missing_grid": ["ppo"]},
        },
    }
    for name, grid in grids.items():
        (root / name).mkdir(parents=True)
        (root / name / "grid.yml").write_text(yaml.safe_dump(grid))
    for seed in (0, 1):
        fake_run(root, "main", "Hopper-v4", "ppo", seed, [0.0, 1000.0, 2000.0 + seed], step, done=True)
    # A seed that main has and reuse does not define: it must not enter reuse's reference row, or the
    # baseline would be read over other seeds than the variants beside it.
    fake_run(root, "main", "Hopper-v4", "ppo", 7, [0.0, 1000.0, 9000.0], step, done=True)
    fake_run(root, "reuse", "Hopper-v4", "offppo_all", 0, [0.0, 3000.0, 3100.0], step, done=True)
    # A copy of a run folder kept as evidence elsewhere under the root is not a run of its own.
    shutil.copytree(root / "main/Hopper-v4/ppo/seed_0", root / "main/evidence_copy")
    out = tmp_path / "REPORT.md"
    assert report.main(["--results", str(root), "--out", str(out), "--reps", "50"]) == 0
    section = out.read_text().split("## Grid `reuse`")[1]
    assert "| main/ppo | 2/2 done |" in section and "| missing_grid/ppo | not run |" in section
    assert "| main/ppo | 2000 [2000, 2001] n=2 at 200k steps |" in section
    assert "| offppo_all | 3100 (no CI, n=1) n=1 at 200k steps |" in section
    assert "| Hopper-v4 | main/ppo | 1 |" in section  # every seed of the reference too
    assert "| Hopper-v4 | main/ppo | 7 |" not in section  # but only the seeds reuse defines
    assert "| Hopper-v4 | ppo | 7 |" in out.read_text().split("## Grid `main`")[1].split("## Grid")[0]


def test_report_renders_with_no_results(tmp_path: Path) -> None:
    out = tmp_path / "REPORT.md"
    (tmp_path / "empty").mkdir()
    assert report.main(["--results", str(tmp_path / "empty"), "--out", str(out)]) == 0
    text = out.read_text()
    assert text.count("not run") >= 24 and "| TD3 | paper (best 3 of 10) | 740 | 380 | 45 | 285 | 455 | 950 |" in text


def test_report_refuses_a_results_root_that_is_not_a_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        report.main(["--results", str(tmp_path / "reslts")])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert f"--results {tmp_path / 'reslts'} is not a folder" in err
    assert not (tmp_path / "reslts").exists()  # nothing written for a typo


def test_report_reads_real_runner_output_of_the_process_pool(tmp_path: Path) -> None:
    grid = write_grid(
        tmp_path, "real", {"ppo": {"algo": "ppo", "hyperparams": None, "overrides": TINY_PPO}}, n_timesteps=600, seeds=[5]
    )
    results = tmp_path / "results"
    assert cli.main([str(grid), "--results", str(results), "--jobs", "2"]) == 0  # spawned worker, one run
    assert report.main(["--results", str(results), "--reps", "100", "--threshold-source", "train"]) == 0
    text = (results / "REPORT.md").read_text()
    assert "| ppo | 1/1 done |" in text
    final = storage.read_csv_rows(results / "real/CartPole-v1/ppo/seed_5/evals.csv")[-1]["mean_return"]
    assert f"| CartPole-v1 | ppo | 5 | 768 | {final:.1f} |" in text
    assert np.isfinite(final)


def test_curve_ci_band_does_not_depend_on_numpys_global_rng() -> None:
    """The figures' CI bands are rebuilt the same (rliable resamples with the global RNG), and building
    them leaves the caller's global RNG where it was."""
    matrix = np.random.default_rng(1).normal(0.0, 1.0, size=(5, 20))
    np.random.seed(7)
    first = stats._mean_ci(matrix, reps=200)
    after_first = np.random.random()
    np.random.seed(123)
    second = stats._mean_ci(matrix, reps=200)
    for a, b in zip(first, second, strict=True):
        np.testing.assert_array_equal(a, b)
    np.random.seed(7)
    assert np.random.random() == after_first
    mean, lo, hi = first
    np.testing.assert_allclose(mean, matrix.mean(axis=0))
    assert np.all(lo < mean) and np.all(mean < hi)


def test_iqm_ci_of_the_same_runs_does_not_depend_on_the_other_methods() -> None:
    rng = np.random.default_rng(0)
    a, b, c = (rng.normal(loc, 100.0, size=(5, 1)) for loc in (1000.0, 1500.0, 2000.0))
    alone = stats.iqm_with_ci({"a": a}, reps=500)["a"]
    np.random.seed(123)  # rliable resamples with numpy's global RNG: its state must not matter either
    assert stats.iqm_with_ci({"b": b, "a": a, "c": c}, reps=500)["a"] == alone
    assert stats.iqm_with_ci({"a": a}, reps=500)["a"] == alone
    lo, hi = alone[1], alone[2]
    assert lo < alone[0] < hi  # and it is an interval around the point estimate


def test_run_rows_prints_a_finished_runs_notes_row(tmp_path: Path) -> None:
    from benchmarks.run_rows import run_row

    run_dir = tmp_path / "Hopper-v4" / "offppo_reuse" / "seed_3"
    run_dir.mkdir(parents=True)
    returns = [10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 5.0]  # mean 215/7 = 30.7; last five 185/5 = 37; best 60
    (run_dir / "evals.csv").write_text("timesteps,mean_return\n" + "".join(f"{i},{r}\n" for i, r in enumerate(returns)))
    with pytest.raises(ValueError, match="not a finished run"):
        run_row(run_dir)
    (run_dir / "done.json").write_text(json.dumps({"steps_per_s": 812.6}))
    attempts = [
        {"from_timesteps": 0, "versions": {"git_commit": "aaaaaaa111"}},  # a start whose checkpoint was lost
        {"from_timesteps": 0, "versions": {"git_commit": "bbbbbbb222"}},
        {"from_timesteps": 450_000, "versions": {"git_commit": "ccccccc333"}},
        {"from_timesteps": 608_935, "versions": {"git_commit": "ddddddd444"}},  # a stop's checkpoint: not a whole k
    ]
    (run_dir / "meta.json").write_text(json.dumps({"attempts": attempts}))
    assert run_row(run_dir) == (
        "| Hopper-v4 | 3 | offppo_reuse | 31 | 37 | 60 | 813 | bbbbbbb, resumed at ccccccc from 450k, "
        "resumed at ddddddd from 608.935k |"
    )


def test_run_rows_skips_an_unfinished_folder_and_says_so(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from benchmarks import run_rows

    finished, unfinished = tmp_path / "Hopper-v4" / "ppo" / "seed_0", tmp_path / "Hopper-v4" / "ppo" / "seed_1"
    for run_dir in (finished, unfinished):
        run_dir.mkdir(parents=True)
        (run_dir / "evals.csv").write_text("timesteps,mean_return\n0,10.0\n1000,30.0\n")
    (finished / "done.json").write_text(json.dumps({"steps_per_s": 700.0}))
    attempt = {"from_timesteps": 0, "versions": {"git_commit": "abc1234"}}
    (finished / "meta.json").write_text(json.dumps({"attempts": [attempt]}))
    assert run_rows.main([str(unfinished), str(finished)]) == 1
    out, err = capsys.readouterr()
    assert out == "| Hopper-v4 | 0 | ppo | 20 | 20 | 30 | 700 | abc1234 |\n"
    assert err == f"skipped: {unfinished} is not a finished run (no done.json)\n"
    assert run_rows.main([str(finished)]) == 0
    capsys.readouterr()
    # An older folder: its attempts keep no versions; meta.json's own are the last attempt's.
    older = {"attempts": [{"from_timesteps": 0}, {"from_timesteps": 186_979}], "versions": {"git_commit": "ea606ec03c"}}
    (finished / "meta.json").write_text(json.dumps(older))
    assert run_rows.main([str(finished)]) == 0
    assert capsys.readouterr().out.endswith("| 700 | unrecorded, resumed at ea606ec from 186.979k |\n")


def test_a_grids_notes_stay_inside_its_section_of_the_report() -> None:
    """A notes.md's "## x" sections are nested under the report's "### Notes" (they would otherwise end the grid's
    "## Grid" section); the shallowest heading becomes level 4, deeper ones keep their depth below it, code blocks
    and words that start with "#" are left alone."""
    notes = "**Lead.**\n\n## What is compared\n\ntext\n\n### Detail\n\n```\n## a comment in code\n```\n#hashtag"
    assert report.nest_headings(notes, under=3) == (
        "**Lead.**\n\n#### What is compared\n\ntext\n\n##### Detail\n\n```\n## a comment in code\n```\n#hashtag"
    )
    assert report.nest_headings("# One\n###### Deep", under=3) == "#### One\n###### Deep"  # at most level 6
    assert report.nest_headings("no headings", under=3) == "no headings"


# --------------------------------------------------------------------------------------------------------------
# What the runner refuses, and what it says


def test_an_edited_grid_is_refused_before_anything_starts_finished_runs_too(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    results = tmp_path / "results"
    ppo = {"ppo": {"algo": "ppo", "hyperparams": None, "overrides": TINY_PPO}}
    grid = write_grid(tmp_path, "edit", ppo, n_timesteps=512, seeds=[0])
    assert cli.main([str(grid), "--results", str(results)]) == 0
    copy_before = (results / "edit" / "grid.yml").read_text()
    edited = {"ppo": {**ppo["ppo"], "overrides": {**TINY_PPO, "n_epochs": 3}}}
    grid = write_grid(tmp_path, "edit", edited, n_timesteps=512, seeds=[0, 1])
    capsys.readouterr()
    # Before the fix: "2 runs: 2 done, 0 failed", seed 0 (n_epochs 2) and seed 1 (n_epochs 3) in one variant.
    assert cli.main([str(grid), "--results", str(results)]) == 1
    err = capsys.readouterr().err
    assert "edit/CartPole-v1/ppo/seed_0 holds a different experiment (hyperparams.n_epochs differ" in err
    assert "1 run folders hold another experiment: nothing started" in err
    assert not (results / "edit" / "CartPole-v1" / "ppo" / "seed_1").exists()
    assert (results / "edit" / "grid.yml").read_text() == copy_before  # the report's copy of the grid is the runs'


def test_the_runner_prints_the_runs_it_does_not_start(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    results = tmp_path / "results"
    ppo = {"ppo": {"algo": "ppo", "hyperparams": None, "overrides": TINY_PPO}}
    grid = write_grid(tmp_path, "again", ppo, n_timesteps=512, seeds=[0])
    assert cli.main([str(grid), "--results", str(results)]) == 0
    capsys.readouterr()
    assert cli.main([str(grid), "--results", str(results)]) == 0
    assert "again/CartPole-v1/ppo/seed_0: already done" in capsys.readouterr().out
    with open(results / "again/CartPole-v1/ppo/seed_0/evals.csv", "a", encoding="utf-8") as f:
        f.write("9999,1.0,1.0,1,1.0\n")
    assert cli.main([str(grid), "--results", str(results)]) == 1
    out = capsys.readouterr().out
    assert "again/CartPole-v1/ppo/seed_0: FAILED: corrupted: evals.csv changed after the run finished" in out
    assert "1 runs: 0 done, 1 failed" in out


@pytest.mark.parametrize(
    ("grid_settings", "options", "message"),
    [
        ({}, ["--envs", "CartPol-v1"], "unknown envs ['CartPol-v1']: the grids have ['CartPole-v1']"),
        ({}, ["--seeds", "7"], "unknown seeds [7]: the grids have [0, 1]"),
        ({}, ["--seeds", "3-1"], "the range '3-1' in '3-1' is empty"),
        ({}, ["--seeds", "0-x"], "seeds must be seeds >= 0 such as [0, 1], 3 or '0-4,7', got '0-x'"),
        ({}, ["--seeds", "-1"], "seeds must be seeds >= 0"),
        ({}, ["--variants", "ppx"], "unknown variants ['ppx']"),
        ({}, ["--stop-after-minutes", "-5"], "--stop-after-minutes must be > 0"),
        ({}, ["--jobs", "0"], "--jobs must be >= 1, got 0"),
        ({"n_timestep": 1500}, [], "unknown keys ['n_timestep']; a grid file's keys are"),
        ({"seeds": None}, [], "missing keys ['seeds']"),
        ({"eval_freq": 0}, [], "variant ppo: eval_freq must be an integer >= 1, got 0"),
        ({"checkpoint_freq": 2.5}, [], "variant ppo: checkpoint_freq must be an integer >= 1, got 2.5"),
        ({"n_timesteps": -100}, [], "variant ppo on CartPole-v1: n_timesteps must be >= 1, got -100"),
        ({"variant": {"overides": {"n_epochs": 3}}}, [], "variant ppo: unknown keys ['overides']"),
    ],
)
def test_a_typo_in_the_grid_or_the_options_is_an_error_naming_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], grid_settings: dict[str, Any], options: list[str], message: str
) -> None:
    """Each of these ran nothing, or the wrong thing, without a word before: a filter that selects no run, a key
    that falls back to a default, a frequency that divided by zero at run time."""
    settings = dict(grid_settings)
    variant = {"algo": "ppo", "hyperparams": None, "overrides": TINY_PPO, **settings.pop("variant", {})}
    grid = write_grid(tmp_path, "typo", {"ppo": variant}, **settings)
    if "seeds" in settings and settings["seeds"] is None:
        data = yaml.safe_load(grid.read_text())
        del data["seeds"]
        grid.write_text(yaml.safe_dump(data))
    with pytest.raises(SystemExit) as exit_info:
        cli.main([str(grid), "--results", str(tmp_path / "results"), *options])
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "results" / "typo").exists()


def test_filters_take_spaces_and_a_value_any_of_several_grids_has(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ppo = {"ppo": {"algo": "ppo", "hyperparams": None, "overrides": TINY_PPO}}
    first = write_grid(tmp_path, "first", ppo)
    second = write_grid(tmp_path, "second", ppo, envs=["Pendulum-v1"], seeds=[5])
    options = ["--results", str(tmp_path / "results"), "--list"]
    assert cli.main([str(first), str(second), *options, "--envs", "CartPole-v1, Pendulum-v1", "--seeds", "1,5"]) == 0
    listed = capsys.readouterr().out
    assert "first/CartPole-v1/ppo/seed_1" in listed and "second/Pendulum-v1/ppo/seed_5" in listed
    assert "seed_0" not in listed


def test_a_reference_cut_to_a_shorter_budget_has_the_steps_and_clock_of_its_cut(tmp_path: Path) -> None:
    root = tmp_path / "results"
    step = 100_000
    grids = {
        "long": {"name": "long", "envs": ["Hopper-v4"], "seeds": [0], "n_timesteps": 400_000, "variants": {"ppo": {}}},
        "short": {
            "name": "short",
            "n_timesteps": 100_000,
            "envs": ["Hopper-v4"],
            "seeds": [0],
            "variants": {"offppo": {"algo": "offppo"}},
            "reference": {"long": ["ppo"]},
        },
    }
    for name, grid in grids.items():
        (root / name).mkdir(parents=True)
        (root / name / "grid.yml").write_text(yaml.safe_dump(grid))
    # fake_run: evaluations every 100k steps, 60 s of training clock apart; done.json: 500 steps/s over the run.
    fake_run(root, "long", "Hopper-v4", "ppo", 0, [0.0, 1000.0, 2000.0, 3000.0, 4000.0], step, done=True)  # 400k
    fake_run(root, "short", "Hopper-v4", "offppo", 0, [0.0, 1500.0], step, done=True)  # 100k
    out = tmp_path / "REPORT.md"
    assert report.main(["--results", str(root), "--out", str(out), "--reps", "50"]) == 0
    section = out.read_text().split("## Grid `short`")[1]
    # Cut to 100k: 100k steps in 60 s of its clock (1667 steps/s, 1 min), not the whole run's 500 steps/s, 13 min.
    wall = next(line for line in section.splitlines() if line.startswith("| long/ppo |") and "steps/s" in line)
    assert "1667 steps/s, 1 min" in wall, wall
    assert "| Hopper-v4 | long/ppo | 0 | 100000 |" in section
    whole = out.read_text().split("## Grid `long`")[1].split("## Grid")[0]
    assert "| Hopper-v4 | ppo | 0 | 400000 |" in whole and "500 steps/s, 13 min" in whole


def test_a_run_stopped_before_it_starts_leaves_no_folder(tmp_path: Path) -> None:
    # Before, it left a folder with spec.json alone, which the report listed as "running" at 0 steps.
    grid = write_grid(tmp_path, "late", {"ppo": {"algo": "ppo", "hyperparams": None, "overrides": TINY_PPO}}, seeds=[0])
    _, (spec,) = grid_spec.load_grid(grid)
    results = tmp_path / "results"
    assert training.run_one(spec.to_dict(), str(results), deadline=0.0).endswith("not started (stop requested)")
    assert not (results / spec.run_dir).exists()


def test_sigterm_to_the_runner_alone_checkpoints_its_pools_runs(tmp_path: Path) -> None:
    """``kill PID`` of a ``--jobs 2`` runner (a scheduler stopping a job's main process) stops its workers at a
    checkpoint, as documented; before, the runner died at once and its workers trained on."""
    import contextlib
    import signal
    import time

    grid = write_grid(
        tmp_path, "term", {"ppo": {"algo": "ppo", "hyperparams": None, "overrides": TINY_PPO}}, n_timesteps=1_000_000
    )
    results = tmp_path / "results"
    runner = subprocess.Popen(
        [sys.executable, "-m", "benchmarks.runner", str(grid), "--results", str(results), "--jobs", "2"],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,  # its own process group: the signal below reaches the runner alone
    )
    run_dirs = [results / "term" / "CartPole-v1" / "ppo" / f"seed_{seed}" for seed in (0, 1)]
    try:
        deadline = time.time() + 120
        while not all((d / "meta.json").exists() for d in run_dirs) and time.time() < deadline:
            time.sleep(0.5)
        assert all((d / "meta.json").exists() for d in run_dirs), "the runs did not start"
        time.sleep(2.0)
        runner.send_signal(signal.SIGTERM)
        output, _ = runner.communicate(timeout=120)
    finally:  # whatever happened, nothing of the runner's group trains on (its workers included)
        with contextlib.suppress(ProcessLookupError):
            os.killpg(runner.pid, signal.SIGKILL)
        runner.wait()
    assert "interrupted: running jobs checkpointed, pending jobs not started" in output, output[-3000:]
    for run_dir in run_dirs:
        assert f"term/CartPole-v1/ppo/{run_dir.name}: stopped at" in output, output[-3000:]
        assert (run_dir / "checkpoint" / "state.json").exists() and not (run_dir / "done.json").exists()


def test_a_finished_run_keeps_no_error_of_an_earlier_attempt(tmp_path: Path) -> None:
    grid = write_grid(tmp_path, "err", {"ppo": {"algo": "ppo", "hyperparams": None, "overrides": TINY_PPO}}, seeds=[0])
    _, (spec,) = grid_spec.load_grid(grid)
    run_dir = tmp_path / "results" / spec.run_dir
    run_dir.mkdir(parents=True)
    (run_dir / "error.txt").write_text("2026-12-23T00:00:00+00:00\nTraceback: an earlier attempt failed\n")
    assert "done" in training.run_one(spec.to_dict(), str(tmp_path / "results"))
    assert not (run_dir / "error.txt").exists()
    assert storage.run_status(run_dir)[0] == "done"
