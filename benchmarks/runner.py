"""Resumable grid runner: (variant x env x seed) training runs, one result folder each.

Usage::

    python -m benchmarks.runner benchmarks/grids/sanity.yml --jobs 2
    python -m benchmarks.runner benchmarks/grids/main.yml --jobs 2 --variants offppo,ppo --seeds 0-4
    python -m benchmarks.runner benchmarks/grids/main.yml --backend ray --ray-address auto

Every run writes into ``<results>/<grid>/<env>/<variant>/seed_<k>/``:

- ``spec.json``: the fully resolved run (algorithm, hyperparameters after overrides, budget, eval settings);
  re-running with a different spec for the same folder is refused instead of mixing two experiments.
- ``meta.json``: exact versions, git commit (``git_dirty``: the tree outside the results root differs from
  it), host, command line, and a log of every start/resume.
- ``episodes.csv``: ``timesteps, return, length, wall_s`` of every finished training episode (Monitor).
- ``evals.csv``: periodic deterministic evaluations on a separate env (``mean_return`` ... ``returns``).
- ``updates.csv``: per-update diagnostics: ``kl_pi_old_pi_new`` (exact KL between the policy before and
  after the update), ``ess``, weight quantiles, losses (the SB3 ``train/*`` keys).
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
import concurrent.futures as cf
import contextlib
import csv
import dataclasses
import datetime
import hashlib
import importlib
import json
import multiprocessing
import os
import pickle
import platform
import random
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import traceback
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np
import yaml

REPO_ROOT = Path(__file__).resolve().parent.parent
RESULTS_IN_REPO = "benchmarks/results"  # relative to REPO_ROOT, as git pathspecs take it
DEFAULT_RESULTS = REPO_ROOT / RESULTS_IN_REPO

#: algorithm name -> "module:Class", imported only when a run needs it (OffPolicyPPO may not exist yet).
ALGOS: dict[str, str] = {
    "offppo": "sb3_offppo:OffPolicyPPO",
    "ppo": "stable_baselines3:PPO",
    # SB3's PPO with OffPolicyPPO's mechanisms that are not reuse (lr_adaptation, log_std_change_limit), for the
    # matched baselines of issue 27 (grid variants ppo_matched). The key keeps its first name: runs record it.
    "ppo_adaptive": "benchmarks.matched_ppo:MatchedPPO",
    "a2c": "stable_baselines3:A2C",
    "sac": "stable_baselines3:SAC",
    "td3": "stable_baselines3:TD3",
    "ddpg": "stable_baselines3:DDPG",
    "trpo": "sb3_contrib:TRPO",
}

#: algorithms that update once per rollout; the others update every step, so their diagnostics are thinned.
ON_POLICY = ("offppo", "ppo", "ppo_adaptive", "a2c", "trpo")

#: test hook: after writing a checkpoint at >= this many steps, the process SIGKILLs itself (a real kill).
KILL_ENV_VAR = "SB3_OFFPPO_BENCH_KILL_AT"

EVAL_SEED_OFFSET = 1_000_000  # eval episodes never share env seeds with training


def evaluation_seed(run_seed: int, n_evals_before: int) -> int:
    """The env seed of a run's evaluation number ``n_evals_before`` (0-based): the same whether or not it resumed."""
    return EVAL_SEED_OFFSET + 1000 * run_seed + n_evals_before


def format_returns(returns: Any) -> str:
    """Per-episode returns as ``evals.csv`` keeps them: 3 decimals, ``;``-separated."""
    return ";".join(f"{r:.3f}" for r in returns)


# --------------------------------------------------------------------------------------------------------------
# Atomic files


# The process umask, read once (os.umask can only be read by setting it), for the mode of atomic writes.
_UMASK = os.umask(0o022)
os.umask(_UMASK)


@contextlib.contextmanager
def _atomic_open(path: Path, newline: str | None = None) -> Iterator[IO[str]]:
    """Open a temporary file beside ``path``; on a clean exit, sync it and move it onto ``path``.

    Readers see either the old file or the whole new one. The temporary name is unique per writer
    (``<name>.<random>.tmp``), so two processes writing the same file at once (two runner commands
    starting together both copy ``grid.yml``) cannot truncate or move each other's temporary file: the
    last ``os.replace`` wins with a complete file. On an error the temporary file is removed.
    """
    fd, tmp_name = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=".tmp")
    tmp = Path(tmp_name)
    try:
        with open(fd, "w", newline=newline, encoding="utf-8") as f:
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


def write_csv_atomic(path: Path, rows: Sequence[dict[str, Any]], first_columns: Sequence[str] = ("timesteps",)) -> None:
    """Rewrite a whole CSV atomically; columns are the union of the rows' keys, ``first_columns`` first."""
    columns = [c for c in first_columns if any(c in r for r in rows)] or list(first_columns)
    for row in rows:
        columns.extend(k for k in row if k not in columns)
    with _atomic_open(path, newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns)
        writer.writeheader()
        writer.writerows(rows)


