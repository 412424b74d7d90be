"""Which stored rollouts narrow the policy: per age of the replay's data, the gradient of OffPolicyPPO's clipped
surrogate with respect to the Gaussian's ``log_std``, at ``pi = pi_old`` (the start of an update; issue 39).

Under reuse the policy's std falls faster than PPO's (``benchmarks/results/zoo_confirm/notes.md``); leaving the
older rollouts out of ``log_std``'s gradient stops the fall on some tasks and not others
(``benchmarks/results/zoo_screen3/notes.md``). This measures, on one stored replay, which ages push the std which
way, before a rule is chosen.

At ``pi = pi_old`` every ratio is 1, inside the clip, so the loss ``-(1/n) sum w A ratio`` has the per-sample
gradient ``d_i = -(1/n) w_i A_i (z_i^2 - 1)`` per action dimension, ``z = (a - mean) / std``. The advantages are
normalised over the whole update (the gradient steps normalise per minibatch, the same on average). Positive ``d``
means gradient descent narrows the policy. Reported per age: the samples, mean ``w``, the raw advantages' mean and
standard deviation, and ``n`` times the mean of ``d`` over the age's samples and the action dimensions (so that
ages of different sizes compare per sample).

A runner checkpoint is written after an update and before the next collection: that collection adds a rollout and
drops the oldest, so the ages printed here are one less than those the next update sees.

    python -m benchmarks.age_gradient RUN_DIR [RUN_DIR ...]   # each run folder's checkpoint/ (or checkpoint.old/)
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import torch as th


def age_gradients(model: Any) -> list[dict[str, float]]:
    """One row per age of the data that ``model``'s next update would sample from its replay, as the module says.
    ``model`` is an OffPolicyPPO with a diagonal-Gaussian policy and a filled replay."""
    if not isinstance(getattr(model.policy, "log_std", None), th.nn.Parameter):
        raise ValueError(f"age_gradients needs a Gaussian policy with a log_std parameter, got {type(model.policy).__name__}")
    model.policy.set_training_mode(False)
    with th.no_grad():
        batch = model._recompute_targets(model._sample_update_data())
        n = batch.returns.shape[0]
        ages = batch.ages.reshape(n).long()
        pi_old = batch.old_distribution  # the policy as the update starts, computed with the targets
        z2 = ((batch.actions - pi_old.loc) / pi_old.scale) ** 2
        advantages = batch.advantages
        normalised = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
        per_sample = -(batch.weights * normalised).unsqueeze(1) * (z2 - 1) / n  # d_i, [n, d]
    rows = []
    for age in sorted(set(ages.tolist())):
        mask = ages == age
        rows.append(
            {
                "age": float(age),
                "samples": float(mask.sum()),
                "mean_w": float(batch.weights[mask].mean()),
                "advantage_mean": float(advantages[mask].mean()),
                "advantage_sd": float(advantages[mask].std()),
                "push_down_per_sample": float(per_sample[mask].mean() * n),
            }
        )
    return rows


def load_checkpoint(run_dir: Path) -> Any:
    """The run's model as its newest checkpoint holds it, with its replay and VecNormalize statistics."""
    from stable_baselines3.common.vec_env import VecNormalize

    from benchmarks.envs import algo_class, make_env, preprocess_hyperparams
    from benchmarks.grid_spec import RunSpec
    from benchmarks.storage import find_checkpoint, read_json

    checkpoint = find_checkpoint(run_dir)
    if checkpoint is None:
        raise ValueError(f"{run_dir} has no complete checkpoint (a finished run keeps none)")
    spec = RunSpec.from_dict(read_json(run_dir / "spec.json"))
    if spec.algo != "offppo":
        raise ValueError(f"{run_dir} is a {spec.algo} run; age_gradients reads OffPolicyPPO's replay")
    _, settings = preprocess_hyperparams(spec)
    env = make_env(spec, settings, seed=spec.seed)
    if settings.normalize_kwargs is not None:
        env = VecNormalize.load(str(checkpoint / "vecnormalize.pkl"), env.venv if isinstance(env, VecNormalize) else env)
    model = algo_class(spec.algo).load(checkpoint / "model.zip", env=env, device="cpu")
    model.load_replay_buffer(checkpoint / "replay_buffer.pkl")
    return model


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dirs", nargs="+", type=Path)
    args = parser.parse_args(argv)
    print("| run | steps | age | samples | mean w | advantage mean | advantage sd | push down per sample |")
    print("|---|---|---|---|---|---|---|---|")
    for run_dir in args.run_dirs:
        model = load_checkpoint(run_dir)
        for row in age_gradients(model):
            print(
                f"| {run_dir} | {model.num_timesteps} | {row['age']:.0f} | {row['samples']:.0f} | {row['mean_w']:.3f} | "
                f"{row['advantage_mean']:+.4f} | {row['advantage_sd']:.4f} | {row['push_down_per_sample']:+.4f} |"
            )


if __name__ == "__main__":
    main()
