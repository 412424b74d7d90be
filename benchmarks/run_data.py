"""The report's input: the run folders (spec, status, CSVs, meta) and the grid copies beside them, read from
the files alone."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import pandas as pd
import yaml

from benchmarks.grid_spec import parse_seeds, run_dir_of
from benchmarks.storage import csv_path, read_json, run_status


@dataclasses.dataclass
class Run:
    path: Path
    spec: dict[str, Any]
    status: str  # done | partial | new
    timesteps: int
    done: dict[str, Any] | None
    evals: pd.DataFrame
    episodes: pd.DataFrame
    updates: pd.DataFrame
    meta: dict[str, Any] = dataclasses.field(default_factory=dict)  # meta.json: versions and CPU of each attempt

    @property
    def key(self) -> tuple[str, str, str]:
        return self.spec["grid"], self.spec["env_id"], self.spec["variant"]


def cut_to_budget(run: Run, budget: float | None) -> Run:
    """The run as if it had stopped at ``budget`` steps (a reference beside a grid with a shorter budget): its
    evaluations up to the first one at or past the budget (within half an evaluation interval), its episodes and
    updates up to there, and a ``done`` whose steps, training clock and steps/s are those of its last evaluation
    kept (a divergence past it is left out). A run within the budget is returned as it is."""
    if budget is None or float(run.spec["n_timesteps"]) <= float(budget):
        return run
    limit = float(budget) + float(run.spec.get("eval_freq", 0)) / 2
    cut = {
        name: frame[frame["timesteps"] <= limit] if "timesteps" in frame else frame
        for name, frame in (("evals", run.evals), ("episodes", run.episodes), ("updates", run.updates))
    }
    done = run.done
    if done and len(cut["evals"]) and "wall_s" in cut["evals"]:
        last = cut["evals"].iloc[-1]
        steps, wall = int(last["timesteps"]), float(last["wall_s"])
        done = {**done, "num_timesteps": steps, "train_wall_s": wall, "steps_per_s": steps / max(wall, 1e-9)}
        if done.get("diverged") and int(done["diverged"]["at_timesteps"]) > limit:
            done.pop("diverged")
    timesteps = int(done["num_timesteps"]) if done else run.timesteps
    spec = {**run.spec, "n_timesteps": int(float(budget))}
    return dataclasses.replace(run, spec=spec, done=done, timesteps=timesteps, **cut)


def diverged_at(run: Run) -> int | None:
    """Timestep at which the run diverged (the runner's ``done.json``), None if it did not."""
    info = (run.done or {}).get("diverged")
    return int(info["at_timesteps"]) if info else None


def _read_csv(path: Path) -> pd.DataFrame:
    if not path.exists() or path.stat().st_size == 0:
        return pd.DataFrame({"timesteps": pd.Series(dtype=float)})
    return pd.read_csv(path)  # a .gz decompressed by its name


def load_runs(results_root: Path) -> list[Run]:
    runs = []
    for spec_path in sorted(results_root.rglob("spec.json")):
        run_dir = spec_path.parent
        spec = read_json(spec_path)
        # Only folders where the runner put them (<grid>/<env>/<variant>/seed_<k>): a run folder copied
        # elsewhere (evidence kept beside a grid's notes) must not count as a second run of its spec.
        expected = run_dir_of(spec.get("grid", ""), spec.get("env_id", ""), spec.get("variant", ""), spec.get("seed", -1))
        if run_dir.relative_to(results_root).as_posix() != expected:
            continue
        status, steps = run_status(run_dir)
        runs.append(
            Run(
                path=run_dir,
                spec=spec,
                status=status,
                timesteps=steps,
                done=read_json(run_dir / "done.json") if status in ("done", "corrupted") else None,
                evals=_read_csv(csv_path(run_dir, "evals")),
                episodes=_read_csv(csv_path(run_dir, "episodes")),
                updates=_read_csv(csv_path(run_dir, "updates")),  # updates.csv.gz, or a plain one from before
                meta=read_json(run_dir / "meta.json") if (run_dir / "meta.json").exists() else {},
            )
        )
    return runs


def load_grids(results_root: Path) -> dict[str, dict[str, Any]]:
    """The grid definitions the runner copied next to their results (``<results>/<grid>/grid.yml``)."""
    grids = {}
    for path in sorted(results_root.glob("*/grid.yml")):
        with open(path, encoding="utf-8") as f:
            grid = yaml.safe_load(f)
        source = path.with_name("grid_source.txt")
        if source.exists():
            grid["_source"] = source.read_text(encoding="utf-8").strip()
        grids[str(grid["name"])] = grid
    return grids


def expected_runs(grid: dict[str, Any]) -> list[tuple[str, str, int]]:
    """(env, variant, seed) of every run the grid defines."""
    out: list[tuple[str, str, int]] = []
    for variant, vdef in grid["variants"].items():
        vdef = vdef or {}
        for env_id in vdef.get("envs", grid["envs"]):
            out.extend((env_id, variant, seed) for seed in parse_seeds(vdef.get("seeds", grid["seeds"])))
    return out


def grid_seeds(grid: dict[str, Any], env_id: str) -> set[int]:
    """The seeds a grid defines on one env (any variant): what its reference rows are restricted to."""
    return {seed for e, _, seed in expected_runs(grid) if e == env_id}


CPU_NOT_RECORDED = "not recorded (attempts from before the runner recorded the CPU)"


def held_attempts(attempts: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The attempts (``meta.json``'s, in order) that the run's steps come from: an attempt that started from
    step 0 (its checkpoint was lost) discards the attempts before it, so they are left out."""
    restarts = [i for i, a in enumerate(attempts) if a.get("from_timesteps") == 0]
    return attempts[restarts[-1] if restarts else 0 :]


def run_cpus(run: Run) -> list[str]:
    """The CPU of each of the run's :func:`held_attempts`: the model name with torch's SIMD level, or
    ``CPU_NOT_RECORDED`` for attempts from before the runner recorded it."""
    labels = []
    for attempt in held_attempts(list(run.meta.get("attempts", []))) or [{}]:
        versions = attempt.get("versions", {})
        cpu, simd = versions.get("cpu"), versions.get("torch_cpu_capability")
        labels.append(CPU_NOT_RECORDED if not cpu else f"{cpu} ({simd})" if simd else str(cpu))
    return labels
