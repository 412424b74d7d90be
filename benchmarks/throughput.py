"""Throughput of OffPolicyPPO against SB3's PPO at identical settings (issue 5).

    python -m benchmarks.throughput                       # everything, about 15 minutes on one core
    python -m benchmarks.throughput --sections ratio --reps 5

Sections (each written to ``benchmarks/results/throughput/<section>.json`` as it finishes, and
all of them to ``THROUGHPUT.md``):

- ``ratio``: steps/s of PPO and OffPolicyPPO, interleaved in one process (the order alternates
  between repetitions) so both see the same machine load; median of the repetitions and the
  ratio OffPolicyPPO/PPO. Settings: the paper's (1024 steps, batch 32, 10 epochs, 64-64 tanh)
  and SB3 PPO's defaults (2048 steps, batch 64, 10 epochs, 64-64 tanh); OffPolicyPPO with a
  4-rollout replay, once with ``sampling='uniform'`` (K samples per update: PPO's
  gradient work, so the ratio is the overhead) and once with ``sampling='all'`` (up to 4K samples
  per update). Each measurement times whole ``learn``
  iterations (collection and update) after a warm-up that fills the replay (one iteration for PPO).
- ``reuse``: the same interleaved steps/s, of the configurations the grid runner trains: reuse_confirm.yml's
  ``offppo_reuse`` (more gradient work per environment step) against main.yml's ``ppo``.
- ``limit``: what the hardware allows an on-policy learner here: env stepping alone (a fixed action, no
  learner) and OffPolicyPPO's collection loop with a zero-cost policy (replay and bookkeeping, no network).
- ``breakdown``: where one iteration's time goes, by timing wrappers around the pieces, with acting per
  step and one gradient step per minibatch.
- ``replay_scaling``: time of one update as the replay grows, for the same data per update,
  and the replay's memory per stored step.
- ``envs``: OffPolicyPPO steps/s with 1, 2 and 4 envs, DummyVecEnv and SubprocVecEnv.

Timings are wall-clock on whatever machine runs this: compare numbers only within one output.
"""

import argparse
import dataclasses
import functools
import json
import os
import platform
import statistics
import sys
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import stable_baselines3
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

import sb3_offppo
import sb3_offppo.fast_policy as fast_policy
import sb3_offppo.offppo as offppo_module
from benchmarks.envs import algo_class, make_env, preprocess_hyperparams
from benchmarks.grid_spec import load_grid
from benchmarks.provenance import cpu_model
from sb3_offppo import OffPolicyPPO, paper_settings

RESULTS = Path(__file__).resolve().parent / "results" / "throughput"
# The paper's MuJoCo settings (Setup section), from the one place the package keeps them. The network is
# split off because the SB3-default settings use the same 64-64 tanh networks, and the replay choices because
# PPO has none: ALGOS below sets them for each OffPolicyPPO variant.
_PAPER = paper_settings()
NET: dict[str, Any] = _PAPER.pop("policy_kwargs")
for _replay_choice in ("buffer_size", "sampling", "lr_adaptation"):
    del _PAPER[_replay_choice]
SETTINGS: dict[str, dict[str, Any]] = {
    "paper": _PAPER,
    # SB3 PPO's constructor defaults (its MlpPolicy is 64-64 tanh too).
    "sb3_default": dict(n_steps=2048, batch_size=64, n_epochs=10, learning_rate=3e-4, gamma=0.99, gae_lambda=0.95),
}


# What is compared, each OffPolicyPPO with a replay of REPLAY_ROLLOUTS rollouts. "offppo" draws
# K = n_steps * n_envs samples per update (the default sampling), so it does exactly PPO's gradient
# work: the fair measure of the overhead. "offppo_all" (sampling="all") updates on the whole replay
# (up to 4K samples: up to 4 times the gradient steps). Neither adapts its step size (0.4's default
# lr_adaptation="tv" would; it costs no gradient work), so both stay what the committed figures measured.
REPLAY_ROLLOUTS = 4
ALGOS: dict[str, tuple[type[OnPolicyAlgorithm], dict[str, Any]]] = {
    "ppo": (PPO, {}),
    "offppo": (OffPolicyPPO, {"sampling": "uniform", "lr_adaptation": None}),
    "offppo_all": (OffPolicyPPO, {"sampling": "all", "lr_adaptation": None}),
}