def read_csv_rows(path: Path) -> list[dict[str, Any]]:
    """Read a CSV written by :func:`write_csv_atomic`; numbers come back as int/float, empty cells are dropped."""
    if not path.exists():
        return []
    rows: list[dict[str, Any]] = []
    with open(path, newline="", encoding="utf-8") as f:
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
# Grid specification


def run_dir_of(grid: str, env_id: str, variant: str, seed: int) -> str:
    """A run's folder relative to the results root: ``<grid>/<env>/<variant>/seed_<k>``."""
    return f"{grid}/{env_id}/{variant}/seed_{seed}"


@dataclasses.dataclass(frozen=True)
class RunSpec:
    """One training run, fully resolved; its JSON form is stored as ``spec.json`` in the run folder."""

    grid: str
    variant: str
    algo: str
    env_id: str
    seed: int
    n_timesteps: int
    hyperparams: dict[str, Any]
    hyperparams_source: str
    eval_freq: int
    n_eval_episodes: int
    checkpoint_freq: int
    diag_freq: int

    @property
    def run_dir(self) -> str:
        return run_dir_of(self.grid, self.env_id, self.variant, self.seed)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RunSpec:
        return cls(**data)


def parse_seeds(value: str | int | Sequence[int]) -> list[int]:
    """``[0, 1]``, ``3`` or ``"0-4,7"`` -> list of ints."""
    if isinstance(value, int):
        return [value]
    if not isinstance(value, str):
        return [int(v) for v in value]
    seeds: list[int] = []
    for part in value.split(","):
        part = part.strip()
        if "-" in part:
            lo, hi = part.split("-")
            seeds.extend(range(int(lo), int(hi) + 1))
        elif part:
            seeds.append(int(part))
    return seeds


def read_zoo_hyperparams(path: Path, env_id: str) -> tuple[dict[str, Any], str]:
    """The entry for ``env_id`` of an rl-zoo3 hyperparameter file (falling back to ``default``, as the zoo does)."""
    with open(path, encoding="utf-8") as f:
        table = yaml.safe_load(f) or {}
    if env_id in table:
        return dict(table[env_id]), f"{path}:{env_id}"
    if "default" in table:
        return dict(table["default"]), f"{path}:default"
    raise ValueError(f"no hyperparameters for {env_id} (and no 'default') in {path}")


def load_grid(
    grid_path: Path,
    hyperparams_dir: Path | None = None,
    variants: Iterable[str] | None = None,
    envs: Iterable[str] | None = None,
    seeds: Iterable[int] | None = None,
) -> tuple[dict[str, Any], list[RunSpec]]:
    """Read a grid file and expand it to run specs.

    Grid file (YAML)::

        name: sanity                 # results go to <results>/<name>/
        description: ...             # copied into the report
        hyperparams_dir: hyperparams # rl-zoo3 files <algo>.yml, relative to the repo root
        envs: [Hopper-v4]
        seeds: [0, 1, 2]             # or "0-9"
        n_timesteps: 300000          # optional: overrides the files' n_timesteps
        eval_freq: 10000             # deterministic evaluation every that many steps (and at 0 and the end)
        n_eval_episodes: 5
        checkpoint_freq: 50000
        diag_freq: 0                 # min steps between two rows of updates.csv (0: every update; default
                                     # 0 for on-policy algorithms, 1000 for those that update every step)
        paper_table: false           # whether the report's Table 1 uses this grid
        variants:
          offppo_buf1:
            algo: offppo             # key of ALGOS
            hyperparams: offppo      # file <hyperparams_dir>/<name>.yml; default: algo; null: overrides only
            overrides: {replay_rollouts: 1, advantage: gae}
            # optional per variant: envs, seeds, n_timesteps, eval_freq, n_eval_episodes, checkpoint_freq, diag_freq

    ``overrides`` are merged into the file's entry for the env before any preprocessing, in the files' own
    format (strings for ``policy_kwargs`` and schedules). ``replay_rollouts: k`` stands for
    ``buffer_size = k * n_steps * n_envs``.
    """
    with open(grid_path, encoding="utf-8") as f:
        grid = yaml.safe_load(f)
    name = str(grid["name"])
    hp_dir = hyperparams_dir if hyperparams_dir is not None else REPO_ROOT / grid.get("hyperparams_dir", "hyperparams")
    wanted_variants = set(variants) if variants is not None else None
    wanted_envs = set(envs) if envs is not None else None
    wanted_seeds = set(seeds) if seeds is not None else None
    if wanted_variants is not None and not wanted_variants <= set(grid["variants"]):
        raise ValueError(f"unknown variants {sorted(wanted_variants - set(grid['variants']))} in {grid_path}")
    specs: list[RunSpec] = []
    for variant, vdef in grid["variants"].items():
        vdef = vdef or {}
        algo = vdef.get("algo", variant)
        if algo not in ALGOS:
            raise ValueError(f"variant {variant}: unknown algo {algo!r}; known: {sorted(ALGOS)}")
        if wanted_variants is not None and variant not in wanted_variants:
            continue
        hp_name = vdef.get("hyperparams", algo)
        for env_id in vdef.get("envs", grid["envs"]):
            if wanted_envs is not None and env_id not in wanted_envs:
                continue
            hyperparams: dict[str, Any]
            if hp_name is None:
                hyperparams, source = {}, "overrides only"
            else:
                hyperparams, source = read_zoo_hyperparams(Path(hp_dir) / f"{hp_name}.yml", env_id)
            hyperparams.update(vdef.get("overrides") or {})
            candidates = (vdef.get("n_timesteps"), grid.get("n_timesteps"), hyperparams.get("n_timesteps"))
            n_timesteps = next((n for n in candidates if n is not None), None)
            if n_timesteps is None:
                raise ValueError(f"variant {variant} on {env_id}: no n_timesteps in grid, variant or hyperparameters")
            hyperparams.pop("n_timesteps", None)

            def setting(key: str, default: int, vdef: dict[str, Any] = vdef) -> int:
                return int(vdef.get(key, grid.get(key, default)))

            for seed in parse_seeds(vdef.get("seeds", grid["seeds"])):
                if wanted_seeds is not None and seed not in wanted_seeds:
                    continue
                specs.append(
                    RunSpec(
                        grid=name,
                        variant=variant,
                        algo=algo,
                        env_id=env_id,
                        seed=seed,
                        n_timesteps=int(float(n_timesteps)),
                        hyperparams=json.loads(json.dumps(hyperparams)),
                        hyperparams_source=source,
                        eval_freq=setting("eval_freq", 10_000),
                        n_eval_episodes=setting("n_eval_episodes", 5),
                        checkpoint_freq=setting("checkpoint_freq", 50_000),
                        diag_freq=setting("diag_freq", 0 if algo in ON_POLICY else 1000),
                    )
                )
    return grid, specs


