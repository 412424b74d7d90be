"""The sample-efficiency ratio of issue 27, as pure functions of evaluation curves.

- **Target**: a reference's return at the end of its budget: the IQM over seeds of the mean of each seed's last
  five evaluations (main.yml's PPO at 1M steps).
- **Steps to target** of a set of seeds: their seed-IQM evaluation curve (the IQM across seeds at each evaluation),
  averaged over a trailing window of five evaluations; the first evaluation step at which that average reaches the
  target. ``None`` if it never does within the runs' budget.
- **Ratio**: the reference's budget divided by the steps to target; with a 95% percentile-bootstrap interval over
  seeds (seeds resampled with replacement; a resample whose curve never reaches the target counts as ratio 0, so a
  lower bound of 0 reads "may not reach it"). A curve at or above the target at step 0 (the untrained policy's
  evaluation; on Ant-v4 standing still scores about 1000, above PPO's 1M-step return) has reached it in 0 steps:
  ratio ``inf``. That is not "never" (a ratio of 0), and it says the target does not measure learning there.
- **Minutes to target** of one seed: the training wall-clock (``evals.csv``'s ``wall_s``) at the first evaluation
  where its own five-evaluation average reaches the target.
"""

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from scipy.stats import trim_mean

WINDOW = 5


def iqm(values: np.ndarray, axis: int | None = None) -> np.ndarray:
    """Interquartile mean (the mean of the middle 50%, as rliable's ``aggregate_iqm``)."""
    return np.asarray(trim_mean(values, 0.25, axis=axis))


def target_return(final_curves: Sequence[np.ndarray]) -> float:
    """IQM over seeds of the mean of each seed's last :data:`WINDOW` evaluation returns."""
    if not final_curves:
        raise ValueError("final_curves must hold at least one curve (one per seed), got none")
    return float(iqm(np.array([np.mean(np.asarray(c, dtype=float)[-WINDOW:]) for c in final_curves])))


def trailing_mean(curve: np.ndarray, window: int = WINDOW) -> np.ndarray:
    """Mean of the last ``window`` values at each point (fewer at the start)."""
    curve = np.asarray(curve, dtype=float)
    sums = np.cumsum(np.insert(curve, 0, 0.0))
    idx = np.arange(1, len(curve) + 1)
    start = np.maximum(idx - window, 0)
    return (sums[idx] - sums[start]) / (idx - start)


def first_reaching(steps: np.ndarray, curve: np.ndarray, target: float) -> float | None:
    """The first step at which ``curve`` is at least ``target``, ``None`` if it never is."""
    hits = np.flatnonzero(np.asarray(curve) >= target)
    return float(steps[hits[0]]) if len(hits) else None


def steps_to_target(steps: np.ndarray, returns: np.ndarray, target: float) -> float | None:
    """Steps at which the seed-IQM curve of ``returns`` (``[seeds, evaluations]``), averaged over five evaluations,
    first reaches ``target``."""
    returns = np.atleast_2d(np.asarray(returns, dtype=float))
    return first_reaching(steps, trailing_mean(iqm(returns, axis=0)), target)


class EfficiencyRatio(NamedTuple):
    """A ratio with its 95% bootstrap interval, and the steps to target it came from (``None``: not reached)."""

    ratio: float
    low: float
    high: float
    steps: float | None


def efficiency_ratio(
    steps: np.ndarray, returns: np.ndarray, target: float, reference_budget: float, reps: int = 2000, seed: int = 0
) -> EfficiencyRatio:
    """``reference_budget / steps_to_target`` and its 95% percentile-bootstrap interval over seeds (0 where a
    curve does not reach the target, ``inf`` where it is there at step 0). The point estimate is 0 if the full set
    of seeds does not reach it; ``steps`` is the full set's steps to target, for the report to print."""
    returns = np.atleast_2d(np.asarray(returns, dtype=float))
    reached = steps_to_target(steps, returns, target)
    rng = np.random.default_rng(seed)
    n = returns.shape[0]
    ratios = np.empty(reps)
    for i in range(reps):
        sample = returns[rng.integers(0, n, size=n)]
        ratios[i] = _ratio(reference_budget, steps_to_target(steps, sample, target))
    low, high = percentiles(ratios, [2.5, 97.5])
    return EfficiencyRatio(_ratio(reference_budget, reached), float(low), float(high), reached)


def _ratio(reference_budget: float, reached: float | None) -> float:
    if reached is None:
        return 0.0
    return reference_budget / reached if reached > 0 else float("inf")


def percentiles(values: np.ndarray, q: Sequence[float]) -> np.ndarray:
    """``np.percentile``'s default (linear) percentiles, also where ``values`` hold ``inf``: a percentile whose
    neighbouring order statistics include ``inf`` is ``inf`` (numpy's interpolation gives ``nan`` there)."""
    ordered = np.sort(np.asarray(values, dtype=float))
    position = (len(ordered) - 1) * np.asarray(q, dtype=float) / 100
    low, high = ordered[np.floor(position).astype(int)], ordered[np.ceil(position).astype(int)]
    with np.errstate(invalid="ignore"):
        between = low + (position - np.floor(position)) * (high - low)
    return np.where(np.isinf(high), np.inf, between)


def minutes_to_target(steps: np.ndarray, returns: np.ndarray, wall_s: np.ndarray, target: float) -> float | None:
    """Training minutes of one seed until its own five-evaluation average first reaches ``target``."""
    hits = np.flatnonzero(trailing_mean(returns) >= target)
    return float(np.asarray(wall_s, dtype=float)[hits[0]] / 60) if len(hits) else None