# --compile-gradient-step: OffPolicyPPO models take the opt-in compiled gradient step (compile_gradient_step).
COMPILE_GRADIENT_STEP = False


def _with_compile_option(model: OnPolicyAlgorithm) -> OnPolicyAlgorithm:
    if isinstance(model, OffPolicyPPO):
        model.compile_gradient_step = COMPILE_GRADIENT_STEP
    return model


def make_model(
    algo: str, env_id: str, settings: str, seed: int, n_envs: int = 1, vec_env_cls: type = DummyVecEnv
) -> OnPolicyAlgorithm:
    env = make_vec_env(env_id, n_envs=n_envs, seed=seed, vec_env_cls=vec_env_cls)
    cls, algo_kwargs = ALGOS[algo]
    if cls is OffPolicyPPO:
        algo_kwargs = {**algo_kwargs, "buffer_size": REPLAY_ROLLOUTS * SETTINGS[settings]["n_steps"] * n_envs}
    return _with_compile_option(cls("MlpPolicy", env, seed=seed, policy_kwargs=NET, **SETTINGS[settings], **algo_kwargs))


GRIDS = Path(__file__).resolve().parent / "grids"
# (grid file, variant) of each configuration the reuse section compares, built as the grid runner builds it.
GRID_CONFIGS = {"offppo_reuse": ("reuse_confirm.yml", "offppo_reuse"), "ppo": ("main.yml", "ppo")}


def make_grid_model(name: str, env_id: str, seed: int) -> OnPolicyAlgorithm:
    """The model the grid runner would train for ``GRID_CONFIGS[name]`` on ``env_id`` (benchmarks/training.py)."""
    grid_file, variant = GRID_CONFIGS[name]
    _, specs = load_grid(GRIDS / grid_file, variants=[variant], envs=[env_id])
    spec = dataclasses.replace(specs[0], seed=seed)
    hyperparams, settings = preprocess_hyperparams(spec)
    env = make_env(spec, settings, seed=seed)
    return _with_compile_option(algo_class(spec.algo)(env=env, seed=seed, device="cpu", verbose=0, **hyperparams))


def steps_per_second(model: OnPolicyAlgorithm, iterations: int) -> float:
    """Warm up until an OffPolicyPPO replay is full (one iteration for PPO), then time ``iterations`` learn
    iterations (collection + update): the steady state, where ``sampling='all'`` updates on the whole replay."""
    rollout = model.n_steps * model.n_envs
    warm_up = model.replay_buffer.capacity // model.n_steps if isinstance(model, OffPolicyPPO) else 1
    model.learn(max(warm_up, 1) * rollout)
    start = time.perf_counter()
    model.learn(iterations * rollout, reset_num_timesteps=False)
    return iterations * rollout / (time.perf_counter() - start)


def interleaved(
    make: Callable[[str, int], OnPolicyAlgorithm], names: list[str], reps: int, iterations: int, label: str
) -> dict[str, list[float]]:
    """Steps/s of each named model per repetition, interleaved in one process (each goes first in turn) so all see
    the same machine load; repetition ``rep`` uses seed ``rep``."""
    samples: dict[str, list[float]] = {name: [] for name in names}
    for rep in range(reps):
        for name in names[rep % len(names) :] + names[: rep % len(names)]:
            model = make(name, rep)
            samples[name].append(steps_per_second(model, iterations))
            model.env.close()  # type: ignore[union-attr]
        print(f"{label} rep {rep}: " + ", ".join(f"{name} {values[-1]:.0f}" for name, values in samples.items()))
    return samples


def ratios(samples: dict[str, list[float]], name: str, baseline: str) -> dict[str, Any]:
    """The median ratio of ``name`` over ``baseline`` and the ratio of each repetition."""
    medians = {key: statistics.median(values) for key, values in samples.items()}
    return {
        "samples_steps_per_s": samples,
        "median_steps_per_s": medians,
        f"ratio_{name}_over_{baseline}": medians[name] / medians[baseline],
        "ratio_per_rep": [a / b for a, b in zip(samples[name], samples[baseline], strict=True)],
    }


