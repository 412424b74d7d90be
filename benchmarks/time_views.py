"""Return against environment steps and against wall-clock minutes, what to pick within a budget, and the
published returns beside ours (issue 40): the report's section "Return against wall-clock time".

- **Algorithms** (:data:`ALGORITHMS`): the recommended OffPolicyPPO (``reuse_confirm/offppo_reuse``), OffPolicyPPO
  on rl-zoo3's PPO (``zoo_confirm/offppo_zoo_passes``, ``from_ppo_hyperparams``' defaults since 0.5), PPO at the
  paper's settings (``main/ppo``), rl-zoo3's tuned PPO (``zoo_confirm/ppo_zoo``), SAC and TD3 (``main/sac``,
  ``main/td3``); finished runs of every seed on disk. One whose grid has no finished runs yet reads "not run" and
  has no curve.
- **Curves**: the mean over seeds of the evaluation return (``evals.csv``), with a 95% bootstrap band (rliable, as the
  report's other curves), interpolated on a common grid up to the shortest run. Against environment steps every
  finished run counts. Against minutes the x axis is ``evals.csv``'s ``wall_s``: the training clock, evaluation and
  checkpoints excluded. One curve per algorithm and CPU (:func:`clock_cpu`): runs on different CPU models are not
  averaged, and a run resumed on another CPU, or one with an attempt whose CPU ``meta.json`` does not record, has
  no single CPU's clock and is left off the time axis (the section counts them).
- **Within a budget** (:func:`within_budget`): per run, the return of its last evaluation at or before the budget, as
  a user who stops then has it. A step budget admits an evaluation up to half an evaluation interval past it (a PPO
  rollout of 2048 steps puts the evaluation "at 100k" at 100,352), as ``run_data.cut_to_budget`` does. A run whose
  training ends before the budget has no value there; a diverged run keeps its last evaluation from the divergence on
  (as the report counts it elsewhere), up to its planned steps and at any number of minutes.
- **A cell** of the "what to pick" table: the IQM over seeds (rliable's, with its 95% stratified-bootstrap interval)
  of the runs' values within the budget. Where a run's training ends before the budget it counts with its last
  evaluation, what a user whose run is over has then, and the cell reads "≥ ..., runs end at ...": a lower bound.
  Minutes: the runs on the one CPU with the most finished runs of that algorithm on that task (ties: by the
  CPU's name), named in the cell. The largest IQM in each column (per task) is in bold.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Collection, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import pandas as pd

from benchmarks.run_data import CPU_NOT_RECORDED, Run, diverged_at, run_cpus
from benchmarks.stats import TASKS, _curve_matrix, _mean_ci, final_return, iqm_with_ci, task_of
from benchmarks.tables import md_table

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure


@dataclasses.dataclass(frozen=True)
class Algorithm:
    """One line of the views: a grid's variant under the name a user knows it by."""

    name: str
    family: str  # "OffPolicyPPO", "PPO", "SAC" or "TD3": the published rows sit under the family's last row
    grid: str
    variant: str

    @property
    def source(self) -> str:
        return f"{self.grid}/{self.variant}"


ALGORITHMS: tuple[Algorithm, ...] = (
    Algorithm("OffPolicyPPO (recommended)", "OffPolicyPPO", "reuse_confirm", "offppo_reuse"),
    Algorithm("OffPolicyPPO on rl-zoo3's PPO", "OffPolicyPPO", "zoo_confirm", "offppo_zoo_passes"),
    Algorithm("PPO (paper's settings)", "PPO", "main", "ppo"),
    Algorithm("PPO (rl-zoo3 tuned)", "PPO", "zoo_confirm", "ppo_zoo"),
    Algorithm("SAC", "SAC", "main", "sac"),
    Algorithm("TD3", "TD3", "main", "td3"),
)
#: The budgets of the "what to pick" table: environment steps, and minutes of one CPU core's training clock.
STEP_BUDGETS: tuple[int, ...] = (100_000, 300_000, 1_000_000)
MINUTE_BUDGETS: tuple[int, ...] = (5, 15, 60)


class External(NamedTuple):
    """Published final returns by task: not our measurements."""

    family: str  # which of our algorithms it sits beside: "PPO", "SAC" or "TD3"
    source: str  # who published it, with the version, seeds and statistic
    returns: dict[str, float]


