"""The hyperparameter files in ``hyperparams/``: every entry builds its model through the zoo."""

import argparse
from pathlib import Path
from typing import Any

import pytest
import yaml

pytest.importorskip("rl_zoo3", reason="the RL Zoo integration needs the zoo extra: pip install 'sb3-offppo[zoo]'")

from rl_zoo3.utils import ALGOS
from stable_baselines3 import PPO
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.distributions import DiagGaussianDistribution
from torch import nn

from sb3_offppo import OffPolicyPPO
from sb3_offppo.zoo import HYPERPARAMS_DIR, ExperimentManager, register

REPO = Path(__file__).resolve().parents[1]
HYPERPARAMS = REPO / "hyperparams"
FILES = ("offppo", "ppo", "sac", "td3")
PAPER_TASKS = ("Swimmer", "Hopper", "HalfCheetah", "Walker2d", "Ant", "Humanoid")
MUJOCO_ENVS = tuple(f"{task}-v{version}" for task in PAPER_TASKS for version in (4, 5))
# The `default` entry is built on an env that no file lists.
DEFAULT_ENTRY_ENV = "Acrobot-v1"
# Keys the zoo consumes itself instead of passing them to the model.
ZOO_KEYS = {"n_timesteps", "n_envs", "policy", "policy_kwargs", "normalize", "noise_type", "noise_std", "env_wrapper"}
# Keys the zoo turns into schedules: a number or "lin_<number>".
SCHEDULE_KEYS = {"learning_rate", "clip_range", "clip_range_vf"}
# Keys whose value is legitimately a string.
STRING_KEYS = {"policy", "policy_kwargs", "noise_type", "sampling", "advantage", "ent_coef", "normalize"}


def load(name: str) -> dict[str, dict[str, Any]]:
    with open(HYPERPARAMS / f"{name}.yml") as f:
        return yaml.safe_load(f)


def all_entries() -> list[Any]:
    return [
        pytest.param(name, entry, id=f"{name}-{entry}", marks=[pytest.mark.mujoco] if entry in MUJOCO_ENVS else [])
        for name in FILES
        for entry in load(name)
    ]


def build(algo: str, env_id: str, log_folder: Path) -> tuple[BaseAlgorithm, dict[str, Any]]:
    """Build the model of one entry the way `train.py` does (schedules, policy_kwargs, noise, ...)."""
    register()
    manager = ExperimentManager(
        argparse.Namespace(),
        algo,
        env_id,
        str(log_folder),
        eval_freq=-1,
        seed=0,
        verbose=0,
        config=str(HYPERPARAMS / f"{algo}.yml"),
    )
    result = manager.setup_experiment()
    assert result is not None
    return result


def test_files_ship_with_the_package() -> None:
    # sb3_offppo/hyperparams is how setup.cfg's package data reaches pip users
    for name in FILES:
        assert (HYPERPARAMS_DIR / f"{name}.yml").read_text() == (HYPERPARAMS / f"{name}.yml").read_text()


def test_files_cover_the_paper_tasks() -> None:
    assert {"default", "CartPole-v1", "Pendulum-v1", *MUJOCO_ENVS} <= set(load("offppo"))
    for name in ("ppo", "sac", "td3"):
        assert set(MUJOCO_ENVS) <= set(load(name)), name


@pytest.mark.parametrize(("name", "entry"), all_entries())
def test_values_are_typed(name: str, entry: str) -> None:
    # A number written without !!float (e.g. 3e-4) is a string to YAML; only schedules may be strings.
    for key, value in load(name)[entry].items():
        if isinstance(value, str):
            assert key in STRING_KEYS or (key in SCHEDULE_KEYS and value.startswith("lin_")), f"{entry}: {key}={value!r}"
            if key not in SCHEDULE_KEYS:
                with pytest.raises(ValueError):
                    float(value)


@pytest.mark.parametrize(("name", "entry"), all_entries())
def test_entry_builds_its_model(name: str, entry: str, tmp_path: Path) -> None:
    env_id = DEFAULT_ENTRY_ENV if entry == "default" else entry
    model, saved = build(name, env_id, tmp_path)
    try:
        assert isinstance(model, ALGOS[name])
        assert saved == dict(sorted(load(name)[entry].items()))
        assert model.n_envs == load(name)[entry].get("n_envs", 1)
        # Every plain value reached the model under its own name
        for key, value in load(name)[entry].items():
            if key in ZOO_KEYS or key in SCHEDULE_KEYS or isinstance(value, str):
                continue
            actual = getattr(model, key)
            assert (actual.frequency if key == "train_freq" else actual) == value, key
        for key in SCHEDULE_KEYS & set(load(name)[entry]):
            value = load(name)[entry][key]
            initial = float(value[len("lin_") :]) if isinstance(value, str) else float(value)
            schedule = model.lr_schedule if key == "learning_rate" else getattr(model, key)
            assert schedule(1.0) == pytest.approx(initial), key
    finally:
        assert model.env is not None
        model.env.close()


@pytest.mark.mujoco
@pytest.mark.parametrize("algo", ["offppo", "ppo"])
@pytest.mark.parametrize("env_id", ["Hopper-v4", "Humanoid-v5"])
def test_paper_settings(algo: str, env_id: str, tmp_path: Path) -> None:
    model, _ = build(algo, env_id, tmp_path)
    try:
        assert isinstance(model, (OffPolicyPPO, PPO))
        assert (model.n_steps, model.n_epochs, model.batch_size, model.n_envs) == (1024, 10, 32, 1)
        assert (model.gamma, model.gae_lambda) == (0.99, 0.95)
        assert model.lr_schedule(1.0) == model.lr_schedule(0.0) == pytest.approx(3e-4)
        assert callable(model.clip_range) and model.clip_range(1.0) == pytest.approx(0.2)
        assert model.policy.net_arch == dict(pi=[64, 64], vf=[64, 64])
        assert model.policy.activation_fn is nn.Tanh
        assert isinstance(model.policy.action_dist, DiagGaussianDistribution)
        assert model.get_vec_normalize_env() is None
        if algo == "offppo":
            assert isinstance(model, OffPolicyPPO)
            # The paper leaves the replay settings open: the algorithm's defaults apply
            defaults = OffPolicyPPO("MlpPolicy", "Pendulum-v1", _init_setup_model=False)
            for key in ("buffer_size", "sampling", "segment_length", "rho_bar", "c_bar", "weight_cap", "advantage"):
                assert getattr(model, key) == getattr(defaults, key), key
    finally:
        assert model.env is not None
        model.env.close()