def section_ratio(envs: list[str], reps: int, iterations: int) -> dict[str, Any]:
    results: dict[str, Any] = {}
    for env_id in envs:
        for settings in SETTINGS:
            samples = interleaved(
                lambda algo, seed, e=env_id, s=settings: make_model(algo, e, s, seed=seed),  # type: ignore[misc]
                list(ALGOS),
                reps,
                iterations,
                f"ratio {env_id} {settings}",
            )
            row = ratios(samples, "offppo", "ppo")
            row["ratio_offppo_all_over_ppo"] = row["median_steps_per_s"]["offppo_all"] / row["median_steps_per_s"]["ppo"]
            results[f"{env_id}/{settings}"] = row
    return results


def section_reuse(envs: list[str], reps: int, iterations: int) -> dict[str, Any]:
    """Interleaved steps/s of the grid configurations (``GRID_CONFIGS``)."""
    results: dict[str, Any] = {}
    for env_id in envs:
        samples = interleaved(
            lambda name, seed, e=env_id: make_grid_model(name, e, seed=seed),  # type: ignore[misc]
            list(GRID_CONFIGS),
            reps,
            iterations,
            f"reuse {env_id}",
        )
        results[env_id] = ratios(samples, "offppo_reuse", "ppo")
    return results


class ZeroCostActor:
    """Stands in for the fast policy route: the same action (zeros) and ``log mu`` every step, no network."""

    def __init__(self, kernels: Any, n_envs: int, action_dim: int) -> None:
        self.policy = kernels.policy
        self._actions = np.zeros((n_envs, action_dim), dtype=np.float32)
        self._log_probs = np.zeros(n_envs, dtype=np.float32)

    def refresh(self) -> None:
        pass

    def usable(self) -> bool:
        return True

    def defers_log_probs(self) -> bool:
        return False  # its log mu costs nothing: nothing to defer

    def act(self, obs: np.ndarray, defer: bool = False) -> tuple[np.ndarray, np.ndarray]:
        return self._actions, self._log_probs


def section_limit(env_id: str, reps: int) -> dict[str, Any]:
    """Steps/s of env stepping alone and of OffPolicyPPO's collection loop with a zero-cost policy (paper settings)."""
    n_steps = SETTINGS["paper"]["n_steps"]
    env_alone, zero_cost = [], []
    for rep in range(reps):
        env = make_vec_env(env_id, n_envs=1, seed=rep)
        env.reset()
        actions = np.zeros((1, *env.action_space.shape), dtype=np.float32)  # type: ignore[misc]
        start = time.perf_counter()
        for _ in range(n_steps):
            env.step(actions)
        env_alone.append(n_steps / (time.perf_counter() - start))
        env.close()
        model = make_model("offppo", env_id, "paper", seed=rep)
        assert isinstance(model, OffPolicyPPO)
        kernels = model._fast_policy()
        assert kernels is not None, "the zero-cost stand-in replaces the fast route"
        model._kernels = ZeroCostActor(kernels, model.n_envs, int(np.prod(model.action_space.shape)))  # type: ignore[assignment,arg-type]
        model.train = lambda: None  # type: ignore[method-assign]
        model.learn(n_steps)  # warm-up
        start = time.perf_counter()
        model.learn(3 * n_steps, reset_num_timesteps=False)
        zero_cost.append(3 * n_steps / (time.perf_counter() - start))
        model.env.close()  # type: ignore[union-attr]
        print(f"limit {env_id} rep {rep}: env alone {env_alone[-1]:.0f}, zero-cost policy {zero_cost[-1]:.0f} steps/s")
    return {
        env_id: {
            "env_alone_steps_per_s": env_alone,
            "zero_cost_policy_steps_per_s": zero_cost,
            "median_env_alone": statistics.median(env_alone),
            "median_zero_cost_policy": statistics.median(zero_cost),
        }
    }