_ZOO = "rl-baselines3-zoo `benchmark.md` (MuJoCo v3, 1 run, 1M steps, the final agent's deterministic evaluation)"
_CLEANRL = "CleanRL `ppo_continuous_action` (MuJoCo v4, 3 seeds, 1M steps, training episodic return, mean over seeds)"
_ZOO_TASKS = ("HalfCheetah", "Hopper", "Walker2d", "Ant", "Swimmer")
#: Published 1M-step returns to place ours against, as the projects' pages give them:
#: https://github.com/DLR-RM/rl-baselines3-zoo/blob/master/benchmark.md (one run per
#: algorithm and env, MuJoCo v3 envs) and https://docs.cleanrl.dev/rl-algorithms/ppo/#ppo_continuous_actionpy
#: (v4 envs, 3 seeds; it lists no Ant or Swimmer result).
EXTERNAL_FINAL_RETURNS: tuple[External, ...] = (
    External("PPO", _ZOO, dict(zip(_ZOO_TASKS, (5819, 2410, 3479, 1327, 282), strict=True))),
    External("PPO", _CLEANRL, {"HalfCheetah": 1443, "Walker2d": 2288, "Hopper": 2383}),
    External("SAC", _ZOO, dict(zip(_ZOO_TASKS, (9535, 2326, 3863, 4616, 346), strict=True))),
    External("TD3", _ZOO, dict(zip(_ZOO_TASKS, (9656, 3606, 4718, 5813, 359), strict=True))),
)

#: algorithm name -> env id -> finished runs.
Collected = dict[str, dict[str, list[Run]]]


def collect(finished_of: Callable[[str], dict[str, dict[str, list[Run]]]], grids: Collection[str]) -> Collected:
    """The finished runs of every algorithm, from ``finished_of(grid)`` (env -> variant -> runs) for the ``grids``
    that exist; an algorithm of a grid that does not exist yet has none."""
    out: Collected = {a.name: {} for a in ALGORITHMS}
    for algo in ALGORITHMS:
        if algo.grid not in grids:
            continue
        for env_id, by_variant in finished_of(algo.grid).items():
            if by_variant.get(algo.variant):
                out[algo.name][env_id] = list(by_variant[algo.variant])
    return out


def tasks_of(collected: Collected) -> list[str]:
    """The env ids with a finished run of any algorithm, in :data:`stats.TASKS` order (others after, by name)."""
    envs = {e for by_env in collected.values() for e in by_env}
    rank = {t: i for i, t in enumerate(TASKS)}
    return sorted(envs, key=lambda e: (rank.get(task_of(e), len(rank)), e))


def clock_cpu(run: Run) -> str | None:
    """The CPU whose clock the run's ``wall_s`` is (``run_data.run_cpus``: model and torch's SIMD level), or None
    where its steps come from attempts on more than one CPU or from an attempt whose CPU is not recorded."""
    cpus = set(run_cpus(run))
    return None if len(cpus) != 1 or CPU_NOT_RECORDED in cpus else cpus.pop()


def cpu_letters(collected: Collected) -> dict[str, str]:
    """A letter per CPU that a run's clock comes from, in the order of the names."""
    cpus = sorted({c for by_env in collected.values() for rs in by_env.values() for r in rs if (c := clock_cpu(r))})
    return {cpu: chr(ord("A") + i) for i, cpu in enumerate(cpus)}


def by_cpu(runs: Sequence[Run]) -> dict[str, list[Run]]:
    """The runs with one CPU's clock, by CPU, the CPU with most runs first (ties: by name)."""
    groups: dict[str, list[Run]] = {}
    for run in runs:
        if (cpu := clock_cpu(run)) is not None:
            groups.setdefault(cpu, []).append(run)
    return dict(sorted(groups.items(), key=lambda kv: (-len(kv[1]), kv[0])))


# -- within a budget ---------------------------------------------------------------------------------------------


def _minutes(run: Run) -> pd.DataFrame:
    return run.evals.assign(minutes=run.evals["wall_s"] / 60)


def run_end(run: Run, axis: str) -> float:
    """Where the run's training ends: its environment steps, or its training clock in minutes."""
    done = run.done or {}
    if axis == "steps":
        return float(done.get("num_timesteps", run.timesteps))
    wall = done.get("train_wall_s")
    return float(wall) / 60 if wall is not None else float(run.evals["wall_s"].iloc[-1]) / 60


