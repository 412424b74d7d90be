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
from stable_baselines3.common.env_util import make_vec_env
from torch import nn

from benchmarks import grid_spec
from sb3_offppo import OffPolicyPPO, paper_settings, reuse_settings
from sb3_offppo.zoo import HYPERPARAMS_DIR, ExperimentManager, register

REPO = Path(__file__).resolve().parents[1]
HYPERPARAMS = REPO / "hyperparams"
# offppo_paper.yml: the paper's settings, which the benchmark grids read; offppo.yml: the zoo's default.
FILES = ("offppo", "offppo_paper", "ppo", "sac", "td3")
# The zoo algorithm whose model a file's entries build.
FILE_ALGO = {"offppo_paper": "offppo"}
PAPER_TASKS = ("Swimmer", "Hopper", "HalfCheetah", "Walker2d", "Ant", "Humanoid")
MUJOCO_ENVS = tuple(f"{task}-v{version}" for task in PAPER_TASKS for version in (4, 5))
# The `default` entry is built on an env that no file lists.
DEFAULT_ENTRY_ENV = "Acrobot-v1"
# Keys the zoo consumes itself instead of passing them to the model.
ZOO_KEYS = {"n_timesteps", "n_envs", "policy", "policy_kwargs", "normalize", "noise_type", "noise_std", "env_wrapper"}
# Keys the zoo turns into schedules: a number or "lin_<number>".
SCHEDULE_KEYS = {"learning_rate", "clip_range", "clip_range_vf"}
# Keys whose value is legitimately a string.
STRING_KEYS = {
    "policy",
    "policy_kwargs",
    "noise_type",
    "sampling",
    "advantage",
    "advantage_normalization",
    "lr_adaptation",
    "lr_adaptation_scope",
    "log_std_samples",
    "ent_coef",
    "normalize",
}


def load(name: str) -> dict[str, dict[str, Any]]:
    with open(HYPERPARAMS / f"{name}.yml") as f:
        return yaml.safe_load(f)


def all_entries() -> list[Any]:
    return [
        pytest.param(name, entry, id=f"{name}-{entry}", marks=[pytest.mark.mujoco] if entry in MUJOCO_ENVS else [])
        for name in FILES
        for entry in load(name)
    ]