# --------------------------------------------------------------------------------------------------------------
# Hyperparameters -> constructor arguments (as rl_zoo3.exp_manager.ExperimentManager does)


@dataclasses.dataclass
class EnvSettings:
    n_envs: int = 1
    normalize_kwargs: dict[str, Any] | None = None  # None: no VecNormalize
    env_kwargs: dict[str, Any] = dataclasses.field(default_factory=dict)
    env_wrapper: Callable[..., Any] | None = None
    vec_env_wrapper: Callable[..., Any] | None = None
    frame_stack: int | None = None
    monitor_kwargs: dict[str, Any] = dataclasses.field(default_factory=dict)


def _zoo_eval(value: Any) -> Any:
    """Evaluate a zoo string like ``"dict(net_arch=[64, 64], activation_fn=nn.Tanh)"`` in the zoo's namespace."""
    if not isinstance(value, str):
        return value
    import rl_zoo3.exp_manager as zoo_exp_manager

    return eval(value, dict(vars(zoo_exp_manager)))


def preprocess_hyperparams(spec: RunSpec) -> tuple[dict[str, Any], EnvSettings]:
    """Split a run's hyperparameters into constructor kwargs and env settings, converting strings to objects."""
    from rl_zoo3.exp_manager import ExperimentManager
    from rl_zoo3.utils import get_class_by_name, get_wrapper_class

    hp = dict(spec.hyperparams)
    settings = EnvSettings(n_envs=int(hp.pop("n_envs", 1)))
    normalize = hp.pop("normalize", False)
    if normalize:
        settings.normalize_kwargs = dict(_zoo_eval(normalize)) if isinstance(normalize, (str, dict)) else {}
        if "gamma" in hp:
            settings.normalize_kwargs["gamma"] = hp["gamma"]
    settings.env_kwargs = dict(_zoo_eval(hp.pop("env_kwargs", {})) or {})
    settings.monitor_kwargs = dict(_zoo_eval(hp.pop("monitor_kwargs", {})) or {})
    settings.env_wrapper = get_wrapper_class(hp)
    hp.pop("env_wrapper", None)
    settings.vec_env_wrapper = get_wrapper_class(hp, "vec_env_wrapper")
    hp.pop("vec_env_wrapper", None)
    frame_stack = hp.pop("frame_stack", None)
    settings.frame_stack = int(frame_stack) if frame_stack is not None else None
    if hp.pop("callback", None) is not None:
        raise ValueError("hyperparameter 'callback' is not supported by the benchmark runner")

    # replay_rollouts: the same key and meaning as in sb3_offppo.zoo (imported only then: it needs optuna)
    if "replay_rollouts" in hp:
        if hp["replay_rollouts"] is not None and spec.algo != "offppo":
            raise ValueError(f"replay_rollouts applies to offppo only, not {spec.algo}")
        from sb3_offppo.zoo_sampler import resolve_replay_rollouts

        resolve_replay_rollouts(hp, settings.n_envs)

    hp = ExperimentManager._preprocess_schedules(hp)
    if isinstance(hp.get("train_freq"), list):
        hp["train_freq"] = tuple(hp["train_freq"])
    for key in ("policy_kwargs", "replay_buffer_class", "replay_buffer_kwargs"):
        if key in hp:
            hp[key] = _zoo_eval(hp[key])
    if isinstance(hp.get("policy"), str) and "." in hp["policy"]:
        hp["policy"] = get_class_by_name(hp["policy"])
    hp.setdefault("policy", "MlpPolicy")
    return hp, settings


