"""RL Zoo integration: registration, the Optuna sampler, and the zoo's scripts end to end."""

import argparse
import os
import pickle
import shutil
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

import matplotlib
import numpy as np
import optuna
import pandas as pd
import pytest

pytest.importorskip("rl_zoo3", reason="the RL Zoo integration needs the zoo extra: pip install 'sb3-offppo[zoo]'")

import rl_zoo3
import rl_zoo3.train
import yaml
from matplotlib import pyplot as plt
from optuna.storages.journal import JournalFileBackend
from rl_zoo3.hyperparams_opt import HYPERPARAMS_CONVERTER, HYPERPARAMS_SAMPLER
from rl_zoo3.plots import all_plots, plot_train
from rl_zoo3.utils import ALGOS
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env

from sb3_offppo import OffPolicyPPO
from sb3_offppo import zoo_sampler as space
from sb3_offppo.zoo import HYPERPARAMS_DIR, ExperimentManager, register, train_main
from sb3_offppo.zoo_sampler import convert_offppo_params, resolve_replay_rollouts, sample_offppo_params

REPO = Path(__file__).resolve().parents[1]
ZOO_HYPERPARAMS = Path(rl_zoo3.__file__).parent / "hyperparams"
# Tiny runs: one or two rollouts of n_steps per env
CARTPOLE_DEFAULT_REPLAY = ["--env", "CartPole-v1", "-params", "n_envs:2", "n_steps:128", "batch_size:64"]
# A replay of 4 rollouts, so that a continued run shows the carried-over replay growing.
CARTPOLE = [*CARTPOLE_DEFAULT_REPLAY, "replay_rollouts:4"]


