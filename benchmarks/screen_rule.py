"""The decision rule of the zoo screens after the first (``benchmarks/grids/zoo_screen2.yml`` wrote it; zoo_screen3,
zoo_screen4 and zoo_screen5 reuse it with their own candidates and tasks; each grid's ``decide.py`` calls
:func:`decide`).

References are zoo_confirm's runs of the same specs (``ppo_zoo`` and ``offppo_zoo``, seeds 0-2). Per task and
variant: each seed's mean evaluation return (all its evaluations), final return (mean of its last five) and whether
it collapsed (diverged, or a final below half its best evaluation), and their means over the seeds. A variant passes
on a task if no seed collapses, its seed-mean mean evaluation is above ppo_zoo's and its seed-mean final at most 5%
below ppo_zoo's. A candidate replaces offppo_zoo if it passes on at least ``min_passes`` tasks and on at least as
many as offppo_zoo, and its geometric mean of the mean-evaluation ratios is above offppo_zoo's (several qualifying:
the largest). A variant with a seed not finished yet is listed as such and nothing is decided.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from benchmarks.stats import screen_scores, seed_scores

SEEDS = (0, 1, 2)
REFERENCE = ("zoo_confirm", "ppo_zoo")
INCUMBENT = ("zoo_confirm", "offppo_zoo")


def seed_stats(results: Path, grid: str, env_id: str, variant: str, seeds: Sequence[int] = SEEDS) -> np.ndarray | None:
    """``[seed, (mean evaluation, final return, collapsed)]`` over ``seeds`` (the screens': :data:`SEEDS`), or
    ``None`` while a seed is unfinished."""
    scores = seed_scores(results, grid, env_id, variant, seeds)
    return None if scores is None else screen_scores(scores)


def task_pass(reference: np.ndarray, stats: np.ndarray) -> tuple[bool, float]:
    """(passes, seed-mean mean-evaluation ratio) of a variant's :func:`seed_stats` against ppo_zoo's on one task: no
    seed collapsed, the seed-mean mean evaluation above ppo_zoo's, the seed-mean final at most 5% below."""
    mean, final = stats[:, 0].mean(), stats[:, 1].mean()
    ref_mean, ref_final = reference[:, 0].mean(), reference[:, 1].mean()
    return bool(stats[:, 2].sum() == 0 and mean > ref_mean and final >= 0.95 * ref_final), float(mean / ref_mean)


def decide(
    results: Path,
    candidates: Sequence[tuple[str, str]],
    tasks: Sequence[str],
    min_passes: int,
    sources: Mapping[tuple[str, str], tuple[str, str]] | None = None,
    incumbent: tuple[str, str] = INCUMBENT,
    passes_first: bool = False,
) -> list[str] | None:
    """Print the rule's table and verdict for ``candidates`` (``(grid, variant)`` pairs) on ``tasks``; return the
    candidates that qualify, the one that replaces the incumbent first (``None`` while runs are missing).
    ``sources`` maps a candidate's ``(variant, env_id)`` to the ``(grid, variant)`` whose runs stand for it on that
    task: the same spec run by another grid, read there rather than run twice. ``incumbent``: the variant a
    candidate must beat (zoo_confirm's offppo_zoo, or a screen's choice that a later screen challenges). A candidate
    qualifies with at least ``min_passes`` passes and, against the incumbent, at least as many passes and a larger
    geometric mean of the mean-evaluation ratios; with ``passes_first``, more passes, or as many and a larger
    geometric mean."""
    print(
        "| task | variant | mean evaluation (seeds 0, 1, 2) | final (seeds 0, 1, 2) | vs ppo_zoo | final vs ppo_zoo | passes |"
    )
    print("|---|---|---|---|---|---|---|")
    verdicts: dict[str, list[tuple[bool, float]]] = {}
    for env_id in tasks:
        reference = seed_stats(results, REFERENCE[0], env_id, REFERENCE[1])
        for grid, variant in (REFERENCE, incumbent, *candidates):
            source_grid, source_variant = (sources or {}).get((variant, env_id), (grid, variant))
            stats = seed_stats(results, source_grid, env_id, source_variant)
            label = (
                variant if (source_grid, source_variant) == (grid, variant) else f"{variant} ({source_grid}/{source_variant})"
            )
            if stats is None:
                print(f"| {env_id} | {label} | not finished | | | | |")
                continue
            per_seed = [", ".join(f"{x:.0f}" for x in stats[:, i]) for i in (0, 1)]
            mean, final = stats[:, 0].mean(), stats[:, 1].mean()
            cells = ["", "", ""]
            if variant != REFERENCE[1] and reference is not None:
                ok, ratio = task_pass(reference, stats)
                verdicts.setdefault(variant, []).append((ok, ratio))
                cells = [f"{ratio - 1:+.1%}", f"{final / reference[:, 1].mean() - 1:+.1%}", "yes" if ok else "no"]
            print(
                f"| {env_id} | {label} | {mean:.0f} ({per_seed[0]}) | {final:.0f} ({per_seed[1]}) | "
                + " | ".join(cells)
                + " |"
            )
    print()
    inc = incumbent[1]
    names = [inc] + [v for _, v in candidates]
    if any(len(verdicts.get(v, [])) < len(tasks) for v in names):
        print("Not decided: runs missing.")
        return None
    passes = {v: sum(ok for ok, _ in verdicts[v]) for v in names}
    geo = {v: float(np.exp(np.mean(np.log([r for _, r in verdicts[v]])))) for v in names}
    for v in names:
        print(f"{v}: passes on {passes[v]} of {len(tasks)} tasks, geometric mean ratio {geo[v]:.3f}")

    def beats_incumbent(v: str) -> bool:
        if passes_first:
            return passes[v] > passes[inc] or (passes[v] == passes[inc] and geo[v] > geo[inc])
        return passes[v] >= passes[inc] and geo[v] > geo[inc]

    qualify = sorted((v for _, v in candidates if passes[v] >= min_passes and beats_incumbent(v)), key=geo.__getitem__)[::-1]
    if qualify:
        print(f"replaces {inc}: {qualify[0]}")
    else:
        print(f"{inc} stays: no candidate qualifies")
    return qualify