BREAKDOWN_ORDER = (
    "env stepping",
    "acting (policy forward, sampling, log-probability)",
    "collection loop (numpy, callbacks)",
    "replay bookkeeping (add)",
    "rollout buffer add",
    "GAE",
    "replay bookkeeping (sample)",
    "no-grad recompute (forward passes)",
    "V-trace",
    "gradient steps",
    "diagnostics (KL, ESS, quantiles)",
    "collection total",
    "update total",
)


class Stopwatch:
    """Accumulates wall time of wrapped callables by label."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = defaultdict(float)

    def wrap(self, label: str, function: Callable[..., Any]) -> Callable[..., Any]:
        @functools.wraps(function)
        def timed(*args: Any, **kwargs: Any) -> Any:
            start = time.perf_counter()
            try:
                return function(*args, **kwargs)
            finally:
                self.seconds[label] += time.perf_counter() - start

        return timed


def section_breakdown(env_id: str, iterations: int) -> dict[str, Any]:
    """Per-iteration seconds of each piece, for OffPolicyPPO and PPO (paper settings)."""
    results: dict[str, Any] = {}
    for algo in ("offppo", "ppo"):
        model = make_model(algo, env_id, "paper", seed=0)
        model.learn(model.n_steps)  # warm-up
        watch = Stopwatch()
        env = model.env
        assert env is not None
        env.step = watch.wrap("env stepping", env.step)  # type: ignore[method-assign]
        model.collect_rollouts = watch.wrap("collection total", model.collect_rollouts)  # type: ignore[method-assign]
        model.train = watch.wrap("update total", model.train)  # type: ignore[method-assign]
        original_vtrace = offppo_module.vtrace
        original_pop = fast_policy.DeferredGaussianLogProbs.pop
        acting = "acting (policy forward, sampling, log-probability)"
        if isinstance(model, OffPolicyPPO):
            kernels = model._fast_policy()
            if kernels is not None:
                kernels.act = watch.wrap(acting, kernels.act)  # type: ignore[method-assign]
                # The log mu that act() leaves for the end of the rollout is acting too.
                fast_policy.DeferredGaussianLogProbs.pop = watch.wrap(acting, original_pop)  # type: ignore[method-assign]
            else:
                model.policy.get_distribution = watch.wrap(acting, model.policy.get_distribution)  # type: ignore[method-assign]
            model.replay_buffer.add = watch.wrap("replay bookkeeping (add)", model.replay_buffer.add)  # type: ignore[method-assign]
            model._sample_update_data = watch.wrap("replay bookkeeping (sample)", model._sample_update_data)  # type: ignore[method-assign]
            model._recompute_targets = watch.wrap("no-grad recompute incl. V-trace", model._recompute_targets)  # type: ignore[method-assign]
            offppo_module.vtrace = watch.wrap("V-trace", original_vtrace)  # type: ignore[assignment,arg-type]
            model._gradient_steps = watch.wrap("gradient steps", model._gradient_steps)  # type: ignore[method-assign]
            model._log_update = watch.wrap("diagnostics (KL, ESS, quantiles)", model._log_update)  # type: ignore[method-assign]
        else:
            model.policy.forward = watch.wrap(acting, model.policy.forward)  # type: ignore[method-assign]
            buffer = model.rollout_buffer
            buffer.add = watch.wrap("rollout buffer add", buffer.add)  # type: ignore[method-assign]
            buffer.compute_returns_and_advantage = watch.wrap(  # type: ignore[method-assign]
                "GAE", buffer.compute_returns_and_advantage
            )
        start = time.perf_counter()
        model.learn(iterations * model.n_steps, reset_num_timesteps=False)
        total = time.perf_counter() - start
        offppo_module.vtrace = original_vtrace
        fast_policy.DeferredGaussianLogProbs.pop = original_pop  # type: ignore[method-assign]
        seconds = dict(watch.seconds)
        collection_other = seconds["collection total"] - seconds["env stepping"]
        collection_other -= seconds.get("replay bookkeeping (add)", 0.0) + seconds.get("rollout buffer add", 0.0)
        collection_other -= seconds.get("GAE", 0.0) + seconds[acting]
        seconds["collection loop (numpy, callbacks)"] = collection_other
        if isinstance(model, OffPolicyPPO):
            seconds["no-grad recompute (forward passes)"] = seconds["no-grad recompute incl. V-trace"] - seconds["V-trace"]
            del seconds["no-grad recompute incl. V-trace"]
        # Minibatches per iteration (K samples per update, as PPO).
        minibatches = model.n_epochs * -(-model.n_steps // model.batch_size)  # type: ignore[attr-defined]
        gradient = seconds.get("gradient steps", seconds["update total"] - seconds.get("GAE", 0.0))
        results[algo] = {
            "per_iteration_seconds": {key: value / iterations for key, value in seconds.items()},
            "steps_per_s": iterations * model.n_steps / total,
            "acting_us_per_step": 1e6 * seconds[acting] / (iterations * model.n_steps),
            # PPO's update is all gradient steps but for the buffer's get; an upper bound for it.
            "gradient_step_ms": 1e3 * gradient / (iterations * minibatches),
        }
        print(f"breakdown {algo}: {results[algo]['steps_per_s']:.0f} steps/s")
    return results


def replay_nbytes(replay: Any) -> int:
    arrays = [replay.actions, replay.rewards, replay.behaviour_log_probs, replay.terminated, replay.truncated]
    observations = replay.observations.values() if isinstance(replay.observations, dict) else [replay.observations]
    total = sum(a.nbytes for a in arrays) + sum(o.nbytes for o in observations) + replay.rollout_ids.nbytes
    for terminal in replay.terminal_observations.values():
        total += sum(v.nbytes for v in terminal.values()) if isinstance(terminal, dict) else terminal.nbytes
    return total


def section_replay_scaling(env_id: str, rollouts: list[int], reps: int) -> dict[str, Any]:
    """Update time against replay size; each update uses K = n_steps samples (sampling='uniform')."""
    results: dict[str, Any] = {}
    for k in rollouts:
        env = make_vec_env(env_id, n_envs=1, seed=0)
        model = OffPolicyPPO(
            "MlpPolicy",
            env,
            seed=0,
            policy_kwargs=NET,
            buffer_size=k * 1024,
            sampling="uniform",
            lr_adaptation=None,
            **SETTINGS["paper"],
        )
        model.learn(k * 1024)  # fills the replay (and trains k times)
        times = []
        for _ in range(reps):
            start = time.perf_counter()
            model.train()
            times.append(time.perf_counter() - start)
        nbytes = replay_nbytes(model.replay_buffer)
        results[str(k)] = {
            "replay_steps": model.replay_buffer.size(),
            "update_seconds_median": statistics.median(times),
            "update_seconds": times,
            "replay_bytes": nbytes,
            "bytes_per_stored_step": nbytes / (model.replay_buffer.capacity * model.replay_buffer.n_envs),
        }
        print(f"replay {k} rollouts: update {statistics.median(times):.3f} s, {nbytes / 1e6:.1f} MB")
        env.close()
    return results


def section_envs(env_id: str, iterations: int) -> dict[str, Any]:
    results: dict[str, Any] = {}
    for vec_env_cls in (DummyVecEnv, SubprocVecEnv):
        for n_envs in (1, 2, 4):
            model = make_model("offppo", env_id, "paper", seed=0, n_envs=n_envs, vec_env_cls=vec_env_cls)
            value = steps_per_second(model, iterations)
            model.env.close()  # type: ignore[union-attr]
            results[f"{vec_env_cls.__name__}/{n_envs}"] = value
            print(f"envs {vec_env_cls.__name__} x{n_envs}: {value:.0f} steps/s")
    return results


def machine_info() -> dict[str, Any]:
    return {
        "python": platform.python_version(),
        "platform": platform.platform(),
        "processor": platform.processor(),
        "cpu": cpu_model(),
        "torch_cpu_capability": th.backends.cpu.get_cpu_capability(),
        "cpu_count": os.cpu_count(),
        "torch": th.__version__,
        "torch_threads": th.get_num_threads(),
        "stable_baselines3": stable_baselines3.__version__,
        "sb3_offppo": sb3_offppo.__version__,
        "numpy": np.__version__,
    }


def _cpu_label(machine: dict[str, Any]) -> str:
    # Sections measured before the CPU was recorded say so: numbers compare only within one CPU.
    if "cpu" not in machine:
        return "CPU not recorded"
    return f"{machine['cpu']} ({machine['torch_cpu_capability']})"


def write_json(path: Path, payload: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(payload, indent=2))
    os.replace(tmp, path)


def _per_rep(row: dict[str, Any]) -> str:
    return ", ".join(f"{r:.2f}" for r in row["ratio_per_rep"])


def render_markdown(results_dir: Path) -> str:
    lines = ["# Throughput: OffPolicyPPO against SB3 PPO", ""]
    for name in ("ratio", "reuse", "limit", "breakdown", "replay_scaling", "envs"):
        path = results_dir / f"{name}.json"
        if not path.exists():
            lines += [f"## {name}", "", "not run", ""]
            continue
        payload = json.loads(path.read_text())
        data, meta = payload["results"], payload["meta"]
        lines += [
            f"## {name}",
            "",
            f"Command: `{meta['command']}` ({meta['date']}, {meta['machine']['platform']}, "
            f"{_cpu_label(meta['machine'])}, {meta['machine']['cpu_count']} CPUs, torch {meta['machine']['torch']} "
            "with 1 thread)",
            "",
        ]
        if name == "ratio":
            lines += [
                "OffPolicyPPO with `sampling='uniform'` does PPO's gradient work (K samples per update): its ratio is the "
                "overhead. `sampling='all'` updates on the whole replay (up to 4K samples), so it pays up to "
                "4 times the gradient steps. Both with a 4-rollout replay. Medians over the repetitions.",
                "",
                "| env / settings | PPO steps/s | OffPolicyPPO (uniform) steps/s | ratio | ratio per repetition "
                "| OffPolicyPPO (all) steps/s | ratio |",
                "|---|---|---|---|---|---|---|",
            ]
            for key, row in data.items():
                med = row["median_steps_per_s"]
                lines.append(
                    f"| {key} | {med['ppo']:.0f} | {med['offppo']:.0f} | {row['ratio_offppo_over_ppo']:.2f} | "
                    f"{_per_rep(row)} | {med['offppo_all']:.0f} | {row['ratio_offppo_all_over_ppo']:.2f} |"
                )
        elif name == "breakdown":
            lines += [
                "Seconds per iteration of 1024 steps (paper settings; OffPolicyPPO with `sampling='uniform'`):",
                "",
                "| piece | OffPolicyPPO | PPO |",
                "|---|---|---|",
            ]
            keys = [
                key
                for key in BREAKDOWN_ORDER
                if key in data["offppo"]["per_iteration_seconds"] or key in data["ppo"]["per_iteration_seconds"]
            ]
            for key in keys:
                cells = [
                    f"{data[a]['per_iteration_seconds'][key]:.3f}" if key in data[a]["per_iteration_seconds"] else "-"
                    for a in ("offppo", "ppo")
                ]
                lines.append(f"| {key} | {cells[0]} | {cells[1]} |")
            lines.append(f"| steps/s | {data['offppo']['steps_per_s']:.0f} | {data['ppo']['steps_per_s']:.0f} |")
            if "acting_us_per_step" in data["offppo"]:
                lines.append(
                    f"| acting, us per step | {data['offppo']['acting_us_per_step']:.0f} "
                    f"| {data['ppo']['acting_us_per_step']:.0f} |"
                )
                lines.append(
                    f"| one gradient step (minibatch of 32), ms | {data['offppo']['gradient_step_ms']:.2f} "
                    f"| {data['ppo']['gradient_step_ms']:.2f} (update total per minibatch) |"
                )
        elif name == "reuse":
            lines += [
                "Steps/s of the configurations the grid runner trains, built as it builds them: reuse_confirm.yml's "
                "`offppo_reuse` (rollouts of 512, the whole 3-rollout replay each update: about 3 times PPO's "
                "gradient steps per environment step) against main.yml's `ppo` (the paper's settings). Medians.",
                "",
                "| env | PPO steps/s | offppo_reuse steps/s | ratio | ratio per repetition |",
                "|---|---|---|---|---|",
            ]
            for key, row in data.items():
                med = row["median_steps_per_s"]
                lines.append(
                    f"| {key} | {med['ppo']:.0f} | {med['offppo_reuse']:.0f} | "
                    f"{row['ratio_offppo_reuse_over_ppo']:.2f} | {_per_rep(row)} |"
                )
        elif name == "limit":
            lines += [
                "What an on-policy learner could reach here: env stepping alone (a fixed action), and OffPolicyPPO's "
                "collection loop (replay, bookkeeping, callbacks) with a zero-cost policy and no update. Medians.",
                "",
                "| env | env alone steps/s | env + zero-cost policy steps/s |",
                "|---|---|---|",
            ]
            for key, row in data.items():
                lines.append(f"| {key} | {row['median_env_alone']:.0f} | {row['median_zero_cost_policy']:.0f} |")
        elif name == "replay_scaling":
            lines += [
                "Each update uses 1024 samples (`sampling='uniform'`); the replay holds k rollouts of 1024 steps.",
                "",
                "| replay (rollouts) | stored steps | update seconds (median) | replay MB | bytes per stored step |",
                "|---|---|---|---|---|",
            ]
            for k, row in data.items():
                lines.append(
                    f"| {k} | {row['replay_steps']} | {row['update_seconds_median']:.3f} | "
                    f"{row['replay_bytes'] / 1e6:.2f} | {row['bytes_per_stored_step']:.0f} |"
                )
        elif name == "envs":
            lines += [
                "OffPolicyPPO with `sampling='uniform'`, paper settings, `n_steps=1024` per env.",
                "",
                "| vec env / n_envs | OffPolicyPPO steps/s |",
                "|---|---|",
            ]
            lines += [f"| {key} | {value:.0f} |" for key, value in data.items()]
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sections", default="ratio,reuse,limit,breakdown,replay_scaling,envs")
    parser.add_argument("--envs", default="Hopper-v4,HalfCheetah-v4", help="envs of the ratio section")
    parser.add_argument("--reps", type=int, default=3)
    parser.add_argument("--iterations", type=int, default=3, help="timed learn iterations per measurement")
    parser.add_argument("--rollouts", default="1,2,4,8,16,32", help="replay sizes of replay_scaling, in rollouts")
    parser.add_argument("--out", type=Path, default=RESULTS)
    parser.add_argument(
        "--compile-gradient-step",
        action="store_true",
        help="OffPolicyPPO with compile_gradient_step = True (the compile happens in each model's warm-up)",
    )
    args = parser.parse_args(argv)
    global COMPILE_GRADIENT_STEP
    COMPILE_GRADIENT_STEP = args.compile_gradient_step
    th.set_num_threads(1)
    meta = {
        "command": "python -m benchmarks.throughput " + " ".join(sys.argv[1:] if argv is None else argv),
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
        "machine": machine_info(),
    }
    envs = args.envs.split(",")
    for section in args.sections.split(","):
        if section == "ratio":
            results = section_ratio(envs, args.reps, args.iterations)
        elif section == "reuse":
            results = section_reuse(envs, args.reps, args.iterations)
        elif section == "limit":
            results = section_limit(envs[0], args.reps)
        elif section == "breakdown":
            results = section_breakdown(envs[0], args.iterations)
        elif section == "replay_scaling":
            results = section_replay_scaling(envs[0], [int(k) for k in args.rollouts.split(",")], args.reps)
        elif section == "envs":
            results = section_envs(envs[0], args.iterations)
        else:
            raise ValueError(f"unknown section {section!r}")
        write_json(args.out / f"{section}.json", {"meta": meta, "results": results})
        (args.out / "THROUGHPUT.md").write_text(render_markdown(args.out))
    print((args.out / "THROUGHPUT.md").read_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