def within_budget(run: Run, axis: str, budget: float) -> float | None:
    """The return of the run's last evaluation at or before ``budget`` (``axis`` "steps": environment steps, up to
    half an evaluation interval past it; "minutes": training clock); None where its training ends before the budget.
    A diverged run keeps its last evaluation from the divergence on (up to its planned steps, at any minutes)."""
    slack = float(run.spec.get("eval_freq", 0)) / 2 if axis == "steps" else 0.0
    if diverged_at(run) is not None:
        reaches = axis == "minutes" or float(run.spec["n_timesteps"]) + slack >= budget
    else:
        reaches = run_end(run, axis) + slack >= budget
    evals = run.evals if axis == "steps" else _minutes(run)
    x = evals["timesteps" if axis == "steps" else "minutes"].to_numpy(dtype=float)
    before = np.flatnonzero(x <= budget + slack)
    if not reaches or len(before) == 0:
        return None
    return float(evals["mean_return"].iloc[before[-1]])


class Cell(NamedTuple):
    """One cell of the "what to pick" table: the IQM (None: no run) and its text, unbolded. ``lower_bound``: some run's
    training ends before the budget, so the IQM is of what the runs have when they end, which the budget exceeds."""

    iqm: float | None
    text: str
    lower_bound: bool = False


def _span(values: Sequence[float], axis: str) -> str:
    """The range of run ends, "300k" or "12-20 min"."""
    scale, unit = (1000, "k") if axis == "steps" else (1, " min")
    lo, hi = f"{min(values) / scale:.0f}", f"{max(values) / scale:.0f}"
    return (lo if lo == hi else f"{lo}-{hi}") + unit


def _fmt_steps(steps: float) -> str:
    """Steps as "300k", or as "1M" from a million on ("1.5M")."""
    return f"{steps / 1e6:g}M" if steps >= 1e6 else f"{steps / 1000:.0f}k"


def budget_cell(runs: Sequence[Run], axis: str, budget: float, reps: int, cpu_letter: str | None = None) -> Cell:
    """IQM [95% CI] over ``runs`` of their return within the budget. Where a run's training ends before it, the run
    counts with its last evaluation (what a user whose run is over has at the budget) and the cell is a lower bound,
    "≥", that says where the runs end."""
    if not runs:
        return Cell(None, "not run")
    within = [within_budget(r, axis, budget) for r in runs]
    values = [final_return(r) if v is None else v for r, v in zip(runs, within, strict=True)]
    lower_bound = any(v is None for v in within)
    iqm, lo, hi = iqm_with_ci({"runs": np.array(values, dtype=float)[:, None]}, reps)["runs"]
    ci = f"[{lo:.0f}, {hi:.0f}]" if len(values) >= 2 else "(no CI)"
    on = f", CPU {cpu_letter}" if cpu_letter else ""
    if lower_bound:
        ends = _span([run_end(r, axis) for r in runs], axis)
        return Cell(iqm, f"≥ {iqm:.0f} {ci} n={len(values)}{on}, runs end at {ends}", lower_bound=True)
    return Cell(iqm, f"{iqm:.0f} {ci} n={len(values)}{on}")


def budget_columns() -> list[tuple[str, str, float]]:
    """(header, axis, budget) of the table's columns."""
    steps = [(f"{_fmt_steps(b)} steps", "steps", float(b)) for b in STEP_BUDGETS]
    return steps + [(f"{b} min", "minutes", float(b)) for b in MINUTE_BUDGETS]


def budget_cells(by_algo: dict[str, list[Run]], reps: int, letters: dict[str, str]) -> dict[str, list[Cell]]:
    """Algorithm name -> its cells in :func:`budget_columns` order, for one task."""
    out = {}
    for name, runs in by_algo.items():
        groups = by_cpu(runs)
        cpu, clocked = next(iter(groups.items()), (None, []))
        cells = []
        for _, axis, budget in budget_columns():
            if axis == "steps":
                cells.append(budget_cell(runs, axis, budget, reps))
            elif runs and not clocked:
                cells.append(Cell(None, "no run with one recorded CPU"))
            else:
                cells.append(budget_cell(clocked, axis, budget, reps, letters.get(cpu) if cpu else None))
        out[name] = cells
    return out