def run(command: Sequence[str | Path], cwd: Path, timeout: float = 240, pythonpath: Path = REPO) -> str:
    """Run a command on one CPU thread; return its output, fail with it on a non-zero exit."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "MPLBACKEND": "Agg", "PYTHONPATH": str(pythonpath)}
    result = subprocess.run(
        [str(part) for part in command], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout, check=False
    )
    output = result.stdout + result.stderr
    assert result.returncode == 0, f"{command} exited with {result.returncode}:\n{output[-6000:]}"
    return output


def train_script(*args: str | Path) -> list[str | Path]:
    return [sys.executable, REPO / "train.py", "--num-threads", "1", *args]


def enjoy_script(*args: str | Path) -> list[str | Path]:
    return [sys.executable, REPO / "enjoy.py", "--num-threads", "1", *args]


def assert_zoo_layout(run_dir: Path, env_id: str, n_monitors: int) -> None:
    """What `rl_zoo3.train` writes for one run (and `enjoy.py`/`rl_zoo3.plots` read)."""
    assert (run_dir / f"{env_id}.zip").is_file()
    for name in ("config.yml", "args.yml", "command.txt"):
        assert (run_dir / env_id / name).is_file(), name
    monitors = sorted(run_dir.glob("*.monitor.csv"))
    assert len(monitors) == n_monitors
    episodes = pd.read_csv(monitors[0], skiprows=1)
    assert list(episodes.columns[:3]) == ["r", "l", "t"] and len(episodes) > 0


def replay_size(path: Path) -> int:
    with open(path, "rb") as f:
        return int(pickle.load(f).size())


# ---------------------------------------------------------------- registration


def test_register_makes_offppo_a_zoo_algorithm() -> None:
    register()
    register()  # idempotent
    assert issubclass(ALGOS["offppo"], OffPolicyPPO)
    assert HYPERPARAMS_SAMPLER["offppo"] is sample_offppo_params
    assert HYPERPARAMS_CONVERTER["offppo"] is convert_offppo_params
    assert rl_zoo3.train.ExperimentManager is ExperimentManager
    # The baselines keep the zoo's classes
    assert ALGOS["ppo"] is PPO


@pytest.mark.parametrize(
    ("algo", "env_id", "expected"),
    [
        ("offppo", "Walker2d-v4", HYPERPARAMS_DIR / "offppo.yml"),
        ("offppo", "Acrobot-v1", HYPERPARAMS_DIR / "offppo.yml"),  # its `default` entry
        # The baselines read the zoo's own tuned files, as a zoo user expects (issue 39)
        ("ppo", "Hopper-v5", ZOO_HYPERPARAMS / "ppo.yml"),
        ("td3", "Ant-v4", ZOO_HYPERPARAMS / "td3.yml"),
        ("sac", "Pendulum-v1", ZOO_HYPERPARAMS / "sac.yml"),
        ("a2c", "CartPole-v1", ZOO_HYPERPARAMS / "a2c.yml"),
    ],
)
def test_default_hyperparameter_file(algo: str, env_id: str, expected: Path, tmp_path: Path) -> None:
    register()
    manager = ExperimentManager(argparse.Namespace(), algo, env_id, str(tmp_path))
    assert Path(manager.config) == expected
    custom = tmp_path / "custom.yml"
    custom.write_text(yaml.safe_dump({env_id: {"policy": "MlpPolicy", "n_timesteps": 10}}))
    assert ExperimentManager(argparse.Namespace(), algo, env_id, str(tmp_path), config=str(custom)).config == str(custom)


def test_replay_rollouts_and_buffer_size_together_raise(tmp_path: Path) -> None:
    register()
    params = {"n_steps": 64, "batch_size": 32, "replay_rollouts": 5, "buffer_size": 1000}
    manager = ExperimentManager(argparse.Namespace(), "offppo", "CartPole-v1", str(tmp_path), eval_freq=-1, hyperparams=params)
    with pytest.raises(ValueError, match="replay_rollouts=5 and buffer_size=1000"):
        manager.setup_experiment()
    # buffer_size None (the YAML entry's value overridden away) leaves replay_rollouts in charge
    hyperparams = {"n_steps": 64, "replay_rollouts": 3, "buffer_size": None}
    resolve_replay_rollouts(hyperparams, n_envs=2)
    assert hyperparams == {"n_steps": 64, "buffer_size": 3 * 64 * 2}


def test_replay_rollouts_sizes_the_replay(tmp_path: Path) -> None:
    register()
    params = {"n_envs": 3, "n_steps": 64, "batch_size": 32, "replay_rollouts": 5}
    manager = ExperimentManager(argparse.Namespace(), "offppo", "CartPole-v1", str(tmp_path), eval_freq=-1, hyperparams=params)
    result = manager.setup_experiment()
    assert result is not None
    model, saved = result
    assert saved["replay_rollouts"] == 5
    assert isinstance(model, OffPolicyPPO) and model.buffer_size == 5 * 64 * 3
    assert model.env is not None
    model.env.close()


# ---------------------------------------------------------------- Optuna sampler


def test_sampler_draws_valid_models() -> None:
    n_envs = 2
    env = make_vec_env("Pendulum-v1", n_envs=n_envs)
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    drawn: dict[str, set] = {"sampling": set(), "weight_cap": set(), "buffer_rollouts": set()}
    for _ in range(12):
        trial = study.ask()
        hyperparams = sample_offppo_params(trial, n_actions=1, n_envs=n_envs, additional_args={})
        model = OffPolicyPPO("MlpPolicy", env, **hyperparams)  # raises ValueError on an invalid combination
        rollouts = trial.params["replay_rollouts"]
        assert model.buffer_size == rollouts * model.n_steps * n_envs
        assert model.n_steps in [2**p for p in range(space.N_STEPS_POW[0], space.N_STEPS_POW[1] + 1)]
        assert model.batch_size <= model.n_steps * n_envs
        assert 0.8 <= model.gae_lambda < 1.0
        assert trial.user_attrs["buffer_size"] == model.buffer_size
        # The converter (used for --trial-id) gives the same values, the replay in rollouts
        converted = convert_offppo_params(trial.params)
        assert converted.pop("replay_rollouts") == rollouts
        assert converted == {key: value for key, value in hyperparams.items() if key != "buffer_size"}
        drawn["sampling"].add(model.sampling)
        drawn["weight_cap"].add(model.weight_cap)
        drawn["buffer_rollouts"].add(rollouts)
        study.tell(trial, 0.0)
    # The search space is really searched
    assert len(drawn["sampling"]) > 1 and len(drawn["weight_cap"]) > 1 and len(drawn["buffer_rollouts"]) > 1
    env.close()


# ---------------------------------------------------------------- bad input (in process)


def test_unknown_algorithm_is_argparse_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as excinfo:
        train_main(["--algo", "offpo", "--env", "CartPole-v1", "-f", str(tmp_path)])
    assert excinfo.value.code == 2
    assert "invalid choice: 'offpo'" in capsys.readouterr().err


def test_unknown_env_is_zoo_error(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="CartPol-v1 not found in gym registry, you maybe meant CartPole-v1"):
        train_main(["--env", "CartPol-v1", "-f", str(tmp_path)])


def test_unknown_yaml_key_is_zoo_error(tmp_path: Path) -> None:
    with pytest.raises(TypeError, match="unexpected keyword argument 'n_step'") as excinfo:
        train_main([*CARTPOLE, "n_step:64", "-n", "10", "-f", str(tmp_path)])
    # The error comes from the zoo building the model, not from inside sb3_offppo
    assert "sb3_offppo" not in str(excinfo.traceback[-1].path)


@pytest.mark.parametrize(
    ("value", "name"),
    [("sampling:'newest'", "sampling"), ("gae_lambda:1.5", "gae_lambda"), ("buffer_size:100", "buffer_size")],
)
def test_invalid_yaml_value_is_offppo_value_error(value: str, name: str, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=name):
        train_main([*CARTPOLE_DEFAULT_REPLAY, value, "-n", "10", "-f", str(tmp_path)])


# ---------------------------------------------------------------- end to end (subprocesses)


def test_train_enjoy_continue_cartpole(tmp_path: Path) -> None:
    logs = tmp_path / "logs"
    output = run(
        train_script(
            *CARTPOLE, "-n", "512", "--seed", "3", "--eval-freq", "256", "--eval-episodes", "2", "--save-replay-buffer"
        ),
        cwd=tmp_path,
    )
    run_dir = logs / "offppo" / "CartPole-v1_1"
    assert "Loading hyperparameters from: " + str(HYPERPARAMS_DIR / "offppo.yml") in output
    assert_zoo_layout(run_dir, "CartPole-v1", n_monitors=2)
    assert (run_dir / "best_model.zip").is_file()
    assert np.load(run_dir / "evaluations.npz")["results"].shape == (2, 2)  # 2 evaluations of 2 episodes
    config = yaml.load((run_dir / "CartPole-v1" / "config.yml").read_text(), Loader=yaml.UnsafeLoader)
    assert dict(config)["n_steps"] == 128 and dict(config)["n_envs"] == 2
    args = yaml.load((run_dir / "CartPole-v1" / "args.yml").read_text(), Loader=yaml.UnsafeLoader)
    assert args["algo"] == "offppo" and args["seed"] == 3
    model = OffPolicyPPO.load(run_dir / "CartPole-v1.zip")
    assert model.num_timesteps == 512 and model.n_steps == 128
    first_replay = replay_size(run_dir / "replay_buffer.pkl")

    output = run(enjoy_script("--env", "CartPole-v1", "-f", logs, "--no-render", "-n", "300"), cwd=tmp_path)
    assert f"Loading {run_dir / 'CartPole-v1.zip'}" in output
    assert "Episode Reward:" in output and "Mean reward:" in output

    # -i continues from the saved agent and its replay
    output = run(
        train_script(*CARTPOLE, "-n", "256", "--eval-freq", "-1", "-i", run_dir / "CartPole-v1.zip", "--save-replay-buffer"),
        cwd=tmp_path,
    )
    assert "Loading pretrained agent" in output and "Loading replay buffer" in output
    second = logs / "offppo" / "CartPole-v1_2"
    assert_zoo_layout(second, "CartPole-v1", n_monitors=2)
    # two rollouts from the first run plus one new: the replay was carried over
    assert replay_size(second / "replay_buffer.pkl") == first_replay * 3 // 2


@pytest.mark.mujoco
def test_hopper_with_zoo_flags_and_baseline_comparison(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    logs = tmp_path / "logs"
    common = ["--env", "Hopper-v4", "-n", "1024", "--eval-freq", "512", "--eval-episodes", "2", "--seed", "0"]
    tensorboard: list[str | Path] = ["-tb", tmp_path / "tb", "--save-freq", "512"]
    run(train_script(*common, "-params", "n_steps:256", "batch_size:64", *tensorboard), cwd=tmp_path)
    run_dir = logs / "offppo" / "Hopper-v4_1"
    assert_zoo_layout(run_dir, "Hopper-v4", n_monitors=1)
    assert (run_dir / "rl_model_512_steps.zip").is_file() and (run_dir / "rl_model_1024_steps.zip").is_file()
    assert list((tmp_path / "tb" / "Hopper-v4").glob("OffPolicyPPO_1/events.out.tfevents.*"))
    # The PPO baseline through the same entry point, into the same log folder: the zoo's own tuned entry
    output = run(train_script("--algo", "ppo", *common, "-params", "n_steps:512", "batch_size:64"), cwd=tmp_path)
    assert "Loading hyperparameters from: " + str(ZOO_HYPERPARAMS / "ppo.yml") in output
    assert_zoo_layout(logs / "ppo" / "Hopper-v4_1", "Hopper-v4", n_monitors=1)
    config = yaml.load((logs / "ppo" / "Hopper-v4_1" / "Hopper-v4" / "config.yml").read_text(), Loader=yaml.UnsafeLoader)
    assert dict(config)["normalize"] is True  # the zoo's Hopper-v4 entry, not the paper-settings file

    # The zoo's plots read both (run in this process: they parse sys.argv like the scripts)
    matplotlib.use("Agg")
    figure = tmp_path / "comparison"
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(
        sys, "argv", ["all_plots", "-a", "offppo", "ppo", "-e", "Hopper-v4", "-f", "logs", "--no-display", "-o", str(figure)]
    )
    all_plots()
    with open(f"{figure}.pkl", "rb") as f:
        results = pickle.load(f)
    assert set(results["Hopper-v4"]) == {"OFFPPO-logs", "PPO-logs"}
    for curve in results["Hopper-v4"].values():
        assert list(curve["timesteps"]) == [512, 1024]
    plt.close("all")
    monkeypatch.setattr(sys, "argv", ["plot_train", "-a", "offppo", "-e", "Hopper-v4", "-f", "logs", "-w", "1"])
    plot_train()
    (axes,) = plt.gcf().axes
    assert len(axes.lines) == 1  # one training curve, from the one offppo run
    plt.close("all")


def test_subproc_vec_env(tmp_path: Path) -> None:
    run(train_script(*CARTPOLE, "-n", "256", "--eval-freq", "-1", "--vec-env", "subproc"), cwd=tmp_path)
    run_dir = tmp_path / "logs" / "offppo" / "CartPole-v1_1"
    assert_zoo_layout(run_dir, "CartPole-v1", n_monitors=2)
    args = yaml.load((run_dir / "CartPole-v1" / "args.yml").read_text(), Loader=yaml.UnsafeLoader)
    assert args["vec_env"] == "subproc"
    assert OffPolicyPPO.load(run_dir / "CartPole-v1.zip").num_timesteps == 256


def test_optimize_shared_storage_and_trial_reload(tmp_path: Path) -> None:
    storage = tmp_path / "optuna" / "study.log"
    optimize: list[str | Path] = [
        *("--env", "CartPole-v1", "-n", "300", "-params", "n_envs:1", "n_epochs:2"),
        *("-optimize", "--n-trials", "2", "--n-startup-trials", "1", "--n-evaluations", "1", "--eval-episodes", "2"),
        *("--storage", storage, "--study-name", "shared", "--no-optim-plots"),
    ]
    output = run(train_script(*optimize, "--sampler", "random", "--pruner", "median", "--seed", "1"), cwd=tmp_path)
    assert "Number of finished trials:  2" in output
    reports = list((tmp_path / "logs" / "offppo").glob("report_CartPole-v1_2-trials-300-random-median_*.csv"))
    assert len(reports) == 1
    assert {"params_replay_rollouts", "params_sampling", "params_weight_cap"} <= set(pd.read_csv(reports[0]).columns)
    # A second worker on the same storage joins the study
    output = run(train_script(*optimize, "--sampler", "tpe", "--pruner", "halving", "--seed", "2"), cwd=tmp_path)
    assert "Using an existing study" in output and "Number of finished trials:  4" in output

    # Train with a stored trial's hyperparameters (the zoo ignores --trial-id 0, so use trial 1)
    journal = optuna.storages.JournalStorage(JournalFileBackend(str(storage)))
    trial = optuna.load_study(study_name="shared", storage=journal).trials[1]
    output = run(
        train_script(
            *("--env", "CartPole-v1", "-n", "64", "--eval-freq", "-1", "-params", "n_envs:2", "n_epochs:2"),
            *("--storage", storage, "--study-name", "shared", "--trial-id", "1"),
        ),
        cwd=tmp_path,
    )
    assert "Loading from Optuna study..." in output
    run_dir = max((tmp_path / "logs" / "offppo").glob("CartPole-v1_*"), key=lambda path: int(path.name.split("_")[-1]))
    model = OffPolicyPPO.load(run_dir / "CartPole-v1.zip")
    assert model.n_steps == 2 ** trial.params["n_steps_pow"] and model.sampling == trial.params["sampling"]
    assert model.buffer_size == trial.params["replay_rollouts"] * model.n_steps * 2


def test_pip_installed_console_scripts_and_modules(tmp_path: Path) -> None:
    # A non-editable install of a copy of the checkout: the hyperparameter files must be in it
    source, target, elsewhere = tmp_path / "source", tmp_path / "site", tmp_path / "elsewhere"
    shutil.copytree(
        REPO,
        source,
        symlinks=True,
        ignore=shutil.ignore_patterns(
            ".git", "logs", "build", "dist", "*.egg-info", "__pycache__", ".*_cache", "results", "runs", "quickstart"
        ),
    )
    pip = [sys.executable, "-m", "pip", "install", "--no-deps", "--no-build-isolation", "--no-index", "-q"]
    run([*pip, "--target", target, "."], cwd=source)
    for name in ("offppo", "ppo", "sac", "td3"):
        installed = target / "sb3_offppo" / "hyperparams" / f"{name}.yml"
        assert not installed.is_symlink() and installed.read_text() == (REPO / "hyperparams" / f"{name}.yml").read_text()
    # The console scripts point at the zoo entry points, and the modules behind python -m exist
    (entry_points,) = target.glob("sb3_offppo-*.dist-info/entry_points.txt")
    assert "offppo-train = sb3_offppo.zoo:train_main" in entry_points.read_text()
    assert "offppo-enjoy = sb3_offppo.zoo:enjoy_main" in entry_points.read_text()
    assert (target / "bin" / "offppo-enjoy").is_file() and (target / "sb3_offppo" / "train.py").is_file()
    # Run one console script and one module, from a directory that is not the checkout
    elsewhere.mkdir()
    cartpole = ["--env", "CartPole-v1", "-params", "n_envs:1", "n_steps:256", "batch_size:64", "--eval-freq", "-1"]
    output = run([target / "bin" / "offppo-train", *cartpole, "-n", "256"], cwd=elsewhere, pythonpath=target)
    assert "Loading hyperparameters from: " + str(target / "sb3_offppo" / "hyperparams" / "offppo.yml") in output
    assert (elsewhere / "logs" / "offppo" / "CartPole-v1_1" / "CartPole-v1.zip").is_file()
    # rl-zoo3's enjoy prints "Mean reward:" only once an episode has ended. CartPole-v1 truncates at 500
    # steps, so 600 steps end one whatever the briefly trained policy does (with 200, a policy that
    # happened to balance the pole for 200 steps printed nothing).
    enjoy = ["--env", "CartPole-v1", "-f", "logs", "--no-render", "-n", "600"]
    output = run([sys.executable, "-m", "sb3_offppo.enjoy", *enjoy], cwd=elsewhere, pythonpath=target)
    assert "Mean reward:" in output
