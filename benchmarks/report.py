"""Benchmark report rebuilt from the result folders alone.

Usage::

    python -m benchmarks.report                      # benchmarks/results -> benchmarks/results/REPORT.md + figures/
    python -m benchmarks.report --results DIR --out DIR/REPORT.md --threshold-source train

The definitions used throughout are in :data:`DEFINITIONS` (printed at the top of the report).
"""

from __future__ import annotations

import argparse
import re
import shlex
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks import efficiency, time_views
from benchmarks.figures import plot_panels
from benchmarks.grid_spec import DEFAULT_RESULTS
from benchmarks.run_data import (
    CPU_NOT_RECORDED,
    Run,
    cut_to_budget,
    diverged_at,
    expected_runs,
    grid_seeds,
    load_grids,
    load_runs,
    run_cpus,
)
from benchmarks.stats import (
    EARLY_PHASE,
    LATE_PHASE,
    TASKS,
    THRESHOLDS,
    _curve_matrix,
    final_return,
    iqm_with_ci,
    mean_eval_return,
    run_time_to_threshold,
    summarize_times,
    task_of,
    update_diagnostics,
)
from benchmarks.storage import atomic_write_text
from benchmarks.tables import (
    AGREEMENT_RATIO,
    PAPER_NAMES,
    PAPER_TABLE1,
    _best3,
    _num,
    _seed_list,
    _steps,
    _steps_cell,
    cpu_legend,
    fmt_k,
    md_table,
)

#: Table 1 rows, under the paper's algorithm of the same family, for runs on rl-zoo3's tuned PPO entries (issue 39):
#: (grid, variant, name). They sit beside the paper's column for reference and stay out of the agreement rule and
#: the paper's claim below, whose runs are the paper's settings; a grid that is not on disk adds no row.
ZOO_TABLE1_ROWS: dict[str, tuple[str, str, str]] = {
    "offppo": ("zoo_confirm", "offppo_zoo_passes", "Off-Policy PPO on rl-zoo3's PPO"),
    "ppo": ("zoo_confirm", "ppo_zoo", "PPO (rl-zoo3 tuned)"),
}

DEFINITIONS = """\
Only finished runs (`done.json` present) enter the statistics; unfinished ones are listed with their progress,
and anything not run says so. Definitions used throughout:

- **Time to threshold** of a run: the first timestep at which the deterministic evaluation return (mean over the
  run's `n_eval_episodes` evaluation episodes, `evals.csv`) is at least the threshold; "/" if it never is.
  `--threshold-source train` uses instead the mean return of the last 10 finished training episodes
  (`episodes.csv`), closer to the paper's "during training".
- **Over all seeds**: median and interquartile range of the per-seed times (a run that never reaches the
  threshold counts as later than every run that does, so a "/" quartile means that quartile did not reach it).
- **Paper-style**: the mean of the 3 smallest per-seed times among N seeds ("best 3 of N"; the paper uses N = 10),
  "/" unless 3 seeds reach the threshold.
- **Final return** of a run: the mean return of its last evaluation (at the end of training). Across seeds:
  interquartile mean (IQM) with a 95% stratified-bootstrap confidence interval (`rliable`).
- **Learning curves**: mean over seeds of the evaluation return, 95% bootstrap CI band (`rliable`).
- **KL**: `kl_pi_old_pi_new` of `updates.csv`, the exact KL(pi_old || pi_new) of each update on its states.
- **Sample-efficiency ratio** (grids with `efficiency_target`, e.g. `main/ppo`): the target is that variant's return
  at the end of its budget (IQM over its seeds of the mean of each seed's last five evaluations); a variant's steps
  to target are the first evaluation step at which its seed-IQM evaluation curve, averaged over five evaluations,
  reaches it; the ratio is the target's budget over those steps, with a 95% bootstrap interval over seeds (0: the
  resampled curve does not reach it). Minutes to target: training wall-clock of each seed until its own
  five-evaluation average reaches it.
- **Reference rows** of a grid with a shorter budget than the referenced runs are cut to the grid's budget.
"""


