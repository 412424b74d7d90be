"""Markdown tables of the report: the paper's Table 1, the cells' formats, and the CPU legend."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from benchmarks.run_data import CPU_NOT_RECORDED, Run, diverged_at
from benchmarks.stats import TASKS

#: the paper's Table 1 (thousands of steps, mean of the best 3 of 10 seeds; None = "/", not reached in budget).
PAPER_TABLE1: dict[str, dict[str, float | None]] = {
    "offppo": dict(zip(TASKS, (340, 210, 70, 220, 310, 2800), strict=True)),
    "ppo": dict(zip(TASKS, (520, None, 140, 750, None, 6800), strict=True)),
    "sac": dict(zip(TASKS, (None, 920, 70, 700, 680, 1000), strict=True)),
    "td3": dict(zip(TASKS, (740, 380, 45, 285, 455, 950), strict=True)),
}
PAPER_NAMES = {"offppo": "Off-Policy PPO", "ppo": "PPO", "sac": "SAC", "td3": "TD3"}
#: ours/paper ratio of steps to threshold within which we call the two "in agreement".
AGREEMENT_RATIO = 1.5


def fmt_k(steps: float | None) -> str:
    return "/" if steps is None else f"{steps / 1000:.0f}"


def _steps(steps: float | None) -> str:
    return "not reached" if steps is None else f"{steps / 1000:.0f}k"


def _best3(summary: dict[str, Any]) -> str:
    """The paper's statistic for one side of a comparison; undefined (not "not reached") under 3 seeds."""
    if summary["n"] < 3:
        return "undefined (fewer than 3 seeds)"
    return _steps(summary["best3"])


def cpu_legend(labels: Sequence[str], letter: dict[str, str], per_run: Sequence[Sequence[str]]) -> str:
    """The line under the wall-clock table that names the CPUs its cells refer to."""
    if not labels:
        return "No finished runs."
    if labels == [CPU_NOT_RECORDED]:
        return "The CPU of these runs is not recorded in `meta.json` (they ran before the runner recorded it)."
    if len(labels) == 1:
        return f"All runs on one CPU: {labels[0]} (`meta.json`)."
    runs = {c: sum(c in cs for cs in per_run) for c in labels}
    counted = "; ".join(f"{letter[c]} = {c} ({runs[c]} run{'' if runs[c] == 1 else 's'})" for c in labels)
    return (
        f"CPUs of the runs' attempts (`meta.json`): {counted}. Steps/s and minutes compare only between cells on the same CPU."
    )


def md_table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _steps_cell(run: Run) -> str:
    if not run.done:
        return ""
    at = diverged_at(run)
    return f"{run.done['num_timesteps']}" if at is None else f"{at} (diverged)"


def _num(value: float | None, fmt: str) -> str:
    return "" if value is None else format(value, fmt)


def _seed_list(seeds: Sequence[int]) -> str:
    seeds = sorted(set(seeds))
    if seeds and seeds == list(range(seeds[0], seeds[-1] + 1)) and len(seeds) > 2:
        return f"{seeds[0]}-{seeds[-1]}"
    return ",".join(map(str, seeds)) or "none"