def column_best(cells: dict[str, list[Cell]], column: int) -> float | None:
    """The largest IQM in one column; None if no cell has one."""
    values = [iqm for c in cells.values() if (iqm := c[column].iqm) is not None]
    return max(values) if values else None


def mark_best(cells: dict[str, list[Cell]]) -> dict[str, list[str]]:
    """The cells' texts with the largest IQM of each column in bold (every one of a tie)."""
    best = [column_best(cells, j) for j in range(len(budget_columns()))]
    return {
        name: [f"**{c.text}**" if c.iqm is not None and c.iqm == best[j] else c.text for j, c in enumerate(row)]
        for name, row in cells.items()
    }


def pick_tables(
    collected: Collected, reps: int, letters: dict[str, str]
) -> tuple[list[str], dict[str, dict[str, list[Cell]]]]:
    """The "what to pick" table of each task (Markdown lines), and its cells by task."""
    header = ["algorithm (runs)", *(h for h, _, _ in budget_columns())]
    lines: list[str] = []
    by_task = {}
    for env_id in tasks_of(collected):
        cells = budget_cells({a.name: collected[a.name].get(env_id, []) for a in ALGORITHMS}, reps, letters)
        by_task[env_id] = cells
        texts = mark_best(cells)
        rows = [[f"{a.name} (`{a.source}`)", *texts[a.name]] for a in ALGORITHMS]
        lines += [f"#### {env_id}", "", md_table(header, rows), ""]
    return lines, by_task


def summary_table(by_task: dict[str, dict[str, list[Cell]]]) -> str:
    """Per task and budget, the algorithm with the largest IQM and that IQM: the table's short version."""
    rows = []
    for env_id, cells in by_task.items():
        row = [env_id]
        for j in range(len(budget_columns())):
            best = column_best(cells, j)
            winners = [name for name, c in cells.items() if best is not None and c[j].iqm == best]
            bound = "≥ " if any(cells[name][j].lower_bound for name in winners) else ""
            row.append(f"{' = '.join(winners)} ({bound}{best:.0f})" if best is not None else "no runs")
        rows.append(row)
    return md_table(["task", *(h for h, _, _ in budget_columns())], rows)


# -- final returns beside the published ones ---------------------------------------------------------------------


def external_table(collected: Collected, reps: int) -> str:
    """Our final returns (IQM [95% CI] over seeds, at each algorithm's own budget) with the published ones
    (:data:`EXTERNAL_FINAL_RETURNS`) under the algorithm they belong to."""
    envs = tasks_of(collected) or [f"{t}-v4" for t in _ZOO_TASKS]
    rows = []
    for algo in ALGORITHMS:
        row = [f"ours: {algo.name} (`{algo.source}`)"]
        for env_id in envs:
            runs = collected[algo.name].get(env_id, [])
            values = [v for v in (final_return(r) for r in runs) if v is not None]
            if not values:
                row.append("not run")
                continue
            iqm, lo, hi = iqm_with_ci({"f": np.array(values, dtype=float)[:, None]}, reps)["f"]
            ci = f"[{lo:.0f}, {hi:.0f}]" if len(values) >= 2 else "(no CI)"
            row.append(f"{iqm:.0f} {ci} n={len(values)} at {_fmt_steps(float(runs[0].spec['n_timesteps']))}")
        rows.append(row)
        following = ALGORITHMS[ALGORITHMS.index(algo) + 1 :]
        if not following or following[0].family != algo.family:
            rows += [
                [f"external: {ext.family}, {ext.source}", *(_ext_cell(ext, task_of(e)) for e in envs)]
                for ext in EXTERNAL_FINAL_RETURNS
                if ext.family == algo.family
            ]
    return md_table(["final return", *envs], rows)


def _ext_cell(ext: External, task: str) -> str:
    return f"{ext.returns[task]:.0f}" if task in ext.returns else "not published"


# -- figures -----------------------------------------------------------------------------------------------------

AXIS_LABELS = {"steps": "environment steps", "minutes": "training wall-clock minutes (one CPU core)"}
RETURN_LABEL = "evaluation return"
_LINESTYLES = ("-", "--", ":", "-.")


class Curve(NamedTuple):
    label: str
    colour: int  # index of the algorithm in ALGORITHMS: its colour in every panel and figure
    linestyle: str
    x: np.ndarray
    mean: np.ndarray
    low: np.ndarray
    high: np.ndarray


