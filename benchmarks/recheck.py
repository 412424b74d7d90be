"""Re-evaluate finished runs' final models and compare with the last evaluation they recorded.

    python -m benchmarks.recheck benchmarks/results/main/HalfCheetah-v4/offppo/seed_0
    python -m benchmarks.recheck benchmarks/results/narrowing        # every finished run below it

The runner's last evaluation of a run uses the final model and the evaluation seed
``EVAL_SEED_OFFSET + 1000 * seed + k``, ``k`` the number of evaluations before it. Evaluating
``final_model.zip`` (with ``final_vecnormalize.pkl``'s statistics, if the run normalised) again with that seed
gives the same returns bit for bit on a machine like the one that trained it, and can give others on another
(likely because MKL, torch's matrix library, picks its kernels by instruction set; benchmarks/README.md,
"Reproducible on one machine, not across machines"). Each run's ``meta.json`` names the CPU it ran on, where
the runner recorded it.

A folder rechecks the finished runs below it that have their final model. Git keeps those of the runs committed
before issue 41 and of the grids ``benchmarks/results/.gitignore`` names (main, narrowing, narrowing_cause); a
newer run elsewhere has its model only on the machine that trained it.

Prints one line per run and exits with 0 if every run re-evaluates to its recorded returns, 1 otherwise.
"""

from __future__ import annotations

import argparse
import copy
import csv
import pickle
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.envs import algo_class, evaluation_seed, make_eval_env, preprocess_hyperparams
from benchmarks.grid_spec import RunSpec
from benchmarks.provenance import cpu_model, cpu_simd_flags
from benchmarks.storage import read_json
from benchmarks.training import format_returns


def recheck_run(run_dir: Path) -> dict[str, Any]:
    """Evaluate ``run_dir``'s final model as its last evaluation did; return both sets of returns.

    :param run_dir: a finished run's folder (``<results>/<grid>/<env>/<variant>/seed_<k>``).
    :return: ``run``, ``timesteps`` of the last evaluation, ``recorded`` and ``now`` (per-episode returns as
        ``evals.csv`` writes them), ``match`` (all equal), ``trained_on`` (the CPU and its SIMD flags of the last
        attempt, or None where the run predates that record) and ``this_cpu``.
    :raises ValueError: ``run_dir`` is not a finished run with a final model.
    """
    import torch as th
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import unwrap_vec_normalize

    if not (run_dir / "spec.json").is_file() or not (run_dir / "done.json").is_file():
        raise ValueError(f"run_dir must be a finished run (spec.json and done.json), got {run_dir}")
    if not (run_dir / "final_model.zip").is_file():
        raise ValueError(f"run_dir has no final_model.zip (a diverged run keeps none): {run_dir}")
    spec = RunSpec.from_dict(read_json(run_dir / "spec.json"))
    with open(run_dir / "evals.csv", newline="", encoding="utf-8") as f:
        evals = list(csv.DictReader(f))  # as text: a single return like "1170.630" must not become 1170.63
    if not evals or not evals[-1].get("returns"):
        raise ValueError(f"run_dir has no evaluation with per-episode returns to compare with: {run_dir}")
    last = evals[-1]

    th.set_num_threads(1)  # as the runner trains and evaluates
    _, settings = preprocess_hyperparams(spec)
    env = make_eval_env(spec, settings)
    normalizer = unwrap_vec_normalize(env)
    if normalizer is not None:
        # The runner syncs the eval env's statistics from the training env before each evaluation.
        with open(run_dir / "final_vecnormalize.pkl", "rb") as f:
            saved = pickle.load(f)
        normalizer.obs_rms = copy.deepcopy(saved.obs_rms)
        normalizer.ret_rms = copy.deepcopy(saved.ret_rms)
    model = algo_class(spec.algo).load(run_dir / "final_model.zip", device="cpu")
    env.seed(evaluation_seed(spec.seed, len(evals) - 1))
    returns, _ = evaluate_policy(
        model, env, n_eval_episodes=spec.n_eval_episodes, deterministic=True, return_episode_rewards=True, warn=False
    )
    env.close()

    # Compared as the runner writes them (benchmarks.runner: "returns", 3 decimals), text against text.
    now = format_returns(np.asarray(returns, dtype=float)).split(";")
    recorded = last["returns"].split(";")
    match = now == recorded
    attempts = read_json(run_dir / "meta.json").get("attempts", []) if (run_dir / "meta.json").exists() else []
    trained = attempts[-1].get("versions", {}) if attempts else {}
    trained_on = f"{trained['cpu']} [{trained.get('cpu_simd')}]" if trained.get("cpu") else None
    return {
        "run": str(run_dir),
        "timesteps": int(last["timesteps"]),
        "recorded": recorded,
        "now": now,
        "match": match,
        "trained_on": trained_on,
        "this_cpu": f"{cpu_model()} [{cpu_simd_flags()}]",
    }


def finished_runs(path: Path) -> list[Path]:
    """``path`` itself if it is a finished run, else every finished run with a final model below it."""
    if (path / "done.json").is_file():
        return [path]
    return sorted(p.parent for p in path.rglob("done.json") if (p.parent / "final_model.zip").is_file())


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.recheck", description=__doc__.split("\n\n")[0] if __doc__ else None
    )
    parser.add_argument("paths", nargs="+", help="run folders, or folders to search for finished runs")
    args = parser.parse_args(argv)
    runs = [run for p in args.paths for run in finished_runs(Path(p))]
    if not runs:
        raise ValueError(
            f"paths hold no finished run with a final model: {args.paths} (git keeps new runs' final models only for "
            "the grids benchmarks/results/.gitignore names)"
        )
    all_match = True
    for run in runs:
        result = recheck_run(run)
        all_match &= result["match"]
        verdict = "same" if result["match"] else "DIFFERENT"
        print(
            f"{result['run']}: {verdict} at {result['timesteps']} steps; recorded {result['recorded']}, now {result['now']}; "
            f"trained on {result['trained_on'] or 'unrecorded CPU'}, rechecked on {result['this_cpu']}"
        )
    return 0 if all_match else 1


if __name__ == "__main__":
    sys.exit(main())
