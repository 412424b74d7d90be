"""benchmarks/age_gradient.py: the per-age log_std gradient at pi = pi_old, against autograd on each age's part of
the clipped surrogate (SB3's evaluate_actions, not the closed form under test), and its command on a run folder."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from benchmarks import age_gradient, grid_spec, training
from sb3_offppo import OffPolicyPPO
from sb3_offppo.objective import clipped_surrogate
from tests.test_benchmarks import write_grid


def test_age_gradients_are_autograds_per_age_of_the_surrogate_at_pi_old() -> None:
    model = OffPolicyPPO("MlpPolicy", "Pendulum-v1", n_steps=32, batch_size=32, n_epochs=2, seed=0, device="cpu")
    model.learn(5 * 32)  # a full 3-rollout replay, with a policy that has moved since the oldest
    rows = age_gradient.age_gradients(model)
    assert [row["age"] for row in rows] == [0.0, 1.0, 2.0] and all(row["samples"] == 32 for row in rows)

    batch = model._recompute_targets(model._sample_update_data())
    n = batch.returns.shape[0]
    ages = batch.ages.reshape(n)
    advantages = (batch.advantages - batch.advantages.mean()) / (batch.advantages.std() + 1e-8)
    for row in rows:
        mask = ages == row["age"]
        model.policy.log_std.grad = None
        _, log_prob, _ = model.policy.evaluate_actions(batch.observations, batch.actions)
        surrogate = clipped_surrogate(log_prob, batch.old_log_prob, advantages, batch.weights, 0.2)
        (-(surrogate * mask).sum() / n).backward()
        expected = model.policy.log_std.grad.mean() * n / mask.sum()
        assert row["push_down_per_sample"] == pytest.approx(float(expected), rel=1e-4, abs=1e-7)
        assert row["mean_w"] == pytest.approx(float(batch.weights[mask].mean()))
    assert rows[0]["mean_w"] != 1.0  # stored after an update: even the newest rollout is one update old


def test_age_gradient_command_reads_a_run_folders_checkpoint(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    overrides = {"n_steps": 64, "batch_size": 64, "n_epochs": 1, "replay_rollouts": 3, "normalize": True}
    grid = write_grid(
        tmp_path,
        "ages",
        {"offppo": {"algo": "offppo", "hyperparams": None, "overrides": overrides}},
        envs=["Pendulum-v1"],
        seeds=[0],
        n_timesteps=448,
        eval_freq=448,
        checkpoint_freq=256,  # one checkpoint mid-run, with a full replay (4 rollouts collected)
    )
    _, (spec,) = grid_spec.load_grid(grid)
    training.run_one(spec.to_dict(), str(tmp_path / "results"), keep_checkpoint=True)
    run_dir = tmp_path / "results" / spec.run_dir
    age_gradient.main([str(run_dir)])
    lines = [line for line in capsys.readouterr().out.splitlines() if line.startswith(f"| {run_dir} |")]
    assert [line.split(" | ")[2] for line in lines] == ["0", "1", "2"]
    steps = json.loads((run_dir / "checkpoint" / "state.json").read_text())["num_timesteps"]
    assert steps >= 256 and all(line.split(" | ")[1] == str(steps) for line in lines)


def test_age_gradient_needs_a_checkpoint_and_a_gaussian_policy(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="no complete checkpoint"):
        age_gradient.load_checkpoint(tmp_path)
    discrete = OffPolicyPPO("MlpPolicy", "CartPole-v1", n_steps=32, batch_size=32, seed=0, device="cpu")
    with pytest.raises(ValueError, match="needs a Gaussian policy"):
        age_gradient.age_gradients(discrete)