def nest_headings(text: str, under: int) -> str:
    """Markdown ``text`` with its headings moved below level ``under``: the shallowest becomes ``under + 1`` and the
    others keep their depth below it (at most level 6). A grid's notes.md, whose "## x" sections would otherwise end
    the grid's section in the report, stays inside its "### Notes". Code blocks are left as they are."""
    lines, fenced, headings = text.splitlines(), False, {}  # line index -> heading level
    for i, line in enumerate(lines):
        if line.startswith("```"):
            fenced = not fenced
        elif not fenced and (m := re.match(r"(#{1,6}) ", line)):
            headings[i] = len(m[1])
    if not headings:
        return text
    shift = under + 1 - min(headings.values())
    for i, level in headings.items():
        lines[i] = "#" * min(6, level + shift) + lines[i][level:]
    return "\n".join(lines)


def _median_cell(s: dict[str, Any]) -> str:
    """Table 1's "median [IQR] (reached/seeds)" cell of :func:`summarize_times`' summary."""
    return f"{fmt_k(s['median'])} [{fmt_k(s['q25'])}, {fmt_k(s['q75'])}] ({s['n_reached']}/{s['n']})"


def _best3_cell(s: dict[str, Any]) -> str:
    """Table 1's "best 3 of N" cell of :func:`summarize_times`' summary."""
    return f"{fmt_k(s['best3'])} (N={s['n']})"


def _budget_of(runs: Sequence[Run]) -> str:
    """The budget and finished seeds of one variant's runs on a task, as Table 1's notes give them."""
    return f"{runs[0].spec['n_timesteps'] / 1000:g}k steps, seeds {_seed_list([r.spec['seed'] for r in runs])} finished"


