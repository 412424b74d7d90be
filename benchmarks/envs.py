"""A run's hyperparameters as rl-zoo3 files write them -> constructor arguments, env settings and envs
(as ``rl_zoo3.exp_manager.ExperimentManager`` does)."""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Callable
from typing import Any

import numpy as np

from benchmarks.grid_spec import ALGOS, RunSpec

EVAL_SEED_OFFSET = 1_000_000  # eval episodes never share env seeds with training


def evaluation_seed(run_seed: int, n_evals_before: int) -> int:
    """The env seed of a run's evaluation number ``n_evals_before`` (0-based): the same whether or not it resumed."""
    return EVAL_SEED_OFFSET + 1000 * run_seed + n_evals_before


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