def add_action_noise(hp: dict[str, Any], action_space: Any) -> dict[str, Any]:
    """``noise_type``/``noise_std`` -> ``action_noise`` object (zoo semantics)."""
    from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

    noise_type = hp.pop("noise_type", None)
    noise_std = hp.pop("noise_std", None)
    if noise_type is None:
        return hp
    n_actions = action_space.shape[0]
    mean, sigma = np.zeros(n_actions), float(noise_std) * np.ones(n_actions)
    if "normal" in noise_type:
        hp["action_noise"] = NormalActionNoise(mean=mean, sigma=sigma)
    elif "ornstein-uhlenbeck" in noise_type:
        hp["action_noise"] = OrnsteinUhlenbeckActionNoise(mean=mean, sigma=sigma)
    else:
        raise ValueError(f"unknown noise_type {noise_type!r}")
    return hp


def algo_class(algo: str) -> type[Any]:
    module, name = ALGOS[algo].split(":")
    return getattr(importlib.import_module(module), name)


def make_eval_env(spec: RunSpec, settings: EnvSettings) -> Any:
    """The run's evaluation env (each evaluation reseeds it with :func:`evaluation_seed`)."""
    return make_env(spec, settings, seed=EVAL_SEED_OFFSET + spec.seed, eval_env=True)


