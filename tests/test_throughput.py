"""The throughput benchmark runs and writes what it reports (no timing is asserted)."""

import json
from pathlib import Path

import pytest
import torch as th

from benchmarks import throughput


@pytest.mark.slow
def test_breakdown_and_replay_scaling_write_their_tables(tmp_path: Path) -> None:
    assert (
        throughput.main(
            [
                "--sections",
                "breakdown,replay_scaling",
                "--envs",
                "Pendulum-v1",
                "--iterations",
                "1",
                "--reps",
                "1",
                "--rollouts",
                "1,2",
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    breakdown = json.loads((tmp_path / "breakdown.json").read_text())["results"]
    pieces = breakdown["offppo"]["per_iteration_seconds"]
    # The pieces are parts of the iteration: none is negative, none exceeds its whole.
    assert all(value >= 0 for value in pieces.values())
    assert pieces["gradient steps"] <= pieces["update total"]
    assert pieces["env stepping"] <= pieces["collection total"]
    scaling = json.loads((tmp_path / "replay_scaling.json").read_text())["results"]
    assert scaling["1"]["replay_steps"] == 1024 and scaling["2"]["replay_steps"] == 2048
    # Pendulum: 3 float32 observations, 1 float32 action, reward, log mu, two flags, a rollout id
    # = 34 bytes, plus the terminal observations of the few truncated steps (200-step episodes).
    assert 34 < scaling["1"]["bytes_per_stored_step"] < 34 + 12 * 1024 / 200 / 1024 + 1
    report = (tmp_path / "THROUGHPUT.md").read_text()
    assert "| gradient steps |" in report and "## ratio" in report and "not run" in report


@pytest.mark.slow
def test_limit_and_reuse_sections_measure_what_they_name(tmp_path: Path) -> None:
    args = ["--iterations", "1", "--reps", "1", "--out", str(tmp_path)]
    assert throughput.main(["--sections", "limit", "--envs", "Pendulum-v1", *args]) == 0
    limit = json.loads((tmp_path / "limit.json").read_text())["results"]["Pendulum-v1"]
    # The loop with a zero-cost policy does everything env stepping alone does, and more.
    assert 0 < limit["median_zero_cost_policy"] < limit["median_env_alone"]
    assert throughput.main(["--sections", "reuse", "--envs", "Hopper-v4", *args]) == 0
    reuse = json.loads((tmp_path / "reuse.json").read_text())["results"]["Hopper-v4"]
    assert set(reuse["median_steps_per_s"]) == {"offppo_reuse", "ppo"} and len(reuse["ratio_per_rep"]) == 1
    # The models are the grid runner's: reuse_confirm.yml's offppo_reuse and main.yml's ppo.
    model = throughput.make_grid_model("offppo_reuse", "Hopper-v4", seed=0)
    assert (model.n_steps, model.batch_size, model.sampling, model.lr_adaptation) == (512, 48, "all", "tv")
    assert model.replay_buffer.capacity == 3 * 512
    report = (tmp_path / "THROUGHPUT.md").read_text()
    assert "## limit" in report and "| Hopper-v4 |" in report


@pytest.mark.slow
def test_compile_gradient_step_flag_reaches_the_models(tmp_path: Path) -> None:
    args = ["--sections", "breakdown", "--envs", "Pendulum-v1", "--iterations", "1", "--out", str(tmp_path)]
    assert throughput.main([*args, "--compile-gradient-step"]) == 0
    assert throughput.make_model("offppo", "Pendulum-v1", "paper", seed=0).compile_gradient_step
    meta = json.loads((tmp_path / "breakdown.json").read_text())["meta"]
    assert "--compile-gradient-step" in meta["command"]
    assert throughput.main(["--sections", "limit", "--envs", "Pendulum-v1", "--reps", "1", "--out", str(tmp_path)]) == 0
    assert not throughput.make_model("offppo", "Pendulum-v1", "paper", seed=0).compile_gradient_step


@pytest.mark.parametrize("algo", ["ppo", "offppo"])
def test_paper_settings_models_are_the_papers_setup(algo: str) -> None:
    # The paper's Setup section, written out here rather than read from sb3_offppo.paper_settings(), which the
    # benchmark now takes them from: K = 1024, M = 32, N = 10, Adam 3e-4, gamma 0.99, lambda 0.95, 64-64 tanh.
    model = throughput.make_model(algo, "Pendulum-v1", "paper", seed=0)
    assert (model.n_steps, model.batch_size, model.n_epochs) == (1024, 32, 10)
    assert (model.learning_rate, model.gamma, model.gae_lambda, model.clip_range(1.0)) == (3e-4, 0.99, 0.95, 0.2)
    assert model.policy.net_arch == dict(pi=[64, 64], vf=[64, 64])
    assert model.policy.activation_fn is th.nn.Tanh
    sb3 = throughput.make_model(algo, "Pendulum-v1", "sb3_default", seed=0)
    assert (sb3.n_steps, sb3.batch_size, sb3.policy.net_arch) == (2048, 64, dict(pi=[64, 64], vf=[64, 64]))