def build(name: str, env_id: str, log_folder: Path) -> tuple[BaseAlgorithm, dict[str, Any]]:
    """Build the model of file ``name``'s entry the way `train.py -conf <name>.yml` does (schedules, ...)."""
    algo = FILE_ALGO.get(name, name)
    register()
    manager = ExperimentManager(
        argparse.Namespace(),
        algo,
        env_id,
        str(log_folder),
        eval_freq=-1,
        seed=0,
        verbose=0,
        config=str(HYPERPARAMS / f"{name}.yml"),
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
    assert {"default", *MUJOCO_ENVS} <= set(load("offppo_paper"))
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
        assert isinstance(model, ALGOS[FILE_ALGO.get(name, name)])
        assert saved == dict(sorted(load(name)[entry].items()))
        assert model.n_envs == load(name)[entry].get("n_envs", 1)
        # Every plain value reached the model under its own name
        for key, value in load(name)[entry].items():
            if key in ZOO_KEYS or key in SCHEDULE_KEYS or isinstance(value, str):
                continue
            if key == "replay_rollouts":  # the zoo integration's key: buffer_size in rollouts
                assert model.buffer_size == value * model.n_steps * model.n_envs
                continue
            actual = getattr(model, key)
            actual = actual.frequency if key == "train_freq" else actual
            assert (list(actual) if isinstance(actual, tuple) else actual) == value, key
        for key in SCHEDULE_KEYS & set(load(name)[entry]):
            value = load(name)[entry][key]
            initial = float(value[len("lin_") :]) if isinstance(value, str) else float(value)
            schedule = model.lr_schedule if key == "learning_rate" else getattr(model, key)
            assert schedule(1.0) == pytest.approx(initial), key
    finally:
        assert model.env is not None
        model.env.close()


@pytest.mark.mujoco
@pytest.mark.parametrize("name", ["offppo_paper", "ppo"])
@pytest.mark.parametrize("env_id", ["Hopper-v4", "Humanoid-v5"])
def test_paper_settings(name: str, env_id: str, tmp_path: Path) -> None:
    model, _ = build(name, env_id, tmp_path)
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
        if name == "offppo_paper":
            assert isinstance(model, OffPolicyPPO)
            # The paper leaves the replay open: the file keeps 0.3's defaults (2 rollouts, stratified, no
            # step-size rule), which 0.4's reuse defaults changed; the rest are the algorithm's defaults.
            assert (model.buffer_size, model.sampling, model.lr_adaptation) == (2 * 1024, "stratified", None)
            defaults = OffPolicyPPO("MlpPolicy", "Pendulum-v1", _init_setup_model=False)
            for key in ("segment_length", "rho_bar", "c_bar", "weight_cap", "advantage", "advantage_normalization"):
                assert getattr(model, key) == getattr(defaults, key), key
    finally:
        assert model.env is not None
        model.env.close()


REUSE_TASKS = ("Swimmer-v4", "Hopper-v4", "HalfCheetah-v4", "Walker2d-v4", "Ant-v4")


@pytest.mark.parametrize("env_id", REUSE_TASKS)
def test_offppo_file_carries_the_confirmed_reuse_configuration(env_id: str) -> None:
    # What `--algo offppo` trains on a MuJoCo task is exactly what reuse_confirm.yml measured as offppo_reuse
    # (and reuse_humanoid.yml runs): a change to either must be made to both.
    entry = dict(load("offppo")[env_id])
    assert entry.pop("n_timesteps") == 1e6
    for grid in ("reuse_confirm", "reuse_humanoid"):
        task = env_id if grid == "reuse_confirm" else "Humanoid-v4"
        _, specs = grid_spec.load_grid(REPO / "benchmarks" / "grids" / f"{grid}.yml", variants=["offppo_reuse"], envs=[task])
        assert specs and all(spec.hyperparams == entry for spec in specs), grid


def test_offppo_file_gives_every_mujoco_task_the_same_settings() -> None:
    entries = load("offppo")
    for env_id in MUJOCO_ENVS:
        entry, hopper = dict(entries[env_id]), dict(entries["Hopper-v4"])
        assert entry.pop("n_timesteps") == (1e7 if env_id.startswith("Humanoid") else 1e6)
        hopper.pop("n_timesteps")
        assert entry == hopper, env_id


# Attributes through which a built model shows its configuration (the policy's, and OffPolicyPPO's own).
CONFIG_ATTRIBUTES = (
    "n_steps",
    "batch_size",
    "n_epochs",
    "gamma",
    "gae_lambda",
    "n_envs",
    "buffer_size",
    "sampling",
    "segment_length",
    "advantage",
    "weight_cap",
    "advantage_normalization",
    "lr_adaptation",
    "lr_target",
    "lr_adaptation_factor",
    "lr_bounds",
    "lr_adaptation_scope",
    "log_std_change_limit",
    "log_std_samples",
    "min_rollout_ess",
    "rho_bar",
    "c_bar",
)


@pytest.mark.mujoco
@pytest.mark.parametrize(("name", "settings"), [("offppo", reuse_settings), ("offppo_paper", paper_settings)])
def test_presets_are_what_the_zoo_files_build(name: str, settings: Any, tmp_path: Path) -> None:
    zoo_model, _ = build(name, "Walker2d-v4", tmp_path)
    preset_model = OffPolicyPPO("MlpPolicy", "Walker2d-v4", **settings())
    try:
        assert isinstance(zoo_model, OffPolicyPPO)
        for key in CONFIG_ATTRIBUTES:
            assert getattr(zoo_model, key) == getattr(preset_model, key), key
        assert zoo_model.lr_schedule(0.5) == pytest.approx(preset_model.lr_schedule(0.5))
        assert zoo_model.clip_range(0.5) == pytest.approx(preset_model.clip_range(0.5))
        for key in ("net_arch", "activation_fn", "ortho_init"):
            assert getattr(zoo_model.policy, key) == getattr(preset_model.policy, key), key
    finally:
        assert zoo_model.env is not None and preset_model.env is not None
        zoo_model.env.close()
        preset_model.env.close()


@pytest.mark.parametrize("settings", [reuse_settings, paper_settings])
def test_presets_scale_the_replay_with_the_envs(settings: Any) -> None:
    rollout, rollouts = (512, 3) if settings is reuse_settings else (1024, 2)
    assert settings()["buffer_size"] == rollouts * rollout
    assert settings(n_envs=4)["buffer_size"] == rollouts * rollout * 4
    for bad in (0, -1, 1.5, True, "2"):
        with pytest.raises(ValueError, match="n_envs"):
            settings(n_envs=bad)


@pytest.mark.parametrize("n_envs", [1, 3])
def test_class_defaults_are_the_confirmed_reuse_configuration(n_envs: int) -> None:
    # 0.4 made reuse_confirm.yml's offppo_reuse the defaults (above PPO with and without its step-size rule on all
    # five tasks); the preset pins each choice, so the two agree only while the defaults are that configuration.
    env = make_vec_env("Pendulum-v1", n_envs=n_envs, seed=0)
    default = OffPolicyPPO("MlpPolicy", env, seed=0)
    preset = OffPolicyPPO("MlpPolicy", env, seed=0, **reuse_settings(n_envs))
    for key in [k for k in CONFIG_ATTRIBUTES if k != "buffer_size"] + ["learning_rate", "normalize_advantage"]:
        assert getattr(default, key) == getattr(preset, key), key
    assert default.replay_buffer.capacity == preset.replay_buffer.capacity == 3 * 512  # rows of n_envs transitions
    assert default.clip_range(1.0) == preset.clip_range(1.0) == 0.1
    for key in ("net_arch", "activation_fn", "ortho_init"):
        assert getattr(default.policy, key) == getattr(preset.policy, key), key
