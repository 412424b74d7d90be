"""Run storage: atomic files, result digests, checkpoint folders, run status and the run lock.

All files are written to a temporary ``<name>.<random>.tmp`` and moved into place with ``os.replace``; the
checkpoint folder is built as ``checkpoint.tmp/`` and swapped in whole, ``state.json`` last. ``done.json`` is
written last and records the SHA-256 of the result files, so a later change of one is detected.

The per-update CSV is ``updates.csv.gz`` since issue 41 (item 5): gzip without a timestamp (the same rows give the
same bytes), and float32 numbers in the shortest digits that read back as the same float32. A run begun before
keeps writing the plain ``updates.csv`` it began with; every reader takes either (:func:`csv_path`).
"""

from __future__ import annotations

import contextlib
import csv
import gzip
import hashlib
import io
import json
import math
import os
import shutil
import socket
import tempfile
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np

from benchmarks.grid_spec import RunSpec
from benchmarks.provenance import utc_now

# --------------------------------------------------------------------------------------------------------------
# Atomic files


# The process umask, read once (os.umask can only be read by setting it), for the mode of atomic writes.
_UMASK = os.umask(0o022)
os.umask(_UMASK)


@contextlib.contextmanager
def _atomic_open(path: Path, newline: str | None = None, binary: bool = False) -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path``; on a clean exit, sync it and move it onto ``path``.

    Readers see either the old file or the whole new one. The temporary name is unique per writer
    (``<name>.<random>.tmp``), so two processes writing the same file at once (two runner commands
    starting together both copy ``grid.yml``) cannot truncate or move each other's temporary file: the
    last ``os.replace`` wins with a complete file. On an error the temporary file is removed.
    """
    fd, tmp_name = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=".tmp")
    tmp = Path(tmp_name)
    try:
        with open(fd, "wb") if binary else open(fd, "w", newline=newline, encoding="utf-8") as f:
            os.fchmod(f.fileno(), 0o666 & ~_UMASK)  # mkstemp makes 0600; give the mode open() would give
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` so that readers see either the old file or the whole new one."""
    with _atomic_open(path) as f:
        f.write(text)


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that readers see either the old file or the whole new one."""
    with _atomic_open(path, binary=True) as f:
        f.write(data)


def atomic_write_json(path: Path, obj: Any) -> None:
    atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=True, default=_json_default) + "\n")


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


#: the run CSVs written compressed (``<name>.csv.gz``) by runs begun since issue 41; the others stay plain
COMPRESSED_CSVS = frozenset({"updates"})


def csv_path(run_dir: Path, name: str) -> Path:
    """The file of a run's CSV ``name`` (``episodes``, ``evals``, ``updates``): ``<name>.csv`` if the run has one
    (every CSV of a run begun before issue 41; ``episodes`` and ``evals`` always), else ``<name>.csv.gz`` for the
    compressed ones. The runner writes to the same file, so a run keeps one form from its first to its last row."""
    plain = run_dir / f"{name}.csv"
    return run_dir / f"{name}.csv.gz" if name in COMPRESSED_CSVS and not plain.exists() else plain


def float32_digits(value: Any) -> Any:
    """A CSV cell for ``value``: a float that is exactly a float32 (torch's losses and statistics) as the shortest
    digits that read back as the same float32 (``csv`` writes a float's 17-digit ``repr``), anything else as it is.
    Lossless for the float32; read back, the float64 is the one of those digits."""
    if isinstance(value, float) and math.isfinite(value):
        single = np.float32(value)
        if float(single) == value:
            return str(single)
    return value


def write_csv_atomic(path: Path, rows: Sequence[dict[str, Any]], first_columns: Sequence[str] = ("timesteps",)) -> None:
    """Rewrite a whole CSV atomically; columns are the union of the rows' keys, ``first_columns`` first. A path
    ending in ``.gz`` is written compressed (no timestamp: the same rows give the same bytes) with
    :func:`float32_digits`."""
    columns = [c for c in first_columns if any(c in r for r in rows)] or list(first_columns)
    for row in rows:
        columns.extend(k for k in row if k not in columns)
    if path.suffix == ".gz":
        text = io.StringIO(newline="")
        writer = csv.DictWriter(text, fieldnames=columns)
        writer.writeheader()
        writer.writerows({k: float32_digits(v) for k, v in row.items()} for row in rows)
        atomic_write_bytes(path, gzip.compress(text.getvalue().encode("utf-8"), mtime=0))
        return
    with _atomic_open(path, newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns)
        writer.writeheader()
        writer.writerows(rows)


def _open_csv(path: Path) -> IO[str]:
    """A CSV file opened for reading, plain or ``.gz``."""
    if path.suffix == ".gz":
        return gzip.open(path, "rt", newline="", encoding="utf-8")
    return open(path, newline="", encoding="utf-8")


def read_csv_rows(path: Path) -> list[dict[str, Any]]:
    """Read a CSV written by :func:`write_csv_atomic` (plain or ``.gz``); numbers come back as int/float, empty
    cells are dropped."""
    if not path.exists():
        return []
    rows: list[dict[str, Any]] = []
    with _open_csv(path) as f:
        for raw in csv.DictReader(f):
            rows.append({k: _parse_cell(v) for k, v in raw.items() if v not in ("", None)})
    return rows


def _parse_cell(value: str) -> Any:
    for cast in (int, float):
        with contextlib.suppress(ValueError):
            return cast(value)
    return value


def read_json(path: Path) -> Any:
    with open(path, encoding="utf-8") as f:
        return json.load(f)


# --------------------------------------------------------------------------------------------------------------
# Checkpoint folders


def swap_in_checkpoint(run_dir: Path) -> None:
    """Replace ``checkpoint/`` by the complete ``checkpoint.tmp/``; at every instant one complete one exists."""
    current, tmp, old = run_dir / "checkpoint", run_dir / "checkpoint.tmp", run_dir / "checkpoint.old"
    if not current.exists() and (old / "state.json").exists():
        # A crash between the two renames below left the old one the only complete one (a resume found it there):
        # it becomes current again, so that it is not deleted before tmp is in place.
        os.replace(old, current)
    shutil.rmtree(old, ignore_errors=True)
    if current.exists():
        os.replace(current, old)
    os.replace(tmp, current)
    shutil.rmtree(old, ignore_errors=True)


def find_checkpoint(run_dir: Path) -> Path | None:
    """The newest complete checkpoint folder (one whose ``state.json`` exists), if any."""
    for name in ("checkpoint", "checkpoint.old"):
        if (run_dir / name / "state.json").exists():
            return run_dir / name
    return None


# --------------------------------------------------------------------------------------------------------------
# Finished runs and their status

#: the files of a finished run whose SHA-256 ``done.json`` records, so that a later change is detected
RESULT_FILES = ("episodes.csv", "evals.csv", "updates.csv", "updates.csv.gz", "final_model.zip")

#: result files a finished run may lack without a change: git keeps the final models of new runs out
#: (``benchmarks/results/.gitignore``), so a clone has none of them; one that is there must match its digest
MAY_BE_ABSENT = frozenset({"final_model.zip"})


def file_digests(run_dir: Path) -> dict[str, str]:
    """SHA-256 of each of the run's :data:`RESULT_FILES` that exists."""
    return {
        name: hashlib.sha256((run_dir / name).read_bytes()).hexdigest() for name in RESULT_FILES if (run_dir / name).exists()
    }


# done.json's row counts, for runs finished before it recorded digests.
_COUNTED_FILES = {"episodes.csv": "n_episodes", "evals.csv": "n_evals", "updates.csv": "n_update_rows"}


def _count_rows(path: Path) -> int | None:
    if not path.exists():
        return None
    with _open_csv(path) as f:
        return sum(1 for _ in csv.DictReader(f))


def changed_result_files(run_dir: Path, done: dict[str, Any] | None = None) -> list[str]:
    """Result files of a finished run that differ from (or are missing against) the digests in its ``done.json``
    (``done``: its content, if already read); a missing file of :data:`MAY_BE_ABSENT` is no change. Runs finished
    before digests were recorded are checked by the weaker test their ``done.json`` allows: each CSV still has
    the number of rows it had at the end, which catches the failure seen here (a partial snapshot restored over a
    finished run)."""
    done = done if done is not None else read_json(run_dir / "done.json")
    if "sha256" not in done:
        return sorted(name for name, key in _COUNTED_FILES.items() if key in done and _count_rows(run_dir / name) != done[key])
    now = file_digests(run_dir)
    return sorted(
        name
        for name, digest in done["sha256"].items()
        if now.get(name) != digest and not (name in MAY_BE_ABSENT and name not in now)
    )


def finished_status(spec: RunSpec, results_root: Path) -> str:
    """Status line of a run that has ``done.json``: skipped, or FAILED if its result files changed since."""
    changed = changed_result_files(results_root / spec.run_dir)
    if changed:
        return (
            f"{spec.run_dir}: FAILED: corrupted: {', '.join(changed)} changed after the run finished "
            "(restore them, or move the folder away to rerun it)"
        )
    return f"{spec.run_dir}: already done"


def split_finished(specs: Sequence[RunSpec], results_root: Path) -> tuple[list[RunSpec], list[str]]:
    """(specs still to run, status lines of those with ``done.json``), for either backend."""
    pending = [s for s in specs if not (results_root / s.run_dir / "done.json").exists()]
    return pending, [finished_status(s, results_root) for s in specs if s not in pending]


def run_status(run_dir: Path) -> tuple[str, int]:
    """("done" | "corrupted" | "partial" | "new", timesteps reached) from the files alone. "corrupted": finished,
    but a result file changed after ``done.json`` recorded its digest (e.g. a git checkout of an older version)."""
    if (run_dir / "done.json").exists():
        done = read_json(run_dir / "done.json")
        return ("corrupted" if changed_result_files(run_dir, done) else "done"), int(done["num_timesteps"])
    ckpt = find_checkpoint(run_dir)
    if ckpt is not None:
        return "partial", int(read_json(ckpt / "state.json")["num_timesteps"])
    return "new", 0


# --------------------------------------------------------------------------------------------------------------
# The run lock
# One run


class RunBusyError(RuntimeError):
    """Another live process holds the run's lock: the run is not ours to start, and not a failure of the run."""


@contextlib.contextmanager
def run_lock(run_dir: Path) -> Any:
    """Refuse to run a folder that a live process on this host is running; take over stale locks.

    A free lock is taken with ``os.link`` of a complete temporary file, which fails if ``lock`` exists: of
    two runners starting the same run at once exactly one gets it, and a lock is never seen half-written.
    """
    lock = run_dir / "lock"
    host, pid = socket.gethostname(), os.getpid()
    mine = json.dumps({"host": host, "pid": pid, "since": utc_now()}, indent=2, sort_keys=True) + "\n"
    fd, tmp_name = tempfile.mkstemp(dir=run_dir, prefix="lock.", suffix=".tmp")
    try:
        with open(fd, "w", encoding="utf-8") as f:
            f.write(mine)
        _acquire(run_dir, lock, Path(tmp_name), mine, host, pid)
    finally:
        Path(tmp_name).unlink(missing_ok=True)
    try:
        yield
    finally:
        with contextlib.suppress(OSError):
            if lock.read_text(encoding="utf-8") == mine:  # ours: a lock another runner took over is left to it
                lock.unlink()


def _acquire(run_dir: Path, lock: Path, complete: Path, mine: str, host: str, pid: int) -> None:
    """Take ``lock``: free, by ``os.link`` of the ``complete`` file holding ``mine``; held by a dead process (or by
    this one), by replacing it; held by a live one, ``RunBusyError``.

    Takeovers go one at a time (``flock`` on the lock file, where the platform has it), each reading the owner
    again once it holds that: of two runners that found the same dead owner, the second sees the first's lock."""
    try:
        import fcntl
    except ImportError:  # not POSIX: takeovers are not serialised
        fcntl = None  # type: ignore[assignment]
    for _ in range(3):
        try:
            os.link(complete, lock)
            return
        except FileExistsError:
            pass
        try:
            held = open(lock, "rb")  # noqa: SIM115 (closed by the with below)
        except FileNotFoundError:  # its owner finished meanwhile: take it as a free one
            continue
        with held:
            if fcntl is not None:
                fcntl.flock(held, fcntl.LOCK_EX)
            with contextlib.suppress(OSError, ValueError, KeyError):
                owner = read_json(lock)
                if owner["host"] == host and owner["pid"] != pid and _pid_alive(int(owner["pid"])):
                    raise RunBusyError(f"{run_dir} is being run by pid {owner['pid']}") from None
                if owner["host"] != host and time.time() - lock.stat().st_mtime < 24 * 3600:
                    raise RunBusyError(f"{run_dir} is locked by {owner['host']} (delete {lock} if that run is dead)") from None
            atomic_write_text(lock, mine)  # a stale lock (dead process, or our own): take it over
            return
    raise RunBusyError(f"{run_dir}: its lock changed hands three times while this runner tried to take it")


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


# --------------------------------------------------------------------------------------------------------------
# The grid copy beside its results


def save_grid_copy(grid: dict[str, Any], grid_path: Path, results_root: Path) -> None:
    """Keep the grid definition (seeds, variants, description) beside its results for the report."""
    grid_dir = results_root / str(grid["name"])
    grid_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_text(grid_dir / "grid.yml", Path(grid_path).read_text(encoding="utf-8"))
    try:
        source = Path(grid_path).resolve().relative_to(Path.cwd())
    except ValueError:
        source = Path(grid_path).resolve()
    atomic_write_text(grid_dir / "grid_source.txt", f"{source}\n")