def curves(collected: Collected, env_id: str, axis: str, reps: int, letters: dict[str, str]) -> list[Curve]:
    """One task's curves: per algorithm against steps; per algorithm and CPU against minutes."""
    out = []
    for i, algo in enumerate(ALGORITHMS):
        runs = collected[algo.name].get(env_id, [])
        if axis == "steps":
            groups: list[tuple[str, list[Run], str]] = [(algo.name, runs, "-")] if runs else []
        else:
            groups = [
                (f"{algo.name}, CPU {letters[cpu]}", rs, _LINESTYLES[(ord(letters[cpu]) - ord("A")) % len(_LINESTYLES)])
                for cpu, rs in by_cpu(runs).items()
            ]
        for label, rs, style in groups:
            frame = (lambda r: r.evals) if axis == "steps" else _minutes
            matrix = _curve_matrix(rs, "timesteps" if axis == "steps" else "minutes", "mean_return", frame)
            if matrix is None:
                continue
            grid, values = matrix
            mean, low, high = _mean_ci(values, reps)
            out.append(Curve(f"{label} (n={values.shape[0]})", i, style, grid, mean, low, high))
    return out


def _draw(ax: Axes, env_id: str, panel: list[Curve], axis: str, palette: Sequence[str]) -> None:
    from matplotlib.ticker import FuncFormatter

    for c in panel:
        colour = palette[c.colour % len(palette)]
        ax.plot(c.x, c.mean, label=c.label, color=colour, linestyle=c.linestyle)
        ax.fill_between(c.x, c.low, c.high, alpha=0.2, color=colour)
    x_max = max(float(c.x[-1]) for c in panel)
    for budget in STEP_BUDGETS if axis == "steps" else MINUTE_BUDGETS:
        if budget <= x_max:
            ax.axvline(budget, color="grey", linestyle=":", linewidth=0.8)
    if axis == "steps":
        ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x / 1000:g}k"))
    ax.set_title(env_id)
    ax.set_xlabel(AXIS_LABELS[axis])
    ax.set_ylabel(RETURN_LABEL)
    ax.legend(fontsize=7)


#: axis ("steps", "minutes") -> (env id, its curves) of each task with a curve on that axis.
Views = dict[str, list[tuple[str, list[Curve]]]]


def views(collected: Collected, reps: int) -> Views:
    """Every task's curves on both axes, computed once for all the figures that show them."""
    letters = cpu_letters(collected)
    out: Views = {}
    for axis in AXIS_LABELS:
        out[axis] = [(e, p) for e in tasks_of(collected) if (p := curves(collected, e, axis, reps, letters))]
    return out


def figure(views: Views, axes_kinds: Sequence[str], letters: dict[str, str], cols: int | None = None) -> Figure | None:
    """A figure with one row of panels (one per task) per axis in ``axes_kinds`` ("steps", "minutes"), wrapped
    into rows of ``cols`` panels where given; None if there is nothing to plot. Where a panel is against minutes,
    the ``letters`` of the CPUs are named under the panels."""
    import matplotlib
    from matplotlib.figure import Figure

    rows_of_panels = [[(e, axis, p) for e, p in views[axis]] for axis in axes_kinds if views[axis]]
    if not rows_of_panels:
        return None
    width = cols or max(len(p) for p in rows_of_panels)
    grid_rows = [row[i : i + width] for row in rows_of_panels for i in range(0, len(row), width)]
    height = 3.6 * len(grid_rows) + 0.4  # inches; the last 0.4 for the CPU key
    fig = Figure(figsize=(5 * width, height))
    axes = fig.subplots(len(grid_rows), width, squeeze=False)
    palette = matplotlib.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax_row, panels in zip(axes, grid_rows, strict=True):
        for ax, (env_id, axis, panel) in zip(ax_row, panels, strict=False):
            _draw(ax, env_id, panel, axis, palette)
        for ax in ax_row[len(panels) :]:
            ax.axis("off")
    if "minutes" in axes_kinds and letters:
        fig.text(0.01, 0.01, cpu_key(letters), fontsize=8)
    fig.tight_layout(rect=(0, 0.4 / height, 1, 1))
    return fig


def cpu_key(letters: dict[str, str]) -> str:
    return "Minutes on the CPU named by its letter: " + "; ".join(f"CPU {x} = {cpu}" for cpu, x in letters.items()) + "."


