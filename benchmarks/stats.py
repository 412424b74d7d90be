"""Statistics of the report: thresholds and times to them, IQMs with bootstrap intervals, per-run scores,
per-update diagnostics by phase, and curves on a common grid."""

from __future__ import annotations

import contextlib
import math
import warnings
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from benchmarks.run_data import Run
from benchmarks.storage import read_json, run_status

#: Table 1 thresholds of the paper (Wang et al. 2019's), by task.
THRESHOLDS: dict[str, float] = {
    "Swimmer": 90,
    "Hopper": 3000,
    "HalfCheetah": 3000,
    "Walker2d": 3000,
    "Ant": 3000,
    "Humanoid": 5000,
}
TASKS = tuple(THRESHOLDS)


TRAIN_SMOOTHING_EPISODES = 10


def task_of(env_id: str) -> str:
    return env_id.split("-v")[0]


def time_to_threshold(
    timesteps: Sequence[float] | np.ndarray, values: Sequence[float] | np.ndarray, threshold: float
) -> float | None:
    """First timestep whose value is >= threshold, or None."""
    for t, v in zip(timesteps, values, strict=True):
        if v >= threshold:
            return float(t)
    return None


def threshold_curve(run: Run, source: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(timesteps, value, wall_s) of the curve that thresholds are read from."""
    if source == "eval":
        df = run.evals
        if "mean_return" not in df:
            return np.array([]), np.array([]), np.array([])
        return df["timesteps"].to_numpy(), df["mean_return"].to_numpy(), df["wall_s"].to_numpy()
    df = run.episodes
    if "return" not in df:
        return np.array([]), np.array([]), np.array([])
    smooth = df["return"].rolling(TRAIN_SMOOTHING_EPISODES, min_periods=TRAIN_SMOOTHING_EPISODES).mean()
    return df["timesteps"].to_numpy(), smooth.fillna(-np.inf).to_numpy(), df["wall_s"].to_numpy()


def run_time_to_threshold(run: Run, source: str) -> tuple[float | None, float | None]:
    """(timesteps, training wall-clock seconds) at which the run first reaches its task's threshold."""
    threshold = THRESHOLDS.get(task_of(run.spec["env_id"]))
    if threshold is None:
        return None, None
    ts, values, wall = threshold_curve(run, source)
    hit = time_to_threshold(ts, values, threshold)
    if hit is None:
        return None, None
    return hit, float(wall[np.flatnonzero(ts == hit)[0]])


def summarize_times(times: Sequence[float | None]) -> dict[str, Any]:
    """Median/IQR over all seeds (None = not reached, ranked after every reached time) and best-3 mean."""
    n = len(times)
    reached = sorted(t for t in times if t is not None)
    out: dict[str, Any] = {"n": n, "n_reached": len(reached)}
    if n == 0:
        return out
    never = math.inf
    ranked = np.array(reached + [never] * (n - len(reached)), dtype=float)
    # Linear interpolation between order statistics, "/" once the upper one is a run that never got there.
    for name, q in (("q25", 25), ("median", 50), ("q75", 75)):
        upper = np.percentile(ranked, q, method="higher")
        out[name] = None if math.isinf(upper) else float(np.percentile(np.minimum(ranked, 1e300), q))
    out["best3"] = float(np.mean(reached[:3])) if len(reached) >= 3 else None
    return out


@contextlib.contextmanager
def _bootstrap_rng(seed: int) -> Iterator[None]:
    """Make an rliable bootstrap repeatable. rliable 1.2's StratifiedBootstrap draws its resampling indices
    from numpy's *global* RNG (np.random.choice in _get_indices), whatever random_state says, so the global
    RNG is seeded for the call and restored after: a rebuilt report repeats its numbers and figures."""
    global_state = np.random.get_state()
    np.random.seed(seed)
    try:
        with warnings.catch_warnings():  # arch (under rliable) deprecates RandomState, which rliable passes on
            warnings.simplefilter("ignore", FutureWarning)
            yield
    finally:
        np.random.set_state(global_state)


def iqm_with_ci(scores: dict[str, np.ndarray], reps: int, seed: int = 0) -> dict[str, tuple[float, float, float]]:
    """IQM and 95% stratified-bootstrap CI per method; ``scores[m]`` has shape (runs, tasks)."""
    from rliable import library as rly
    from rliable import metrics

    out = {}
    for method, values in scores.items():
        if values.shape[0] < 1:
            continue
        # Once per method: the same runs get the same CI in every table they appear in.
        with _bootstrap_rng(seed):
            point, interval = rly.get_interval_estimates(
                {method: values},
                lambda x: np.array([metrics.aggregate_iqm(x)]),
                reps=reps,
                random_state=np.random.RandomState(seed),
            )
        out[method] = (float(point[method][0]), float(interval[method][0][0]), float(interval[method][1][0]))
    return out


def final_return(run: Run) -> float | None:
    if "mean_return" not in run.evals or run.evals.empty:
        return None
    return float(run.evals["mean_return"].iloc[-1])


def mean_eval_return(run: Run) -> float | None:
    """Mean of a run's evaluation returns (equally spaced in steps): the area under its learning curve
    divided by the budget, a less noisy measure of sample efficiency than the final return alone."""
    if "mean_return" not in run.evals or run.evals.empty:
        return None
    return float(run.evals["mean_return"].mean())


# Fractions of the budget that bound the "early" and "late" phases of the per-update diagnostics.
EARLY_PHASE, LATE_PHASE = 0.2, 0.8


def update_diagnostics(run: Run) -> dict[str, float | None]:
    """Per-update diagnostics of one run by phase, from its ``updates.csv``: the median KL(pi_old || pi_new)
    over updates before ``EARLY_PHASE`` (20%) of the budget (``kl_early``) and from ``LATE_PHASE`` (80%) on
    (``kl_late``); in the late phase, the share of updates whose ESS of the behaviour weights is under 0.5
    (``ess_low_late``) and the largest single weight (``weight_max_late``); the policy std of the last update
    (``final_std``). None where the run has no such column or no update in that phase (PPO has no weights;
    a diverged run may stop early)."""
    df, budget = run.updates, float(run.spec["n_timesteps"])
    early = df[df["timesteps"] < EARLY_PHASE * budget]
    late = df[df["timesteps"] >= LATE_PHASE * budget]

    def stat(frame: pd.DataFrame, col: str, fn: Callable[[pd.Series], float]) -> float | None:
        values = frame[col].dropna() if col in frame else pd.Series(dtype=float)
        return None if values.empty else float(fn(values))

    return {
        "kl_early": stat(early, "kl_pi_old_pi_new", pd.Series.median),
        "kl_late": stat(late, "kl_pi_old_pi_new", pd.Series.median),
        "ess_low_late": stat(late, "ess", lambda e: (e < 0.5).mean()),
        "weight_max_late": stat(late, "weight_max", pd.Series.max),
        "final_std": stat(df.tail(1), "std", lambda s: s.iloc[-1]),
    }


def _curve_matrix(runs: Sequence[Run], x_col: str, y_col: str, frame: Callable[[Run], pd.DataFrame], smooth: int = 1):
    """Per-seed curves interpolated on a common x grid (up to the shortest run); None if nothing to plot."""
    curves = []
    for run in runs:
        df = frame(run)
        if y_col not in df or df[y_col].dropna().empty:
            continue
        df = df[[x_col, y_col]].dropna()
        y = df[y_col].rolling(smooth, min_periods=1).mean() if smooth > 1 else df[y_col]
        curves.append((df[x_col].to_numpy(dtype=float), y.to_numpy(dtype=float)))
    if not curves:
        return None
    x_max = min(c[0][-1] for c in curves)
    grid = np.unique(np.concatenate([c[0][c[0] <= x_max] for c in curves]))
    if len(grid) > 200:
        grid = np.linspace(grid[0], grid[-1], 200)
    return grid, np.stack([np.interp(grid, x, y) for x, y in curves])


def _mean_ci(matrix: np.ndarray, reps: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    from rliable import library as rly

    if matrix.shape[0] < 2:
        mean = matrix.mean(axis=0)
        return mean, mean, mean
    with _bootstrap_rng(0):
        point, interval = rly.get_interval_estimates(
            {"m": matrix}, lambda x: np.mean(x, axis=0), reps=reps, random_state=np.random.RandomState(0)
        )
    return point["m"], interval["m"][0], interval["m"][1]


def seed_scores(results: Path, grid: str, env_id: str, variant: str, seeds: Iterable[int]) -> np.ndarray | None:
    """The decision scripts' per-seed scores, read from the run folders: ``[seed, (mean evaluation return over all
    evaluations, final return = mean of the last five, diverged, best evaluation)]``; ``None`` while a seed has not
    finished (no ``done.json``)."""
    rows = []
    for seed in seeds:
        run_dir = results / grid / env_id / variant / f"seed_{seed}"
        if not (run_dir / "done.json").exists():
            return None
        if run_status(run_dir)[0] == "corrupted":  # a decision must not read files changed after the run finished
            raise ValueError(f"{run_dir} is corrupted: its result files changed after it finished (done.json's digests)")
        returns = pd.read_csv(run_dir / "evals.csv")["mean_return"].to_numpy()
        diverged = "diverged" in read_json(run_dir / "done.json")
        rows.append((returns.mean(), returns[-5:].mean(), float(diverged), returns.max()))
    return np.array(rows)


def screen_scores(scores: np.ndarray) -> np.ndarray:
    """The zoo screens' ``[seed, (mean evaluation, final return, collapsed)]`` from :func:`seed_scores`' rows: a run
    collapses if it diverged or its final return is below half of its best evaluation."""
    collapsed = np.maximum(scores[:, 2], scores[:, 1] < 0.5 * scores[:, 3])
    return np.column_stack([scores[:, 0], scores[:, 1], collapsed])
