"""A short Off-Policy PPO run with a progress bar: saves the model and a learning-curve plot.

python -m sb3_offppo.quickstart                      # Hopper-v4, 50k steps, into ./quickstart/
python -m sb3_offppo.quickstart --settings paper     # the paper's settings instead of the reuse configuration
python -m sb3_offppo.quickstart --env Walker2d-v4 --timesteps 200000 --out runs/walker
"""

import argparse
import pathlib
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.monitor import load_results

from sb3_offppo import OffPolicyPPO
from sb3_offppo.presets import paper_settings, reuse_settings

# --settings: the recommended reuse configuration (the default) or the paper's settings.
SETTINGS: dict[str, Callable[[], dict[str, Any]]] = {"reuse": reuse_settings, "paper": paper_settings}


def plot_learning_curve(monitor_dir: pathlib.Path, title: str, path: pathlib.Path) -> None:
    """Episode returns against environment steps, with a moving average over 10 episodes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    episodes = load_results(str(monitor_dir))
    steps = episodes["l"].cumsum().to_numpy()
    returns = episodes["r"].to_numpy()
    window = min(10, len(returns))
    smoothed = np.convolve(returns, np.ones(window) / window, mode="valid") if window else returns
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(steps, returns, alpha=0.3, label="episode return")
    ax.plot(steps[window - 1 :], smoothed, label=f"mean of {window} episodes")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("return")
    ax.set_title(title)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _positive_int(text: str) -> int:
    """argparse type of ``--timesteps``: an integer >= 1 (with none, no update runs and there is nothing to show)."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}")
    return value


def main(argv: list[str] | None = None) -> pathlib.Path:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="Hopper-v4", help="Gymnasium env id")
    parser.add_argument("--timesteps", type=_positive_int, default=50_000, help="environment steps to train for")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--settings",
        choices=sorted(SETTINGS),
        default="reuse",
        help="reuse: the recommended reuse configuration (sb3_offppo.reuse_settings); paper: the paper's settings",
    )
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("quickstart"), help="output folder")
    args = parser.parse_args(argv)
    try:  # a mistyped id fails here, with gymnasium's suggestion, before the output folder is made
        gym.spec(args.env)
    except gym.error.Error as exc:
        parser.error(f"--env {args.env}: {exc}")

    th.set_num_threads(1)  # small MLPs train fastest on one thread
    args.out.mkdir(parents=True, exist_ok=True)
    env = make_vec_env(args.env, n_envs=1, seed=args.seed, monitor_dir=str(args.out))
    model = OffPolicyPPO("MlpPolicy", env, seed=args.seed, verbose=0, **SETTINGS[args.settings]())
    model.learn(args.timesteps, progress_bar=True)

    model_path = args.out / f"offppo_{args.env}.zip"
    model.save(model_path)
    plot_path = args.out / f"learning_curve_{args.env}.png"
    plot_learning_curve(args.out, f"OffPolicyPPO ({args.settings} settings) on {args.env} (seed {args.seed})", plot_path)
    stats = model.last_update_stats
    print(f"saved {model_path} and {plot_path}")
    print(
        f"last update: KL(pi_old||pi_new)={stats['kl_pi_old_pi_new']:.4f} ESS={stats['ess']:.3f} "
        f"data age={stats['data_age']:.2f} rollouts"
    )
    return plot_path


if __name__ == "__main__":
    main()