def save(fig: Figure, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.stem + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    tmp.replace(path)


FIGURES = {"steps": ("steps",), "minutes": ("minutes",), "overview": ("steps", "minutes")}


def section(
    finished_of: Callable[[str], dict[str, dict[str, list[Run]]]],
    grids: Collection[str],
    fig_dir: Path,
    out_dir: Path,
    reps: int,
) -> list[str]:
    """The report's section "Return against wall-clock time" from the finished runs of :func:`collect`: figures
    (written to ``fig_dir``, linked relative to ``out_dir``), the "what to pick" tables, their short version and the
    final returns beside the published ones."""
    collected = collect(finished_of, grids)
    letters = cpu_letters(collected)
    lines = [
        "## Return against wall-clock time",
        "",
        "Which algorithm to pick depends on whether environment steps or minutes of CPU are scarce. Finished runs of "
        + ", ".join(f"{a.name} (`{a.source}`)" for a in ALGORITHMS)
        + ", every seed on disk.",
        "",
    ]
    missing = [f"`{a.source}`" for a in ALGORITHMS if not collected[a.name]]
    if missing:
        lines += [f"No finished runs yet (not run, no curve): {', '.join(missing)}.", ""]
    lines += [
        "Curves: mean over seeds of the evaluation return with a 95% bootstrap band, up to the shortest run. "
        "Minutes are the training clock (`evals.csv`'s `wall_s`: evaluation and checkpoints excluded), one run per "
        "CPU core; runs on different CPUs are separate curves (line style and letter), never averaged. Dotted "
        "vertical lines: the budgets of the table below.",
        "",
    ]
    off_clock = {
        a.name: sum(clock_cpu(r) is None for rs in collected[a.name].values() for r in rs)
        for a in ALGORITHMS
        if any(clock_cpu(r) is None for rs in collected[a.name].values() for r in rs)
    }
    if letters:
        lines += [cpu_key(letters), ""]
    if off_clock:
        lines += [
            "Left off the time axis and the minute columns (resumed on another CPU, or an attempt whose CPU "
            "`meta.json` does not record): "
            + "; ".join(f"{name} {n} run{'' if n == 1 else 's'}" for name, n in off_clock.items())
            + ".",
            "",
        ]
    curves_of = views(collected, reps)
    for name, kinds in FIGURES.items():
        fig = figure(curves_of, kinds, letters, cols=None if name == "overview" else 3)
        if fig is None:
            lines += [f"`time_views_{name}`: no data yet (not run).", ""]
            continue
        path = fig_dir / f"time_views_{name}.png"
        save(fig, path)
        rel = path.relative_to(out_dir)
        what = " and ".join(AXIS_LABELS[k] for k in kinds)
        lines += [f"![time views {name}]({rel})", "", f"`{rel}`: evaluation return against {what}.", ""]
    table_lines, by_task = pick_tables(collected, reps, letters)
    lines += [
        "### What to pick: evaluation return within a budget",
        "",
        "Per run, the return of its **last evaluation at or before the budget**, as a user who stops then has it "
        "(a step budget admits an evaluation up to half an evaluation interval past it: a PPO rollout puts the one "
        "'at 100k' at 100,352). A cell: the IQM over seeds with its 95% stratified-bootstrap interval (rliable) and "
        "the number of runs. '≥' where a run's training ends before the budget: such a run counts with its last "
        "evaluation, what its user has at the budget, so the cell is a lower bound, and it says where the runs end (a "
        "diverged run keeps its last evaluation). Minutes: one core's training clock, over the runs on the CPU with the most "
        "finished runs of that algorithm on that task (its letter in the cell; speeds differ between CPUs, so a "
        "minute column compares across letters only roughly). **Bold**: the largest IQM of the column.",
        "",
        *table_lines,
    ]
    if by_task:
        lines += [
            "### In short: the largest IQM within each budget",
            "",
            "'≥': the winner's runs end before the budget (a lower bound, above every other cell's value).",
            "",
            summary_table(by_task),
            "",
        ]
    lines += [
        "### Final returns beside published ones",
        "",
        "Ours: IQM [95% CI] over seeds of the last evaluation, at each algorithm's own budget (in the cell; "
        "the published rows are at 1M). External rows are from the projects' pages, not our runs: other versions of "
        "the envs, other seeds and statistics, as each row says.",
        "",
        external_table(collected, reps),
        "",
    ]
    return lines