def make_env(spec: RunSpec, settings: EnvSettings, seed: int, eval_env: bool = False) -> Any:
    """Vectorised env with Monitor (true episode returns), the zoo's wrappers and, if asked, VecNormalize."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecFrameStack, VecNormalize

    env = make_vec_env(
        spec.env_id,
        n_envs=1 if eval_env else settings.n_envs,
        seed=seed,
        env_kwargs=settings.env_kwargs,
        wrapper_class=settings.env_wrapper,
        monitor_kwargs=settings.monitor_kwargs,
    )
    if settings.vec_env_wrapper is not None:
        env = settings.vec_env_wrapper(env)
    if settings.normalize_kwargs is not None:
        kwargs = dict(settings.normalize_kwargs)
        if eval_env:
            kwargs.update(training=False, norm_reward=False)
        env = VecNormalize(env, **kwargs)
    if settings.frame_stack is not None:
        env = VecFrameStack(env, settings.frame_stack)
    return env


# --------------------------------------------------------------------------------------------------------------
# Provenance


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
    for mod in ("numpy", "torch", "gymnasium", "mujoco", "stable_baselines3", "sb3_contrib", "rl_zoo3", "sb3_offppo"):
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


def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


# --------------------------------------------------------------------------------------------------------------
# Stopping


class StopFlag:
    """Set by SIGINT/SIGTERM in this process; also true once a deadline passes or ``<results>/STOP`` exists."""

    requested = False

    @classmethod
    def handler(cls, signum: int, frame: Any) -> None:
        cls.requested = True


def stop_requested(results_root: Path, deadline: float | None) -> bool:
    return StopFlag.requested or (deadline is not None and time.time() >= deadline) or (results_root / "STOP").exists()


# --------------------------------------------------------------------------------------------------------------
# The callback that records everything and checkpoints


class Clock:
    """Training wall clock, excluding evaluation and checkpoint time, summed over resumes."""

    def __init__(self, train_s: float = 0.0, eval_s: float = 0.0, checkpoint_s: float = 0.0) -> None:
        self.offset = {"train": train_s, "eval": eval_s, "checkpoint": checkpoint_s}
        self.excluded = {"eval": 0.0, "checkpoint": 0.0}
        self.start = time.perf_counter()

    def train_s(self) -> float:
        elapsed = time.perf_counter() - self.start - sum(self.excluded.values())
        return self.offset["train"] + elapsed

    def totals(self) -> dict[str, float]:
        return {
            "train_wall_s": self.train_s(),
            "eval_wall_s": self.offset["eval"] + self.excluded["eval"],
            "checkpoint_wall_s": self.offset["checkpoint"] + self.excluded["checkpoint"],
        }


class RunRecorder:
    """Rows of the three CSV files, kept in memory and rewritten atomically."""

    FILES = ("episodes", "evals", "updates")

    def __init__(self, run_dir: Path) -> None:
        self.run_dir = run_dir
        self.rows: dict[str, list[dict[str, Any]]] = {name: [] for name in self.FILES}

    def load(self, upto_timesteps: int) -> None:
        """Rows of a previous attempt up to the checkpoint; later rows belong to the lost part of the run."""
        for name in self.FILES:
            rows = read_csv_rows(self.run_dir / f"{name}.csv")
            self.rows[name] = [r for r in rows if int(r["timesteps"]) <= upto_timesteps]

    def write(self) -> None:
        for name in self.FILES:
            write_csv_atomic(self.run_dir / f"{name}.csv", self.rows[name])


def _make_callback_class() -> type[Any]:
    from stable_baselines3.common.callbacks import BaseCallback

    class BenchmarkCallback(BaseCallback):
        """Episodes, evaluations, per-update diagnostics and checkpoints at update boundaries.

        Everything except episode bookkeeping happens in ``_on_rollout_start``: for on-policy algorithms that is
        right after ``train()`` with an empty rollout buffer, for off-policy ones right after the gradient steps
        with every transition stored, so a checkpoint there is a consistent state to resume from.
        """

        def __init__(
            self,
            spec: RunSpec,
            run_dir: Path,
            results_root: Path,
            recorder: RunRecorder,
            clock: Clock,
            eval_env: Any,
            deadline: float | None,
            start_timesteps: int,
        ) -> None:
            super().__init__(verbose=0)
            self.spec = spec
            self.run_dir = run_dir
            self.results_root = results_root
            self.recorder = recorder
            self.clock = clock
            self.eval_env = eval_env
            self.deadline = deadline
            evals = recorder.rows["evals"]
            self.n_evals = len(evals)
            self.next_eval = (int(evals[-1]["timesteps"]) // spec.eval_freq + 1) * spec.eval_freq if evals else 0
            self.next_checkpoint = (start_timesteps // spec.checkpoint_freq + 1) * spec.checkpoint_freq
            self.last_update_row = int(recorder.rows["updates"][-1]["timesteps"]) if recorder.rows["updates"] else -1
            self.last_n_updates = 0
            self.kl_states: Any = None
            self.kl_old_dist: Any = None
            self.stopped_at: int | None = None  # the checkpoint's timesteps once stopped on request
            kill_at = os.environ.get(KILL_ENV_VAR)
            self.kill_at = int(kill_at) if kill_at else None

        def _on_training_start(self) -> None:
            self.last_n_updates = self.model._n_updates
            from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm

            # OffPolicyPPO reports its own exact KL in last_update_stats; for other on-policy algorithms the
            # callback measures it on the rollout's states (the paper's Figure 3).
            self.track_kl = isinstance(self.model, OnPolicyAlgorithm) and not hasattr(self.model, "last_update_stats")

        def _on_step(self) -> bool:
            for info in self.locals.get("infos", []):
                episode = info.get("episode")
                if episode is not None:
                    self.recorder.rows["episodes"].append(
                        {
                            "timesteps": self.num_timesteps,
                            "return": float(episode["r"]),
                            "length": int(episode["l"]),
                            "wall_s": round(self.clock.train_s(), 3),
                        }
                    )
            return self.stopped_at is None

        def _on_rollout_end(self) -> None:
            if self.track_kl and self.spec.diag_freq == 0:
                import torch as th

                model: Any = self.model  # an on-policy algorithm with a RolloutBuffer (track_kl)
                obs = model.rollout_buffer.observations
                if isinstance(obs, dict):
                    states: Any = {k: th.as_tensor(v.reshape(-1, *v.shape[2:])) for k, v in obs.items()}
                else:
                    states = th.as_tensor(obs.reshape(-1, *obs.shape[2:]))
                self.kl_states = states
                with th.no_grad():
                    self.kl_old_dist = model.policy.get_distribution(self._to_device(states)).distribution

        def _to_device(self, states: Any) -> Any:
            if isinstance(states, dict):
                return {k: v.to(self.model.device) for k, v in states.items()}
            return states.to(self.model.device)

        def _on_rollout_start(self) -> None:
            self._record_update()
            if self.num_timesteps >= self.next_eval:
                self._evaluate()
            if stop_requested(self.results_root, self.deadline):
                self._checkpoint()
                # learn() still takes one env step before on_step() ends it; that step is not in the
                # checkpoint and is redone on resume, so the attempt ends here.
                self.stopped_at = self.num_timesteps
            elif self.num_timesteps >= self.next_checkpoint:
                self._checkpoint()

        def _on_training_end(self) -> None:
            if self.stopped_at is not None:
                return
            self._record_update()
            evals = self.recorder.rows["evals"]
            if not evals or int(evals[-1]["timesteps"]) != self.num_timesteps:
                self._evaluate()

        def _record_update(self) -> None:
            n_updates = self.model._n_updates
            if n_updates == self.last_n_updates:
                return
            self.last_n_updates = n_updates
            if self.spec.diag_freq and self.num_timesteps - self.last_update_row < self.spec.diag_freq:
                return
            row: dict[str, Any] = {"timesteps": self.num_timesteps, "wall_s": round(self.clock.train_s(), 3)}
            for key, value in self.model.logger.name_to_value.items():
                if key.startswith("train/") and np.isscalar(value):
                    row[key[len("train/") :]] = float(np.asarray(value))
            row.update({k: float(v) for k, v in (getattr(self.model, "last_update_stats", None) or {}).items()})
            row["n_updates"] = n_updates
            if self.track_kl and self.kl_old_dist is not None:
                import torch as th

                from sb3_offppo.objective import distribution_kl

                with th.no_grad():
                    policy: Any = self.model.policy
                    new_dist = policy.get_distribution(self._to_device(self.kl_states)).distribution
                    # The same exact KL that OffPolicyPPO logs, so the two curves are comparable.
                    row["kl_pi_old_pi_new"] = float(distribution_kl(self.kl_old_dist, new_dist).mean())
                self.kl_old_dist = None
            self.recorder.rows["updates"].append(row)
            self.last_update_row = self.num_timesteps

        def _evaluate(self) -> None:
            from stable_baselines3.common.evaluation import evaluate_policy
            from stable_baselines3.common.vec_env import sync_envs_normalization

            start = time.perf_counter()
            if self.model.get_vec_normalize_env() is not None:
                sync_envs_normalization(self.training_env, self.eval_env)
            # Each evaluation has its own seed, so it is the same whether or not the run was resumed.
            self.eval_env.seed(evaluation_seed(self.spec.seed, self.n_evals))
            returns, lengths = evaluate_policy(
                self.model,
                self.eval_env,
                n_eval_episodes=self.spec.n_eval_episodes,
                deterministic=True,
                return_episode_rewards=True,
                warn=False,
            )
            self.clock.excluded["eval"] += time.perf_counter() - start
            rets = np.asarray(returns, dtype=float)
            self.recorder.rows["evals"].append(
                {
                    "timesteps": self.num_timesteps,
                    "wall_s": round(self.clock.train_s(), 3),
                    "mean_return": float(rets.mean()),
                    "std_return": float(rets.std()),
                    "min_return": float(rets.min()),
                    "max_return": float(rets.max()),
                    "mean_length": float(np.mean(lengths)),
                    "n_episodes": len(rets),
                    "returns": format_returns(rets),
                }
            )
            self.n_evals += 1
            self.next_eval = (self.num_timesteps // self.spec.eval_freq + 1) * self.spec.eval_freq
            self.recorder.write()  # progress is visible between checkpoints; rows past the checkpoint are dropped on resume

        def _checkpoint(self) -> None:
            import torch as th

            start = time.perf_counter()
            tmp = self.run_dir / "checkpoint.tmp"
            shutil.rmtree(tmp, ignore_errors=True)
            tmp.mkdir()
            self.model.save(tmp / "model.zip")
            if hasattr(self.model, "save_replay_buffer"):
                self.model.save_replay_buffer(tmp / "replay_buffer.pkl")
            vec_normalize = self.model.get_vec_normalize_env()
            if vec_normalize is not None:
                vec_normalize.save(str(tmp / "vecnormalize.pkl"))
            rng = {"python": random.getstate(), "numpy": np.random.get_state(), "torch": th.get_rng_state()}
            with open(tmp / "rng.pkl", "wb") as f:
                pickle.dump(rng, f)
            self.recorder.write()
            self.clock.excluded["checkpoint"] += time.perf_counter() - start
            state = {"num_timesteps": self.num_timesteps, "written_at": _now(), **self.clock.totals()}
            state["rows"] = {name: len(rows) for name, rows in self.recorder.rows.items()}
            atomic_write_json(tmp / "state.json", state)
            swap_in_checkpoint(self.run_dir)
            self.next_checkpoint = (self.num_timesteps // self.spec.checkpoint_freq + 1) * self.spec.checkpoint_freq
            if self.kill_at is not None and self.num_timesteps >= self.kill_at:
                os.kill(os.getpid(), signal.SIGKILL)

    return BenchmarkCallback


def swap_in_checkpoint(run_dir: Path) -> None:
    """Replace ``checkpoint/`` by the complete ``checkpoint.tmp/``; at every instant one complete one exists."""
    current, tmp, old = run_dir / "checkpoint", run_dir / "checkpoint.tmp", run_dir / "checkpoint.old"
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


#: the files of a finished run whose SHA-256 ``done.json`` records, so that a later change is detected
RESULT_FILES = ("episodes.csv", "evals.csv", "updates.csv", "final_model.zip")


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
    with path.open(newline="", encoding="utf-8") as f:
        return sum(1 for _ in csv.DictReader(f))


def changed_result_files(run_dir: Path, done: dict[str, Any] | None = None) -> list[str]:
    """Result files of a finished run that differ from (or are missing against) the digests in its ``done.json``
    (``done``: its content, if already read). Runs finished before digests were recorded are checked by the
    weaker test their ``done.json`` allows: each CSV still has the number of rows it had at the end, which
    catches the failure seen here (a partial snapshot restored over a finished run)."""
    done = done if done is not None else read_json(run_dir / "done.json")
    if "sha256" not in done:
        return sorted(name for name, key in _COUNTED_FILES.items() if key in done and _count_rows(run_dir / name) != done[key])
    now = file_digests(run_dir)
    return sorted(name for name, digest in done["sha256"].items() if now.get(name) != digest)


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
    mine = json.dumps({"host": host, "pid": pid, "since": _now()}, indent=2, sort_keys=True) + "\n"
    fd, tmp_name = tempfile.mkstemp(dir=run_dir, prefix="lock.", suffix=".tmp")
    try:
        with open(fd, "w", encoding="utf-8") as f:
            f.write(mine)
        os.link(tmp_name, lock)
    except FileExistsError:
        with contextlib.suppress(OSError, ValueError, KeyError):
            owner = read_json(lock)
            if owner["host"] == host and owner["pid"] != pid and _pid_alive(int(owner["pid"])):
                raise RunBusyError(f"{run_dir} is being run by pid {owner['pid']}") from None
            if owner["host"] != host and time.time() - lock.stat().st_mtime < 24 * 3600:
                raise RunBusyError(f"{run_dir} is locked by {owner['host']} (delete {lock} if that run is dead)") from None
        atomic_write_text(lock, mine)  # a stale lock (dead process, or our own): take it over
    finally:
        Path(tmp_name).unlink(missing_ok=True)
    try:
        yield
    finally:
        lock.unlink(missing_ok=True)


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _limit_threads() -> None:
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[var] = "1"
    import torch as th

    th.set_num_threads(1)


def run_one(
    spec_dict: dict[str, Any],
    results_root: str,
    deadline: float | None = None,
    keep_checkpoint: bool = False,
    command: str | None = None,
) -> str:
    """Train one run into its folder, resuming from its checkpoint if there is one. Returns a status line.

    A plain function of JSON-able arguments, so the local pool and Ray call the same thing.
    """
    spec = RunSpec.from_dict(spec_dict)
    root = Path(results_root)
    run_dir = root / spec.run_dir
    if (run_dir / "done.json").exists():
        return finished_status(spec, root)
    run_dir.mkdir(parents=True, exist_ok=True)
    if (run_dir / "spec.json").exists():
        stored = read_json(run_dir / "spec.json")
        if stored != spec.to_dict():
            diff = sorted(k for k in set(stored) | set(spec.to_dict()) if stored.get(k) != spec.to_dict().get(k))
            raise ValueError(f"{run_dir} holds a different experiment (fields {diff} differ); move it away to rerun")
    else:
        atomic_write_json(run_dir / "spec.json", spec.to_dict())
    if stop_requested(root, deadline):
        return f"{spec.run_dir}: not started (stop requested)"

    _limit_threads()
    with contextlib.ExitStack() as stack:
        with contextlib.suppress(ValueError):  # signal handlers can only be set in a main thread (Ray may differ)
            for sig in (signal.SIGINT, signal.SIGTERM):
                previous = signal.signal(sig, StopFlag.handler)
                stack.callback(signal.signal, sig, previous)
        stack.enter_context(run_lock(run_dir))
        return _train(spec, run_dir, root, deadline, keep_checkpoint, command or command_line())


def _train(spec: RunSpec, run_dir: Path, root: Path, deadline: float | None, keep_checkpoint: bool, command: str) -> str:
    import torch as th
    from stable_baselines3.common.vec_env import VecNormalize

    from sb3_offppo import TrainingDivergedError

    hp, settings = preprocess_hyperparams(spec)
    cls = algo_class(spec.algo)
    ckpt = find_checkpoint(run_dir)
    meta_path = run_dir / "meta.json"
    meta = read_json(meta_path) if meta_path.exists() else {"attempts": []}
    versions = collect_versions(root)
    # meta["versions"] is the latest attempt's; each attempt keeps its own, so a run resumed on another
    # machine still says where its first steps ran.
    meta.update(versions=versions, host=socket.gethostname(), cwd=os.getcwd())
    meta.setdefault("command", command)
    recorder = RunRecorder(run_dir)
    attempt: dict[str, Any] = {"started_at": _now(), "command": command, "host": socket.gethostname(), "versions": versions}

    if ckpt is None:
        env = make_env(spec, settings, seed=spec.seed)
        hp = add_action_noise(hp, env.action_space)
        model = cls(env=env, seed=spec.seed, device="cpu", verbose=0, **hp)
        clock = Clock()
        start_timesteps = 0
        attempt["from_timesteps"] = 0
    else:
        state = read_json(ckpt / "state.json")
        start_timesteps = int(state["num_timesteps"])
        # Fresh env seeds after a resume (the env is reset there), different from the first attempt's.
        env = make_env(spec, settings, seed=spec.seed + start_timesteps)
        if settings.normalize_kwargs is not None:
            env = VecNormalize.load(str(ckpt / "vecnormalize.pkl"), env.venv if isinstance(env, VecNormalize) else env)
        model = cls.load(ckpt / "model.zip", env=env, device="cpu")
        if (ckpt / "replay_buffer.pkl").exists():
            model.load_replay_buffer(ckpt / "replay_buffer.pkl")
        with open(ckpt / "rng.pkl", "rb") as f:
            rng = pickle.load(f)
        random.setstate(rng["python"])
        np.random.set_state(rng["numpy"])
        th.set_rng_state(rng["torch"])
        recorder.load(upto_timesteps=start_timesteps)
        clock = Clock(state["train_wall_s"], state["eval_wall_s"], state["checkpoint_wall_s"])
        attempt["from_timesteps"] = start_timesteps
        replay = getattr(model, "replay_buffer", None)
        if replay is not None and hasattr(replay, "size"):
            attempt["replay_buffer_size"] = int(replay.size())
    meta["attempts"].append(attempt)
    atomic_write_json(meta_path, meta)

    eval_env = make_eval_env(spec, settings)
    callback = _make_callback_class()(spec, run_dir, root, recorder, clock, eval_env, deadline, start_timesteps)
    # learn() counts from the loaded num_timesteps; with nothing left it only runs the final evaluation.
    remaining = max(spec.n_timesteps - model.num_timesteps, 0)
    diverged: dict[str, Any] | None = None
    try:
        model.learn(total_timesteps=remaining, callback=callback, reset_num_timesteps=ckpt is None)
    except TrainingDivergedError as exc:
        # A result, not a crash: resuming would only replay the divergence, and leaving the run
        # unfinished would drop it from the statistics (survivor bias). It is finished here, marked.
        diverged = {"at_timesteps": int(model.num_timesteps), "message": str(exc)}
    eval_env.close()
    env.close()

    stopped = callback.stopped_at is not None and diverged is None
    attempt["ended_at"] = _now()
    attempt["to_timesteps"] = int(callback.stopped_at if stopped else model.num_timesteps)
    if diverged is not None:
        attempt["diverged"] = diverged
    atomic_write_json(meta_path, meta)
    if stopped:
        return f"{spec.run_dir}: stopped at {attempt['to_timesteps']} steps (checkpoint written)"

    recorder.write()
    if diverged is None:  # a diverged model holds NaN parameters: nothing worth loading
        model.save(run_dir / "final_model.zip")
        vec_normalize = model.get_vec_normalize_env()
        if vec_normalize is not None:
            vec_normalize.save(str(run_dir / "final_vecnormalize.pkl"))
    totals = clock.totals()
    evals = recorder.rows["evals"]
    done = {
        "num_timesteps": int(model.num_timesteps),
        **totals,
        "steps_per_s": model.num_timesteps / max(totals["train_wall_s"], 1e-9),
        "n_episodes": len(recorder.rows["episodes"]),
        "n_evals": len(evals),
        "n_update_rows": len(recorder.rows["updates"]),
        # A diverged run's last evaluation is the last one before it diverged.
        "final_eval_mean_return": evals[-1]["mean_return"] if evals else None,
        "n_attempts": len(meta["attempts"]),
        "finished_at": _now(),
        **({"diverged": diverged} if diverged is not None else {}),
        "sha256": file_digests(run_dir),
    }
    atomic_write_json(run_dir / "done.json", done)
    if not keep_checkpoint:
        for name in ("checkpoint", "checkpoint.old", "checkpoint.tmp"):
            shutil.rmtree(run_dir / name, ignore_errors=True)
    if diverged is not None:
        return f"{spec.run_dir}: done, DIVERGED at {diverged['at_timesteps']} steps (recorded as finished)"
    return f"{spec.run_dir}: done, {done['num_timesteps']} steps, {done['steps_per_s']:.0f} steps/s"


# --------------------------------------------------------------------------------------------------------------
# Grids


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
    command = command or command_line()
    if jobs <= 1:
        for spec in pending:
            statuses.append(_guarded(run_one, spec, results_root, deadline, keep_checkpoint, command))
            print(statuses[-1], flush=True)
        return statuses
    _limit_threads()  # inherited by the spawned workers' environment
    context = multiprocessing.get_context("spawn")
    with cf.ProcessPoolExecutor(max_workers=jobs, mp_context=context) as pool:
        futures = {
            pool.submit(run_one, s.to_dict(), str(results_root), deadline, keep_checkpoint, command): s for s in pending
        }
        try:
            for future in cf.as_completed(futures):
                spec = futures[future]
                try:
                    statuses.append(future.result())
                except Exception as exc:
                    statuses.append(_failure(spec, results_root, exc))
                print(statuses[-1], flush=True)
        except KeyboardInterrupt:
            # The workers got the same SIGINT and are writing checkpoints; start nothing new.
            pool.shutdown(wait=True, cancel_futures=True)
            statuses.append("interrupted: running jobs checkpointed, pending jobs not started")
    return statuses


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
        atomic_write_text(run_dir / "error.txt", f"{_now()}\n{text}")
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

    specs: list[RunSpec] = []
    grids: list[tuple[dict[str, Any], Path]] = []
    for grid_path in args.grids:
        grid, grid_specs = load_grid(
            grid_path,
            hyperparams_dir=args.hyperparams_dir,
            variants=args.variants.split(",") if args.variants else None,
            envs=args.envs.split(",") if args.envs else None,
            seeds=parse_seeds(args.seeds) if args.seeds else None,
        )
        grids.append((grid, grid_path))
        specs.extend(grid_specs)
    if args.list:
        for spec in specs:
            status, steps = run_status(args.results / spec.run_dir)
            print(f"{status:8s} {steps:>9d}/{spec.n_timesteps:<9d} {spec.run_dir}")
        return 0
    stop_file = args.results / "STOP"
    if stop_file.exists():
        print(f"removing stale {stop_file}")
        stop_file.unlink()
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


if __name__ == "__main__":
    sys.exit(main())
