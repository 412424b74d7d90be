"""Backends that run a grid's runs: a local process pool (one CPU each) and Ray."""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import multiprocessing
import os
import signal
import traceback
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from benchmarks.grid_spec import RunSpec
from benchmarks.provenance import command_line, utc_now
from benchmarks.storage import RunBusyError, atomic_write_text, split_finished
from benchmarks.training import limit_threads, run_one


def run_grid_local(
    specs: Sequence[RunSpec],
    results_root: Path,
    jobs: int,
    deadline: float | None = None,
    keep_checkpoint: bool = False,
    command: str | None = None,
) -> list[str]:
    """Run specs ``jobs`` at a time, each in its own process with one torch thread; failures are reported, not fatal."""
    pending, statuses = split_finished(specs, results_root)
    _print(statuses)
    command = command or command_line()
    if jobs <= 1:
        for spec in pending:
            statuses.append(_guarded(run_one, spec, results_root, deadline, keep_checkpoint, command))
            print(statuses[-1], flush=True)
        return statuses
    limit_threads()  # inherited by the spawned workers' environment
    context = multiprocessing.get_context("spawn")
    with cf.ProcessPoolExecutor(max_workers=jobs, mp_context=context) as pool, _forward_sigterm(pool):
        futures = {
            pool.submit(run_one, s.to_dict(), str(results_root), deadline, keep_checkpoint, command): s for s in pending
        }
        reported: set[cf.Future[str]] = set()
        try:
            for future in cf.as_completed(futures):
                spec = futures[future]
                reported.add(future)
                try:
                    statuses.append(future.result())
                except Exception as exc:
                    statuses.append(_failure(spec, results_root, exc))
                print(statuses[-1], flush=True)
        except KeyboardInterrupt:
            # The workers got the same SIGINT (a terminal's goes to the process group; a SIGTERM to this process
            # alone is forwarded to them, _forward_sigterm) and are writing checkpoints; start nothing new.
            pool.shutdown(wait=True, cancel_futures=True)
            for future, spec in futures.items():  # the runs that were going: their "stopped at" lines
                if future.done() and not future.cancelled() and future not in reported:
                    try:
                        statuses.append(future.result())
                    except Exception as exc:
                        statuses.append(_failure(spec, results_root, exc))
                    print(statuses[-1], flush=True)
            statuses.append("interrupted: running jobs checkpointed, pending jobs not started")
            print(statuses[-1], flush=True)
    return statuses


@contextlib.contextmanager
def _forward_sigterm(pool: cf.ProcessPoolExecutor) -> Iterator[None]:
    """While the pool runs: a SIGTERM to this process (``kill PID``, a scheduler stopping a job's main process) is
    sent on to the pool's workers, each of which checkpoints its run at the next update boundary and exits
    (``run_one``'s handler), and here it stops the loop as Ctrl-C does. Without it this process died at once and
    its workers trained on, unstoppable but by a signal of their own."""

    def forward(signum: int, frame: Any) -> None:
        processes = getattr(pool, "_processes", None) or {}  # the executor's workers, by pid
        for process in list(processes.values()):
            with contextlib.suppress(OSError):
                os.kill(process.pid, signum)
        raise KeyboardInterrupt

    try:
        previous = signal.signal(signal.SIGTERM, forward)
    except ValueError:  # not the main thread (a caller's own thread): no handler to set
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _print(statuses: Sequence[str]) -> None:
    """The lines of the runs not started (already done, or FAILED: corrupted), as a started run's line is printed."""
    for line in statuses:
        print(line, flush=True)


def _guarded(fn: Callable[..., str], spec: RunSpec, results_root: Path, *args: Any) -> str:
    try:
        return fn(spec.to_dict(), str(results_root), *args)
    except Exception as exc:
        return _failure(spec, results_root, exc)


def _failure(spec: RunSpec, results_root: Path, exc: BaseException) -> str:
    if isinstance(exc, RunBusyError):  # Ray's task error is an instance of its cause too
        # No error.txt: the folder belongs to the process that holds the lock, and its run is fine.
        return f"{spec.run_dir}: busy, not started here ({exc})"
    run_dir = results_root / spec.run_dir
    text = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
    if run_dir.exists():
        atomic_write_text(run_dir / "error.txt", f"{utc_now()}\n{text}")
    return f"{spec.run_dir}: FAILED: {type(exc).__name__}: {exc}"


def run_grid_ray(
    specs: Sequence[RunSpec],
    results_root: Path,
    address: str | None,
    deadline: float | None = None,
    keep_checkpoint: bool = False,
    command: str | None = None,
) -> list[str]:
    """The same ``run_one`` as Ray tasks of one CPU each. ``results_root`` must be on a filesystem all nodes share."""
    import ray

    if address is None:
        # A local instance that ray.init starts runs its workers at nice 15 (the raylet's `worker_niceness`;
        # Ray's own job submission sets it to 0 the same way). Beside any other process on the machine the
        # training tasks, here the only work, would then get almost no CPU: a tiny CartPole run took 20x its
        # local time beside two trainings. A user's own setting, or a running cluster's, is left alone.
        os.environ.setdefault("RAY_worker_niceness", "0")
    ray.init(
        address=address,
        ignore_reinit_error=True,
        runtime_env={"env_vars": {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}},
    )
    remote_run = ray.remote(num_cpus=1, max_retries=2)(run_one)
    command = command or command_line()
    pending, statuses = split_finished(specs, results_root)
    _print(statuses)
    refs = {remote_run.remote(s.to_dict(), str(results_root), deadline, keep_checkpoint, command): s for s in pending}
    remaining = list(refs)
    while remaining:
        ready, remaining = ray.wait(remaining, num_returns=1)
        try:
            statuses.append(ray.get(ready[0]))
        except Exception as exc:  # RayTaskError wraps the run's exception
            statuses.append(_failure(refs[ready[0]], results_root, exc))
        print(statuses[-1], flush=True)
    return statuses
