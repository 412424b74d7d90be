"""Figures of the report: one panel per task, a curve per variant with its 95% bootstrap band."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path

import pandas as pd

from benchmarks.run_data import Run
from benchmarks.stats import THRESHOLDS, _curve_matrix, _mean_ci, task_of


def variant_colours(variants: Sequence[str], palette: Sequence[str]) -> dict[str, str]:
    """One colour per variant, in order of first appearance, the same in every panel of a figure (a task
    where a variant has not run would otherwise shift the colours of the rest)."""
    order = list(dict.fromkeys(variants))
    return {variant: palette[i % len(palette)] for i, variant in enumerate(order)}


def plot_panels(
    runs_by_env: dict[str, dict[str, list[Run]]],
    y_col: str,
    frame: Callable[[Run], pd.DataFrame],
    ylabel: str,
    path: Path,
    reps: int,
    logy: bool = False,
    smooth: int = 1,
    thresholds: bool = False,
) -> bool:
    """One panel per env, one line (mean and 95% CI band) per variant. False if there was nothing to plot."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter

    panels = []
    for env_id, by_variant in runs_by_env.items():
        lines = {}
        for variant, runs in by_variant.items():
            data = _curve_matrix(runs, "timesteps", y_col, frame, smooth)
            if data is not None:
                lines[variant] = data
        if lines:
            panels.append((env_id, lines))
    if not panels:
        return False
    cols = min(3, len(panels))
    rows = math.ceil(len(panels) / cols)
    palette = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    colours = variant_colours([variant for _, lines in panels for variant in lines], palette)
    fig, axes = plt.subplots(rows, cols, figsize=(5 * cols, 3.6 * rows), squeeze=False)
    for ax, (env_id, lines) in zip(axes.flat, panels, strict=False):
        for variant, (grid, matrix) in lines.items():
            mean, lo, hi = _mean_ci(matrix, reps)
            ax.plot(grid, mean, label=f"{variant} (n={matrix.shape[0]})", color=colours[variant])
            ax.fill_between(grid, lo, hi, alpha=0.2, color=colours[variant])
        threshold = THRESHOLDS.get(task_of(env_id))
        if thresholds and threshold is not None:
            ax.axhline(threshold, color="grey", linestyle=":", linewidth=1)
        ax.set_title(env_id)
        ax.set_xlabel("environment steps")
        ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x / 1000:g}k"))
        ax.set_ylabel(ylabel)
        if logy:
            ax.set_yscale("log")
        ax.legend(fontsize=7)
    for ax in list(axes.flat)[len(panels) :]:
        ax.axis("off")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.stem + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)
    return True
