"""The grid runner's command line. Resumable grid runner: (variant x env x seed) training runs, one result folder each.

Usage::

    python -m benchmarks.runner benchmarks/grids/sanity.yml --jobs 2
    python -m benchmarks.runner benchmarks/grids/main.yml --jobs 2 --variants offppo,ppo --seeds 0-4
    python -m benchmarks.runner benchmarks/grids/main.yml --backend ray --ray-address auto

Every run writes into ``<results>/<grid>/<env>/<variant>/seed_<k>/``:

- ``spec.json``: the fully resolved run (algorithm, hyperparameters after overrides, budget, eval settings);
  re-running with a different spec for the same folder is refused instead of mixing two experiments.
- ``meta.json``: exact versions, git commit (``git_dirty``: the tree outside the results root differs from
  it), host, command line, and a log of every start/resume. A resume under other package versions than the
  attempt before it goes on, records them (``versions_changed``) and says so on stderr and in its status line.
- ``episodes.csv``: ``timesteps, return, length, wall_s`` of every finished training episode (Monitor).
- ``evals.csv``: periodic deterministic evaluations on a separate env (``mean_return`` ... ``returns``).
- ``updates.csv.gz``: per-update diagnostics: ``kl_pi_old_pi_new`` (exact KL between the policy before and
  after the update), ``ess``, weight quantiles, losses (the SB3 ``train/*`` keys); gzip, float32 values in their
  shortest digits (a run begun before issue 41 keeps its plain ``updates.csv``; :mod:`benchmarks.storage`).
- ``final_model.zip`` (and ``final_vecnormalize.pkl``): kept out of git outside the grids that
  ``benchmarks/results/.gitignore`` names.
- ``checkpoint/``: model, replay buffer, VecNormalize statistics, RNG state and ``state.json``.
- ``done.json``: written last; a run is finished if and only if this file exists.

All files are written to a temporary ``<name>.<random>.tmp`` and moved into place with ``os.replace``; the
checkpoint folder is built as ``checkpoint.tmp/`` and swapped in whole, ``state.json`` last. CSV rows past
the checkpoint are dropped on resume, so a killed run continues exactly from its last checkpoint
(``num_timesteps``, model, optimiser, replay buffer, normalisation statistics and RNG state); the episode in
progress at the checkpoint is abandoned (the env is reset on resume), so a resumed run is statistically, not
bitwise, the same.

Stopping: SIGINT/SIGTERM, ``--stop-after-minutes`` or a file ``<results>/STOP`` make every running job write a
checkpoint at its next update boundary and exit; the same command later continues them.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from benchmarks.backends import run_grid_local, run_grid_ray
from benchmarks.grid_spec import DEFAULT_RESULTS, RunSpec, check_filters, load_grid, parse_seeds
from benchmarks.provenance import command_line
from benchmarks.storage import run_status, save_grid_copy
from benchmarks.training import other_experiment


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.runner", description=__doc__.split("\n\n")[0])
    parser.add_argument("grids", nargs="+", type=Path, help="grid files, e.g. benchmarks/grids/sanity.yml")
    parser.add_argument("--results", type=Path, default=DEFAULT_RESULTS, help="results root (default: %(default)s)")
    parser.add_argument("--hyperparams-dir", type=Path, default=None, help="overrides the grids' hyperparams_dir")
    parser.add_argument("--jobs", "-j", type=int, default=1, help="parallel local jobs (one CPU each)")
    parser.add_argument("--backend", choices=("local", "ray"), default="local")
    parser.add_argument("--ray-address", default=None, help="ray.init address, e.g. 'auto' for a running cluster")
    parser.add_argument("--variants", default=None, help="comma-separated subset of the grid's variants")
    parser.add_argument("--envs", default=None, help="comma-separated subset of envs")
    parser.add_argument("--seeds", default=None, help="subset of seeds, e.g. '0-4' or '0,2'")
    parser.add_argument("--stop-after-minutes", type=float, default=None, help="checkpoint and stop all runs after this")
    parser.add_argument("--keep-checkpoints", action="store_true", help="keep checkpoint/ (model + replay) of done runs")
    parser.add_argument("--list", action="store_true", help="print the runs and their status, train nothing")
    args = parser.parse_args(argv)
    command = command_line(argv)
    if args.jobs < 1:
        parser.error(f"--jobs must be >= 1, got {args.jobs}")
    if args.stop_after_minutes is not None and not args.stop_after_minutes > 0:
        stop = args.stop_after_minutes
        parser.error(f"--stop-after-minutes must be > 0 (to stop runs now: a file <results>/STOP), got {stop}")

    specs: list[RunSpec] = []
    grids: list[tuple[dict[str, Any], Path]] = []
    try:
        envs = _names(args.envs)
        seeds = parse_seeds(args.seeds) if args.seeds else None
        for grid_path in args.grids:
            grid, grid_specs = load_grid(
                grid_path,
                hyperparams_dir=args.hyperparams_dir,
                variants=_names(args.variants),
                envs=envs,
                seeds=seeds,
                check_filter_values=False,  # checked below, against all the grids
            )
            grids.append((grid, grid_path))
            specs.extend(grid_specs)
        check_filters([grid for grid, _ in grids], envs, seeds)
    except (ValueError, OSError) as error:
        parser.error(str(error))
    if args.list:
        for spec in specs:
            status, steps = run_status(args.results / spec.run_dir)
            print(f"{status:8s} {steps:>9d}/{spec.n_timesteps:<9d} {spec.run_dir}")
        return 0
    stop_file = args.results / "STOP"
    if stop_file.exists():
        print(f"removing stale {stop_file}")
        stop_file.unlink()
    # Before anything is written (the grid's copy included, which the report reads): a folder whose spec.json is
    # another experiment (an edited grid or hyperparameter file) refuses the whole command, finished runs too.
    conflicts = [line for spec in specs if (line := other_experiment(spec, args.results))]
    if conflicts:
        print("\n".join(conflicts), file=sys.stderr)
        print(f"{len(conflicts)} run folders hold another experiment: nothing started", file=sys.stderr)
        return 1
    for grid, grid_path in grids:
        save_grid_copy(grid, grid_path, args.results)
    deadline = time.time() + 60 * args.stop_after_minutes if args.stop_after_minutes is not None else None
    if args.backend == "ray":
        statuses = run_grid_ray(specs, args.results, args.ray_address, deadline, args.keep_checkpoints, command)
    else:
        statuses = run_grid_local(specs, args.results, args.jobs, deadline, args.keep_checkpoints, command)
    failed = [s for s in statuses if "FAILED" in s]
    print(f"{len(statuses)} runs: {sum('done' in s for s in statuses)} done, {len(failed)} failed")
    return 1 if failed else 0


def _names(text: str | None) -> list[str] | None:
    """A comma-separated option (``--variants``, ``--envs``) as its names, spaces around them dropped."""
    return [name.strip() for name in text.split(",") if name.strip()] if text else None


if __name__ == "__main__":
    sys.exit(main())