class ReportBuilder:
    def __init__(self, results_root: Path, out: Path, threshold_source: str, reps: int, command: str) -> None:
        self.root = results_root
        self.out = out
        self.fig_dir = out.parent / "figures"
        self.source = threshold_source
        self.reps = reps
        self.command = command
        self.runs = load_runs(results_root)
        self.grids = load_grids(results_root)
        for run in self.runs:  # runs whose grid file is missing still get reported
            grid = run.spec["grid"]
            if grid not in self.grids:
                self.grids[grid] = {"name": grid, "envs": [], "seeds": [], "variants": {}}

    def finished(self, grid: str) -> dict[str, dict[str, list[Run]]]:
        """env -> variant -> finished runs (sorted by seed), in the grid file's order. Where the grid file
        names its variants, only those count: results a variant left on disk after it was removed from the
        file enter no table, figure or CPU legend (a grid without a file keeps every variant on disk)."""
        out: dict[str, dict[str, list[Run]]] = {}
        g = self.grids[grid]
        named = set(g["variants"])
        for env_id, variant, _ in expected_runs(g):
            out.setdefault(env_id, {}).setdefault(variant, [])
        for run in sorted(self.runs, key=lambda r: r.spec["seed"]):
            if run.spec["grid"] == grid and run.status == "done" and (not named or run.spec["variant"] in named):
                out.setdefault(run.spec["env_id"], {}).setdefault(run.spec["variant"], []).append(run)
        return out

    def with_references(self, grid: str) -> tuple[dict[str, dict[str, list[Run]]], list[str]]:
        """The grid's finished runs plus those of the runs it names under ``reference: {grid: [variants]}``
        (labelled ``grid/variant``, same envs), so that an ablation is read beside its baselines; and the
        variant labels in table order.

        A reference keeps only the seeds this grid itself defines on that env: the referenced grid may
        grow more seeds later (main.yml runs 0-9, its ablations 0-4), and a baseline over other seeds
        than the variants beside it would make the comparison unpaired without saying so."""
        g = self.grids[grid]
        finished = self.finished(grid)
        variants = list(g["variants"]) or sorted({v for by in finished.values() for v in by})
        for other, other_variants in (g.get("reference") or {}).items():
            other_finished = self.finished(other) if other in self.grids else {}
            for variant in other_variants:
                label = f"{other}/{variant}"
                variants.append(label)
                for env_id, by_variant in finished.items():
                    runs = other_finished.get(env_id, {}).get(variant, [])
                    seeds = grid_seeds(g, env_id)
                    budget = g.get("n_timesteps")
                    by_variant[label] = [cut_to_budget(r, budget) for r in runs if r.spec["seed"] in seeds]
        return finished, variants

    def status_cell(self, grid: str, env_id: str, variant: str) -> str:
        """'not run', or 'k/n done' plus diverged, corrupted and unfinished runs."""
        seeds: set[int] | None = None  # None: every seed; for a reference, only this grid's (with_references)
        if "/" in variant:  # a reference to another grid's variant
            seeds = grid_seeds(self.grids[grid], env_id)
            other, variant = variant.split("/", 1)
            if other not in self.grids:
                return "not run"
            grid = other
        expected = [s for e, v, s in expected_runs(self.grids[grid]) if e == env_id and v == variant]
        runs = [r for r in self.runs if r.key == (grid, env_id, variant)]
        if seeds is not None:
            expected = [s for s in expected if s in seeds]
            runs = [r for r in runs if r.spec["seed"] in seeds]
        done = [r for r in runs if r.status == "done"]
        corrupted = [r for r in runs if r.status == "corrupted"]
        partial = [r for r in runs if r.status not in ("done", "corrupted")]
        if not runs:
            return "not run"
        text = f"{len(done)}/{max(len(expected), len(runs))} done"
        n_diverged = sum(diverged_at(r) is not None for r in done)
        if n_diverged:
            text += f" ({n_diverged} diverged)"
        if corrupted:
            # Excluded from every statistic: its curves are not the ones its done.json describes.
            text += "; CORRUPTED (files changed after finishing, excluded): " + ", ".join(
                f"seed {r.spec['seed']}" for r in corrupted
            )
        if partial:
            budget = partial[0].spec["n_timesteps"]
            text += "; running: " + ", ".join(f"seed {r.spec['seed']} at {r.timesteps}/{budget}" for r in partial)
        return text

    # -- sections ----------------------------------------------------------------------------------------------

    def build(self) -> str:
        parts = [
            "# Benchmark report",
            "",
            f"Regenerate: `{self.command}`. Built from the result folders under `{self._rel(self.root)}` alone.",
            "",
            DEFINITIONS.strip(),
            "",
            f"Thresholds are read from **{'evaluation' if self.source == 'eval' else 'smoothed training'}** returns.",
            "",
        ]
        parts += self.table1_section()
        parts += time_views.section(self.finished, set(self.grids), self.fig_dir, self.out.parent, self.reps)
        for grid in self.grids:
            parts += self.grid_section(grid)
        return "\n".join(parts) + "\n"

    def _rel(self, path: Path) -> str:
        try:
            return str(path.resolve().relative_to(Path.cwd()))
        except ValueError:
            return str(path)

    def paper_grids(self) -> list[str]:
        return [g for g, d in self.grids.items() if d.get("paper_table")]

    def table1_section(self) -> list[str]:
        """The paper's Table 1 beside ours, from every grid marked ``paper_table: true``."""
        ours: dict[tuple[str, str], list[Run]] = {}
        budgets: dict[tuple[str, str], str] = {}
        for grid in self.paper_grids():
            for env_id, by_variant in self.finished(grid).items():
                for variant, runs in by_variant.items():
                    if runs and variant in PAPER_TABLE1 and task_of(env_id) in THRESHOLDS:
                        ours.setdefault((variant, task_of(env_id)), []).extend(runs)
                        expected = [s for e, v, s in expected_runs(self.grids[grid]) if e == env_id and v == variant]
                        budgets[(variant, task_of(env_id))] = f"{_budget_of(runs)} (grid: {_seed_list(expected)})"
        lines = [
            "## Table 1: timesteps to reach the threshold (thousands)",
            "",
            "Thresholds: " + ", ".join(f"{t} {v}" for t, v in THRESHOLDS.items()) + ". "
            "Paper: mean of the best 3 of 10 seeds, within 1M steps (Humanoid 10M). "
            "Ours: over all seeds, median [interquartile range] (seeds that reached it / seeds); "
            "paper-style: mean of the best 3 of N seeds.",
            "",
        ]
        header = ["algorithm", "statistic", *TASKS]
        rows = []
        comparisons = []
        zoo_budgets: list[str] = []
        for algo, paper in PAPER_TABLE1.items():
            name = PAPER_NAMES[algo]
            rows.append([name, "paper (best 3 of 10)", *(fmt_k(v * 1000) if v else "/" for v in paper.values())])
            median_row, best_row = [name, "ours: median [IQR]"], [name, "ours: best 3 of N"]
            for task in TASKS:
                found = ours.get((algo, task))
                if not found:
                    cell = self._table1_missing(algo, task)
                    median_row.append(cell)
                    best_row.append(cell)
                    continue
                s = summarize_times([run_time_to_threshold(r, self.source)[0] for r in found])
                median_row.append(_median_cell(s))
                best_row.append(_best3_cell(s))
                comparisons.append(self._compare(name, task, paper[task], s, budgets[(algo, task)]))
            rows += [median_row, best_row]
            zoo_rows = ZOO_TABLE1_ROWS.get(algo)
            if zoo_rows is not None and zoo_rows[0] in self.grids:
                zoo_table_rows, zoo_budget = self._zoo_table1_rows(*zoo_rows)
                rows += zoo_table_rows
                zoo_budgets.append(zoo_budget)
        lines += [md_table(header, rows), ""]
        if zoo_budgets:
            lines += [
                "The rows on rl-zoo3's tuned PPO are runs of the zoo's own entries (VecNormalize, tuned networks and "
                "rates), not of the paper's settings: beside the paper's column for reference, outside the agreement "
                "rule and the paper's claim below. " + "; ".join(zoo_budgets) + ".",
                "",
            ]
        if budgets:
            lines += [
                "Budgets and seeds of our runs: " + "; ".join(f"{PAPER_NAMES[a]} {t}: {b}" for (a, t), b in budgets.items()),
                "",
            ]
        lines += ["### Where we agree with the paper", ""]
        lines += [
            f"Rule: our best-3-of-N time within a factor {AGREEMENT_RATIO} of the paper's counts as agreement; "
            "both '/' agree; a '/' against a number disagrees. Our SAC/TD3 budgets may be smaller than the paper's "
            "1M (see above), so a '/' there can mean 'not within our budget'.",
            "",
        ]
        lines += [f"- {c}" for c in comparisons] or ["- No finished runs of the paper grids yet: nothing to compare."]
        lines += ["", *self._offppo_vs_ppo(ours)]
        return [*lines, ""]

    def _zoo_table1_rows(self, grid: str, variant: str, name: str) -> tuple[list[list[str]], str]:
        """The two Table 1 rows of one variant on rl-zoo3's tuned PPO (:data:`ZOO_TABLE1_ROWS`), and its runs'
        budget and seeds."""
        by_task: dict[str, list[Run]] = {}
        for env_id, by_variant in self.finished(grid).items():
            by_task.setdefault(task_of(env_id), []).extend(by_variant.get(variant, []))
        median_row, best_row = [name, "ours: median [IQR]"], [name, "ours: best 3 of N"]
        for task in TASKS:
            if by_task.get(task):
                s = summarize_times([run_time_to_threshold(r, self.source)[0] for r in by_task[task]])
                median_row.append(_median_cell(s))
                best_row.append(_best3_cell(s))
            else:
                median_row.append("not run")
                best_row.append("not run")
        runs = [r for task_runs in by_task.values() for r in task_runs]
        budget = _budget_of(runs) if runs else "no finished runs"
        return [median_row, best_row], f"{name}: `{grid}/{variant}`, {budget}"

    def _table1_missing(self, algo: str, task: str) -> str:
        for grid in self.paper_grids():
            for env_id, variant, _ in expected_runs(self.grids[grid]):
                if variant == algo and task_of(env_id) == task:
                    cell = self.status_cell(grid, env_id, variant)
                    return "not run" if cell == "not run" else f"({cell})"
        return "not run"

    def _compare(self, name: str, task: str, paper: float | None, s: dict[str, Any], budget: str) -> str:
        ours = s["best3"]
        paper_steps = paper * 1000 if paper is not None else None
        if s["n"] < 3:
            # "best 3 of N" is undefined: no verdict, rather than a '/' that reads as "not reached".
            median = f"{fmt_k(s['median'])}k" if s["median"] is not None else "not reached"
            reached = f"{s['n_reached']}/{s['n']} finished seeds reach it, median {median}"
            return f"{name} on {task} ({budget}): too few finished seeds for best 3 of N ({reached})."
        if ours is None and paper_steps is None:
            verdict = "agree: neither reaches the threshold"
        elif ours is None:
            verdict = f"disagree: the paper reaches it at {fmt_k(paper_steps)}k, ours does not (best 3 of {s['n']})"
        elif paper_steps is None:
            verdict = f"disagree: ours reaches it at {fmt_k(ours)}k (best 3 of {s['n']}), the paper's does not"
        else:
            ratio = ours / paper_steps
            if 1 / AGREEMENT_RATIO <= ratio <= AGREEMENT_RATIO:
                verdict = f"agree: {fmt_k(ours)}k vs the paper's {fmt_k(paper_steps)}k (x{ratio:.2f})"
            else:
                word = "slower" if ratio > 1 else "faster"
                verdict = f"disagree ({word}): {fmt_k(ours)}k vs the paper's {fmt_k(paper_steps)}k (x{ratio:.2f})"
        return f"{name} on {task} ({budget}): {verdict}."

    def _offppo_vs_ppo(self, ours: dict[tuple[str, str], list[Run]]) -> list[str]:
        """The paper's central claim, task by task, on medians over all seeds."""
        lines = ["### The paper's claim: Off-Policy PPO reaches the threshold in fewer steps than PPO", ""]
        for task in TASKS:
            a, b = ours.get(("offppo", task)), ours.get(("ppo", task))
            if not a or not b:
                lines.append(f"- {task}: not run (needs finished offppo and ppo runs).")
                continue
            sa = summarize_times([run_time_to_threshold(r, self.source)[0] for r in a])
            sb = summarize_times([run_time_to_threshold(r, self.source)[0] for r in b])
            ma, mb = sa["median"], sb["median"]
            if ma is None and mb is None:
                verdict = "neither reaches it (median over seeds)"
            elif mb is None or (ma is not None and ma < mb):
                verdict = f"holds: median {_steps(ma)} vs PPO {_steps(mb)}"
            elif ma == mb:
                verdict = f"tie: median {_steps(ma)} for both"
            else:
                verdict = f"does not hold: median {_steps(ma)} vs PPO {_steps(mb)}"
            # The verdict is on medians over all seeds; the counts and the paper's own statistic go beside it,
            # so a task where the median is "not reached" but a few seeds get there reads as such.
            counts = f"seeds reaching it {sa['n_reached']}/{sa['n']} vs {sb['n_reached']}/{sb['n']}"
            best = f"best 3 of N {_best3(sa)} vs {_best3(sb)}"
            lines.append(f"- {task} (seeds {sa['n']} vs {sb['n']}): {verdict}; {counts}; {best}.")
        return lines

    def grid_section(self, grid: str) -> list[str]:
        g = self.grids[grid]
        finished, variants = self.with_references(grid)
        lines = [f"## Grid `{grid}`", ""]
        if g.get("description"):
            lines += [str(g["description"]).strip(), ""]
        source = g.get("_source", f"benchmarks/grids/{grid}.yml")
        lines += [f"Run it: `python -m benchmarks.runner {source} --jobs 2`. Seeds in the grid file: "]
        seeds_line = "; ".join(
            f"{v}: {_seed_list(sorted({s for e, vv, s in expected_runs(g) if vv == v}))}" for v in g["variants"]
        )
        lines[-1] += (seeds_line or "as in the run folders") + "."
        finished_line = "; ".join(
            f"{v} on {e}: {_seed_list([r.spec['seed'] for r in by[v]])}" for e, by in finished.items() for v in by if by[v]
        )
        lines += ["", f"Seeds finished (what every statistic below uses): {finished_line or 'none'}.", ""]
        if g.get("reference"):
            lines += ["Rows `grid/variant` are another grid's runs on the same tasks, shown for comparison.", ""]
        notes = self.root / grid / "notes.md"
        if notes.exists():
            lines += ["### Notes", "", nest_headings(notes.read_text(encoding="utf-8").strip(), under=3), ""]
        lines += ["### Status", ""]
        envs = list(finished)
        lines += [md_table(["variant", *envs], [[v, *(self.status_cell(grid, e, v) for e in envs)] for v in variants]), ""]
        lines += self._final_return_table(finished, variants)
        lines += self._final_return_table(
            finished, variants, mean_eval_return, "Mean evaluation return over training (area under the curve / budget)"
        )
        lines += self._efficiency(grid, finished, variants)
        lines += self._threshold_and_wallclock(finished, variants)
        lines += self._per_seed(finished, variants)
        lines += self._figures(grid, finished)
        return lines

    def _final_return_table(
        self,
        finished: dict[str, dict[str, list[Run]]],
        variants: list[str],
        score: Callable[[Run], float | None] | None = None,
        title: str = "Final return",
    ) -> list[str]:
        score = score or final_return
        lines = [f"### {title}: IQM [95% bootstrap CI] (finished seeds)", ""]
        cells: dict[tuple[str, str], str] = {}
        any_diverged = False
        for env_id, by_variant in finished.items():
            scores = {}
            for variant, runs in by_variant.items():
                values = [v for v in (score(r) for r in runs) if v is not None]
                if values:
                    scores[variant] = np.array(values, dtype=float)[:, None]
            for variant, (iqm, lo, hi) in iqm_with_ci(scores, self.reps).items():
                n = scores[variant].shape[0]
                budget = by_variant[variant][0].spec["n_timesteps"]
                ci = f"[{lo:.0f}, {hi:.0f}]" if n >= 2 else "(no CI, n=1)"
                # The budget is the planned one; a diverged run stopped earlier, at the step given here.
                stops = sorted(at for at in (diverged_at(r) for r in by_variant[variant]) if at is not None)
                note = f"; {len(stops)} diverged (at {', '.join(map(_steps, stops))})" if stops else ""
                any_diverged = any_diverged or bool(stops)
                cells[(env_id, variant)] = f"{iqm:.0f} {ci} n={n} at {budget / 1000:g}k steps{note}"
        rows = [[v, *(cells.get((e, v), "not run") for e in finished)] for v in variants]
        if any_diverged:
            lines += [
                "A diverged run counts with its evaluations up to the divergence (its last one as its final return).",
                "",
            ]
        return [*lines, md_table(["variant", *finished], rows), ""]

    def _efficiency(self, grid: str, finished: dict[str, dict[str, list[Run]]], variants: list[str]) -> list[str]:
        """Sample-efficiency ratio against the grid's ``efficiency_target`` (``grid/variant``), per task."""
        target_label = self.grids[grid].get("efficiency_target")
        if not target_label:
            return []
        other, target_variant = str(target_label).split("/", 1)
        reference = self.finished(other) if other in self.grids else {}
        lines = [f"### Sample efficiency against `{target_label}` at the end of its budget", ""]
        rows: list[list[str]] = []
        targets: list[str] = []
        cells: dict[tuple[str, str], str] = {}
        for env_id, by_variant in finished.items():
            ref_runs = [r for r in reference.get(env_id, {}).get(target_variant, []) if not r.evals.empty]
            if not ref_runs:
                continue
            budget = float(ref_runs[0].spec["n_timesteps"])
            target = efficiency.target_return([r.evals["mean_return"].to_numpy() for r in ref_runs])
            # Where the reference's own untrained policy already scores the target, the ratio cannot measure learning.
            start = float(efficiency.iqm(np.array([r.evals["mean_return"].iloc[0] for r in ref_runs])))
            below_start = f"; below its own step-0 evaluation, IQM {start:.0f}" if target <= start else ""
            targets.append(f"{env_id} {target:.0f} ({len(ref_runs)} seeds, {budget / 1000:g}k steps{below_start})")
            for variant, runs in by_variant.items():
                matrix = _curve_matrix(runs, "timesteps", "mean_return", lambda r: r.evals)
                if matrix is None:
                    continue
                steps, returns = matrix
                point, low, high, reached = efficiency.efficiency_ratio(steps, returns, target, budget, reps=self.reps)
                minutes = [
                    efficiency.minutes_to_target(
                        r.evals["timesteps"].to_numpy(),
                        r.evals["mean_return"].to_numpy(),
                        r.evals["wall_s"].to_numpy(),
                        target,
                    )
                    for r in runs
                    if "wall_s" in r.evals
                ]
                hit = [m for m in minutes if m is not None]
                if reached is None:
                    when = f"not within {_steps(float(steps[-1]))}"
                elif reached == 0:
                    when = "at step 0: the untrained policy's evaluation is at or above the target"
                else:
                    when = f"at {_steps(reached)}"
                wall = f"; {len(hit)}/{len(runs)} seeds, median {np.median(hit):.0f} min" if hit else f"; 0/{len(runs)} seeds"
                cells[(env_id, variant)] = f"{point:.2f} [{low:.2f}, {high:.2f}] ({when}{wall})"
        if not cells:
            return []
        envs = [e for e in finished if any(k[0] == e for k in cells)]
        rows = [[v, *(cells.get((e, v), "not run") for e in envs)] for v in variants]
        lines += [f"Targets: {'; '.join(targets)}.", "", md_table(["variant", *envs], rows), ""]
        return lines

    def _threshold_and_wallclock(self, finished: dict[str, dict[str, list[Run]]], variants: list[str]) -> list[str]:
        envs = [e for e in finished if task_of(e) in THRESHOLDS]
        rows, wall_rows = [], []
        # Steps/s depend on the CPU, and a grid grows across machines: with more than one CPU, each cell
        # says which CPUs its runs used, so that no one compares speeds across machines unawares.
        cpus = {r.path: run_cpus(r) for by_variant in finished.values() for rs in by_variant.values() for r in rs}
        labels = sorted({c for cs in cpus.values() for c in cs}, key=lambda c: (c == CPU_NOT_RECORDED, c))
        letter = {c: "?" if c == CPU_NOT_RECORDED else chr(ord("A") + i) for i, c in enumerate(labels)}
        for variant in variants:
            row, wall_row = [variant], [variant]
            for env_id in finished:
                runs = finished[env_id].get(variant, [])
                if not runs:
                    if env_id in envs:
                        row.append("not run")
                    wall_row.append("not run")
                    continue
                hits = [run_time_to_threshold(r, self.source) for r in runs]
                sps = float(np.median([r.done["steps_per_s"] for r in runs if r.done]))
                minutes = float(np.median([r.done["train_wall_s"] for r in runs if r.done])) / 60
                reached = [w for t, w in hits if t is not None and w is not None]
                to_thr = f"{np.median(reached) / 60:.1f} ({len(reached)}/{len(runs)})" if reached else "/"
                on = ""
                if len(labels) > 1:
                    used = {c for r in runs for c in cpus[r.path]}
                    on = f", CPU {'+'.join(letter[c] for c in labels if c in used)}"
                if env_id in envs:
                    s = summarize_times([t for t, _ in hits])
                    row.append(f"{fmt_k(s['median'])} [{fmt_k(s['q25'])}, {fmt_k(s['q75'])}] ({s['n_reached']}/{s['n']})")
                    wall_row.append(f"{sps:.0f} steps/s, {minutes:.0f} min, to threshold {to_thr}{on}")
                else:
                    wall_row.append(f"{sps:.0f} steps/s, {minutes:.0f} min{on}")
            rows.append(row)
            wall_rows.append(wall_row)
        lines = []
        if envs:
            lines += [
                "### Timesteps to threshold (thousands): median [IQR] (reached/seeds)",
                "",
                md_table(["variant", *envs], rows),
                "",
            ]
        lines += [
            "### Wall clock (one CPU thread per run): median steps/s, median training minutes, "
            "median minutes to threshold (reached/seeds); evaluation and checkpoint time excluded",
            "",
            md_table(["variant", *finished], wall_rows),
            "",
            cpu_legend(labels, letter, list(cpus.values())),
            "",
        ]
        return lines

    def _per_seed(self, finished: dict[str, dict[str, list[Run]]], variants: list[str]) -> list[str]:
        rows = []
        for env_id, by_variant in finished.items():
            for variant in variants:
                for run in by_variant.get(variant, []):
                    t, _ = run_time_to_threshold(run, self.source)
                    fr = final_return(run)
                    d = update_diagnostics(run)
                    rows.append(
                        [
                            env_id,
                            variant,
                            run.spec["seed"],
                            _steps_cell(run),
                            _num(fr, ".1f"),
                            fmt_k(t) if task_of(env_id) in THRESHOLDS else "",
                            _num(d["kl_early"], ".3f"),
                            _num(d["kl_late"], ".3f"),
                            _num(d["ess_low_late"], ".0%"),
                            _num(d["weight_max_late"], ".0f"),
                            _num(d["final_std"], ".2f"),
                        ]
                    )
        if not rows:
            return ["### Every seed", "", "No finished runs.", ""]
        header = [
            "env",
            "variant",
            "seed",
            "steps",
            "final return",
            "k steps to threshold",
            f"median KL, first {EARLY_PHASE:.0%}",
            f"median KL, last {1 - LATE_PHASE:.0%}",
            f"ESS < 0.5, last {1 - LATE_PHASE:.0%}",
            f"largest weight, last {1 - LATE_PHASE:.0%}",
            "final std",
        ]
        legend = (
            "Per-update diagnostics from each run's `updates.csv`, by share of the budget: the median "
            "KL(pi_old || pi_new) per update, the share of updates whose ESS of the behaviour weights is under 0.5, "
            "the largest single weight pi_old/mu (both after `weight_cap`, where a variant sets one), "
            "and the policy std at the last update (mean over action dimensions). "
            "An empty cell: the run has no such column (PPO has no behaviour weights) or no update in that phase."
        )
        return ["### Every seed", "", legend, "", md_table(header, rows), ""]

    def _figures(self, grid: str, finished: dict[str, dict[str, list[Run]]]) -> list[str]:
        lines = ["### Figures", ""]
        specs = [
            ("curves", "mean_return", lambda r: r.evals, "evaluation return", False, 1, True),
            ("kl", "kl_pi_old_pi_new", lambda r: r.updates, "KL(pi_old || pi_new) per update", True, 10, False),
            ("ess", "ess", lambda r: r.updates, "ESS of the behaviour weights", False, 10, False),
        ]
        variants = {v for by in finished.values() for v in by}
        if {"offppo", "ppo"} <= variants:
            pair: dict[str, dict[str, list[Run]]] = {
                e: {v: by[v] for v in ("offppo", "ppo") if v in by} for e, by in finished.items()
            }
            specs_pair = [("curves_offppo_vs_ppo", "mean_return", lambda r: r.evals, "evaluation return", False, 1, True)]
        else:
            pair, specs_pair = {}, []
        for data, todo in ((finished, specs), (pair, specs_pair)):
            for name, y, frame, ylabel, logy, smooth, thr in todo:
                path = self.fig_dir / f"{grid}_{name}.png"
                if plot_panels(data, y, frame, ylabel, path, self.reps, logy=logy, smooth=smooth, thresholds=thr):
                    rel = path.relative_to(self.out.parent)
                    lines += [f"![{grid} {name}]({rel})", "", f"`{rel}`: {ylabel}, mean and 95% CI over seeds.", ""]
                else:
                    lines += [f"`{grid}_{name}`: no data yet (not run).", ""]
        return lines


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.report", description=__doc__.split("\n\n")[0])
    parser.add_argument("--results", type=Path, default=DEFAULT_RESULTS, help="results root (default: %(default)s)")
    parser.add_argument("--out", type=Path, default=None, help="Markdown file (default: <results>/REPORT.md)")
    parser.add_argument("--threshold-source", choices=("eval", "train"), default="eval")
    parser.add_argument("--reps", type=int, default=2000, help="bootstrap replications")
    args = parser.parse_args(argv)
    if not args.results.is_dir():
        # A mistyped --results would otherwise write a report of nothing (and create the folder to hold it).
        parser.error(f"--results {args.results} is not a folder; give the results root the runner wrote to")
    out = args.out or args.results / "REPORT.md"
    command = shlex.join(["python", "-m", "benchmarks.report", *(sys.argv[1:] if argv is None else argv)])
    builder = ReportBuilder(args.results, out, args.threshold_source, args.reps, command)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out, builder.build())
    print(f"wrote {out} ({len(builder.runs)} run folders, {sum(r.status == 'done' for r in builder.runs)} finished)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
