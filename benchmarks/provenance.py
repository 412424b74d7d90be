"""Provenance of a run: package versions, git commit and dirty state, the CPU and its instruction set, the command."""

from __future__ import annotations

import datetime
import importlib
import platform
import shlex
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from benchmarks.grid_spec import REPO_ROOT, RESULTS_IN_REPO


def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(["git", *args], cwd=REPO_ROOT, capture_output=True, text=True, timeout=10, check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip()


# The instruction-set extensions by which MKL (torch's matrix products) and other native code pick their
# kernels. A VM's model name is often just "Intel(R) Xeon(R) Processor": the model alone does not tell two
# machines apart.
SIMD_FLAGS = (
    "sse4_2",
    "avx",
    "avx2",
    "fma",
    "avx512f",
    "avx512bw",
    "avx512vl",
    "avx512_vnni",
    "avx512_bf16",
    "avx512_fp16",
    "amx_tile",
    "amx_bf16",
    "amx_int8",
    "asimd",
    "sve",
)


def _cpuinfo_field(name: str) -> str | None:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                key, _, value = line.partition(":")
                if key.strip() == name:
                    return value.strip()
    except OSError:
        pass
    return None


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo`` on Linux, else ``platform.processor()``)."""
    return _cpuinfo_field("model name") or platform.processor() or "unknown"


def cpu_simd_flags() -> str | None:
    """The CPU's :data:`SIMD_FLAGS`, space-separated (Linux ``/proc/cpuinfo``; None elsewhere)."""
    flags = _cpuinfo_field("flags") or _cpuinfo_field("Features")  # x86 / aarch64
    if flags is None:
        return None
    present = set(flags.split())
    return " ".join(f for f in SIMD_FLAGS if f in present)


def _results_pathspecs(results_root: Path | None) -> list[str]:
    """Git pathspecs that leave the result folders out of ``git_dirty``: the default root, and
    ``results_root`` (a ``--results`` folder) where it lies inside the repository."""
    excluded = [RESULTS_IN_REPO]
    if results_root is not None:
        try:
            rel = Path(results_root).resolve().relative_to(REPO_ROOT.resolve()).as_posix()
        except ValueError:  # outside the repository: git does not see it
            rel = None
        if rel is not None and rel not in (".", RESULTS_IN_REPO):
            excluded.append(rel)
    return [f":(exclude){rel}" for rel in excluded]


#: The packages whose versions a run records; a resume under other versions of any of them is flagged
#: (:func:`changed_packages`), since the steps before and after it were computed by different code.
PACKAGES = ("numpy", "torch", "gymnasium", "mujoco", "stable_baselines3", "sb3_contrib", "rl_zoo3", "sb3_offppo")


def changed_packages(before: dict[str, Any], after: dict[str, Any]) -> dict[str, list[Any]]:
    """``{name: [before, after]}`` for Python and each of :data:`PACKAGES` whose version differs between two
    attempts' ``versions``. A name the earlier attempt did not record is not a change (older meta files)."""
    return {
        name: [before[name], after.get(name)]
        for name in ("python", *PACKAGES)
        if name in before and before[name] != after.get(name)
    }


def collect_versions(results_root: Path | None = None) -> dict[str, Any]:
    """Package versions, git commit, and the CPU with the instruction set torch dispatches to.

    The same seed gives the same run bit for bit on one machine, but not across machines: MKL, torch's
    matrix library, picks its kernels by instruction set, and their last-bit differences grow into
    different trajectories. Torch's own elementwise kernels follow ``get_cpu_capability()``. Recording the
    CPU says which runs can be compared step by step.
    """
    versions: dict[str, Any] = {
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "cpu": cpu_model(),
        "cpu_simd": cpu_simd_flags(),
    }
    for mod in PACKAGES:
        try:
            versions[mod] = getattr(importlib.import_module(mod), "__version__", "unknown")
        except Exception:  # a missing or broken optional package is recorded, not fatal
            versions[mod] = None
    # git_dirty: does the code differ from git_commit? The committed result folders are left out: runs
    # beside this one write into them, and counting those made every run of a busy machine "dirty".
    status = _git("status", "--porcelain", "--", ".", *_results_pathspecs(results_root))
    versions["git_commit"] = _git("rev-parse", "HEAD")
    versions["git_dirty"] = bool(status) if status is not None else None
    try:
        import torch as th

        versions["torch_cpu_capability"] = th.backends.cpu.get_cpu_capability()
    except Exception:  # as for a missing package: recorded, not fatal
        versions["torch_cpu_capability"] = None
    return versions


def command_line(argv: Sequence[str] | None = None) -> str:
    """The command as typed (``python -m benchmarks.runner ...``), with the interpreter's full path.

    :param argv: the arguments given to :func:`main`, when called from Python (a test, a notebook),
        where the process's own command line is someone else's.
    """
    if argv is not None:
        return shlex.join([sys.executable, "-m", "benchmarks.runner", *argv])
    return shlex.join([sys.executable, *sys.orig_argv[1:]])


def utc_now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
