"""Benchmark harness for sb3_offppo: a resumable grid runner and a report built from result folders alone.

``python -m benchmarks.runner GRID.yml`` trains every (variant, env, seed) of a grid and writes one folder per run
under ``benchmarks/results/``; ``python -m benchmarks.report`` turns those folders into Markdown and PNG figures.
See ``benchmarks/README.md``.
"""
