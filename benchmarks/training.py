"""Training of one run: the callback that records episodes, evaluations and per-update diagnostics and writes
checkpoints at update boundaries, stopping on request, and resuming from the last checkpoint."""

from __future__ import annotations

import contextlib
import json
import os
import pickle
import random
import shutil
import signal
import socket
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.envs import add_action_noise, algo_class, evaluation_seed, make_env, make_eval_env, preprocess_hyperparams
from benchmarks.grid_spec import RunSpec
from benchmarks.provenance import changed_packages, collect_versions, command_line, utc_now
from benchmarks.storage import (
    atomic_write_json,
    csv_path,
    file_digests,
    find_checkpoint,
    finished_status,
    read_csv_rows,
    read_json,
    run_lock,
    swap_in_checkpoint,
    write_csv_atomic,
)

#: test hook: after writing a checkpoint at >= this many steps, the process SIGKILLs itself (a real kill).
KILL_ENV_VAR = "SB3_OFFPPO_BENCH_KILL_AT"


def format_returns(returns: Any) -> str:
    """Per-episode returns as ``evals.csv`` keeps them: 3 decimals, ``;``-separated."""
    return ";".join(f"{r:.3f}" for r in returns)


# --------------------------------------------------------------------------------------------------------------
# Stopping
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
    """Rows of the three CSV files, kept in memory and rewritten atomically, each to the file
    :func:`~benchmarks.storage.csv_path` names when the attempt starts: a run begun before the per-update CSV was
    compressed resumes into its plain ``updates.csv``, a new one writes ``updates.csv.gz``."""

    FILES = ("episodes", "evals", "updates")

    def __init__(self, run_dir: Path) -> None:
        self.run_dir = run_dir
        self.paths = {name: csv_path(run_dir, name) for name in self.FILES}
        self.rows: dict[str, list[dict[str, Any]]] = {name: [] for name in self.FILES}

    def load(self, upto_timesteps: int, checkpoint_rows: dict[str, int] | None = None) -> None:
        """Rows of a previous attempt up to the checkpoint; later rows belong to the lost part of the run.

        ``checkpoint_rows``: the rows each file had when the checkpoint was written (its ``state.json``). Fewer now
        means the files are older than the checkpoint (a checkout of partial results under a newer local
        checkpoint): resuming would leave a gap in the curve, so it is refused."""
        for name in self.FILES:
            rows = read_csv_rows(self.paths[name])
            self.rows[name] = [r for r in rows if int(r["timesteps"]) <= upto_timesteps]
            expected = (checkpoint_rows or {}).get(name)
            if expected is not None and len(self.rows[name]) < expected:
                raise ValueError(
                    f"{self.paths[name]} holds {len(self.rows[name])} rows up to the checkpoint's {upto_timesteps} steps, "
                    f"the checkpoint recorded {expected}: the files are older than the checkpoint. Restore them, or "
                    f"delete {self.run_dir / 'checkpoint'} to rerun from the start"
                )

    def write(self) -> None:
        for name in self.FILES:
            write_csv_atomic(self.paths[name], self.rows[name])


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

                from benchmarks.matched_ppo import rollout_states

                model: Any = self.model  # an on-policy algorithm with a RolloutBuffer (track_kl)
                states = rollout_states(model.rollout_buffer)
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
            state = {"num_timesteps": self.num_timesteps, "written_at": utc_now(), **self.clock.totals()}
            state["rows"] = {name: len(rows) for name, rows in self.recorder.rows.items()}
            atomic_write_json(tmp / "state.json", state)
            swap_in_checkpoint(self.run_dir)
            self.next_checkpoint = (self.num_timesteps // self.spec.checkpoint_freq + 1) * self.spec.checkpoint_freq
            if self.kill_at is not None and self.num_timesteps >= self.kill_at:
                os.kill(os.getpid(), signal.SIGKILL)

    return BenchmarkCallback


# --------------------------------------------------------------------------------------------------------------
# One run


def limit_threads() -> None:
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[var] = "1"
    import torch as th

    th.set_num_threads(1)


#: Where the hyperparameters were read (an absolute path of the checkout that wrote spec.json): provenance, not
#: the experiment; ``hyperparams`` holds the values. A run started in one checkout resumes in another.
PROVENANCE_FIELDS = frozenset({"hyperparams_source"})

#: Pins added to grid files after some of their runs had started, with the value those runs trained with (the
#: class default of the time; ``None``: the argument was off or did not exist yet, as sb3_offppo's LEGACY_VALUES
#: says for a saved model). A run whose ``spec.json`` lacks the key and whose grid now pins it to this value is the
#: same experiment; a pin to any other value is not.
LATER_PINS: dict[str, Any] = {
    "advantage_normalization": "unweighted",
    "lr_adaptation": None,
    "lr_target": None,
    "lr_adaptation_factor": None,
    "lr_bounds": [1.0e-6, 1.0e-2],
    "lr_adaptation_scope": "all",
    "log_std_change_limit": None,
    "log_std_samples": "all",
    "min_rollout_ess": None,
}


def different_experiment_fields(stored: dict[str, Any], spec: dict[str, Any]) -> list[str]:
    """The fields, provenance aside, in which a run folder's ``spec.json`` differs from the spec to run; a
    hyperparameter is named as ``hyperparams.<key>``. A hyperparameter that ``stored`` lacks and ``spec`` pins to
    the value the run had (:data:`LATER_PINS`) is no difference."""
    spec = json.loads(json.dumps(spec))  # as spec.json would hold it (a tuple reads back as a list)
    fields = [k for k in (set(stored) | set(spec)) - PROVENANCE_FIELDS - {"hyperparams"} if stored.get(k) != spec.get(k)]
    stored_hp, spec_hp = stored.get("hyperparams") or {}, spec.get("hyperparams") or {}
    for key in sorted(set(stored_hp) | set(spec_hp)):
        if key not in stored_hp and key in LATER_PINS and spec_hp[key] == LATER_PINS[key]:
            continue
        if key not in stored_hp or key not in spec_hp or stored_hp[key] != spec_hp[key]:
            fields.append(f"hyperparams.{key}")
    return sorted(fields)


def other_experiment(spec: RunSpec, results_root: Path) -> str | None:
    """Why the run's folder is not this spec's (its ``spec.json`` is another experiment), or None where it has none
    or the same one."""
    run_dir = Path(results_root) / spec.run_dir
    if not (run_dir / "spec.json").exists():
        return None
    diff = different_experiment_fields(read_json(run_dir / "spec.json"), spec.to_dict())
    if not diff:
        return None
    return f"{run_dir} holds a different experiment ({', '.join(diff)} differ from its spec.json); move it away to rerun"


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
    # Before the done check too: a finished run of another experiment is not this one's result. (The command line
    # checks every run before it starts any; this holds for a folder written since, and for a caller of run_one.)
    conflict = other_experiment(spec, root)
    if conflict:
        raise ValueError(conflict)
    if (run_dir / "done.json").exists():
        return finished_status(spec, root)
    if stop_requested(root, deadline):  # before the folder: a run never started leaves none (the report's "running")
        return f"{spec.run_dir}: not started (stop requested)"
    run_dir.mkdir(parents=True, exist_ok=True)
    if not (run_dir / "spec.json").exists():
        atomic_write_json(run_dir / "spec.json", spec.to_dict())

    limit_threads()
    with contextlib.ExitStack() as stack:
        with contextlib.suppress(ValueError):  # signal handlers can only be set in a main thread (Ray may differ)
            for sig in (signal.SIGINT, signal.SIGTERM):
                previous = signal.signal(sig, StopFlag.handler)
                stack.callback(signal.signal, sig, previous)
        stack.enter_context(run_lock(run_dir))
        if (run_dir / "done.json").exists():  # another runner finished it while this one started: never retrain it
            return finished_status(spec, root)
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
    attempt: dict[str, Any] = {"started_at": utc_now(), "command": command, "host": socket.gethostname(), "versions": versions}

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
        recorder.load(upto_timesteps=start_timesteps, checkpoint_rows=state.get("rows"))
        clock = Clock(state["train_wall_s"], state["eval_wall_s"], state["checkpoint_wall_s"])
        attempt["from_timesteps"] = start_timesteps
        replay = getattr(model, "replay_buffer", None)
        if replay is not None and hasattr(replay, "size"):
            attempt["replay_buffer_size"] = int(replay.size())
        changed = changed_packages(meta["attempts"][-1].get("versions", {}), versions) if meta["attempts"] else {}
        if changed:  # the run goes on (its steps so far are valid), but says its two halves ran different code
            attempt["versions_changed"] = changed
            print(
                f"{spec.run_dir}: resumes at {start_timesteps} steps under other versions: {_changes(changed)}",
                file=sys.stderr,
                flush=True,
            )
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
    attempt["ended_at"] = utc_now()
    attempt["to_timesteps"] = int(callback.stopped_at if stopped else model.num_timesteps)
    if diverged is not None:
        attempt["diverged"] = diverged
    atomic_write_json(meta_path, meta)
    if stopped:
        return f"{spec.run_dir}: stopped at {attempt['to_timesteps']} steps (checkpoint written){_versions_note(attempt)}"

    recorder.write()
    if diverged is None:  # a diverged model holds NaN parameters: nothing worth loading
        model.save(run_dir / "final_model.zip")
        vec_normalize = model.get_vec_normalize_env()
        if vec_normalize is not None:
            vec_normalize.save(str(run_dir / "final_vecnormalize.pkl"))
    totals = clock.totals()
    evals = recorder.rows["evals"]
    # An earlier attempt's failure (backends._failure) is past once the run has finished; left, it reads as this run's.
    (run_dir / "error.txt").unlink(missing_ok=True)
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
        "finished_at": utc_now(),
        **({"diverged": diverged} if diverged is not None else {}),
        "sha256": file_digests(run_dir),
    }
    atomic_write_json(run_dir / "done.json", done)
    if not keep_checkpoint:
        for name in ("checkpoint", "checkpoint.old", "checkpoint.tmp"):
            shutil.rmtree(run_dir / name, ignore_errors=True)
    if diverged is not None:
        return f"{spec.run_dir}: done, DIVERGED at {diverged['at_timesteps']} steps (recorded as finished)"
    return f"{spec.run_dir}: done, {done['num_timesteps']} steps, {done['steps_per_s']:.0f} steps/s{_versions_note(attempt)}"


def _changes(changed: dict[str, list[Any]]) -> str:
    """``torch 2.12.0 -> 2.13.0, numpy 2.4.5 -> 2.4.6`` from :func:`changed_packages`."""
    return ", ".join(f"{name} {before} -> {after}" for name, (before, after) in changed.items())


def _versions_note(attempt: dict[str, Any]) -> str:
    """``; resumed under other versions: torch 2.12.0 -> 2.13.0`` for an attempt that did, else ``""``."""
    changed = attempt.get("versions_changed")
    return f"; resumed under other versions: {_changes(changed)}" if changed else ""
