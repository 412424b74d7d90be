"""Adopt another grid's finished runs into a grid that specifies the same experiment, rather than run them twice.

A confirmation grid that takes a screen's candidate (issue 39: zoo_confirm after zoo_screen4-7) would otherwise
rerun, seed for seed, runs the screen has already made with the same spec. Training here is deterministic for a
given spec and seed (``tests/test_adopt_runs.py`` trains one twice, PPO and OffPolicyPPO under VecNormalize, and
compares every evaluation and update row), so the rerun would only repeat them. This copies such a run folder to
where the destination grid's runner and report look for it:

    python -m benchmarks.adopt_runs benchmarks/grids/zoo_confirm.yml VARIANT --source GRID/VARIANT \\
        [--envs ...] [--seeds 0 1 2] [--results benchmarks/results]

Every run is checked before anything is copied, and nothing is copied if one fails: the source has finished
and its result files still match the digests in its ``done.json``; its ``spec.json`` differs from the destination
variant's spec in nothing but the grid and variant names (and the provenance that
:func:`benchmarks.training.different_experiment_fields` ignores); the destination folder does not exist. The copy's
``spec.json`` names the destination grid and variant (so :func:`benchmarks.run_data.load_runs` counts it there),
its result files are the source's byte for byte, and ``adopted.json`` records the source folder and the command.
The source is not changed.
"""

from __future__ import annotations

import argparse
import shutil
from collections.abc import Sequence
from pathlib import Path

from benchmarks.grid_spec import load_grid, parse_grid_variant, run_dir_of
from benchmarks.provenance import command_line, utc_now
from benchmarks.storage import atomic_write_json, changed_result_files, read_json
from benchmarks.training import different_experiment_fields

#: The fields in which an adopted run's spec may differ from the source's: where it is filed, not what it is.
FILING_FIELDS = frozenset({"grid", "variant"})
#: Run state that is not a result (``benchmarks/results/.gitignore``): never copied.
NOT_COPIED = ("lock", "*.tmp", "STOP", "checkpoint", "checkpoint.old", "checkpoint.tmp")


def adopt(
    grid_path: Path,
    variant: str,
    source: tuple[str, str],
    results: Path,
    envs: Sequence[str] | None = None,
    seeds: Sequence[int] | None = None,
    command: str | None = None,
) -> list[str]:
    """Copy ``source`` (``(grid, variant)``)'s finished runs to ``variant`` of the grid at ``grid_path``, for the
    grid's envs and seeds (or ``envs`` and ``seeds``); return the destination folders, relative to ``results``."""
    _, specs = load_grid(grid_path, variants=[variant], envs=envs, seeds=seeds)
    if not specs:
        raise ValueError(f"variant: {grid_path} has no runs of {variant!r} for these envs and seeds")
    plan = []
    for spec in specs:
        src = results / run_dir_of(source[0], spec.env_id, source[1], spec.seed)
        dst = results / spec.run_dir
        if not (src / "done.json").exists():
            raise ValueError(f"source: {src} is not a finished run (no done.json)")
        changed = changed_result_files(src)
        if changed:
            raise ValueError(f"source: {src} changed after it finished ({', '.join(changed)}); restore it first")
        stored = read_json(src / "spec.json")
        diff = [f for f in different_experiment_fields(stored, spec.to_dict()) if f not in FILING_FIELDS]
        if diff:
            raise ValueError(f"source: {src} is another experiment than {variant!r} ({', '.join(diff)} differ)")
        if dst.exists():
            raise ValueError(f"{dst} exists; a run folder is never overwritten (move it away to adopt into it)")
        plan.append((src, dst, {**stored, "grid": spec.grid, "variant": spec.variant}))
    for src, dst, spec_dict in plan:
        tmp = dst.with_name(dst.name + ".tmp")  # ignored by git; renamed only when complete
        shutil.rmtree(tmp, ignore_errors=True)
        shutil.copytree(src, tmp, ignore=shutil.ignore_patterns(*NOT_COPIED))
        atomic_write_json(tmp / "spec.json", spec_dict)
        atomic_write_json(
            tmp / "adopted.json",
            {
                "from": src.relative_to(results).as_posix(),
                "source_grid": source[0],
                "source_variant": source[1],
                "adopted_at": utc_now(),
                "command": command or command_line(),
            },
        )
        tmp.rename(dst)
    return [dst.relative_to(results).as_posix() for _, dst, _ in plan]


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("grid", type=Path, help="the destination grid file")
    parser.add_argument("variant", help="the destination variant")
    parser.add_argument("--source", required=True, help="GRID/VARIANT whose finished runs are adopted")
    parser.add_argument("--results", type=Path, default=Path("benchmarks/results"))
    parser.add_argument("--envs", nargs="+")
    parser.add_argument("--seeds", nargs="+", type=int)
    args = parser.parse_args(argv)
    for path in adopt(args.grid, args.variant, parse_grid_variant(args.source, "source"), args.results, args.envs, args.seeds):
        print(f"adopted: {path}")


if __name__ == "__main__":
    main()
